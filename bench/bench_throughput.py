"""Throughput of `physcomp run` over a manifest at each profile: shapes per minute and the
seconds of each stage (from the run's timings.csv).

    python bench/bench_throughput.py [MANIFEST] [--profiles fast,paper,accurate] [--jobs K]
                                     [--out DIR]

MANIFEST defaults to the embedded data_manifest.yaml.  Each profile runs in a fresh
``physcomp run`` process into a fresh folder (``DIR/<profile>``, default a temporary
folder), so nothing is cached.  Printed per profile: entries (ok / all), the run's wall
time, shapes per minute (entries / wall time), and per stage the total wall and CPU
seconds over the entries and the mean wall seconds per entry, with the load average at
the start.  A benchmark prints; it asserts nothing about time.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import pandas as pd

ROOT = Path(__file__).resolve().parents[1]


def run_profile(manifest: Path, out: Path, profile: str, jobs: int) -> dict:
    """One fresh ``physcomp run`` at ``profile``: its wall time and its timings.csv."""
    if out.exists() and any(out.iterdir()):
        raise SystemExit(f"{out}: not empty; give a fresh --out folder (nothing may be cached)")
    start = time.perf_counter()
    proc = subprocess.run([sys.executable, "-m", "physcomp_cli.app", "run", str(manifest),
                           "-o", str(out), "--profile", profile, "--jobs", str(jobs)],
                          capture_output=True, text=True)
    wall = time.perf_counter() - start
    if proc.returncode not in (0, 1) or not (out / "timings.csv").is_file():
        raise SystemExit(f"physcomp run --profile {profile} failed:\n{proc.stderr[-2000:]}")
    timings = pd.read_csv(out / "timings.csv")
    metrics = pd.read_csv(out / "metrics.csv", keep_default_na=False)
    failed = set(metrics.loc[metrics["status"] != "ok", "shape_id"])
    return {"profile": profile, "timings": timings, "wall_s": wall,
            "entries": timings["entry_id"].nunique(),
            "ok": timings["entry_id"].nunique() - len(failed)}


def summary_rows(result: dict) -> list[dict]:
    """The printed rows of one profile: the whole run, then one per stage."""
    n, wall = result["entries"], result["wall_s"]
    rows = [{"profile": result["profile"], "stage": "(run)", "entries ok/all":
             f"{result['ok']}/{n}", "wall s": wall, "shapes/min": 60.0 * n / wall}]
    for stage, group in result["timings"].groupby("stage", sort=False):
        rows.append({"profile": result["profile"], "stage": stage,
                     "wall s": group["wall_s"].sum(), "cpu s": group["cpu_s"].sum(),
                     "s/shape": group["wall_s"].mean(),
                     "shapes/min": 60.0 * len(group) / group["wall_s"].sum()})
    return rows


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("manifest", nargs="?", type=Path, default=ROOT / "data_manifest.yaml")
    parser.add_argument("--profiles", default="fast,paper,accurate")
    parser.add_argument("--jobs", type=int, default=1)
    parser.add_argument("--out", type=Path, default=None,
                        help="Folder for the run folders (default: a temporary folder).")
    args = parser.parse_args(argv)
    print(f"manifest {args.manifest}, --jobs {args.jobs}, load average at start "
          f"{', '.join(f'{x:.2f}' for x in os.getloadavg())}, {os.cpu_count()} cpus")
    with tempfile.TemporaryDirectory(prefix="physcomp-throughput-") as tmp:
        base = args.out or Path(tmp)
        for profile in [p.strip() for p in args.profiles.split(",") if p.strip()]:
            rows = summary_rows(run_profile(args.manifest.resolve(), base / profile, profile,
                                            args.jobs))
            print(pd.DataFrame(rows).to_string(index=False, na_rep="", float_format="%.2f")
                  + "\n", flush=True)


if __name__ == "__main__":
    main()
