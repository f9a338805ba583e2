"""Standing by design on the shared meshes (issue 13): material rule, levers, inverse statics.

For each shape of bench/shared_manifest.yaml (tet meshes at 5 cm, fast resolution; e547 at its
own 2.5 cm with the task match): the material rule picks E (physcomp.inverse.material_rule),
the optimize stage runs with the profile's settings and scene (default profile fast: ground
attachment plus contact), and the evaluate stage (pipelines.evaluate.evaluate_shape, its own
scene construction on each rest shape) judges baseline and ours.  Prints one row per shape
and writes bench/out/standing.csv:

    shape, tets, E (and why), baseline margin / dynamic verdict / image L1, the target's
    margin, the lever taken (h, |a|), change RMS / max, ours margin / dynamic verdict / image
    L1, optimize_status, inverse-statics steps, optimize wall time

and the acceptance figures of issue 13 (ours standable by both verdicts, no shape standable
as baseline and not as ours, ours image L1 no worse where no standing change was needed).

    python bench/bench_standing.py [--meshes DIR] [--profile fast] [--only a,b]

DIR holds <id>.vtu; a missing one is tetrahedralized there from ../shared/data/meshes
(`physcomp tetrahedralize --resolution fast --size-m 0.05`).  Needs ../shared/data.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import pandas as pd
import yaml

from physcomp.inverse import optimize_rest_shape
from physcomp.inverse.material_rule import choose_material
from physcomp.mesh.io import read_tetmesh
from physcomp.metrics.settings import EvaluateSettings
from physcomp.settings import replace
from pipelines.config import load_settings
from physcomp.metrics.evaluation import Conditions
from pipelines.evaluate import ShapeInputs, evaluate_shape

ROOT = Path(__file__).resolve().parents[1]
SHARED = ROOT.parent / "shared" / "data"


def entries() -> list[dict]:
    """The entries of bench/shared_manifest.yaml, paths resolved."""
    manifest = yaml.safe_load((ROOT / "bench" / "shared_manifest.yaml").read_text())
    out = []
    for e in manifest["entries"]:
        out.append({**e, "path": (ROOT / "bench" / e["path"]).resolve(),
                    "size_m": e.get("size_m", 0.05), "task": e.get("task", "both")})
    return out


def tet_mesh(entry: dict, folder: Path):
    """The entry's tet mesh: DIR/<id>.vtu, made at the fast resolution where missing (a
    .veg input is read as it is: e547 is at its own size)."""
    if entry["path"].suffix == ".veg":
        return read_tetmesh(entry["path"])
    path = folder / f"{entry['id']}.vtu"
    if not path.is_file():
        from physcomp.mesh.tetrahedralize import load_profile
        from pipelines.tetrahedralize import tetrahedralize_file
        folder.mkdir(parents=True, exist_ok=True)
        tetrahedralize_file(entry["path"], path, load_profile("fast"), up=entry.get("up", "z"),
                            size_m=entry["size_m"])
    return read_tetmesh(path)


def run_one(entry: dict, mesh, profile: str) -> dict:
    s = load_settings(profile)
    settings = replace(s.optimize, {"task": entry["task"]})
    t0 = time.perf_counter()
    choice = choose_material(mesh, s.scene, solver=s.solver)
    t_rule = time.perf_counter() - t0
    t0 = time.perf_counter()
    res = optimize_rest_shape(mesh, choice.material, s.scene, settings, s.solver,
                              baseline=choice.baseline)
    t_opt = time.perf_counter() - t0
    ev = evaluate_shape(ShapeInputs(entry["id"], entry["method"], mesh,
                                    ours=mesh.with_vertices(res.X_rest)),
                        Conditions(choice.material, s.scene, s.solver,
                                   EvaluateSettings(image_size=256)))
    rows = {v.row["variant"]: v.row for v in ev.variants}
    b, o, m = rows["baseline"], rows["ours"], res.summary
    return {"shape": entry["id"], "task": entry["task"], "tets": mesh.n_tets,
            "E": choice.material.E, "E_held": choice.held,
            "base_margin_mm": 1e3 * b["stand_margin_m"], "base_dyn": b["standable_dynamic"],
            "base_l1": b["image_l1"],
            "target_margin_mm": _mm(m["target_margin_m"]), "lever": m["lever"],
            "h_mm": _mm(m["lever_height_m"]), "accel": m["lever_accel_m_s2"],
            "change_rms_mm": 1e3 * m["change_rms_m"], "change_max_mm": 1e3 * m["change_max_m"],
            "ours_margin_mm": 1e3 * o["stand_margin_m"], "ours_dyn": o["standable_dynamic"],
            "ours_l1": o["image_l1"], "status": m["optimize_status"],
            "inverse_its": m["inverse_iterations"], "fp_its": m["fp_iterations"],
            "final_rms_m": m["final_rms_m"], "rule_s": t_rule, "optimize_s": t_opt,
            "ours_ok": o["status"] == "ok", "reason": m["optimize_reason"],
            "E_reason": choice.reason}


def _mm(v):
    return None if v is None else 1e3 * v


def acceptance(df: pd.DataFrame) -> list[str]:
    both = df.ours_margin_mm.gt(0) & df.ours_dyn.astype(bool)
    base = df.base_margin_mm.gt(0) & df.base_dyn.astype(bool)
    unchanged = df.change_rms_mm.eq(0)
    lines = [f"ours standable by both verdicts: {int(both.sum())} of {len(df)} "
             f"({100 * both.mean():.0f} %; target >= 90 %)",
             f"standable as baseline and not as ours: "
             f"{', '.join(df['shape'][base & ~both]) or 'none'}",
             f"no standing change, ours image L1 > baseline's: "
             f"{', '.join(df['shape'][unchanged & (df.ours_l1 > df.base_l1)]) or 'none'}"]
    for _, r in df[~both].iterrows():
        lines.append(f"does not stand: {r['shape']}: margin {r.ours_margin_mm:.2f} mm, "
                     f"rigid-body {'stands' if r.ours_dyn else 'topples'}: {r.reason}")
    return lines


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--meshes", type=Path, default=ROOT / "bench" / "out" / "standing_meshes")
    ap.add_argument("--profile", default="fast")
    ap.add_argument("--only", default="", help="comma-separated entry ids")
    ap.add_argument("--out", type=Path, default=ROOT / "bench" / "out")
    args = ap.parse_args()
    if not SHARED.is_dir():
        print(f"skipped: {SHARED} not found")
        return 0
    only = set(filter(None, args.only.split(",")))
    rows = []
    for entry in entries():
        if only and entry["id"] not in only:
            continue
        rows.append(run_one(entry, tet_mesh(entry, args.meshes), args.profile))
        r = rows[-1]
        print(f"{r['shape']:14s} E {r['E']:.0e} base {r['base_margin_mm']:+6.2f} mm "
              f"{'S' if r['base_dyn'] else 'T'} | target {r['target_margin_mm'] or 0:+6.2f} | "
              f"{r['lever'] or '-':11s} h {r['h_mm'] or 0:.1f} | change "
              f"{r['change_rms_mm']:.3f}/{r['change_max_mm']:.2f} mm | ours "
              f"{r['ours_margin_mm']:+6.2f} mm {'S' if r['ours_dyn'] else 'T'} | L1 "
              f"{r['base_l1']:.4f} -> {r['ours_l1']:.4f} | {r['status']:12s} | inv "
              f"{r['inverse_its']} fp {r['fp_its']} | {r['optimize_s']:.1f} s", flush=True)
    df = pd.DataFrame(rows)
    args.out.mkdir(parents=True, exist_ok=True)
    df.to_csv(args.out / "standing.csv", index=False)
    print("\n".join(acceptance(df)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
