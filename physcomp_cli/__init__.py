"""The ``physcomp`` command line (Typer): parse, call :mod:`pipelines`, print."""
