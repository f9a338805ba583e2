"""Settings: frozen dataclasses filled from YAML (``yaml.safe_load``) and validated.

Each concern owns a frozen dataclass of its settings, and the dataclass field defaults
are the defaults users get (each field documented, with its unit, where it is defined:
``physcomp.fem.static.SolverSettings``, ``physcomp.fem.scene.Scene``,
``physcomp.inverse.settings.OptimizeSettings``, ``physcomp.metrics.settings.EvaluateSettings``,
...).  The YAML files of ``configs/`` (:func:`config_dir`) hold named presets and
overrides only: ``materials.yaml`` the material presets, ``tetrahedralize.yaml`` the
mesh-resolution profiles, ``profiles.yaml`` the speed/accuracy profiles; a manifest or the
command line may override single fields.  :func:`from_mapping` turns a nested mapping into a
dataclass, refusing unknown keys and values of the wrong type with a
:class:`~physcomp.errors.ConfigError` naming the source.
:func:`field_docs`, :func:`field_default` and :func:`field_choices` read a field's docstring,
default and allowed values for help texts (the CLI's), so that none is typed twice.
"""

from __future__ import annotations

import ast
import math
import dataclasses
import functools
import inspect
import typing
from importlib import resources
from pathlib import Path
from typing import Any, Mapping, TypeVar

import yaml

from physcomp.errors import ConfigError, InvalidValue

T = TypeVar("T")


#: PyYAML's safe loader, in C where it is built with libyaml.
_SAFE_LOADER = getattr(yaml, "CSafeLoader", yaml.SafeLoader)


def config_dir() -> Path:
    """The folder of the packaged YAML configs (``configs/`` in the repository)."""
    return Path(str(resources.files("configs")))


def load_yaml(path: str | Path) -> dict:
    """Read a YAML mapping with ``safe_load`` (through libyaml's safe loader where PyYAML has
    it: the same result, 10x faster than the pure-Python parser, which took most of the command
    line's start-up); a clear error if it is not one."""
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as exc:
        raise ConfigError(f"{path}: cannot read ({exc.strerror})") from None
    try:
        data = yaml.load(text, Loader=_SAFE_LOADER)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" at line {mark.line + 1}" if mark is not None else ""
        raise ConfigError(f"{path}: not valid YAML{where}") from None
    if data is None:
        return {}
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: expected a mapping at the top level")
    return data


def _coerce(value: Any, hint: Any, where: str) -> Any:
    origin = typing.get_origin(hint)
    args = typing.get_args(hint)
    if dataclasses.is_dataclass(hint):
        if isinstance(value, hint):
            return value
        if not isinstance(value, Mapping):
            raise ConfigError(f"{where}: expected a mapping")
        return from_mapping(hint, value, where)
    if origin is typing.Union or (origin is not None and str(origin) == "<class 'types.UnionType'>"):
        if value is None and type(None) in args:
            return None
        errors = []
        for arg in args:
            if arg is type(None):
                continue
            try:
                return _coerce(value, arg, where)
            except ConfigError as exc:
                errors.append(str(exc))
        raise ConfigError(errors[0] if errors else f"{where}: invalid value {value!r}")
    if origin is typing.Literal:
        return check_choice(value, args, where)
    if origin in (tuple, list):
        if not isinstance(value, (list, tuple)):
            raise ConfigError(f"{where}: expected a list")
        item = args[0] if args else Any
        return tuple(_coerce(v, item, f"{where}[{i}]") for i, v in enumerate(value))
    if hint is float:
        if isinstance(value, str):
            # YAML 1.1 (PyYAML) reads exponents without a sign, such as 5.0e5, as strings.
            try:
                number = float(value)
            except ValueError:
                raise ConfigError(f"{where}: expected a number, got {value!r}") from None
            if math.isnan(number):
                raise ConfigError(f"{where}: expected a number, got nan")
            return number
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f"{where}: expected a number, got {value!r}")
        if math.isnan(value):
            raise ConfigError(f"{where}: expected a number, got nan")
        return float(value)
    if hint is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"{where}: expected an integer, got {value!r}")
        return value
    if hint is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"{where}: expected true or false, got {value!r}")
        return value
    if hint is str:
        if not isinstance(value, str):
            raise ConfigError(f"{where}: expected a string, got {value!r}")
        return value
    return value


@functools.cache
def _type_hints(cls: type) -> dict[str, Any]:
    """``typing.get_type_hints`` of a dataclass, evaluated once per class (its annotations are
    strings; read only)."""
    return typing.get_type_hints(cls)


def from_mapping(cls: type[T], data: Mapping[str, Any], where: str = "settings") -> T:
    """Build the frozen dataclass ``cls`` from ``data``; missing fields keep defaults.

    Unknown keys and values of the wrong type raise ConfigError naming ``where``.
    """
    hints = _type_hints(cls)
    names = {f.name for f in dataclasses.fields(cls)}
    unknown = sorted(set(data) - names)
    if unknown:
        raise ConfigError(f"{where}: unknown setting(s) {', '.join(unknown)} "
                          f"(known: {', '.join(sorted(names))})")
    kwargs = {k: _coerce(v, hints[k], f"{where}.{k}") for k, v in data.items()}
    try:
        return cls(**kwargs)
    except (TypeError, ValueError, ConfigError) as exc:   # the checks of __post_init__
        raise ConfigError(f"{where}: {exc}") from None


def replace(obj: T, overrides: Mapping[str, Any] | None, where: str = "settings") -> T:
    """A copy of the dataclass ``obj`` with (possibly nested) ``overrides`` applied."""
    if not overrides:
        return obj
    merged = merge(to_dict(obj), overrides)
    return from_mapping(type(obj), merged, where)


def merge(base: Mapping[str, Any], over: Mapping[str, Any]) -> dict:
    """Recursive dict merge: values in ``over`` win, nested mappings merge."""
    out = dict(base)
    for key, value in over.items():
        if isinstance(value, Mapping) and isinstance(out.get(key), Mapping):
            out[key] = merge(out[key], value)
        else:
            out[key] = value
    return out


def to_dict(obj: Any) -> Any:
    """Plain (YAML/JSON-safe) nested dict of a settings dataclass."""
    if dataclasses.is_dataclass(obj):
        return {f.name: to_dict(getattr(obj, f.name)) for f in dataclasses.fields(obj)}
    if isinstance(obj, Mapping):
        return {key: to_dict(value) for key, value in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [to_dict(v) for v in obj]
    return obj


def check_choice(value: Any, choices: typing.Iterable[Any], where: str) -> Any:
    """``value`` when it is one of ``choices``, else a ConfigError naming ``where``."""
    choices = tuple(choices)
    if value not in choices:
        raise ConfigError(f"{where}: {value!r} is not one of {', '.join(map(str, choices))}")
    return value


def preset(presets: Mapping[str, T], name: str, kind: str) -> T:
    """``presets[name]``, or a ConfigError naming the ``kind`` of preset and the known names."""
    if name not in presets:
        raise ConfigError(f"unknown {kind} preset {name!r} (known: {', '.join(sorted(presets))})")
    return presets[name]


def _field(cls: type, name: str) -> dataclasses.Field:
    for f in dataclasses.fields(cls):
        if f.name == name:
            return f
    raise KeyError(f"{cls.__name__} has no field {name!r}")


def field_default(cls: type, name: str) -> Any:
    """The default of the dataclass field ``cls.name`` (a factory's value for mutable ones)."""
    f = _field(cls, name)
    if f.default is not dataclasses.MISSING:
        return f.default
    if f.default_factory is not dataclasses.MISSING:
        return f.default_factory()
    raise KeyError(f"{cls.__name__}.{name} has no default")


def field_choices(cls: type, name: str) -> tuple:
    """The values a ``Literal[...]`` field (or ``Literal[...] | None``) may take, in order."""
    hint = _type_hints(cls)[_field(cls, name).name]
    for candidate in (hint, *typing.get_args(hint)):
        if typing.get_origin(candidate) is typing.Literal:
            return typing.get_args(candidate)
    raise TypeError(f"{cls.__name__}.{name} is not a Literal field")


@functools.cache
def field_docs(cls: type) -> dict[str, str]:
    """{field name: its attribute docstring, white space folded} of a dataclass and its bases.

    Read from the class source: the string literal right under an annotated field.
    """
    docs: dict[str, str] = {}
    for klass in reversed(cls.__mro__):
        try:
            body = _class_nodes(inspect.getsourcefile(klass))[klass.__qualname__].body
        except (OSError, TypeError, KeyError):      # no source (a builtin, a class in a function)
            continue
        for node, after in zip(body, body[1:]):
            if (isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name)
                    and isinstance(after, ast.Expr) and isinstance(after.value, ast.Constant)
                    and isinstance(after.value.value, str)):
                docs[node.target.id] = " ".join(after.value.value.split())
    return docs


@functools.cache
def _class_nodes(filename: str) -> dict[str, ast.ClassDef]:
    """{qualified name: its ClassDef} of the classes of a source file, parsed once per file
    (inspect.getsource parses a class's whole module again for each class: the command
    line's help reads a dozen)."""
    nodes: dict[str, ast.ClassDef] = {}

    def visit(body: list, prefix: str) -> None:
        for node in body:
            if isinstance(node, ast.ClassDef):
                nodes.setdefault(prefix + node.name, node)
                visit(node.body, f"{prefix}{node.name}.")

    visit(ast.parse(Path(filename).read_text(encoding="utf-8")).body, "")
    return nodes


def format_value(value: Any) -> str:
    """A setting's value as a user types it: 1e-06, 200, true, none, fast,paper."""
    if isinstance(value, bool):
        return str(value).lower()
    if value is None:
        return "none"
    if isinstance(value, float):
        return f"{value:g}"
    if isinstance(value, (list, tuple)):
        return ",".join(format_value(v) for v in value)
    return str(value)


#: The ranges a numeric setting may be restricted to: name -> (description, test).  NaN
#: fails every test; ``inf`` passes only where the description says so.
RANGES = {
    "positive": ("a positive number", lambda v: 0 < v < math.inf),
    "positive or inf": ("a positive number (inf: no limit)", lambda v: v > 0),
    ">= 0": ("a number >= 0", lambda v: 0 <= v < math.inf),
    "int >= 0": ("an integer >= 0", lambda v: v >= 0),
    "int >= 1": ("an integer >= 1", lambda v: v >= 1),
    "(0, 1)": ("a number in (0, 1)", lambda v: 0 < v < 1),
    "(0, 1]": ("a number in (0, 1]", lambda v: 0 < v <= 1),
    "[0, 1]": ("a number in [0, 1]", lambda v: 0 <= v <= 1),
    "[0, 1)": ("a number in [0, 1)", lambda v: 0 <= v < 1),
}


def check_ranges(obj: Any, ranges: Mapping[str, str]) -> None:
    """ValueError ``"FIELD: expected DESCRIPTION, got VALUE"`` for the first field of the
    settings dataclass ``obj`` outside its range (``ranges``: field -> a key of
    :data:`RANGES`; a None value passes, for fields that allow it).  Called from the
    dataclasses' ``__post_init__``; :func:`from_mapping` prefixes where the value came from.
    """
    for name, key in ranges.items():
        value = getattr(obj, name)
        description, test = RANGES[key]
        if value is not None and not test(value):
            raise InvalidValue(f"{name}: expected {description}, got {value!r}")
