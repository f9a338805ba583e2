"""`physcomp optimize`."""

from __future__ import annotations

import typer

from physcomp_cli.common import not_yet


def register(app: typer.Typer) -> None:
    @app.command("optimize", context_settings={"allow_extra_args": True, "ignore_unknown_options": True})
    def optimize():
        """Not yet available."""
        not_yet("optimize")
