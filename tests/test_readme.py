"""The README's "Python" snippet runs as it stands from the repository root, imports nothing
from pipelines or the CLI, and gives exactly the numbers of its shape's metrics.csv rows of
``physcomp run`` with the embedded manifest's settings."""

from __future__ import annotations

import csv
import json
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SHAPE = "leaning_figure_triposr"
#: The metrics.csv columns the snippet's results give.
COLUMNS = ("mean_von_mises_kpa", "standable", "stand_margin_m", "stand_verdict",
           "standable_dynamic", "dynamic_tilt_deg", "image_l1", "mask_iou", "fracture_auc")


def readme_snippet() -> str:
    """The first ```python block of the README's "## Python" section."""
    text = (ROOT / "README.md").read_text()
    section = text.split("\n## Python\n", 1)[1].split("\n## ", 1)[0]
    return re.search(r"```python\n(.*?)```", section, re.S).group(1)


#: Runs the snippet in a fresh interpreter at the repository root and reports its numbers
#: and whether anything of pipelines or the CLI was imported.
RUNNER = """
import json, sys
exec(compile(sys.stdin.read(), "README.md", "exec"))
out = {v: {k: (val if isinstance(val, str) else float(val)) for k, val in m.values.items()}
       for v, m in metrics.items()}
out["n_components"] = [meshed.n_components, physical.rest.pieces[0]]
out["E"] = physical.choice.material.E
out["upward"] = sorted(m for m in sys.modules if m.split(".")[0] in ("pipelines", "physcomp_cli"))
print("RESULT" + json.dumps(out))
"""


def test_the_snippet_names_its_shape_and_imports_no_file_layer():
    code = readme_snippet()
    assert SHAPE in code
    assert not re.search(r"^\s*(from|import)\s+(pipelines|physcomp_cli)\b", code, re.M)


@pytest.mark.slow
def test_the_readme_snippet_reproduces_the_cli_rows(leaning_figure_run):
    run = subprocess.run([sys.executable, "-c", RUNNER], input=readme_snippet(), cwd=ROOT,
                         capture_output=True, text=True, timeout=1800)
    assert run.returncode == 0, run.stderr[-3000:]
    got = json.loads(run.stdout.split("RESULT", 1)[1])
    assert got.pop("upward") == []

    _, out = leaning_figure_run      # physcomp run of the same entry (tests/conftest.py)
    with open(out / "metrics.csv", newline="") as f:
        rows = {r["variant"]: r for r in csv.DictReader(f)}
    assert [int(rows[v]["n_components"]) for v in ("baseline", "ours")] == got["n_components"]
    for variant in ("baseline", "ours"):
        assert float(rows[variant]["E"]) == got["E"]
        for column in COLUMNS:
            value, cell = got[variant][column], rows[variant][column]
            if isinstance(value, str):
                assert cell == value, (variant, column)
                continue
            # CSV floats are Python reprs, which read back exactly; booleans are True/False
            read = float(cell == "True") if cell in ("True", "False") else float(cell)
            assert read == value, (variant, column, cell, value)
