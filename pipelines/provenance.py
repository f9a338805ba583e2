"""Provenance: what every result records about how it was made, in one format.

:func:`provenance` is the one place that says what a result was computed from; the
tetrahedralize sidecar (``mesh.json``), the simulate sidecar, the optimize stage's
``summary.json``, each shape of ``metrics.h5``, ``run.json`` and ``tradeoff.json``
all store its dict under the key ``provenance``::

    settings    {name: the settings dataclass or value, as plain data}
    inputs      {name: {"file": path, "sha256": digest}} of the input files
    versions    physcomp, Python and the libraries the numbers depend on
    host        machine name, platform and the CPUs of the allocation
    created_at  UTC time of the record (ISO 8601)

``inputs`` uses the same ``{"file", "sha256"}`` description as the cache keys of
:mod:`pipelines.runner`, so a result can be traced to the exact bytes it came from.
"""

from __future__ import annotations

import datetime
import functools
import platform
from pathlib import Path
from typing import Any, Mapping

from physcomp import __version__
from physcomp.errors import InputError
from physcomp.settings import to_dict
from pipelines.backends import available_cpus
from pipelines.store import file_digest

#: Distributions whose versions are recorded (besides physcomp and Python).
LIBRARIES = ("numpy", "scipy", "numba", "meshio", "trimesh", "h5py", "gmsh", "mmgpy", "libigl",
             "pytetwild", "mujoco", "scikit-sparse")


@functools.cache
def software_versions() -> dict:
    """{name: version} of physcomp, Python, :data:`LIBRARIES`, the usable linear solvers and
    the form of the compiled loops (:mod:`physcomp.fem.compiled`: ahead of time, as its module,
    or numba)."""
    # heavy (physcomp.fem.linsolve, physcomp.fem.compiled: the solver stack): imported when used
    from physcomp.fem import compiled
    from physcomp.fem.linsolve import available_backends

    out: dict[str, Any] = {"physcomp": __version__, "python": platform.python_version()}
    out.update({name: distribution_version(name) for name in LIBRARIES})
    out["linear_solvers"] = available_backends()
    out["compiled_loops"] = compiled.description()
    return out


def distribution_version(name: str) -> str | None:
    """The installed version of distribution ``name`` (None if it is not installed): the
    ``Version`` field of its core metadata's header, read without parsing the whole file as
    ``importlib.metadata.version`` does (16 ms for mujoco's 230 kB of metadata; 50 ms for
    :data:`LIBRARIES`, at every command)."""
    from importlib.metadata import PackageNotFoundError, distribution   # heavy: 0.09 s alone

    try:
        dist = distribution(name)
    except PackageNotFoundError:
        return None
    text = dist.read_text("METADATA") or dist.read_text("PKG-INFO") or ""   # (an .egg-info)
    for line in text.splitlines():
        if not line:                          # the header ends at the first empty line
            break
        if line.startswith("Version:"):
            return line.removeprefix("Version:").strip()
    return None


def host() -> dict:
    """The machine: its name, platform and the CPUs this process may use."""
    return {"name": platform.node(), "platform": platform.platform(), "cpus": available_cpus()}


def describe_file(path: str | Path) -> dict:
    """``{"file": path, "sha256": digest of its bytes}``; InputError when it cannot be read."""
    try:
        return {"file": str(path), "sha256": file_digest(path)}
    except IsADirectoryError:
        raise InputError(path, "is a directory, not a file") from None
    except FileNotFoundError:
        raise InputError(path, "no such file") from None
    except OSError as exc:
        raise InputError(path, f"cannot read ({exc.strerror or exc})") from None


def _recorded_file(path: str | Path) -> dict:
    """:func:`describe_file`, with ``sha256`` None for a file that cannot be read (the record
    of a failure names what it could not use)."""
    try:
        return describe_file(path)
    except InputError:
        return {"file": str(path), "sha256": None}


def provenance(settings: Mapping[str, Any],
               inputs: Mapping[str, str | Path | None] | None = None) -> dict:
    """The provenance record of a result (layout in the module docstring).

    settings: {name: settings dataclass, mapping or plain value}; inputs: {name: path}
    (None values are left out; an unreadable file is recorded with ``sha256`` None).
    """
    return {
        "settings": {name: to_dict(value) for name, value in settings.items()},
        "inputs": {name: _recorded_file(path) for name, path in (inputs or {}).items()
                   if path is not None},
        "versions": software_versions(),
        "host": host(),
        "created_at": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
    }
