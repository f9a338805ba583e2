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
- :mod:`.rest_shape`: the rest shape recovered from Fp and the refinement over rest positions
  (inverse statics, Gauss-Newton) that closes the gap left by an incompatible Fp.
- :mod:`.settings`: :class:`OptimizeSettings`.
- :mod:`.driver`: :func:`optimize_rest_shape`, the whole stage.
"""

from physcomp.inverse.driver import OptimizeResult, optimize_rest_shape
from physcomp.inverse.settings import OptimizeSettings

__all__ = ["OptimizeResult", "OptimizeSettings", "optimize_rest_shape"]
