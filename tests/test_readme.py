"""The README's "Python" snippet runs as it stands from the repository root, imports nothing
from pipelines or the CLI, and gives exactly the numbers of its shape's metrics.csv rows of
``physcomp run`` with the embedded manifest's settings; that run (tests/conftest.py, one per
test process: both tests are in this file) is what the README says of the leaning figure."""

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


@pytest.mark.slow
def test_real_stages_on_the_embedded_leaning_figure(leaning_figure_run):
    """All four real stages through `physcomp run`, at the defaults users get (5 cm, the
    material rule; the embedded manifest's): the figure stands as designed, but at E 5e4 the
    rest shape made for it tips over on the floor (its heel must pull where the floor held
    it; on a table it lifts and the soft body bends further over), so the rule takes 5e5,
    where both stand and the optimized rest shape matches the target closer."""
    import pandas as pd
    from typer.testing import CliRunner

    from physcomp_cli.app import app

    manifest, out = leaning_figure_run
    table = pd.read_csv(out / "metrics.csv").set_index("variant")
    assert set(table["status"]) == {"ok"} and set(table["E"]) == {5e5}
    assert "5e+04 rejected: holds" in table.loc["baseline", "E_reason"]
    assert "put on the floor, topples" in table.loc["baseline", "E_reason"]
    for variant in ("baseline", "ours"):
        assert table.loc[variant, "standable"] and table.loc[variant, "standable_dynamic"]
    assert table.loc["ours", "optimize_status"] == "converged"
    assert table.loc["ours", "lever"] == "none"       # the target stands: matching is enough
    assert table.loc["ours", "image_l1"] < table.loc["baseline", "image_l1"]
    assert table.loc["ours", "tilt_deg"] < table.loc["baseline", "tilt_deg"]
    again = CliRunner().invoke(app, ["run", str(manifest), "-o", str(out)])
    assert again.exit_code == 0, again.output
    for stage in ("tetrahedralize", "material", "optimize", "evaluate"):
        assert f"{stage:<15} 1 cached" in again.output      # resumed, nothing recomputed
