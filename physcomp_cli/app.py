"""The ``physcomp`` Typer application: one module per command, registered here."""

import gc

import typer

from physcomp import __version__
from physcomp_cli import common

app = typer.Typer(
    name="physcomp",
    help="Make single-image 3D reconstructions physical: tetrahedralize, optimize the rest "
    "shape under gravity, evaluate five physical metrics.",
    no_args_is_help=True,
    pretty_exceptions_enable=False,  # plain tracebacks for cluster logs
    add_completion=False,
    rich_markup_mode=None,  # help texts hold units in brackets, e.g. [Pa]: not markup
    # the root's --help unset is False, not None: Typer checks a None flag's value with
    # pydantic, which every `physcomp COMMAND ...` then imported (0.15 s of `COMMAND --help`)
    context_settings={"default_map": {"help": False}},
)


def _version(value: bool):
    if value:
        typer.echo(f"physcomp {__version__}")
        raise typer.Exit()


@app.callback()
def _root(
    debug: bool = typer.Option(False, "--debug", help="Show full tracebacks on errors."),
    version: bool = typer.Option(False, "--version", callback=_version, is_eager=True,
                                 help="Print the version and exit."),
):
    common.state["debug"] = debug


def _register():
    from physcomp_cli import (ablation_cmd, evaluate_cmd, optimize_cmd, report_cmd, run_cmd,
                              simulate_cmd, tetrahedralize_cmd, tradeoff_cmd)

    for module in (tetrahedralize_cmd, simulate_cmd, optimize_cmd, evaluate_cmd, run_cmd,
                   report_cmd, tradeoff_cmd, ablation_cmd):
        module.register(app)


_register()


def main():
    """The ``physcomp`` script: the app, in a process that ends when it returns."""
    try:
        app()
    finally:
        # The process ends here: frozen, the objects the solver stack made (1.4 million after
        # the e547 solve) are spared the interpreter's last collection, 0.4 s of its exit.
        gc.freeze()


if __name__ == "__main__":
    main()
