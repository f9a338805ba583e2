"""Rest-shape optimization by implicit differentiation (paper eq. 4-6, appendices B-C).

- :mod:`.parameters`: the symmetric plastic field Fp (6 numbers per tet), its eigenvalue
  floor and the element-graph Laplacian regularizer.
- :mod:`.losses`: matching and standing losses of the static shape.
- :mod:`.adjoint`: the gradient of a loss of x_static with respect to the element rest
  matrices (one adjoint solve with the equilibrium stiffness), chained to Fp or to the rest
  vertex positions.
- :mod:`.objective`: the Fp objective J(p) (equilibrium solve + adjoint gradient), with
  fixed terms.
- :mod:`.optimizers`: gradient descent (the reference's), Adam, and L-BFGS, as generators.
- :mod:`.fp_stage`: the Fp loop (stopping rules, restarts of a stalled line search) and the
  rest shape of an Fp; :mod:`.paper`: method fp, the paper's optimization then refinement.
- :mod:`.rest_shape`: the rest shape recovered from Fp and the refinement over rest positions
  (inverse statics, Gauss-Newton) that closes the gap left by an incompatible Fp.
- :mod:`.scene_rule`: the scene built on a rest shape as the evaluation builds it.
- :mod:`.levers`, :mod:`.standing`: deformations that make a shape stand, and the search for
  the nearest one that does by both verdicts (support polygon, rigid-body test).
- :mod:`.realize`: a goal shape's rest shape (inverse statics, fallbacks) and its verification.
- :mod:`.material_rule`: the per-shape choice of E (the softest candidate that holds).
- :mod:`.settings`: :class:`OptimizeSettings`, :class:`StandSettings`.
- :mod:`.driver`: :func:`optimize_rest_shape`, the whole stage; :mod:`.outcome`,
  :mod:`.summary`: what it chose and its summary.

The public names below are imported on first use (:mod:`physcomp.lazy`): the settings
without the solver stack.
"""

from physcomp.lazy import lazy_attributes

_SOURCES = {"OptimizeResult": "physcomp.inverse.driver",
            "optimize_rest_shape": "physcomp.inverse.driver",
            "OptimizeSettings": "physcomp.inverse.settings",
            "StandSettings": "physcomp.inverse.settings"}
__getattr__ = lazy_attributes(__name__, _SOURCES)
__all__ = sorted(_SOURCES)
