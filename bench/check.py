"""Whether this machine reproduces the README's times: `python bench/run_all.py --check`.

    python bench/run_all.py --check [--figures e547_simulate_solve,embedded_run,...]

Measures this machine's factor (bench/calibrate.py), then reruns each timed figure of
bench/expected_times.yaml as the README measured it (the commands through the installed
``physcomp`` beside this Python, the bench figures in a fresh child process), measuring the
factor again after each run, and prints per figure: the measured seconds, the README's
seconds scaled to this machine (readme_s times the mean factor around its run over the
factor of the machine that measured it; unscaled where that factor is not recorded yet), the
ratio measured / expected and the factors before and after its run.  A ratio near 1 reproduces the
README; the load average is printed with it, since other processes slow every figure.
Asserts nothing.
"""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import yaml

import calibrate
from measure import E547, E547_MATERIAL, MESHES, measure

ROOT = Path(__file__).resolve().parents[1]
EXPECTED = Path(__file__).resolve().parent / "expected_times.yaml"
PHYSCOMP = Path(sys.executable).with_name("physcomp")


def _command(args: list[str]) -> tuple[float, str]:
    """(wall seconds, stdout) of ``physcomp ARGS`` run from the repository root."""
    t0 = time.perf_counter()
    out = subprocess.run([str(PHYSCOMP), *args], cwd=ROOT, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    if out.returncode != 0:
        raise RuntimeError(f"physcomp {' '.join(args)} exited {out.returncode}: "
                           f"{out.stderr.strip()[-300:]}")
    return wall, out.stdout


def simulate_e547(work: Path) -> dict:
    wall, text = _command(["simulate", str(E547 / "reconstruct_res.veg"), "-o",
                           str(work / "static.vtu"), "--E", str(E547_MATERIAL.E),
                           "--nu", str(E547_MATERIAL.nu), "--rho", str(E547_MATERIAL.rho)])
    solve = float(re.search(r", ([0-9.]+) s \(\w+\)$", text, re.MULTILINE).group(1))
    return {"e547_simulate_command": wall, "e547_simulate_solve": solve}


def optimize_e547(work: Path) -> dict:
    wall, _ = _command(["optimize", str(E547 / "reconstruct_res.veg"), "-o", str(work / "opt"),
                        "--task", "match", "--E", str(E547_MATERIAL.E),
                        "--fixed", str(E547 / "fixed.txt")])
    stage = json.loads((work / "opt" / "summary.json").read_text())["wall_s"]
    return {"e547_optimize_command": wall, "e547_optimize_stage": stage}


def embedded_run(work: Path) -> dict:
    return {"embedded_run": _command(["run", "data_manifest.yaml", "-o", str(work / "emb")])[0]}


def shared_run(work: Path) -> dict:
    return {"shared_run": _command(["run", "bench/shared_manifest.yaml", "-o",
                                    str(work / "shared"), "--jobs", "2"])[0]}


def _bunny(out_dir: str) -> dict:
    import bench_tetrahedralize
    from physcomp.mesh.tetrahedralize import load_profile

    row = bench_tetrahedralize.bench_one(MESHES / "stanford-bunny.obj", load_profile("paper"),
                                         Path(out_dir))
    return {"wall": row["wall_s"]}


def tetrahedralize_bunny(work: Path) -> dict:
    return {"tetrahedralize_bunny_paper": measure(_bunny, str(work))["wall"]}


def scaling_105k(work: Path) -> dict:
    import bench_scaling

    return {"scaling_105k_solve": measure(bench_scaling.job_size, 100_000)["solve_s"]}


#: Which run measures which figures (one run may give several).
RUNS = {simulate_e547: ("e547_simulate_solve", "e547_simulate_command"),
        optimize_e547: ("e547_optimize_stage", "e547_optimize_command"),
        embedded_run: ("embedded_run",), shared_run: ("shared_run",),
        tetrahedralize_bunny: ("tetrahedralize_bunny_paper",),
        scaling_105k: ("scaling_105k_solve",)}


def expected_figures() -> list[dict]:
    """The figures of bench/expected_times.yaml."""
    return yaml.safe_load(EXPECTED.read_text())["figures"]


def expected_here(figure: dict, factor: float) -> tuple[float, bool]:
    """(the figure's seconds expected on a machine of ``factor``, whether it is scaled)."""
    if figure.get("factor") is None:
        return float(figure["readme_s"]), False
    return float(figure["readme_s"]) * factor / float(figure["factor"]), True


def check(only: list[str] | None = None) -> list[dict]:
    """Measure the figures (all, or the ids ``only``) and print the comparison table.

    The machine factor is measured before the first run and after each: a figure is scaled
    by the mean of the factors just before and just after its run, since a shared VM's speed
    drifts within minutes (1.7x within 20 minutes on the project's machine, 2026-12-25)."""
    figures = [f for f in expected_figures() if not only or f["id"] in only]
    unknown = sorted(set(only or ()) - {f["id"] for f in expected_figures()})
    if unknown:
        raise SystemExit(f"unknown figure(s) {', '.join(unknown)} (in {EXPECTED})")
    factor, _ = calibrate.machine_factor()
    load = os.getloadavg()
    print(f"machine factor {factor:.2f} (bench/calibrate.py), load average {load[0]:.1f} "
          f"{load[1]:.1f} {load[2]:.1f}", flush=True)
    wanted = {f["id"] for f in figures}
    measured: dict[str, float] = {}
    around: dict[str, tuple[float, float]] = {}    # figure -> factors before and after its run
    with tempfile.TemporaryDirectory(prefix="physcomp_check_") as work:
        for run, ids in RUNS.items():
            if wanted & set(ids):
                before = factor
                try:
                    measured.update(run(Path(work)))
                except Exception as exc:    # a failed run is a row, not the end of the check
                    print(f"  {run.__name__}: FAILED: {exc}", flush=True)
                factor, _ = calibrate.machine_factor()
                around.update({i: (before, factor) for i in ids})
    print(f"\n{'figure':28s} {'measured s':>10s} {'README s':>9s} {'expected s':>10s} "
          f"{'ratio':>6s}  {'factor here':>11s}  README's machine factor")
    rows = []
    for f in figures:
        before, after = around.get(f["id"], (factor, factor))
        expected, scaled = expected_here(f, (before + after) / 2)
        got = measured.get(f["id"])
        ratio = got / expected if got is not None else None
        rows.append({"id": f["id"], "measured_s": got, "expected_s": expected, "ratio": ratio,
                     "factor_before": before, "factor_after": after})
        print(f"{f['id']:28s} {'failed' if got is None else f'{got:10.2f}':>10s} "
              f"{f['readme_s']:9.2f} {expected:10.2f} {'' if ratio is None else f'{ratio:6.2f}':>6s}"
              f"  {before:5.2f}-{after:<5.2f}  {f['factor'] if scaled else 'not recorded (unscaled)'}")
    return rows
