"""Rigid-body cross-check of standability with a physics engine (optional extra ``rigid``).

The support-polygon test (:mod:`physcomp.metrics.standability`) is the static criterion; this
module drops the same static shape, as a rigid body, on a plane with pybullet and checks that
it stays upright.  The body's collision shape is the convex hull of its vertices (exact for
resting contact on a plane), its centre of mass the one given (from the tet masses).  Rigid
standability does not depend on the size, so the shape is scaled to a longest side of
``RigidSettings.size_m`` first, which keeps pybullet's collision margins negligible.  The
inertia is pybullet's (from the hull's bounding box): it changes how fast a shape tips, not
whether.  Needs ``pip install physcomp[rigid]`` (pybullet).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import ConvexHull


@dataclass(frozen=True)
class RigidSettings:
    """The drop test."""

    size_m: float = 1.0
    """Longest side the shape is scaled to before simulating [m]."""
    duration_s: float = 3.0
    """Simulated time [s]."""
    time_step_s: float = 1.0 / 240.0
    """Physics time step [s]."""
    friction: float = 0.8
    """Lateral friction coefficient of body and plane [-]."""
    tilt_tol_deg: float = 10.0
    """Stands when the body's final tilt from its initial orientation is below this [deg]."""


def rigid_drop(x: np.ndarray, com: np.ndarray, settings: RigidSettings = RigidSettings()) -> dict:
    """Drop the rigid shape x (N, 3) [m] with centre of mass com (3,) [m] on z = min z.

    Returns ``stands`` (bool), ``tilt_deg`` (final tilt, deg) and ``com_drop`` (how far the
    centre of mass fell, in units of the scaled size, i.e. fraction of the longest side).
    """
    import pybullet as pb

    x = np.asarray(x, dtype=np.float64)
    scale = settings.size_m / float(np.ptp(x, axis=0).max())
    pts = (x - np.asarray(com, dtype=np.float64)) * scale  # body frame at the centre of mass
    hull = pts[ConvexHull(pts).vertices]
    client = pb.connect(pb.DIRECT)
    try:
        pb.setGravity(0.0, 0.0, -9.8, physicsClientId=client)
        pb.setTimeStep(settings.time_step_s, physicsClientId=client)
        plane = pb.createMultiBody(0.0, pb.createCollisionShape(pb.GEOM_PLANE,
                                                                physicsClientId=client),
                                   physicsClientId=client)
        shape = pb.createCollisionShape(pb.GEOM_MESH, vertices=hull.tolist(),
                                        physicsClientId=client)
        z0 = -float(hull[:, 2].min())
        body = pb.createMultiBody(1.0, shape, basePosition=[0.0, 0.0, z0],
                                  physicsClientId=client)
        for b in (plane, body):
            pb.changeDynamics(b, -1, lateralFriction=settings.friction, physicsClientId=client)
        for _ in range(int(round(settings.duration_s / settings.time_step_s))):
            pb.stepSimulation(physicsClientId=client)
        pos, orn = pb.getBasePositionAndOrientation(body, physicsClientId=client)
        rot = np.array(pb.getMatrixFromQuaternion(orn)).reshape(3, 3)
    finally:
        pb.disconnect(client)
    tilt = float(np.degrees(np.arccos(np.clip(rot[2, 2], -1.0, 1.0))))
    return {"stands": tilt < settings.tilt_tol_deg, "tilt_deg": tilt,
            "com_drop": (z0 - pos[2]) / settings.size_m}
