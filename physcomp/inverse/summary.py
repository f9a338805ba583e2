"""The optimize stage's summary: a JSON-safe dict of figures (lengths in m, times in s).

The fields the tables need (metrics.csv / summary.csv): ``optimize_status`` and
``optimize_reason``, ``lever`` (none, feet, squash, lean, squash+lean, carve, carve+lean, ...,
baseline, or empty for the task match and method fp), ``change_rms_m`` / ``change_max_m``
(goal - target), ``target_margin_m``, ``stand_margin_m``, ``standable``, ``standable_dynamic``
and ``dynamic_tilt_deg`` (the verified static shape), ``E``, and the carving's
``carved_volume_fraction``, ``min_wall_m`` (the thinnest wall of the rest shape, None without
a void), ``mass_before_kg`` / ``mass_after_kg``.  The rest are diagnostics.
"""

from __future__ import annotations

import time

import numpy as np

from physcomp.fem.static import StaticResult
from physcomp.inverse.carve import min_wall
from physcomp.inverse.outcome import Outcome
from physcomp.inverse.realize import Stage, rest_verdicts
from physcomp.inverse.rest_shape import rms
from physcomp.mesh.tetmesh import signed_volumes


def _max_distance(a: np.ndarray, b: np.ndarray) -> float:
    """Largest vertex distance [m] of (N, 3) arrays."""
    return float(np.sqrt(((a - b) ** 2).sum(axis=1)).max())


def summarize(stage: Stage, baseline: StaticResult | None, out: Outcome) -> dict:
    """The summary of one optimize stage (module docstring)."""
    r, where = out.final, out.where(stage)
    T, mesh = where.target, where.mesh
    v = rest_verdicts(where, r.X, r.x)
    return {
        "optimize_status": out.status,
        "optimize_reason": out.reason,
        "task": stage.settings.task,
        "method": r.method,
        "E": stage.material.E,
        **_standing(stage, out),
        **_carving(stage, out),
        "initial_rms_m": rms(baseline.x, stage.target) if baseline is not None else None,
        "final_rms_m": rms(r.x, T),
        "final_max_m": _max_distance(r.x, T),
        "goal_rms_m": rms(r.x, r.goal),
        "rest_change_rms_m": rms(r.X, mesh.vertices),
        "stand_margin_m": v.margin,
        "standable": bool(v.margin > 0),
        "standable_dynamic": v.dynamic,
        "dynamic_tilt_deg": v.tilt_deg,
        **_baseline(stage, baseline),
        **_fp(r.fp, T),
        "refine": r.message,
        "refine_iterations": sum(h["iteration"] > 0 for h in r.history),
        "inverse_iterations": r.inverse_iterations,
        "scene_rounds": r.scene_rounds,
        "min_rest_volume_ratio": float((signed_volumes(r.X, mesh.tets) / mesh.volumes()).min()),
        "verified_cold": r.verify is not None,
        "verify_newton_iterations": r.verify.iterations if r.verify is not None else None,
        "newton_iterations": _newton_iterations(stage, baseline, r),
        "timings_s": dict(stage.timings),
        "cpu_timings_s": dict(stage.cpu_timings),
        "wall_s": time.perf_counter() - stage.t0,
    }


def _standing(stage: Stage, out: Outcome) -> dict:
    """The standing search: the lever taken, the change it made, the target's verdict."""
    chosen, search = out.chosen, out.search
    d = chosen.deformation if chosen is not None else None
    target = search.tried[0].verdict if search is not None else None
    return {
        "lever": d.lever if d is not None else "",
        "lever_height_m": d.height_m if d is not None else None,
        "lever_accel_m_s2": d.accel if d is not None else None,
        "change_rms_m": rms(out.final.goal, out.where(stage).target),
        "change_max_m": _max_distance(out.final.goal, out.where(stage).target),
        "change_allowed_m": stage.settings.stand.max_change * stage.size,
        "safe_margin_m": stage.settings.stand.safe_margin * stage.size,
        "target_margin_m": target.margin if target is not None else None,
        "target_standable_dynamic": target.dynamic if target is not None else None,
        "candidates": [c.row() for c in search.tried] if search is not None else [],
        "attempts": list(out.attempts),
    }


def _carving(stage: Stage, out: Outcome) -> dict:
    """The carving (physcomp.inverse.carve): the volume removed, the thinnest wall of the
    final rest shape, the masses of the input and of the result; the carving's own line where
    one was tried ('' where not)."""
    where, r = out.where(stage), out.final
    d = out.chosen.deformation if out.chosen is not None else None
    body = d.carving if d is not None else None
    tried = [c for c in (out.search.tried if out.search else []) if c.deformation.lever == "carve"]
    rho = stage.material.rho
    return {
        "carved_volume_fraction": body.removed_volume_fraction if body is not None else 0.0,
        "min_wall_m": min_wall(r.X, where.mesh.tets, body.outer) if body is not None else None,
        "mass_before_kg": float(rho * stage.mesh.volumes().sum()),
        "mass_after_kg": float(rho * np.abs(signed_volumes(r.X, where.mesh.tets)).sum()),
        "carve_s": body.seconds if body is not None else None,
        "carve_message": tried[0].deformation.message if tried else "",
        "carve_margin_m": tried[0].verdict.margin if tried and tried[0].verdict else None,
        "carve_reachable_margin_m": tried[0].deformation.carving.reachable_margin_m
        if tried and tried[0].deformation.carving is not None else None,
    }


def _newton_iterations(stage: Stage, baseline: StaticResult | None, r) -> int:
    """Newton iterations of the stage's static solves: the Fp equilibria, the refinement's,
    the verification and the baseline where this stage solved it (not the lever search's)."""
    n = sum(int(h.get("newton_iterations") or 0) for h in r.history)
    n += r.fp.equilibria.newton_iterations if r.fp is not None else 0
    n += r.verify.iterations if r.verify is not None and r.method != "baseline" else 0
    if baseline is not None and "baseline" in stage.timings:
        n += baseline.iterations
    return n


def _baseline(stage: Stage, baseline: StaticResult | None) -> dict:
    if baseline is None:
        return {"baseline_margin_m": None, "baseline_standable_dynamic": None}
    v = rest_verdicts(stage, stage.mesh.vertices, baseline.x)
    return {"baseline_margin_m": v.margin, "baseline_standable_dynamic": v.dynamic}


def _fp(fp, T: np.ndarray) -> dict:
    """The Fp stage's figures (zeros and None where it did not run)."""
    eq = fp.equilibria if fp is not None else None
    x_fp = fp.state.result.x if fp is not None else None
    return {
        "stop_reason": fp.stop if fp is not None else "not run",
        "fp_iterations": len(fp.history) - 1 if fp is not None else 0,
        "fp_restarts": fp.restarts if fp is not None else 0,
        "fp_status": fp.status if fp is not None else None,
        "equilibrium_solves": eq.solves if eq is not None else 0,
        "fp_newton_iterations": eq.newton_iterations if eq is not None else 0,
        "failed_solves": eq.failed if eq is not None else 0,
        "fp_seconds": fp.seconds if fp is not None else 0.0,
        "fp_equilibrium_rms_m": rms(x_fp, T) if x_fp is not None else None,
        "fp_equilibrium_max_m": _max_distance(x_fp, T) if x_fp is not None else None,
    }
