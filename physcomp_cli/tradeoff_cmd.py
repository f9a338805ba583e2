"""`physcomp tradeoff`."""

from __future__ import annotations

import typer

from physcomp_cli.common import not_yet


def register(app: typer.Typer) -> None:
    @app.command("tradeoff", context_settings={"allow_extra_args": True, "ignore_unknown_options": True})
    def tradeoff():
        """Not yet available."""
        not_yet("tradeoff")
