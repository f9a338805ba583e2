"""Method ``fp``: the paper's optimization of the plastic field, then the refinement.

The Fp stage (:mod:`physcomp.inverse.fp_stage`) minimizes the matching loss (tasks match,
both) plus the standing penalty (tasks stand, both; support polygon of the baseline's static
shape, the safe margin of the settings) from Fp = I, warm-started with the baseline solve.
Its rest shape is solved without gravity (where that inverts a tet, the rest shape of the Fp
stage's equilibrium is found by inverse statics instead).  The refinement over rest positions (inverse
statics with the scene built on the rest shape, as in method inverse) follows for the task
match, and for both where the Fp stage's shape stands with the safe margin; it is dropped
where it would topple what the Fp stage made stand, or end farther from the target.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from physcomp.inverse.outcome import Baseline, Outcome
from physcomp.inverse.fp_stage import FpTask, fp_optimize, fp_rest
from physcomp.inverse.losses import stand_target
from physcomp.inverse.realize import Realized, Stage, realize, refine, rest_verdicts, verify_rest
from physcomp.inverse.rest_shape import rms


def optimize(stage: Stage, base: Baseline, progress) -> Outcome:
    """The Fp stage, its rest shape, the refinement where it applies, and the choice."""
    s, T = stage.settings, stage.target
    b = base.get()
    stand = None
    if s.task != "match":
        stand = stand_target(b.x, stage.scene.contact_tol, s.stand.safe_margin * stage.size)
    problem = stage.rule.problem(stage.mesh.vertices)
    task = FpTask(stage.rule.solver(problem), problem, T, stand, s, stage.deadline,
                  stage.scene.contact_tol)
    with stage.timed("fp"):
        out = fp_optimize(task, initial=b, progress=progress)
        rest = fp_rest(task, out.state)
    x = _stress_free(stage, rest.result.x, out.state.result.x) if rest.valid else None
    if x is None:
        # No usable Fp rest shape: the rest shape of the Fp stage's equilibrium instead.
        r = dataclasses.replace(realize(stage, out.state.result.x), fp=out)
        return Outcome(r, "converged" if r.converged else out.status,
                       f"Fp stage: {out.stop}; its rest shape inverts a tet or has no "
                       f"stress-free equilibrium: the rest shape of its equilibrium by "
                       f"{r.method} ({r.message})")
    X = rest.result.x
    x, verify = verify_rest(stage, X, x)
    fp_result = Realized(T, X, x, rms(x, T) <= s.verify_rms_tol * stage.size, "fp", out.stop,
                         verify, [], out)
    v = rest_verdicts(stage, X, x)
    refine = s.refine and (s.task == "match" or (s.task == "both" and v.stands(stand.safe_margin)))
    chosen, note = fp_result, "not refined"
    if refine:
        chosen, note = _refined(stage, fp_result, v)
    status = "converged" if (chosen.converged or out.status == "converged") else out.status
    return Outcome(chosen, status, f"Fp stage: {out.stop}; refinement: {note}")


def _stress_free(stage: Stage, X: np.ndarray, start: np.ndarray) -> np.ndarray | None:
    """The static shape of X taken stress-free, warm-started from ``start`` (N, 3); None
    where that solve does not converge."""
    problem = stage.rule.problem(X)
    res = stage.rule.solver(problem).solve(problem, np.where(problem.fixed[:, None], X, start))
    return res.x if res.converged else None


def _refined(stage: Stage, fp_result: Realized, fp_verdict) -> tuple[Realized, str]:
    """The refinement from the Fp rest shape, unless it ends farther from the target or
    topples what the Fp stage made stand."""
    T = stage.target
    with stage.timed("inverse"):
        ref, method, rounds = refine(stage, T, fp_result.X)
    if not ref.history:
        return fp_result, f"failed: {ref.message}"
    x, verify = verify_rest(stage, ref.X, ref.x if ref.solved else None)
    refined = Realized(T, ref.X, x, rms(x, T) <= stage.settings.verify_rms_tol * stage.size,
                       method, ref.message, verify, ref.history, fp_result.fp, rounds,
                       ref.iterations if method == "inverse statics" else 0)
    dropped = None
    if rms(x, T) > rms(fp_result.x, T):
        dropped = f"refinement dropped: {ref.message}, and it did not get closer"
    elif stage.settings.task == "both" and fp_verdict.stands(0.0):
        v = rest_verdicts(stage, ref.X, x)
        if not v.stands(0.0):
            dropped = (f"refinement dropped: {ref.message}, but its static shape does not "
                       f"stand (margin {v.margin:.3g} m)")
    if dropped:
        return dataclasses.replace(fp_result, message=dropped, history=ref.history), dropped
    return refined, ref.message
