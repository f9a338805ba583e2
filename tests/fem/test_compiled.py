"""The compiled loops as a process calls them: ahead of time (numba.pycc) or numba's, the same
bits from both, whatever the layout and dtype of their arguments."""

from __future__ import annotations

import importlib.util
import os
import shutil

import numpy as np
import pytest

from physcomp.errors import InvalidValue
from physcomp.fem import compiled, kernels
from physcomp.fem.material import Material
from physcomp.fem.problem import StaticProblem

from conftest import box_mesh
from fem_cases import RNG

#: numba.pycc compiles with the platform's C compiler; without one the loops stay numba's.
NO_COMPILER = shutil.which(os.environ.get("CC", "cc")) is None
WHY = "no C compiler: the loops cannot be compiled ahead of time"
needs_compiler = pytest.mark.skipif(NO_COMPILER, reason=WHY)


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    """The loops compiled ahead of time into a fresh folder (beside a module of other
    sources, which the build removes), imported from there (20 s)."""
    if NO_COMPILER:
        pytest.skip(WHY)
    folder = tmp_path_factory.mktemp("loops")
    stale = folder / "_loops_0123456789abcdef.so"
    stale.write_bytes(b"")
    path = compiled.build(folder)
    spec = importlib.util.spec_from_file_location(compiled.module_name(), path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return {"path": path, "module": module, "left": sorted(p.name for p in folder.iterdir())}


def _calls(problem: StaticProblem, u: np.ndarray) -> dict:
    """Arguments of every loop of :data:`SIGNATURES` on ``problem`` at displacements u."""
    mesh, rest, pattern = problem.mesh, problem.rest, problem.pattern
    slots, nnz = pattern.slots(False)
    F = np.eye(3) + 0.1 * RNG.standard_normal((mesh.n_tets, 3, 3))
    common = (u, mesh.tets, rest.G, rest.W, problem.strain_offset, problem.mu, problem.lam_s)
    return {
        "elastic_energy": common,
        "element_forces": common + (np.empty((mesh.n_tets, 4, 3)),),
        "hessian_blocks": (F, rest.G, rest.W, rest.GG, rest.cross, problem.mu, problem.lam_s,
                           problem.alpha, True, np.empty((mesh.n_tets, 12, 12))),
        "scatter_blocks": (RNG.standard_normal((mesh.n_tets, 12, 12)), slots, nnz),
        "assemble": (u, mesh.tets, rest.G, rest.W, rest.GG, rest.cross, problem.strain_offset,
                     problem.mu, problem.lam_s, problem.alpha, True, slots, nnz),
        "vertex_rotations": (mesh.vertices + u, u, mesh.tets, 2),
        "sparsity_pattern": (mesh.tets, pattern.elem_local, pattern.n_free),
    }


@pytest.fixture(scope="module")
def case():
    mesh = box_mesh(2, 2, 3)
    fixed = mesh.vertices[:, 2] < 1e-9
    problem = StaticProblem.create(mesh, Material(E=1e5, nu=0.45), fixed)
    return _calls(problem, 0.05 * RNG.standard_normal(mesh.vertices.shape))


def _same(a, b) -> bool:
    if isinstance(a, tuple):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b))
    return np.asarray(a).dtype == np.asarray(b).dtype and np.array_equal(a, b)


@needs_compiler
def test_this_process_runs_the_loops_compiled_ahead_of_time():
    """scripts/setup.sh builds them: a command starts without numba."""
    assert compiled.FORM == compiled.AHEAD_OF_TIME, \
        "run `python -m physcomp.fem.compiled` (scripts/setup.sh does)"
    assert compiled.cached()


def test_a_build_names_its_module_for_its_sources_and_removes_the_others(built):
    assert built["path"].name.startswith(compiled.module_name() + ".")
    assert built["left"] == [built["path"].name]


@pytest.mark.parametrize("name", sorted(compiled.SIGNATURES))
def test_both_forms_give_the_same_bits(built, case, name):
    ahead, jit = compiled.bind(built["module"]), compiled.bind(kernels)
    assert _same(getattr(ahead, name)(*case[name]), getattr(jit, name)(*case[name]))


@pytest.mark.parametrize("name", ["assemble", "vertex_rotations", "sparsity_pattern"])
def test_a_loop_takes_any_layout_and_dtype(built, case, name):
    """Fortran-ordered floats and int32 indices (which the ahead-of-time loop would read as
    raw memory) are passed as its signature says: the same result as C-ordered int64."""
    other = tuple(np.asfortranarray(a.astype(np.int32) if a.dtype == np.int64 else a)
                  if isinstance(a, np.ndarray) and a.ndim > 1 else a for a in case[name])
    loop = getattr(compiled.bind(built["module"]), name)
    assert _same(loop(*other), loop(*case[name]))


def test_a_call_of_the_wrong_shape_is_an_error_not_a_crash(built, case):
    loop = compiled.bind(built["module"]).vertex_rotations
    x, u, tets, smoothing = case["vertex_rotations"]
    with pytest.raises(InvalidValue, match="2-d array"):
        loop(x.ravel(), u, tets, smoothing)
    with pytest.raises(TypeError, match="takes 4 arguments"):
        loop(x, u, tets)


def test_a_missing_or_stale_module_falls_back_to_numba():
    module, form = compiled.load("_loops_0000000000000000")
    assert module is kernels and form == compiled.NUMBA


def test_the_module_name_changes_with_the_sources(tmp_path, monkeypatch):
    for name in ("kernels.py", "eigensystem.py"):
        shutil.copy(compiled._HERE / name, tmp_path / name)
    monkeypatch.setattr(compiled, "_HERE", tmp_path)
    same = compiled.module_name()
    with open(tmp_path / "eigensystem.py", "a") as f:
        f.write("\n")
    changed = compiled.module_name()
    monkeypatch.undo()
    assert same == compiled.module_name() and changed != same
