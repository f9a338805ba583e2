"""The five metrics of SPEC section 4 as functions of arrays.

1. connected components: :func:`physcomp.mesh.surface.count_components` (reused);
2. von Mises statistics: :mod:`physcomp.metrics.stress_stats`;
3. standability: :mod:`physcomp.metrics.stand`;
4. image L1: :mod:`physcomp.metrics.image` with the renderer :mod:`physcomp.metrics.render`;
5. fracture rate curve and area: :mod:`physcomp.metrics.fracture`.

The public names below are imported on first use (:mod:`physcomp.lazy`), so that the settings
(:mod:`physcomp.metrics.settings`) come without numpy.
"""

from physcomp.lazy import lazy_attributes

_SOURCES = {
    **dict.fromkeys(("fracture_auc", "fracture_curve", "fracture_thresholds"),
                    "physcomp.metrics.fracture"),
    **dict.fromkeys(("image_l1", "load_target_image"), "physcomp.metrics.image"),
    **dict.fromkeys(("center_of_mass", "stand_margin", "stand_verdict", "standability",
                     "support_polygon", "tet_masses"), "physcomp.metrics.stand"),
    "EvaluateSettings": "physcomp.metrics.settings",
    "von_mises_stats": "physcomp.metrics.stress_stats",
    "count_components": "physcomp.mesh.surface",
}
__getattr__ = lazy_attributes(__name__, _SOURCES)
__all__ = sorted(_SOURCES)
