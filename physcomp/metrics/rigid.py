"""Dynamic standability (SPEC section 4, metric 3): the static shape as a rigid body on a plane.

The support-polygon test (:mod:`physcomp.metrics.stand`) is the static criterion.  This
module is the dynamic one of DSO (2025), with MuJoCo: the static shape becomes one rigid body
(mass, centre of mass and inertia tensor integrated exactly over its tets, at the material
density; :func:`rigid_body`), its contact geometry the convex hull of its vertices (exact for a
body touching a plane).  It starts at rest, in the orientation of the static shape, with its
lowest point on the plane z = 0, and is simulated for ``RigidSettings.duration_s`` under gravity;
it has toppled when its final tilt (the angle between its initial and final vertical axis)
exceeds ``RigidSettings.tilt_tol_deg``.  A rotation about the vertical (a spin) is no tilt.

The simulation runs at the shape's true size.  MuJoCo's contacts are soft; with its defaults
(time constant 0.02 s, impedance 0.9-0.95) a resting body sinks 5e-5 m into the plane, 0.1 % of a
5 cm shape, and a 6 cm column loaded near one edge of its base tips where a 1.2 m one stands.
The contact here is harder (``contact_timeconst_s`` 5 ms, critically damped: no bounce;
``contact_impedance`` 0.99): a resting cube sinks 3.2e-7 m, at 5 cm as at 1 m (the depth does not
depend on the size), and leaning boxes and columns get the same verdict and tilt at 6 cm as at
1.2 m.  The verdict is
exact (the support-polygon one) for centres of mass more than 0.5 % of the base's half width
from its edge; closer, MuJoCo's float32 mesh vertices (1e-8 of the size) and its contact
selection make it chaotic (tests/metrics/test_rigid.py, bench/bench_rigid.py).  MuJoCo is
deterministic: the same input gives the same tilt bit for bit on one machine and version.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from physcomp.errors import InvalidValue
from physcomp.fem.scene_settings import GRAVITY
# the test's settings (light, for the command line), here beside the simulation that uses them
from physcomp.metrics.settings import RigidSettings


@dataclass(frozen=True, eq=False)
class RigidBody:
    """Mass properties of a rigid shape and its contact hull."""

    mass: float
    """Total mass [kg]."""
    com: np.ndarray
    """Centre of mass (3,) [m]."""
    inertia: np.ndarray
    """Inertia tensor about the centre of mass (3, 3) [kg m^2], world axes."""
    hull: np.ndarray
    """Vertices of the convex hull (H, 3) [m]."""


def rigid_body(x: np.ndarray, tets: np.ndarray, masses: np.ndarray) -> RigidBody:
    """The rigid body of a deformed tet mesh: x (N, 3) [m], tets (Z, 4), masses (Z,) [kg].

    Each tet carries its (rest) mass spread uniformly over its current shape, so its second
    moment about the origin is m/20 (sum_i p_i p_i^T + s s^T), s = sum_i p_i, exactly.
    """
    from scipy.spatial import ConvexHull, QhullError  # heavy: scipy, imported where needed

    x = np.asarray(x, dtype=np.float64)
    masses = np.asarray(masses, dtype=np.float64)
    p = x[tets]  # (Z, 4, 3)
    s = p.sum(axis=1)
    mass = float(masses.sum())
    com = masses @ s / (4.0 * mass)
    second = (np.einsum("z,zki,zkj->ij", masses, p, p)
              + np.einsum("z,zi,zj->ij", masses, s, s)) / 20.0
    second -= mass * np.outer(com, com)  # about the centre of mass
    inertia = np.trace(second) * np.eye(3) - second
    try:
        hull = x[ConvexHull(x).vertices]
    except QhullError as exc:
        raise InvalidValue(f"the shape has no 3-D convex hull ({str(exc).splitlines()[0]})") from None
    return RigidBody(mass=mass, com=com, inertia=inertia, hull=hull)


def _numbers(values) -> str:
    return " ".join(f"{float(v):.17g}" for v in np.ravel(values))


def _model_xml(body: RigidBody, settings: RigidSettings, gravity) -> str:
    """MJCF of the plane and the free body; body frame = world frame at the start."""
    shift = np.array([0.0, 0.0, -body.hull[:, 2].min()])  # lowest point on z = 0
    i = body.inertia
    contact = (f'condim="3" friction="{_numbers([settings.friction, 0.0, 0.0])}" '
               f'solref="{_numbers([settings.contact_timeconst_s, settings.contact_dampratio])}" '
               f'solimp="{_numbers([settings.contact_impedance] * 2 + [1e-3])}"')
    return f"""<mujoco model="standing">
  <option timestep="{settings.time_step_s:.17g}" gravity="{_numbers(gravity)}"/>
  <asset><mesh name="hull" vertex="{_numbers(body.hull + shift)}"/></asset>
  <worldbody>
    <geom name="ground" type="plane" size="0 0 1" {contact}/>
    <body name="shape">
      {_joints(body, settings, gravity, shift)}
      <inertial pos="{_numbers(body.com + shift)}" mass="{body.mass:.17g}"
                fullinertia="{_numbers([i[0, 0], i[1, 1], i[2, 2], i[0, 1], i[0, 2], i[1, 2]])}"/>
      <geom type="mesh" mesh="hull" {contact}/>
    </body>
  </worldbody>
</mujoco>"""


def _joints(body: RigidBody, settings: RigidSettings, gravity, shift: np.ndarray) -> str:
    """The body's joints: free (undamped), or three slides and a damped ball at the centre of
    mass (RigidSettings.roll_damping_ratio)."""
    if settings.roll_damping_ratio == 0:
        return "<freejoint/>"
    h = max(float(body.com[2] - body.hull[:, 2].min()), 1e-12)
    about_base = body.inertia + body.mass * h * h * np.eye(3)
    inertia = float(np.linalg.eigvalsh(about_base).max())
    g = float(np.linalg.norm(gravity))
    damping = settings.roll_damping_ratio * 2.0 * np.sqrt(inertia * body.mass * g * h)
    slides = "".join(f'<joint type="slide" axis="{a}"/>' for a in ("1 0 0", "0 1 0", "0 0 1"))
    return (f'{slides}<joint type="ball" pos="{_numbers(body.com + shift)}" '
            f'damping="{damping:.17g}"/>')


def simulate_standing(body: RigidBody, settings: RigidSettings = RigidSettings(),
                      gravity=GRAVITY, up=(0.0, 0.0, 1.0)) -> dict:
    """Simulate the body resting on the plane; returns the verdict and the tilt.

    ``standable_dynamic`` (bool: final tilt <= tilt_tol_deg), ``dynamic_tilt_deg`` (final tilt,
    deg), ``dynamic_max_tilt_deg`` (largest tilt over the run, deg) and ``dynamic_slide_m`` (how
    far the centre of mass moved horizontally, m).  The tilt is the angle between +z and the
    body's axis ``up`` (3,), given in the body's starting pose (default +z: from the start).
    """
    # heavy (MuJoCo): loaded for the rigid-body test only
    import mujoco

    model = mujoco.MjModel.from_xml_string(_model_xml(body, settings, gravity))
    data = mujoco.MjData(model)
    steps = int(round(settings.duration_s / settings.time_step_s))
    mujoco.mj_forward(model, data)
    start = data.xipos[1].copy()
    up = np.asarray(up, dtype=np.float64) / np.linalg.norm(up)
    max_cos = float(data.xmat[1][6:9] @ up)
    for _ in range(steps):
        mujoco.mj_step(model, data)
        max_cos = min(max_cos, float(data.xmat[1][6:9] @ up))
    tilt = float(np.degrees(np.arccos(np.clip(data.xmat[1][6:9] @ up, -1.0, 1.0))))
    return {"standable_dynamic": bool(tilt <= settings.tilt_tol_deg), "dynamic_tilt_deg": tilt,
            "dynamic_max_tilt_deg": float(np.degrees(np.arccos(np.clip(max_cos, -1.0, 1.0)))),
            "dynamic_slide_m": float(np.linalg.norm(data.xipos[1][:2] - start[:2]))}


def dynamic_standability(x: np.ndarray, tets: np.ndarray, masses: np.ndarray,
                         settings: RigidSettings = RigidSettings(),
                         gravity=GRAVITY, up=(0.0, 0.0, 1.0)) -> dict:
    """:func:`simulate_standing` of :func:`rigid_body` (x (N, 3) [m], tets (Z, 4), masses (Z,)),
    its tilt measured from the axis ``up`` (3,) of x."""
    return simulate_standing(rigid_body(x, tets, masses), settings, gravity, up)
