"""The compiled loops of :mod:`physcomp.fem.kernels` as a process calls them.

numba compiles those loops at their first call, or loads them from its on-disk cache; either
way the process first imports numba and sets up its compiler: about a second of every
command's start (0.3 s of imports, 0.7 s of set-up at the first load; bench/bench_startup.py),
which a job array of one-shape commands pays at every task.  ``python -m
physcomp.fem.compiled`` (scripts/setup.sh runs it) compiles the same loops ahead of time
with ``numba.pycc`` into an extension module beside this file, named for a digest of their
sources and signatures (:func:`module_name`).  A process that finds the module of its sources
imports it and never imports numba; one that does not (not built, stale after a change of the
sources, another Python) falls back to numba's loops.  Both give the same bits (the module is
compiled for a generic CPU of the platform, without fast-math, as numba compiles them).

The ahead-of-time loops do not check their arguments (an array of another layout or dtype is
read as raw memory), so every loop here is called through :func:`bind`, which passes each
array C-contiguous in the dtype of its signature (a copy only where it is not) and each
scalar as its Python type: both forms get the same inputs.  A loop that fills an ``out``
array returns it (or its copy, where ``out`` was not C-contiguous float64): use the result.
"""

from __future__ import annotations

import hashlib
import importlib
import types
import warnings
from pathlib import Path
from typing import Callable

import numpy as np

from physcomp.errors import InvalidValue

_HERE = Path(__file__).resolve().parent
_SOURCES = ("kernels.py", "eigensystem.py")
"""The files of the compiled loops (physcomp.fem): their bytes name the module."""

_F1, _F2, _F3, _I2 = "f8[::1]", "f8[:,::1]", "f8[:,:,::1]", "i8[:,::1]"

#: Each loop's signature in numba's notation: (result, arguments).  Arrays are C-contiguous
#: float64 (f8) or int64 (i8), one dimension per ``:``-slice; scalars are float
#: (f8), int (i8) or bool (b1).
SIGNATURES = {
    "elastic_energy": ("f8", (_F2, _I2, _F3, _F1, _F3, "f8", "f8")),
    "element_forces": (_F3, (_F2, _I2, _F3, _F1, _F3, "f8", "f8", _F3)),
    "hessian_blocks": (_F3, (_F3, _F3, _F1, _F3, _F3, "f8", "f8", "f8", "b1", _F3)),
    "scatter_blocks": (_F1, (_F3, _I2, "i8")),
    "assemble": (_F1, (_F2, _I2, _F3, _F1, _F3, _F3, _F3, "f8", "f8", "f8", "b1", _I2, "i8")),
    "vertex_rotations": (_F2, (_F2, _F2, _I2, "i8")),
    "sparsity_pattern": (f"Tuple((i8[::1], i8[::1], {_I2}))", (_I2, _I2, "i8")),
}

_DTYPES = {"f8": np.float64, "i8": np.int64}
_SCALARS = {"f8": float, "i8": int, "b1": bool}

NUMBA = "numba"
AHEAD_OF_TIME = "ahead of time"


def module_name() -> str:
    """``_loops_`` and 16 hex digits of the SHA-256 of the loops' sources and
    :data:`SIGNATURES`: the extension module compiled from exactly these."""
    digest = hashlib.sha256(repr(SIGNATURES).encode())
    for name in _SOURCES:
        digest.update((_HERE / name).read_bytes())
    return f"_loops_{digest.hexdigest()[:16]}"


def load(name: str) -> tuple[types.ModuleType, str]:
    """The module of the loops and its form: the extension module ``name`` of this package
    (:data:`AHEAD_OF_TIME`) where it imports, else :mod:`physcomp.fem.kernels` (:data:`NUMBA`)."""
    try:
        return importlib.import_module(f"{__package__}.{name}"), AHEAD_OF_TIME
    except ImportError:
        from physcomp.fem import kernels   # heavy: numba

        return kernels, NUMBA


def _converter(kind: str) -> Callable:
    """The function that passes one argument of numba type ``kind`` as the loop takes it."""
    if "[" not in kind:
        return _SCALARS[kind]
    dtype, ndim = _DTYPES[kind[:2]], kind.count(",") + 1

    def convert(value):
        array = np.ascontiguousarray(value, dtype=dtype)
        if array.ndim != ndim:
            raise InvalidValue(f"a compiled loop takes a {ndim}-d array here, "
                             f"not shape {array.shape}")
        return array

    return convert


def bind(module: types.ModuleType) -> types.SimpleNamespace:
    """The loops of :data:`SIGNATURES` in ``module`` (the extension module or
    :mod:`physcomp.fem.kernels`), each called with its arguments converted to its signature."""

    def bound(name: str) -> Callable:
        loop, converters = getattr(module, name), [_converter(k) for k in SIGNATURES[name][1]]

        def call(*args):
            if len(args) != len(converters):
                raise TypeError(f"{name} takes {len(converters)} arguments, not {len(args)}")
            return loop(*(convert(a) for convert, a in zip(converters, args)))

        call.__name__ = call.__qualname__ = name
        call.__doc__ = (f"physcomp.fem.kernels.{name} of {module.__name__}, compiled as "
                        f"{SIGNATURES[name]}.")
        return call

    return types.SimpleNamespace(**{name: bound(name) for name in SIGNATURES})


def cached() -> bool:
    """Whether this process's loops are ready to run without compiling: ahead of time, or in
    numba's cache (:func:`physcomp.fem.kernels.kernels_cached`)."""
    if FORM == AHEAD_OF_TIME:
        return True
    from physcomp.fem.kernels import kernels_cached   # heavy: numba (the loops are its)

    return kernels_cached()


def description() -> str:
    """The loops this process runs, as its provenance records them: "numba", or "ahead of
    time: " and the name of the module it imported."""
    return NUMBA if FORM == NUMBA else f"{FORM}: {_MODULE.__name__.rpartition('.')[2]}"


def build(output_dir: Path = _HERE) -> Path:
    """Compile the loops of :data:`SIGNATURES` ahead of time into the extension module
    :func:`module_name` in ``output_dir`` (default this package, where :func:`load` looks),
    remove the modules of other sources there, and return the module's path (10-20 s)."""
    with warnings.catch_warnings():      # pycc is "pending deprecation" with no replacement yet
        warnings.simplefilter("ignore")
        from numba.pycc import CC       # heavy: numba's compiler, needed to build only
    from physcomp.fem import kernels    # heavy: numba

    name = module_name()
    cc = CC(name)
    cc.output_dir = str(output_dir)
    cc.target_cpu = "generic"            # runs on every CPU of the platform, as a cluster needs
    cc.verbose = False
    for loop, (result, arguments) in SIGNATURES.items():
        cc.export(loop, f"{result}({', '.join(arguments)})")(getattr(kernels, loop).py_func)
    cc.compile()
    built = next(Path(output_dir).glob(f"{name}.*"))
    for old in Path(output_dir).glob("_loops_*"):
        if old.name.split(".")[0] != name:
            old.unlink()
    return built


_MODULE, FORM = load(module_name())
_LOOPS = bind(_MODULE)
elastic_energy = _LOOPS.elastic_energy
element_forces = _LOOPS.element_forces
hessian_blocks = _LOOPS.hessian_blocks
scatter_blocks = _LOOPS.scatter_blocks
assemble = _LOOPS.assemble
vertex_rotations = _LOOPS.vertex_rotations
sparsity_pattern = _LOOPS.sparsity_pattern


if __name__ == "__main__":
    print(f"{build()}: the compiled loops, ahead of time")
