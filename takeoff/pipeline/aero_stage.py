"""The aerodynamic stage on a model's kinematics: the points the posture angles need, taken from the
model's keypoint sites at the IK solution (complete and smooth, unlike raw keypoints), the air velocity
(wind − CoM velocity), and the per-part loads of the database."""
from __future__ import annotations

import numpy as np

from takeoff.model import com, com_jacobian, point_set

# aero_db point name -> model site (skeleton:keypoint) or contact point
POSTURE_SITES = {
    "hip_r": "halpe26:right_hip", "hip_l": "halpe26:left_hip", "knee_r": "halpe26:right_knee",
    "knee_l": "halpe26:left_knee", "ankle_r": "halpe26:right_ankle", "ankle_l": "halpe26:left_ankle",
    # the skis lie along the sole: heel and 2nd-metatarsal head contact points (the heel -> big-toe keypoints
    # tilt ~5 deg against the sole, which would read as an angle of attack with the skis flat on the table)
    "heel_r": "contact:right:heel", "heel_l": "contact:left:heel", "toe_r": "contact:right:met2",
    "toe_l": "contact:left:met2", "shoulder_r": "halpe26:right_shoulder", "shoulder_l": "halpe26:left_shoulder",
    "wrist_r": "halpe26:right_wrist", "wrist_l": "halpe26:left_wrist", "elbow_r": "halpe26:right_elbow",
    "elbow_l": "halpe26:left_elbow", "neck": "halpe26:neck", "mid_hip": "halpe26:hip",
}


def posture_points(model, q: np.ndarray) -> dict[str, np.ndarray]:
    """Named points (n, 3) m, table frame, for ``aero_db.posture_angles`` from coordinates q (n, nq)."""
    names = list(POSTURE_SITES)
    ps = point_set(model, [POSTURE_SITES[n] for n in names])
    data = model.create_data()
    X = np.array([ps.positions(model, data, qk) for qk in np.atleast_2d(q)])
    return {n: X[:, i] for i, n in enumerate(names)}


def posture_angles_of(model, q: np.ndarray, air_velocity: np.ndarray) -> dict[str, np.ndarray]:
    """The database's posture angles (rad, (n,) each; ``aero_db.posture_angles``) of coordinates q (n, nq), with
    the air velocity (n, 3) m/s for the angle of attack."""
    import aero_db

    return aero_db.posture_angles(posture_points(model, q), air_velocity)


def com_and_velocity(model, q: np.ndarray, qd: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Whole-body centre of mass (n, 3) m and its velocity (n, 3) m/s."""
    data = model.create_data()
    c = np.array([com(model, qk, data) for qk in q])
    v = np.array([com_jacobian(model, qk, data) @ vk for qk, vk in zip(q, qd)])
    return c, v


OUTSIDE_TOLERANCE_RAD = np.radians(5.0)   # a posture within 5 deg of the sampled region is not flagged


def aerodynamic_loads(model, q, qd, db, height_m: float, density_kg_m3: float, wind=(0.0, 0.0, 0.0)):
    """``aero_db.AeroLoads`` per frame: posture from the model sites, air velocity = wind − CoM velocity.
    Postures outside the database's sampled region are clamped to it; ``loads.outside`` flags the frames more
    than 5 deg outside. Returns (loads, posture angles dict, com (n,3), com velocity (n,3))."""
    import aero_db

    points = posture_points(model, q)
    c, v = com_and_velocity(model, q, qd)
    air = np.asarray(wind, dtype=float)[None, :] - v
    angles = aero_db.posture_angles(points, air)
    loads = aero_db.aero_loads(db, angles, air, height_m, density_kg_m3, points=points,
                               tolerance_rad=OUTSIDE_TOLERANCE_RAD)
    return loads, angles, c, v
