"""The static problem: what is simulated, as immutable data.

A :class:`StaticProblem` is one tet mesh with its element rest data, a material, the fixed
vertices, gravity and an optional ground contact.  It holds no solver state: the energy and
its derivatives at a state are functions of it (:mod:`physcomp.fem.energy`), and a
:class:`~physcomp.fem.newton.NewtonSolver` solves it.  The free-DOF sparsity pattern depends
only on the tets and the fixed mask, so it is built once and shared by every problem derived
with :meth:`StaticProblem.with_rest` (a plastic Fp, a refined rest shape): those problems
keep one pattern, and one Newton solver keeps one symbolic factorization for all of them.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

from physcomp.errors import InvalidValue
from physcomp.fem.assembly import FreeDofPattern, lumped_masses
from physcomp.fem.contact import GroundContact
from physcomp.fem.elements import ElementRest, rest_data, rest_matrices
from physcomp.fem.material import Material, lame
from physcomp.fem.neohookean import stable_params
from physcomp.fem.scene import GRAVITY
from physcomp.mesh.tetmesh import TetMesh


@dataclass(frozen=True, eq=False)
class StaticProblem:
    """One mesh + rest data + material + attachment + loads (build it with :meth:`create`).

    The fields after ``ground`` are derived in ``__post_init__`` and documented here because
    other modules read them: ``element_masses`` (Z,) [kg] = rho W of the rest volumes W,
    ``masses`` (N,) [kg] lumped from them (a quarter of each tet's to each vertex), ``f_ext``
    (N, 3) [N] the gravity load, ``gravity_norm`` |f_ext| [N] (the residual scale), the Lame
    parameters ``mu``, ``lam`` [Pa] and the stable Neo-Hookean ``lam_s`` [Pa], ``alpha`` [-]
    (:func:`physcomp.fem.neohookean.stable_params`).
    """

    mesh: TetMesh
    """The tet mesh; its vertices are the default start of a solve (N, 3) [m]."""
    material: Material
    fixed: np.ndarray
    """(N,) bool, read-only: the vertices held where the start of a solve has them."""
    pattern: FreeDofPattern
    """Free-DOF sparsity pattern of tets and ``fixed`` (shared by derived problems)."""
    rest: ElementRest
    """Element rest data: R = Dm of the rest shape, or Fp Dm under a plastic field."""
    gravity: np.ndarray
    """Gravitational acceleration (3,) [m/s^2]."""
    ground: GroundContact | None = None
    element_masses: np.ndarray = field(init=False, repr=False)
    masses: np.ndarray = field(init=False, repr=False)
    f_ext: np.ndarray = field(init=False, repr=False)
    f_ext_free: np.ndarray = field(init=False, repr=False)
    gravity_norm: float = field(init=False, repr=False)
    mu: float = field(init=False, repr=False)
    lam: float = field(init=False, repr=False)
    lam_s: float = field(init=False, repr=False)
    alpha: float = field(init=False, repr=False)

    @classmethod
    def create(cls, mesh: TetMesh, material: Material, fixed: np.ndarray, *,
               gravity=GRAVITY, Fp: np.ndarray | None = None,
               rest_vertices: np.ndarray | None = None,
               ground: GroundContact | None = None) -> "StaticProblem":
        """The problem of ``mesh`` with rest matrices Fp Dm of ``rest_vertices`` (default the
        mesh vertices; Fp (Z, 3, 3) default identity); builds the free-DOF pattern."""
        fixed = np.array(fixed, dtype=bool)
        if fixed.shape != (mesh.n_vertices,):
            raise InvalidValue(f"fixed mask must have shape ({mesh.n_vertices},)")
        fixed.flags.writeable = False
        X = mesh.vertices if rest_vertices is None else rest_vertices
        return cls(mesh=mesh, material=material, fixed=fixed,
                   pattern=FreeDofPattern(mesh.tets, np.repeat(~fixed, 3)),
                   rest=rest_data(rest_matrices(X, mesh.tets, Fp)),
                   gravity=np.asarray(gravity, dtype=np.float64), ground=ground)

    def __post_init__(self):
        if self.pattern.n_dofs != 3 * self.mesh.n_vertices:
            raise InvalidValue("the free-DOF pattern belongs to another mesh")
        derived = {"element_masses": self.material.rho * self.rest.W,
                   "masses": lumped_masses(self.mesh.tets, self.rest.W, self.material.rho,
                                           self.mesh.n_vertices)}
        derived["f_ext"] = derived["masses"][:, None] * self.gravity              # (N, 3) [N]
        derived["f_ext_free"] = self.gather(derived["f_ext"])
        derived["gravity_norm"] = float(np.linalg.norm(derived["f_ext"])) or 1.0
        derived["mu"], derived["lam"] = lame(self.material)
        derived["lam_s"], derived["alpha"] = stable_params(derived["mu"], derived["lam"])
        for name, value in derived.items():
            object.__setattr__(self, name, value)

    def with_rest(self, rest: ElementRest) -> "StaticProblem":
        """The same problem with other element rest data (masses follow the rest volumes);
        shares the pattern."""
        return dataclasses.replace(self, rest=rest)

    def with_rest_positions(self, X: np.ndarray) -> "StaticProblem":
        """The same problem with the stress-free rest shape X (N, 3) [m] (R = edge matrices)."""
        return self.with_rest(rest_data(rest_matrices(X, self.mesh.tets)))

    @cached_property
    def unheld(self) -> str:
        """Why the problem has no static equilibrium because a piece of the mesh holds no
        fixed vertex nor one the ground contact sticks (:func:`unheld_pieces`), or ""."""
        held = self.fixed.copy()
        if self.ground is not None:
            held[self.ground.stick] = True
        pieces, loose, vertices = unheld_pieces(self.mesh, held)
        if not loose:
            return ""
        return (f"{loose} of the mesh's {pieces} pieces ({vertices} vertices) hold no fixed "
                "or ground-stuck vertex: no static equilibrium (a tet mesh in several pieces, or an attachment "
                "that misses a piece)")

    @property
    def reference(self) -> np.ndarray:
        """The reference positions X (N, 3) [m] (the mesh vertices) that displacements
        u = x - X are measured from: the Newton iteration works on u, which keeps its relative
        precision when it is 1e-12 of X (a rigid material)."""
        return self.mesh.vertices

    @cached_property
    def strain_offset(self) -> np.ndarray:
        """H0 = F(X) - I (Z, 3, 3) [-]: the displacement gradient of the reference positions
        against the rest data (0 up to rounding when the rest shape is the mesh itself)."""
        X, tets = self.mesh.vertices, self.mesh.tets
        edges = X[tets[:, 1:]] - X[tets[:, :1]]                            # (Z, 3, 3): a, r
        return np.einsum("zar,zac->zrc", edges, self.rest.G[:, 1:]) - np.eye(3)

    @cached_property
    def size(self) -> float:
        """Bounding-box diagonal of the mesh vertices [m] (1 for a degenerate mesh)."""
        return float(np.linalg.norm(np.ptp(self.mesh.vertices, axis=0))) or 1.0

    def gather(self, a: np.ndarray) -> np.ndarray:
        """The free-DOF entries (n_free,) of a per-vertex array (N, 3)."""
        return a.reshape(-1)[self.pattern.free_dofs]

    def scatter(self, u_free: np.ndarray) -> np.ndarray:
        """A free-DOF vector (n_free,) as (N, 3), zero on the fixed vertices."""
        return self.pattern.scatter(u_free)

    def assemble(self, Ke: np.ndarray, diagonal: np.ndarray | None = None):
        """Element blocks Ke (Z, 12, 12) (+ ``diagonal`` (n_free,)) as the free-DOF sparse
        matrix (n_free, n_free) on the fixed pattern."""
        return self.pattern.matrix(Ke, diagonal)


def unheld_pieces(mesh: TetMesh, fixed: np.ndarray) -> tuple[int, int, int]:
    """(pieces, pieces without a fixed vertex, vertices of those) of a tet mesh
    (:attr:`TetMesh.pieces`); fixed (N,) bool.  A piece that nothing holds falls (or,
    on the ground, slides) freely: it has no static equilibrium, and Newton would spend its
    whole budget on the singular stiffness."""
    (count, labels), tets = mesh.pieces, mesh.tets
    held = np.zeros(count, dtype=bool)
    held[labels[fixed[tets].any(axis=1)]] = True
    loose = ~held[labels]
    return count, int(count - held.sum()), int(len(np.unique(tets[loose])))
