"""Shared fixtures: the real data beside the repository, and tiny canonical meshes."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from physcomp.tetmesh import TetMesh

SHARED_DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data"
E547 = SHARED_DATA / "physcomp_examples" / "e547b70f8bb549e3ad5cea9a4eed800d"


@pytest.fixture(scope="session")
def shared_data() -> Path:
    """``../shared/data``; the test is skipped with a message when it is absent."""
    if not SHARED_DATA.is_dir():
        pytest.skip(f"shared test data not found at {SHARED_DATA}")
    return SHARED_DATA


def box_mesh(nx: int = 2, ny: int = 2, nz: int = 2, size=(1.0, 1.0, 1.0)) -> TetMesh:
    """A box [0, sx] x [0, sy] x [0, sz] split into nx*ny*nz cubes of 6 tets each."""
    xs = [np.linspace(0.0, s, n + 1) for s, n in zip(size, (nx, ny, nz))]
    grid = np.stack(np.meshgrid(*xs, indexing="ij"), axis=-1).reshape(-1, 3)

    def vid(i, j, k):
        return (i * (ny + 1) + j) * (nz + 1) + k

    cube = []
    for i in range(nx):
        for j in range(ny):
            for k in range(nz):
                c = [vid(i + a, j + b, k + d) for a in (0, 1) for b in (0, 1) for d in (0, 1)]
                # Kuhn split of the cube along its main diagonal c[0]-c[7].
                for p in ((1, 2), (1, 4), (2, 1), (2, 4), (4, 1), (4, 2)):
                    path = [c[0], c[p[0]], c[p[0] | p[1]], c[7]]
                    cube.append(path)
    return TetMesh.oriented(grid, np.array(cube))


@pytest.fixture
def box():
    return box_mesh()
