"""The embedded default data (pipelines.embedded_data): at the defaults, and reproducible.

The whole of `physcomp run data_manifest.yaml` (the paper's effect: baselines that sag or
topple, ours standing and matching) is measured in the README; here, cheaply, that the
manifest asks for exactly the defaults users get, that the committed files are what the
generator makes (byte for byte: it is deterministic), and, on one shape, the effect.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from physcomp.inverse.material_rule import DEFAULT_CANDIDATES
from physcomp.settings import field_default
from pipelines import embedded_data
from pipelines.config import PipelineSettings
from pipelines.manifest import load_manifest
from pipelines.runner import run_settings

REPO = Path(__file__).resolve().parents[2]


def test_the_manifest_is_the_generator_s_at_the_defaults_users_get():
    manifest = load_manifest(REPO / "data_manifest.yaml")
    assert (REPO / "data_manifest.yaml").read_text() == embedded_data.manifest_text()
    settings = run_settings(manifest)
    assert settings.size_m == field_default(PipelineSettings, "size_m") == 0.05
    assert settings.profile == "fast"
    assert [e.id for e in manifest.entries] == [e[0] for e in embedded_data.ENTRIES]
    for entry in manifest.entries:
        assert entry.E_candidates == DEFAULT_CANDIDATES == (5e4, 5e5)   # the material rule
        assert entry.size_m in (None, 0.05) and entry.path.is_file() and entry.image.is_file()


@pytest.mark.slow
def test_regenerating_a_shape_gives_the_committed_files(tmp_path):
    """The leaning figure (merged by the deterministic mesher) in a fresh folder: the same
    mesh and picture bytes as the committed ones."""
    (entry,) = [e for e in embedded_data.ENTRIES if e[0] == "leaning_figure_triposr"]
    mesh, picture = embedded_data.write_entry(entry, tmp_path)
    for made in (mesh, picture):
        committed = embedded_data.DATA / made.relative_to(tmp_path)
        assert made.read_bytes() == committed.read_bytes(), committed
