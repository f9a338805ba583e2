"""Small stand-in stages for testing the run machinery (store, resume, shards, backends).

An entry's "mesh" is a text file of numbers.  ``tetrahedralize`` scales them,
``optimize`` adds one, ``evaluate`` turns both into metrics rows with the real
column layout (pipelines.tables.METRIC_COLUMNS), so the report runs unchanged.
A file that is not numbers is a "corrupt mesh" (InputError).  ``delay_s`` slows
every stage down so that a test can kill a run mid-way.
"""

from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from physcomp.errors import InputError
from physcomp.inverse.settings import MaterialRuleSettings
from pipelines.stages import PipelineStage, StageCall

ROWS_FILE = "rows.npy"


@dataclass(frozen=True)
class StandinSettings:
    """Settings of the stand-in stages."""

    scale: float = 2.0
    """Factor tetrahedralize applies to the numbers."""
    offset: float = 1.0
    """What optimize adds."""
    delay_s: float = 0.0
    """Sleep per stage [s]."""
    limits: dict = field(default_factory=lambda: {"threads": 1})
    """How, not what, tetrahedralize computes (left out of its cache key)."""
    size_m: float = 0.05
    """The run's size [m], read by the CLI's check of sizes before the work."""
    material_rule: MaterialRuleSettings = field(default_factory=MaterialRuleSettings)
    """Read by the same check (its max_sag)."""


def _read(path: Path) -> np.ndarray:
    try:
        values = np.loadtxt(path, ndmin=1)
    except ValueError:
        raise InputError(path, "not a list of numbers (corrupt mesh)") from None
    return values


def tetrahedralize(call: StageCall) -> dict:
    time.sleep(call.settings.delay_s)
    if call.entry.path.read_text().strip() == "crash":
        os._exit(3)                 # a worker dying (segfault, out of memory) mid-stage
    values = _read(call.entry.path) * call.settings.scale
    np.savetxt(call.outdir / "mesh.txt", values)
    return {"n": int(values.size)}


def optimize(call: StageCall) -> dict:
    time.sleep(call.settings.delay_s)
    values = np.loadtxt(call.upstream_dir("tetrahedralize") / "mesh.txt", ndmin=1)
    if np.any(values < 0):
        raise ValueError("negative values do not optimize")
    np.savetxt(call.outdir / "rest.txt", values + call.settings.offset)
    return {"loss": float(values.sum())}


def evaluate(call: StageCall) -> dict:
    """Rows of the real layout from the numbers; writes metrics.h5 as the real stage does."""
    from pipelines.tables import METRIC_COLUMNS, MetricsData, metrics_frame, write_metrics_h5

    time.sleep(call.settings.delay_s)
    entry = call.entry
    variants = {"baseline": np.loadtxt(call.upstream_dir("tetrahedralize") / "mesh.txt", ndmin=1)}
    opt = call.upstream.get("optimize")
    if opt is not None and opt.ok:
        variants["ours"] = np.loadtxt(call.upstream_dir("optimize") / "rest.txt", ndmin=1)
    rows, arrays = [], {}
    thresholds = np.linspace(0.0, 20.0, 11)
    for variant, values in variants.items():
        row = dict.fromkeys(METRIC_COLUMNS)
        row.update(shape_id=entry.id, method=entry.method, variant=variant, status="ok",
                   error="", n_components=1, mean_von_mises_kpa=float(values.mean()),
                   standable=bool(values.min() > 2), stand_margin_m=float(values.min()),
                   image_l1=float(values.std()), fracture_auc=float(values.max()),
                   n_vertices=int(values.size), n_tets=int(values.size), E=entry.material.E,
                   nu=entry.material.nu, rho=entry.material.rho, converged=True)
        if values.max() > 100:             # "failrows": every row fails, the stage does not
            row.update(status="failed", error="static solve did not converge",
                       mean_von_mises_kpa=None, standable=None, stand_margin_m=None,
                       image_l1=None, fracture_auc=None, converged=False)
        rows.append(row)
        if row["status"] == "ok":
            arrays[(entry.id, variant)] = {"fracture_thresholds_kpa": thresholds,
                                           "fracture_rate": np.exp(-thresholds / values.max())}
    if opt is not None and not opt.ok:
        rows.append(dict(dict.fromkeys(METRIC_COLUMNS), shape_id=entry.id, method=entry.method,
                         variant="ours", status="failed", error=opt.error, E=entry.material.E,
                         nu=entry.material.nu, rho=entry.material.rho))
    data = MetricsData(frame=metrics_frame(rows), arrays=arrays,
                       provenance={entry.id: {"settings": {"scale": call.settings.scale}}})
    write_metrics_h5(call.outdir / "metrics.h5", data)
    return {"rows": rows}


STAGES = (
    PipelineStage("tetrahedralize", tetrahedralize, sections=("scale", "limits"), entry_fields=("path",),
          key_ignores=("limits.threads",)),
    PipelineStage("optimize", optimize, sections=("offset",), entry_fields=("material",),
          needs=("tetrahedralize",)),
    PipelineStage("evaluate", evaluate, entry_fields=("id", "method", "material"),
          needs=("tetrahedralize",), uses=("optimize",)),
)


def write_dataset(folder: Path, n: int = 6, bad: dict | None = None) -> Path:
    """``n`` number files and a manifest over them in ``folder``; returns the manifest path.

    ``bad``: {index: "missing" | "corrupt" | "negative" | "crash" | "failrows"} makes those
    entries fail ("crash" kills the process running it; "failrows" gives an evaluate stage
    that succeeds with every row failed).
    """
    folder.mkdir(parents=True, exist_ok=True)
    bad = bad or {}
    lines = ["defaults:", "  material: {E: 1.0e+5, nu: 0.4, rho: 900}", "entries:"]
    for i in range(n):
        name = f"shape{i}.txt"
        kind = bad.get(i)
        if kind in ("corrupt", "crash"):
            (folder / name).write_text("this is not a mesh\n" if kind == "corrupt" else "crash\n")
        elif kind != "missing":
            sign = -1 if kind == "negative" else 1
            np.savetxt(folder / name, sign * (np.arange(3) + i + 1.0 + 1000 * (kind == "failrows")))
        method = ("A", "B", "C")[i % 3]
        lines += [f"  - id: s{i}", f"    method: {method}", f"    path: {name}"]
    path = folder / "manifest.yaml"
    path.write_text("\n".join(lines) + "\n")
    return path


def standin_process(manifest: Path, out: Path, delay_s: float) -> subprocess.Popen:
    """A stand-in run of ``manifest`` into ``out`` in a child process (stderr piped)."""
    here = Path(__file__).resolve()
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(here.parent),
                                                        os.environ.get("PYTHONPATH", "")])}
    return subprocess.Popen([sys.executable, str(here), str(manifest), str(out), str(delay_s)],
                            env=env, stderr=subprocess.PIPE)


@contextlib.contextmanager
def reaped(proc: subprocess.Popen):
    """``proc`` within the block; killed and waited for after it if still running (a test
    that fails leaves no child behind)."""
    try:
        yield proc
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()


def terminate(proc: subprocess.Popen, timeout_s: float = 60.0) -> int:
    """Send ``proc`` SIGTERM; its exit code."""
    proc.send_signal(signal.SIGTERM)
    return proc.wait(timeout=timeout_s)


def wait_for(path: Path, proc: subprocess.Popen, timeout_s: float = 60.0) -> None:
    """Wait until ``path`` exists while ``proc`` runs (its stderr shown if it ended)."""
    deadline = time.monotonic() + timeout_s
    while not path.exists():
        assert proc.poll() is None, proc.stderr.read().decode()
        assert time.monotonic() < deadline, f"{path} did not appear"
        time.sleep(0.05)


if __name__ == "__main__":
    # python tests/pipeline_standins.py MANIFEST OUT DELAY_S: a stand-in run (killed by tests).
    from pipelines.manifest import load_manifest
    from pipelines.runner import run_manifest

    manifest, out, delay = sys.argv[1], sys.argv[2], float(sys.argv[3])
    summary = run_manifest(load_manifest(manifest), out, StandinSettings(delay_s=delay),
                           stages=STAGES)
    sys.exit(1 if summary.failed else 0)
