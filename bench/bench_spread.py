"""Spread of every metric over remeshings: is a verdict a property of the shape or of its mesh?

The same manifest is run K times, each with one mesher setting scaled by a factor (default:
the boundary edge length ``tetrahedralize.edge_length_fac`` times 0.9, 0.95, 1, 1.05, 1.1),
so each shape gets K equally good but different tet meshes.  For every (shape, variant) the
bench prints the spread (max - min over the K runs) of each metric, and for the standing
verdicts how many runs call the shape standable; a verdict that the meshes split is not a
verdict.  The margin spread is what a tolerance on the standing margin must cover.

    python bench/bench_spread.py bench/shared_manifest.yaml -o bench/out/spread --jobs 2

Writes OUT/run_<factor>/ (ordinary run folders, resumable) and OUT/spread.csv.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import pandas as pd

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from physcomp.settings import merge  # noqa: E402
from pipelines.config import load_settings  # noqa: E402
from pipelines.manifest import load_manifest  # noqa: E402
from pipelines.runner import RunOptions, run_manifest, run_settings  # noqa: E402

#: Metrics whose spread is reported (metrics.csv columns).
METRICS = ("n_tets", "mean_von_mises_kpa", "stand_margin_m", "dynamic_tilt_deg", "image_l1",
           "mask_iou", "fracture_auc")
#: Verdicts whose agreement over the runs is reported.
VERDICTS = ("standable", "standable_dynamic")


def nested(key: str, value: float) -> dict:
    """``{"a": {"b": value}}`` for ``key`` "a.b"."""
    out: dict = value
    for part in reversed(key.split(".")):
        out = {part: out}
    return out


def run_variants(manifest_path: Path, out: Path, knob: str, factors: list[float],
                 jobs: int) -> dict[float, Path]:
    """Run the manifest once per factor with ``knob`` scaled by it; {factor: run folder}."""
    manifest = load_manifest(manifest_path)
    base = run_settings(manifest)
    section, field = knob.split(".")
    value = getattr(getattr(base, section), field)
    folders = {}
    for factor in factors:
        folder = out / f"run_{factor:g}"
        overrides = merge(manifest.settings_overrides, nested(knob, value * factor))
        settings = load_settings(manifest.profile, overrides)
        summary = run_manifest(manifest, folder, settings, RunOptions(jobs=jobs))
        print(f"{knob} = {value * factor:.4g} (x{factor:g}): {folder}, "
              f"{len(summary.failed)} failed", flush=True)
        folders[factor] = folder
    return folders


def spread_table(folders: dict[float, Path]) -> pd.DataFrame:
    """One row per (shape, variant): the spread of each metric and the verdict counts."""
    frames = []
    for factor, folder in folders.items():
        frame = pd.read_csv(folder / "metrics.csv")
        frames.append(frame[frame["status"] == "ok"].assign(factor=factor))
    data = pd.concat(frames)
    rows = []
    for (shape, variant), group in data.groupby(["shape_id", "variant"], sort=True):
        row = {"shape_id": shape, "variant": variant, "runs": len(group)}
        for name in METRICS:
            values = pd.to_numeric(group[name], errors="coerce").dropna()
            row[f"{name}_min"] = values.min()
            row[f"{name}_spread"] = values.max() - values.min()
        for name in VERDICTS:
            row[f"{name}_count"] = int(group[name].astype(str).str.lower().eq("true").sum())
        rows.append(row)
    return pd.DataFrame(rows)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("manifest", type=Path)
    parser.add_argument("-o", "--out", type=Path, default=Path("bench/out/spread"))
    parser.add_argument("--knob", default="tetrahedralize.edge_length_fac")
    parser.add_argument("--factors", default="0.9,0.95,1,1.05,1.1")
    parser.add_argument("--jobs", type=int, default=1)
    args = parser.parse_args(argv)
    factors = [float(f) for f in args.factors.split(",")]
    folders = run_variants(args.manifest, args.out, args.knob, factors, args.jobs)
    table = spread_table(folders)
    table.to_csv(args.out / "spread.csv", index=False)
    shown = ["shape_id", "variant", "runs", "n_tets_min", "n_tets_spread",
             "mean_von_mises_kpa_spread", "stand_margin_m_min", "stand_margin_m_spread",
             "image_l1_spread", "standable_count", "standable_dynamic_count"]
    with pd.option_context("display.width", 200, "display.max_columns", 20):
        print(table[shown].to_string(index=False, float_format=lambda v: f"{v:.4g}"))
    split = table[(table["standable_count"] % table["runs"] != 0)
                  | (table["standable_dynamic_count"] % table["runs"] != 0)]
    print(f"\n{len(split)} of {len(table)} (shape, variant) rows have a verdict the meshes split")
    return 0


if __name__ == "__main__":
    sys.exit(main())
