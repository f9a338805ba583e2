"""The material stage: the Young's modulus a shape takes, and its baseline static solve.

SPEC section 2: a manifest gives either candidate E values (the default [5e4, 5e5]), of which
each shape takes the softest at which its baseline static solve converges without collapsing
(:func:`physcomp.inverse.material_rule.choose_material`), or one E / a preset, which fixes it.
The choice is made once per shape, here, and the optimize and evaluate stages both use it.

OUTDIR/material.json         the choice: E, nu, rho, name, ``rule`` (``candidates`` or
                             ``fixed``), ``held``, the one-line ``reason``, every candidate
                             tried with its RMS sag, and the baseline solve's figures
OUTDIR/baseline_static.npy   the baseline static shape (N, 3) [m] at the E taken: the shape
                             itself as the rest shape under the scene built on it.  It is
                             the optimize stage's and the evaluate stage's baseline solve
                             (the same mesh, material, scene and solver), reused, not solved
                             again.

Both files are deterministic (no times), so the stage's digest changes only with the choice.
A shape for which no candidate holds gets ``held: false`` and its reason; the optimize stage
then fails with that reason and the evaluate stage records both rows as failed with it.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Sequence

import numpy as np

from physcomp.fem.material import Material
from physcomp.fem.scene import Scene
from physcomp.fem.static import SolverSettings, StaticResult
from physcomp.inverse.material_rule import MaterialChoice, MaterialRuleSettings, material_choice
from physcomp.mesh.io import read_tetmesh, write_text
from pipelines.checks import check_tetmesh, writable_folder
from pipelines.store import to_json

CHOICE_FILE = "material.json"
BASELINE_FILE = "baseline_static.npy"
#: The StaticResult fields material.json keeps of the baseline solve (the time goes to the
#: stage record, not the file).
_SOLVE_FIELDS = ("converged", "iterations", "rel_residual", "linear_solver",
                 "projected_iterations", "message", "model", "max_strain")


def choose_file(tet_path: str | Path, outdir: str | Path, *, material: Material,
                candidates: Sequence[float] = (), scene: Scene = Scene(),
                solver: SolverSettings = SolverSettings(),
                settings: MaterialRuleSettings = MaterialRuleSettings()) -> dict:
    """The material of the tet mesh ``tet_path`` (its vertices the rest shape [m]): the rule's
    choice among ``candidates`` [Pa] with ``material``'s nu and rho, or ``material`` itself
    where ``candidates`` is empty.  Writes OUTDIR's files; returns material.json's content."""
    outdir = writable_folder(outdir)
    mesh = read_tetmesh(tet_path)
    check_tetmesh(tet_path, mesh)
    size = float(np.ptp(mesh.vertices, axis=0).max())
    chosen = material_choice(mesh, material, candidates, scene, solver, settings)
    rule = "candidates" if candidates else "fixed"
    record = _record(chosen, rule, tuple(candidates), size)
    np.save(outdir / BASELINE_FILE, chosen.baseline.x)
    write_text(outdir / CHOICE_FILE, to_json(record))
    return record


def _finite(value: float) -> float | None:
    return float(value) if np.isfinite(value) else None


def _record(choice: MaterialChoice, rule: str, candidates: tuple, size: float) -> dict:
    m, res = choice.material, choice.baseline
    return {
        "E": m.E, "nu": m.nu, "rho": m.rho, "name": m.name, "rule": rule,
        "candidates": list(candidates), "held": choice.held, "reason": choice.reason,
        "size_m": size,
        "sags": [{"E": E, "sag_rms_m": _finite(sag),
                  "sag_fraction": _finite(sag / size)} for E, sag in choice.sags],
        "sag_rms_m": _finite(choice.sag_rms_m),
        "baseline_solve": {**{f: getattr(res, f) for f in _SOLVE_FIELDS},
                           "residual_history": np.asarray(res.residual_history).tolist()},
    }


def load_choice(folder: str | Path) -> MaterialChoice:
    """The material stage's choice from its folder, with the baseline static solve it made
    (x (N, 3) [m]) as a :class:`~physcomp.fem.static.StaticResult`."""
    folder = Path(folder)
    record = json.loads((folder / CHOICE_FILE).read_text())
    material = Material(E=record["E"], nu=record["nu"], rho=record["rho"], name=record["name"])
    solve = dict(record["baseline_solve"])
    history = np.asarray(solve.pop("residual_history"), dtype=float)
    baseline = StaticResult(x=np.load(folder / BASELINE_FILE), residual_history=history, **solve)
    sag = record["sag_rms_m"]
    return MaterialChoice(material, record["held"], record["reason"], (), baseline,
                          float("inf") if sag is None else sag,
                          tuple((s["E"], s["sag_rms_m"]) for s in record["sags"]))
