"""Shared fixtures: the real data beside the repository, and tiny canonical meshes."""

from __future__ import annotations

from pathlib import Path

import pytest

from physcomp.mesh.tetmesh import box_mesh  # noqa: F401 (the tests' canonical mesh)

SHARED_DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data"
E547 = SHARED_DATA / "physcomp_examples" / "e547b70f8bb549e3ad5cea9a4eed800d"


@pytest.fixture(scope="session")
def shared_data() -> Path:
    """``../shared/data``; the test is skipped with a message when it is absent."""
    if not SHARED_DATA.is_dir():
        pytest.skip(f"shared test data not found at {SHARED_DATA}")
    return SHARED_DATA


@pytest.fixture
def box():
    return box_mesh()
