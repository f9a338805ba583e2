"""FEM core, the sparse symmetric solvers: agreement, indefinite matrices, unavailable backends."""

from __future__ import annotations

import numpy as np
import pytest

from physcomp.fem.material import Material
from physcomp.fem.newton import solve_static
from physcomp.fem.static import SolverSettings

from conftest import box_mesh


def test_linear_solvers_agree():
    pytest.importorskip("sksparse")
    mesh = box_mesh(1, 1, 4, size=(0.2, 0.2, 1.0))
    fixed = mesh.vertices[:, 2] < 1e-9
    a = solve_static(mesh, Material(E=1e5), fixed, SolverSettings(linear_solver="cholmod"))
    b = solve_static(mesh, Material(E=1e5), fixed, SolverSettings(linear_solver="scipy"))
    assert a.linear_solver == "cholmod" and b.linear_solver == "scipy"
    np.testing.assert_allclose(a.x, b.x, atol=1e-9)


@pytest.mark.parametrize("backend", ["scipy", "cholmod"])
def test_an_indefinite_or_singular_matrix_raises_not_positive_definite(backend):
    """The factorization reports an indefinite or singular matrix by type, not by a flag."""
    import scipy.sparse as sp

    from physcomp.errors import NotPositiveDefinite
    from physcomp.fem.linsolve import SymmetricSolver, available_backends

    if backend not in available_backends():
        pytest.skip(f"{backend} is not installed")
    def matrix(a, b):  # one sparsity pattern, as the solver requires
        return sp.csr_matrix(np.array([[a, b, 0.0], [b, 1.0, 0.0], [0.0, 0.0, 3.0]]))

    solver = SymmetricSolver(backend)
    solver.factorize(matrix(2.0, 0.5))
    np.testing.assert_allclose(solver.solve(np.array([2.5, 1.5, 3.0])), 1.0)
    for a, b in ((-2.0, 0.5), (1.0, 2.0), (1.0, 1.0)):    # indefinite twice, then singular
        with pytest.raises(NotPositiveDefinite):
            solver.factorize(matrix(a, b))
    solver.factorize(matrix(2.0, 0.5))
    np.testing.assert_allclose(solver.solve(np.array([2.5, 1.5, 3.0])), 1.0)


def test_an_unavailable_linear_solver_is_a_one_line_error(tmp_path, monkeypatch):
    """`physcomp simulate --linear-solver cholmod` without scikit-sparse: a ConfigError, printed
    as one line with exit code 1 (no traceback)."""
    from typer.testing import CliRunner

    from physcomp.errors import ConfigError
    from physcomp.fem import linsolve
    from physcomp.mesh.io import write_vtu
    from physcomp_cli.app import app

    monkeypatch.setattr(linsolve, "_cholmod", None)
    with pytest.raises(ConfigError, match="'cholmod' is not available"):
        linsolve.resolve_backend("cholmod")
    write_vtu(tmp_path / "box.vtu", box_mesh(1, 1, 2))
    r = CliRunner().invoke(app, ["simulate", str(tmp_path / "box.vtu"), "-o", str(tmp_path / "s.vtu"),
                                 "--linear-solver", "cholmod"])
    assert r.exit_code == 1, r.output
    assert "Traceback" not in r.output and r.exception is None or isinstance(r.exception, SystemExit)
    lines = [line for line in r.output.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith("error: ") and "cholmod" in lines[0]
    assert not (tmp_path / "s.vtu").exists()
