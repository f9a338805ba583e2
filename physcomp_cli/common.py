"""What every command shares: the error boundary, the console, and the shared options.

Help texts that describe a setting are made from the settings dataclasses (the field's
docstring, choices and default: :func:`physcomp.settings.field_docs` and friends) and the
default profile, so no default is typed twice.
"""

import contextlib
import functools
import inspect
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, List, Optional

import typer

from physcomp.errors import PhyscompError
from physcomp.fem.material import Material
from physcomp.settings import field_default, field_docs, format_value
from pipelines.config import DEFAULT_PROFILE, profile_names
from pipelines.lock import Terminated


class LazyConsole:
    """A rich Console made when first used (importing rich takes 40 ms, and --help, which Typer
    formats without it here, needs none); its attributes are the Console's, :attr:`console`
    is the Console itself (for rich's own classes)."""

    def __init__(self, **options):
        self._options = options

    @functools.cached_property
    def console(self):
        # heavy (rich, 40 ms): imported when a command first prints
        from rich.console import Console

        return Console(**self._options)

    def __getattr__(self, name: str):
        return getattr(self.console, name)


console = LazyConsole(stderr=False, highlight=False)
err_console = LazyConsole(stderr=True, highlight=False)

#: Set by the ``--debug`` option of the app callback: show tracebacks.
state = {"debug": False}


def user_errors(func):
    """Turn a PhyscompError into one line on stderr and its exit code.

    With ``physcomp --debug`` the traceback is shown instead.
    """

    @functools.wraps(func)
    def wrapper(*args, **kwargs):
        try:
            return func(*args, **kwargs)
        except PhyscompError as exc:
            if state["debug"]:
                raise
            err_console.print(f"error: {exc}", markup=False, soft_wrap=True)
            raise typer.Exit(exc.exit_code) from None
        except KeyboardInterrupt:
            err_console.print("interrupted", markup=False)
            raise typer.Exit(130) from None
        except Terminated as exc:          # SIGTERM during a run: as Ctrl-C, its own code
            err_console.print("interrupted by SIGTERM", markup=False)
            raise typer.Exit(exc.code) from None

    return wrapper


def add_command(app: typer.Typer, name: str, command) -> None:
    """Add the plain function ``command`` to ``app`` as ``physcomp NAME``, behind
    :func:`user_errors`."""
    app.command(name)(user_errors(command))


def compile_note() -> str:
    """"compiling kernels (first run only)" when the compiled loops are neither built ahead of
    time nor in numba's cache (the work that follows compiles them first: once per install or
    source change, numba's cache keeps them for every later run), else ""."""
    from physcomp.fem.compiled import cached   # heavy: the loops (the work needs them anyway)

    return "" if cached() else "compiling kernels (first run only)"


@contextlib.contextmanager
def working(text: str):
    """A spinner on stderr saying ``text`` while the work runs, and first, where it applies,
    that the kernels are being compiled (:func:`compile_note`).  Shown on a terminal only,
    like every progress display, so that a log keeps its one line per error."""
    if not err_console.is_terminal:      # (rich's status display: 13 ms of imports)
        yield
        return
    note = compile_note()
    with err_console.status(f"{note}, then {text}" if note else text):
        yield


def material_from_options(name, E, nu, rho) -> Material:
    """A Material from ``--material NAME`` and the ``--E/--nu/--rho`` overrides."""
    from physcomp.fem.material import load_material

    overrides = {k: v for k, v in (("E", E), ("nu", nu), ("rho", rho)) if v is not None}
    base = load_material(name) if name else load_material(None)
    return load_material(overrides, base=base) if overrides else base


def scene_options(fixed: Path | None, fix_below: float | None,
                  contact: bool | None = None) -> dict:
    """The Scene fields set by ``--fixed FILE``, ``--fix-below H`` (both make the scene
    glued) and ``--contact/--no-contact`` (unset options keep the profile's; ``--set
    scene.kind=glued`` is the band rule alone), as overrides for
    :func:`pipelines.config.shape_settings`."""
    from pipelines.checks import input_file

    out: dict = {}
    if fixed is not None:   # an explicit attachment is the glued scene (the reference's)
        out.update(kind="glued", fixed_vertices=str(input_file(fixed)))
    if fix_below is not None:
        out.update(kind="glued", fix_below=fix_below)
    if contact is not None:
        out["contact"] = contact
    return out


def parse_sets(items: List[str] | None) -> dict:
    """``section.field=value`` strings (``--set``, None: none) -> nested overrides."""
    from physcomp.errors import ConfigError
    from physcomp.settings import merge

    out: dict = {}
    for item in items or ():
        key, sep, value = item.partition("=")
        if not sep or not key.strip():
            raise ConfigError(f"--set {item!r}: expected section.field=value, e.g. solver.tol=1e-8")
        nested: dict = {}
        node = nested
        parts = key.strip().split(".")
        for part in parts[:-1]:
            node = node.setdefault(part, {})
        node[parts[-1]] = _value(value.strip())
        out = merge(out, nested)
    return out


def _value(text: str):
    """A number when ``text`` is one (also ``1e-8``, which YAML 1.1 reads as a string), else
    the YAML value (true, null, [1, 2], a string); text that is not YAML stays a string (the
    settings then say what they expected)."""
    import yaml

    for kind in (int, float):
        try:
            return kind(text)
        except ValueError:
            pass
    try:
        return yaml.safe_load(text)
    except yaml.YAMLError:
        return text


def profile_help(default: str = DEFAULT_PROFILE) -> str:
    """Help of a ``--profile`` option: the profiles of configs/profiles.yaml and the default."""
    try:
        names = " | ".join(_profile_names())
    except PhyscompError:   # a broken profiles.yaml is reported when a command loads it
        names = "a profile"
    return f"{names} (configs/profiles.yaml); default: {default}."


@functools.cache
def _profile_names() -> tuple[str, ...]:
    """The profiles of configs/profiles.yaml, read once for the help of every ``--profile``."""
    return tuple(profile_names())


@functools.cache
def _default_settings():
    """The settings of the default profile, or None when configs/profiles.yaml is broken (a
    command that loads it then says so)."""
    from pipelines.config import load_settings

    try:
        return load_settings(DEFAULT_PROFILE)
    except PhyscompError:
        return None


def setting_help(section: str, name: str) -> str:
    """Help of an option that overrides the profile's ``section.name`` (a field of a section
    of PipelineSettings): the field's choices when it has a fixed set, its docstring, and its
    value in the default profile."""
    from physcomp.settings import field_choices
    from pipelines.config import PipelineSettings

    cls = type(field_default(PipelineSettings, section))
    try:
        choices = f"{', '.join(map(str, field_choices(cls, name)))}: "
    except TypeError:
        choices = ""
    settings = _default_settings()
    current = "" if settings is None else \
        f" ({DEFAULT_PROFILE}: {format_value(getattr(getattr(settings, section), name))})"
    return f"{choices}{field_docs(cls)[name]} Default: the profile's{current}."


def _material_help() -> str:
    parts = [f"{name} {format_value(field_default(Material, name))}" for name in ("E", "nu", "rho")]
    return f"Material preset of configs/materials.yaml (default: {', '.join(parts)})."


# Options shared by the commands that simulate (simulate, optimize, tradeoff).
MaterialOption = Annotated[Optional[str], typer.Option("--material", help=_material_help())]
EOption = Annotated[Optional[float], typer.Option("--E", help=field_docs(Material)["E"])]
NuOption = Annotated[Optional[float], typer.Option("--nu", help=field_docs(Material)["nu"])]
RhoOption = Annotated[Optional[float], typer.Option("--rho", help=field_docs(Material)["rho"])]
FixedOption = Annotated[Optional[Path], typer.Option(
    "--fixed", help="File of 0-based vertex indices to fix, one per line: the glued scene "
    "(replaces the --fix-below rule; the default scene rests on the floor).")]
FixBelowOption = Annotated[Optional[float], typer.Option(
    "--fix-below", help=setting_help("scene", "fix_below"))]
ContactOption = Annotated[Optional[bool], typer.Option(
    "--contact/--no-contact", help=setting_help("scene", "contact"))]


@dataclass(frozen=True)
class PhysicalOptions:
    """The material and scene options of a command that simulates (:func:`physical_options`)."""

    material: str | None = None
    E: float | None = None
    nu: float | None = None
    rho: float | None = None
    fixed: Path | None = None
    fix_below: float | None = None
    contact: bool | None = None

    def the_material(self) -> Material:
        """The Material of ``--material`` and ``--E/--nu/--rho``."""
        return material_from_options(self.material, self.E, self.nu, self.rho)

    def scene(self) -> dict:
        """The Scene overrides of ``--fixed``, ``--fix-below`` and ``--contact``."""
        return scene_options(self.fixed, self.fix_below, self.contact)


#: The options of :class:`PhysicalOptions`, declared once for every command that takes them.
_PHYSICAL = {"material": MaterialOption, "E": EOption, "nu": NuOption, "rho": RhoOption,
             "fixed": FixedOption, "fix_below": FixBelowOption, "contact": ContactOption}


def physical_options(*, without: tuple[str, ...] = ()):
    """Decorator of a command: adds the material and scene options (those not ``without``)
    after the command's own and hands them to it as its ``physical`` parameter, a
    :class:`PhysicalOptions`."""
    def decorate(func):
        names = [n for n in _PHYSICAL if n not in without]
        own = [p for p in inspect.signature(func, eval_str=True).parameters.values()
               if p.name != "physical"]
        extra = [inspect.Parameter(n, inspect.Parameter.POSITIONAL_OR_KEYWORD, default=None,
                                   annotation=_PHYSICAL[n]) for n in names]

        @functools.wraps(func)
        def command(*args, **kwargs):
            physical = PhysicalOptions(**{n: kwargs.pop(n, None) for n in names})
            return func(*args, physical=physical, **kwargs)

        command.__signature__ = inspect.Signature(own + extra)
        command.__annotations__ = {p.name: p.annotation for p in own + extra}
        return command
    return decorate


BreakLockOption = Annotated[bool, typer.Option(
    "--break-lock", help="Take over the run folder's lock even from a writer that seems alive "
    "(one on another host, killed less than lock.stale_after_s ago; docs/pipeline.md).")]
JobsOption = Annotated[int, typer.Option(
    "--jobs", "-j", help="Entries in parallel (local processes; BLAS threads are split "
    "among them).")]
SetsOption = Annotated[Optional[List[str]], typer.Option(
    "--set", help="Override a setting of the profile: section.field=value (repeatable), e.g. "
    "solver.tol=1e-8 (sections: the fields of physcomp.profiles.PipelineSettings).")]
