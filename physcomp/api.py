"""The Python API: the three things users do, on meshes and pictures in memory.

``physcomp run`` does the same per manifest entry with files in between (pipelines/); its
stages call the library functions these call, so the numbers agree (the README's "Python"
section, run by tests/test_readme.py):

- :func:`tetrahedralize`: a surface (trimesh mesh or arrays) to a normalized tet mesh;
- :func:`make_physical`: the material rule (the softest candidate E that holds the shape)
  and the rest-shape optimization;
- :func:`evaluate`: the metrics of the baseline and of ours against a picture (or a render).

The settings are one :class:`physcomp.profiles.PipelineSettings`: its defaults are
``physcomp run``'s, ``physcomp.load_settings("fast")`` a profile of configs/profiles.yaml.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from physcomp.fem.material import Material
from physcomp.inverse import OptimizeResult, optimize_rest_shape
from physcomp.inverse.material_rule import DEFAULT_CANDIDATES, MaterialChoice, material_choice
from physcomp.mesh.surface import count_components, weld
from physcomp.mesh.tetmesh import TetMesh
from physcomp.mesh.tetrahedralize import tetrahedralize_surface
from physcomp.metrics.evaluation import Conditions, ShapeMetrics, evaluate_rest, make_target
from physcomp.metrics.view import View
from physcomp.profiles import PipelineSettings


@dataclass(frozen=True, eq=False)
class Tetrahedralized:
    """A surface made a tet mesh (:func:`tetrahedralize`)."""

    mesh: TetMesh
    """The tet mesh [m]: largest piece, z up, longest side ``settings.size_m``, min z 0."""
    n_components: int
    """Connected components of the surface given (SPEC metric 1)."""
    info: dict
    """What the preparation and the mesher did (physcomp.mesh.tetrahedralize)."""


def tetrahedralize(surface, settings: PipelineSettings = PipelineSettings(), *,
                   up: str = "z") -> Tetrahedralized:
    """Tetrahedralize a surface as the tetrahedralize stage does.

    Parameters
    ----------
    surface : trimesh.Trimesh or (vertices (N, 3), faces (M, 3))
      Any quality, any unit; vertices at equal positions are merged first.
    settings : PipelineSettings
      Its ``tetrahedralize`` section (mesher, resolution) and ``size_m`` [m].
    up : str
      The surface's up axis (``z``, ``y``, ``-x``, ...), turned to +z.

    Returns
    -------
    Tetrahedralized
    """
    vertices, faces = (surface.vertices, surface.faces) if hasattr(surface, "faces") else surface
    vertices, faces = weld(np.asarray(vertices, dtype=np.float64),
                           np.asarray(faces, dtype=np.int64).reshape(-1, 3))
    mesh, info = tetrahedralize_surface(vertices, faces, settings.tetrahedralize, up=up,
                                        size_m=settings.size_m)
    return Tetrahedralized(mesh, int(count_components(vertices, faces)), info)


@dataclass(frozen=True, eq=False)
class Physical:
    """A shape made physical (:func:`make_physical`)."""

    mesh: TetMesh
    """The shape given: the baseline rest shape and the target geometry [m]."""
    choice: MaterialChoice
    """The material taken (``choice.material``), why, and the baseline static solve."""
    result: OptimizeResult | None
    """The optimization (rest shape, static shape, ``summary``) at the E taken (the stiffest
    candidate where none holds the shape: ``choice.reason`` says so); None: not optimized."""

    @property
    def rest(self) -> TetMesh | None:
        """The rest shape to fabricate or simulate, stress-free [m] (None: not optimized)."""
        return None if self.result is None else self.mesh.with_vertices(self.result.X_rest)


def make_physical(mesh: TetMesh, settings: PipelineSettings = PipelineSettings(), *,
                  material: Material = Material(),
                  candidates: tuple[float, ...] = DEFAULT_CANDIDATES) -> Physical:
    """The material rule and the rest-shape optimization, as the material and optimize
    stages make them.

    Parameters
    ----------
    mesh : TetMesh
      The shape [m]: its vertices are the baseline rest shape and the target.
    settings : PipelineSettings
      Its ``scene``, ``solver``, ``material_rule`` and ``optimize`` (``task``) sections.
    material : Material
      nu [-] and rho [kg/m^3]; E [Pa] too where ``candidates`` is empty.
    candidates : tuple of float
      Candidate E [Pa]: the softest that holds the shape is taken, else the stiffest (SPEC
      section 4: no shape leaves the table for a physical reason).

    Returns
    -------
    Physical
    """
    choice = material_choice(mesh, material, candidates, settings.scene, settings.solver,
                             settings.material_rule)
    result = optimize_rest_shape(mesh, choice.material, settings.scene, settings.optimize,
                                 settings.solver, baseline=choice.baseline)
    return Physical(mesh, choice, result)


def evaluate(physical: Physical, settings: PipelineSettings = PipelineSettings(), *,
             picture: np.ndarray | None = None, view: View | None = None
             ) -> dict[str, ShapeMetrics]:
    """The metrics of the baseline and of ours, as the evaluate stage computes them.

    Parameters
    ----------
    physical : Physical
      From :func:`make_physical`: the baseline (``physical.mesh``), its material and static
      solve (reused), and ours (``physical.rest``, when optimized).
    settings : PipelineSettings
      Its ``evaluate``, ``scene`` and ``solver`` sections.
    picture : (H, W, 3) or (H, W, 4) float in [0, 1], optional
      The input photo (:func:`physcomp.metrics.image.read_picture`); None: compared with a
      render of the baseline.
    view : View, optional
      The camera's view (default: searched for the picture's silhouette).

    Returns
    -------
    dict
      ``{"baseline": ShapeMetrics, "ours": ShapeMetrics}`` (``ours`` only when optimized);
      a shape that cannot be measured has ``error`` set.
    """
    baseline = physical.mesh
    target = make_target(baseline, settings.evaluate, picture, view)
    conditions = Conditions(physical.choice.material, settings.scene, settings.solver,
                            settings.evaluate)
    out = {"baseline": evaluate_rest(baseline, conditions, target,
                                     solved=physical.choice.baseline)}
    if physical.rest is not None:
        same = np.array_equal(physical.rest.tets, baseline.tets)
        out["ours"] = evaluate_rest(physical.rest, conditions, target,
                                    target_shape=baseline.vertices if same else None)
    return out
