"""Von Mises stress statistics at static equilibrium (SPEC section 4, metric 2)."""

from __future__ import annotations

import numpy as np


def von_mises_stats(vm_pa: np.ndarray, volumes: np.ndarray) -> dict:
    """Mean, volume-weighted mean and max of per-tet von Mises stresses.

    vm_pa: von Mises stress per tet (Z,) [Pa]; volumes: rest volumes (Z,) [m^3],
    the weights of the volume-weighted mean.  Returns floats in kPa under the
    keys ``mean_von_mises_kpa`` (plain mean over tets, the table's metric),
    ``vw_mean_von_mises_kpa`` and ``max_von_mises_kpa``.
    """
    vm_kpa = np.asarray(vm_pa, dtype=np.float64) / 1e3
    volumes = np.abs(np.asarray(volumes, dtype=np.float64))
    return {
        "mean_von_mises_kpa": float(vm_kpa.mean()),
        "vw_mean_von_mises_kpa": float(volumes @ vm_kpa / volumes.sum()),
        "max_von_mises_kpa": float(vm_kpa.max()),
    }
