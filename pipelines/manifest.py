"""The data manifest: which baseline outputs to process, and with what material and task.

A manifest is a YAML file (paths relative to it)::

    defaults:                  # all optional
      material: {E: [5.0e+4, 5.0e+5], nu: 0.45, rho: 1000}   # candidate E: the softest that
                               # holds, per shape (the default); or one E (E: 5.0e+5), or a
                               # preset name (configs/materials.yaml): E fixed
      size_m: 0.05             # longest side after normalization [m] (default 0.05)
      profile: paper           # fast | paper | accurate (configs/profiles.yaml)
      task: both               # match | stand | both
      up: z                    # up axis of the outputs: x y z -x -y -z
      scene: resting                              # or glued, or overrides of physcomp.fem.scene.Scene
      camera: {margin: 0.1}                       # overrides of physcomp.metrics.render.CameraSettings
    entries:
      - id: bunny_triposr      # unique; letters, digits, . _ -; used in file names
        method: TripoSR        # the baseline that produced the output
        path: meshes/bunny.obj # surface or tet mesh
        image: images/bunny.png   # optional target picture
        up: y                  # optional up axis (default from defaults, else z)
        rotation: [0, 0, 90]   # optional Euler angles [deg] about x, y, z, applied after `up`
        material: {E: 5.0e+4}  # optional override of fields of the default material
        task: match            # optional override
        size_m: 0.025          # optional override
        scene: {fixed_vertices: fixed.txt}        # optional override (paths relative)
        view: triposr          # optional camera of the image: a preset (configs/views.yaml) or
                               # {azimuth_deg: 90, elevation_deg: 10, distance: 2.0}; without
                               # one, an image's view is searched (physcomp.metrics.view)

:func:`load_manifest` validates everything it can without reading the meshes and
raises one :class:`~physcomp.errors.ConfigError` listing every problem, each
naming the manifest file and the entry.  A missing or unreadable mesh is not a
manifest error: that entry fails alone when it runs.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

from physcomp.errors import ConfigError, PhyscompError
from physcomp.fem.material import Material, load_material
from physcomp.fem.scene_settings import Scene
from physcomp.inverse.settings import DEFAULT_CANDIDATES, OptimizeSettings
from physcomp.mesh.settings import UP_ROTATION_ROWS
from physcomp.metrics.settings import CameraSettings
from physcomp.metrics.view_spec import View, load_view
from physcomp.settings import (check_choice, field_choices, field_default, from_mapping, load_yaml,
                               merge)
from pipelines.config import check_size, profile_names

#: Optimization tasks: those of :class:`physcomp.inverse.OptimizeSettings` ``task``.
TASKS: tuple[str, ...] = field_choices(OptimizeSettings, "task")
#: Up axes a file may have: those :data:`physcomp.mesh.surface.UP_ROTATIONS` turns to +z.
UP_AXES: tuple[str, ...] = tuple(UP_ROTATION_ROWS)
_ID = re.compile(r"[A-Za-z0-9][A-Za-z0-9._-]*")
_TOP_KEYS = ("defaults", "entries", "description")
_DEFAULT_KEYS = ("material", "size_m", "profile", "task", "up", "scene", "camera")
_ENTRY_KEYS = ("id", "method", "path", "image", "up", "rotation", "material", "task", "size_m",
               "scene", "view")


@dataclass(frozen=True)
class Entry:
    """One baseline output to process, with its resolved per-entry settings."""

    id: str
    """Unique name, used in file names and the tables' ``shape_id``."""
    method: str
    """The reconstruction method that produced the output (the tables group by it)."""
    path: Path
    """Absolute path of the surface or tet mesh."""
    index: int = 0
    """Position in the manifest (0-based); shards deal entries by it."""
    image: Path | None = None
    """Absolute path of the target picture, or None (render the target geometry)."""
    up: str = "z"
    """Up axis of the file: one of :data:`UP_AXES`."""
    rotation: tuple[float, ...] | None = None
    """Euler angles [deg] about x, y, z applied after the up axis, or None."""
    material: Material = field(default_factory=Material)
    """Material of the shape (defaults merged with the entry's override): nu, rho, the preset
    name, and E where the manifest fixes it (one E, or a preset); with ``E_candidates`` its
    E is the stiffest candidate, and the E a shape takes is the material rule's (recorded in
    the rows)."""
    E_candidates: tuple[float, ...] = DEFAULT_CANDIDATES
    """Candidate Young's moduli [Pa] of the material rule (SPEC section 2): the shape takes the
    softest at which its baseline holds (physcomp.inverse.material_rule); empty where the
    manifest fixes E."""
    task: str = field_default(OptimizeSettings, "task")
    """Optimization task: one of :data:`TASKS`."""
    size_m: float | None = None
    """Longest side after normalization [m]; None: the run's ``size_m``."""
    scene: Mapping[str, Any] = field(default_factory=dict)
    """Overrides of the run's Scene (``fixed_vertices`` made absolute)."""
    view: View | None = None
    """Camera of the target image, or None (search it for an image, else the default camera)."""


@dataclass(frozen=True)
class Manifest:
    """A validated manifest."""

    path: Path
    """Absolute path of the manifest file."""
    entries: tuple[Entry, ...]
    """The entries in manifest order."""
    profile: str | None = None
    """The profile named in ``defaults`` (the command line may override it)."""
    settings_overrides: Mapping[str, Any] = field(default_factory=dict)
    """Run-level settings from ``defaults`` (size_m, evaluate.camera), as PipelineSettings overrides."""


def load_manifest(path: str | Path) -> Manifest:
    """Read and validate a manifest; one ConfigError listing all problems."""
    path = Path(path).resolve()
    data = load_yaml(path)
    problems = _Problems(path)
    for key in sorted(set(data) - set(_TOP_KEYS)):
        problems.add(None, f"unknown top-level key {key!r} (known: {', '.join(_TOP_KEYS)})")
    defaults = data.get("defaults") or {}
    if not isinstance(defaults, Mapping):
        problems.add(None, "defaults: expected a mapping")
        defaults = {}
    base = _defaults(defaults, path, problems)
    raw_entries = data.get("entries")
    if not isinstance(raw_entries, list) or not raw_entries:
        problems.add(None, "entries: expected a non-empty list of entries")
        raw_entries = []
    entries, seen = [], {}
    for index, raw in enumerate(raw_entries):
        entry = _entry(index, raw, base, path, problems)
        if entry is None:
            continue
        if entry.id in seen:
            problems.add(_label(index, entry.id), f"duplicate id (also entry #{seen[entry.id]})")
            continue
        seen[entry.id] = index
        entries.append(entry)
    problems.raise_if_any()
    overrides = {}
    if "size_m" in defaults:
        overrides["size_m"] = base["size_m"]
    if "camera" in defaults:
        overrides["evaluate"] = {"camera": dict(defaults["camera"])}
    return Manifest(path=path, entries=tuple(entries), profile=defaults.get("profile"),
                    settings_overrides=overrides)


class _Problems:
    """Collects the problems of one manifest file; raises them together."""

    def __init__(self, path: Path):
        self.path = path
        self.items: list[str] = []

    def add(self, where: str | None, problem: str) -> None:
        self.items.append(f"{where}: {problem}" if where else problem)

    def check(self, where: str | None, func, *args):
        """``func(*args)``; a PhyscompError becomes a problem and the result None."""
        try:
            return func(*args)
        except PhyscompError as exc:
            self.add(where, str(exc))
            return None

    def raise_if_any(self) -> None:
        if len(self.items) == 1:
            raise ConfigError(f"{self.path}: {self.items[0]}")
        if self.items:
            lines = "\n".join(f"  - {item}" for item in self.items)
            raise ConfigError(f"{self.path}: {len(self.items)} problems:\n{lines}")


def _label(index: int, entry_id: Any = None) -> str:
    return f"entry #{index}" + (f" ({entry_id})" if isinstance(entry_id, str) else "")


def _defaults(raw: Mapping, path: Path, problems: _Problems) -> dict:
    """The entry defaults from the ``defaults`` section, each validated."""
    where = "defaults"
    for key in sorted(set(raw) - set(_DEFAULT_KEYS)):
        problems.add(where, f"unknown key {key!r} (known: {', '.join(_DEFAULT_KEYS)})")
    base = {k: field_default(Entry, k) for k in ("material", "E_candidates", "task", "up",
                                                 "size_m", "scene")}
    if "material" in raw:
        base["material"], base["E_candidates"] = problems.check(
            where, load_material_spec, raw["material"], (Material(), DEFAULT_CANDIDATES)) \
            or (Material(), DEFAULT_CANDIDATES)
    for key, check in _FIELD_CHECKS:
        if key in raw:
            base[key] = problems.check(where, check, raw[key], key)
    if "scene" in raw:
        base["scene"] = problems.check(where, _scene, raw["scene"], path.parent) or {}
    if "camera" in raw:
        problems.check(where, _section, CameraSettings, raw["camera"], "camera")
    if "profile" in raw:
        problems.check(where, check_choice, raw["profile"], profile_names(), "profile")
    return base


def _entry(index: int, raw: Any, base: dict, path: Path, problems: _Problems) -> Entry | None:
    if not isinstance(raw, Mapping):
        problems.add(_label(index), "expected a mapping with id, method and path")
        return None
    where = _label(index, raw.get("id"))
    before = len(problems.items)
    for key in sorted(set(raw) - set(_ENTRY_KEYS)):
        problems.add(where, f"unknown key {key!r} (known: {', '.join(_ENTRY_KEYS)})")
    for key in ("id", "method", "path"):
        if not isinstance(raw.get(key), str) or not raw[key].strip():
            problems.add(where, f"{key}: required, a non-empty string")
    if isinstance(raw.get("id"), str) and raw["id"] and not _ID.fullmatch(raw["id"]):
        problems.add(where, "id: use only letters, digits, '.', '_' and '-' "
                            "(it names files), starting with a letter or digit")
    image = raw.get("image")
    if image is not None and not isinstance(image, str):
        problems.add(where, "image: expected a path (string)")
    material = (base["material"], base["E_candidates"])
    if "material" in raw:
        material = problems.check(where, load_material_spec, raw["material"], material)
    values = {k: base[k] for k in ("task", "up", "size_m")}
    for key, check in _FIELD_CHECKS:
        if key in raw:
            values[key] = problems.check(where, check, raw[key], key)
    rotation = problems.check(where, _rotation, raw["rotation"]) if "rotation" in raw else None
    view = problems.check(where, load_view, raw["view"]) if "view" in raw else None
    scene = base["scene"]
    if "scene" in raw:
        scene = merge(scene, problems.check(where, _scene, raw["scene"], path.parent) or {})
    if len(problems.items) > before:
        return None
    return Entry(id=raw["id"], method=raw["method"], path=(path.parent / raw["path"]).resolve(),
                 index=index, image=(path.parent / image).resolve() if image else None,
                 up=values["up"], rotation=rotation, material=material[0],
                 E_candidates=material[1], task=values["task"],
                 size_m=values["size_m"], scene=scene, view=view)


def load_material_spec(value: Any, base: tuple[Material, tuple[float, ...]]
                       ) -> tuple[Material, tuple[float, ...]]:
    """(material, E candidates) of a manifest's ``material`` over ``base`` (the same pair of
    the defaults): a mapping whose E is a list gives the rule's candidates (the material's E
    the stiffest of them); a single E or a preset fixes E (no candidates); a mapping without
    E changes only nu/rho and keeps the base's E or candidates.  ConfigError on bad values."""
    material, candidates = base
    if isinstance(value, Mapping) and isinstance(value.get("E"), (list, tuple)):
        chosen = _candidates(value["E"])
        return load_material({**value, "E": chosen[-1]}, material), chosen
    fixed = isinstance(value, str) or (isinstance(value, Mapping)
                                       and ("E" in value or "preset" in value))
    return load_material(value, material), () if fixed else candidates


def _candidates(values: list) -> tuple[float, ...]:
    good = [v for v in values if isinstance(v, (int, float)) and not isinstance(v, bool)
            and 0 < v < float("inf")]
    if not values or len(good) != len(values):
        raise ConfigError(f"material: E: expected a positive number [Pa] or a non-empty list of "
                          f"them, got {list(values)!r}")
    return tuple(sorted({float(v) for v in good}))


def _task(value: Any, key: str) -> str:
    return check_choice(value, TASKS, key)


def _up(value: Any, key: str) -> str:
    return check_choice(value, UP_AXES, key)


#: The fields that ``defaults`` and entries both may set, with their checks.
_FIELD_CHECKS = (("task", _task), ("up", _up), ("size_m", check_size))


def _rotation(value: Any) -> tuple[float, ...]:
    if (not isinstance(value, (list, tuple)) or len(value) != 3
            or not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in value)):
        raise ConfigError(f"rotation: expected 3 Euler angles in degrees [x, y, z], got {value!r}")
    return tuple(float(v) for v in value)


def _section(cls: type, value: Any, key: str):
    if not isinstance(value, Mapping):
        raise ConfigError(f"{key}: expected a mapping")
    return from_mapping(cls, value, key)


def _scene(value: Any, folder: Path) -> dict:
    """Scene overrides, validated against Scene; a ``fixed_vertices`` file path made absolute
    (it is read when the stage runs: pipelines.scenes); ``resting`` or ``glued`` alone names
    the kind, and an attachment (``fix_below``, ``fixed_vertices``) without a kind is glued."""
    if isinstance(value, str):
        value = {"kind": value}
    if not isinstance(value, Mapping):
        raise ConfigError("scene: expected a mapping, or resting | glued")
    if "kind" not in value and ("fix_below" in value or "fixed_vertices" in value):
        value = {**value, "kind": "glued"}      # an attachment is the glued scene, as --fix-below
    path = value.get("fixed_vertices")
    _section(Scene, {k: v for k, v in value.items() if not (k == "fixed_vertices" and isinstance(path, str))},
             "scene")
    value = dict(value)
    if isinstance(path, str):
        value["fixed_vertices"] = str((folder / path).resolve())
    return value
