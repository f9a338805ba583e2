"""Fracture rate curve (SPEC section 4, metric 5; the paper's Figure 3).

For each stress threshold tau the fraction of tets whose von Mises stress
exceeds tau: a non-increasing curve that starts at 1 at tau = 0 whenever every
tet carries some stress.  Its area (trapezoid rule over the thresholds) is in kPa.
"""

from __future__ import annotations

import numpy as np


def fracture_thresholds(min_kpa: float, max_kpa: float, points: int) -> np.ndarray:
    """The threshold grid (T,) [kPa]: ``points`` evenly spaced values from min to max."""
    return np.linspace(min_kpa, max_kpa, points)


def fracture_curve(vm_pa: np.ndarray, thresholds_kpa: np.ndarray) -> np.ndarray:
    """Fractions (T,) in [0, 1] of tets with von Mises stress > tau, per threshold.

    vm_pa: per-tet von Mises stress (Z,) [Pa]; thresholds_kpa: (T,) [kPa].
    """
    vm_kpa = np.sort(np.asarray(vm_pa, dtype=np.float64) / 1e3)
    at_or_below = np.searchsorted(vm_kpa, np.asarray(thresholds_kpa, dtype=np.float64), side="right")
    return 1.0 - at_or_below / len(vm_kpa)


def fracture_auc(curve: np.ndarray, thresholds_kpa: np.ndarray) -> float:
    """Area under the fracture curve [kPa], trapezoid rule over the thresholds."""
    return float(np.trapezoid(curve, thresholds_kpa))
