"""The five metrics of SPEC section 4 as functions of arrays.

1. connected components: :func:`physcomp.mesh.surface.count_components` (reused);
2. von Mises statistics: :mod:`physcomp.metrics.stress_stats`;
3. standability: :mod:`physcomp.metrics.standability`;
4. image L1: :mod:`physcomp.metrics.image` with the renderer :mod:`physcomp.metrics.render`;
5. fracture rate curve and area: :mod:`physcomp.metrics.fracture`.
"""

from physcomp.metrics.fracture import fracture_auc, fracture_curve, fracture_thresholds
from physcomp.metrics.image import image_l1, load_target_image
from physcomp.metrics.settings import EvaluateSettings
from physcomp.metrics.standability import (center_of_mass, stand_margin, stand_verdict,
                                           standability, support_polygon, tet_masses)
from physcomp.metrics.stress_stats import von_mises_stats
from physcomp.mesh.surface import count_components

__all__ = ["EvaluateSettings", "center_of_mass", "count_components", "fracture_auc", "fracture_curve",
           "fracture_thresholds", "image_l1", "load_target_image", "stand_margin", "stand_verdict", "standability",
           "support_polygon", "tet_masses", "von_mises_stats"]
