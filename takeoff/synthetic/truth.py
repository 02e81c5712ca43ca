"""Ground truth of a synthetic jump: the motion and everything the chain should recover from it —
3D keypoints, aerodynamic loads from the database, the GRF that inverse dynamics of the motion implies (both
feet, table friction), joint moments and static-optimisation activations."""
from __future__ import annotations

import numpy as np

from takeoff.model import point_set

MU = 0.018


def clip_times(motion, fps: float) -> np.ndarray:
    """Frame times of the reference camera (s, 0 = start of the extension): from ``lead_in_time`` before it to
    the end of the flight, offset by half a frame so no frame falls exactly on release (where the acceleration
    jumps)."""
    lead = motion.spec.lead_in_time
    n = int(round((lead + motion.duration) * fps))
    return -lead + (np.arange(n) + 0.5) / fps


def build_motion(model, spec, athlete, density: float, db=None):
    """The take-off motion with the database's aerodynamic force and pitch moment about the CoM along its own
    path (two passes: a first motion with a constant force gives the posture and speed history, the second uses
    the loads of the first)."""
    import aero_db

    from takeoff.pipeline.aero_stage import aerodynamic_loads
    from takeoff.synthetic.motion import TakeoffMotion

    db = db or aero_db.default_database()
    first = TakeoffMotion(model, spec)
    ts = np.linspace(0.0, first.duration, 41)
    q, qd, _ = first.derivatives(ts)
    loads, _, c, _ = aerodynamic_loads(model, q, qd, db, athlete.height_m, density)
    parts = list(loads.parts.values())
    total = np.nansum(np.stack([p.force for p in parts], axis=1), axis=1)   # (41, 3)
    pitch = np.nansum([np.cross(p.point - c, p.force)[:, 2] + p.moment[:, 2] for p in parts], axis=0)  # (41,)

    def aero_force(t: float) -> np.ndarray:
        return np.array([np.interp(t, ts, total[:, k]) for k in range(3)])

    def aero_moment(t: float) -> float:
        return float(np.interp(t, ts, pitch))

    return TakeoffMotion(model, spec, aero_force=aero_force, aero_moment=aero_moment)


def jump_truth(model, motion, athlete, times: np.ndarray, skeleton: str, keypoint_names, density: float,
               db=None) -> dict[str, np.ndarray]:
    """Arrays for ``truth/<jump>.npz`` at the reference camera's frame ``times`` (s)."""
    import aero_db

    from takeoff.dynamics import TableFrame, estimate_grf
    from takeoff.dynamics.angular_momentum import centroidal_angular_momentum
    from takeoff.pipeline.aero_stage import aerodynamic_loads

    db = db or aero_db.default_database()
    q, qd, qdd = motion.derivatives(times)
    data = model.create_data()
    ps = point_set(model, [f"{skeleton}:{n}" for n in keypoint_names])
    pts = np.array([ps.positions(model, data, qk) for qk in q])
    loads, angles, c, v = aerodynamic_loads(model, q, qd, db, athlete.height_m, density)
    table = TableFrame.from_degrees(motion.spec.table_inclination_deg, edge_x=0.0)
    contact = np.repeat((times <= motion.release_time + 1e-9)[:, None], 2, axis=1)
    body_loads = list(loads.parts.values())
    # the true CoP is where the motion's pitch balance puts it (under the boot: takeoff.synthetic.motion), down to
    # the last instant of contact
    est = estimate_grf(model, q, qd, qdd, times, "iterative", table, MU, contact=contact, body_loads=body_loads,
                       cop="balance", cop_min_normal=1e-3)
    grf, id_result = est.grf, est.id_result
    out = {
        "time": times, "q": q, "qd": qd, "qdd": qdd, "coordinate_names": np.array(model.coordinate_names),
        "keypoint_names": np.array(keypoint_names), "points_3d": pts, "com": c, "com_velocity": v,
        "release_index": np.array(int(np.searchsorted(times, motion.release_time, side="right") - 1)),
        "normal_force_design": np.interp(times, np.linspace(0, motion.release_time, len(motion.normal_force)),
                                         motion.normal_force, right=0.0),
        "contact": contact, "posture_angles": np.column_stack([angles[k] for k in aero_db.ANGLE_NAMES]),
        "aero_parts": np.array(list(loads.parts)),
        "aero_force": np.stack([p.force for p in loads.parts.values()], axis=1),
        "aero_total": np.nansum(np.stack([p.force for p in loads.parts.values()], axis=1), axis=1),
        "grf_right": grf["right"].force, "grf_left": grf["left"].force,
        "grf_right_point": grf["right"].point, "grf_left_point": grf["left"].point,
        "moment_names": np.array(id_result.joint_moments.names),
        "moments": id_result.joint_moments.values,                 # at each coordinate's own joint
        "generalized_forces": id_result.generalized_forces.values,  # what static optimisation balances
        "residual_force": id_result.pelvis_residual_force,
        "residual_moment": id_result.pelvis_residual_moment,
        "mass": np.array(model.mass), "height": np.array(athlete.height_m),
        "speed": np.linalg.norm(v, axis=1),
        "angular_momentum": centroidal_angular_momentum(model, q, qd).momentum,   # (n, 3) about the CoM
    }
    try:
        from takeoff.muscles.from_model import static_optimisation  # noqa: F401
    except ImportError:
        return out
    so = _truth_activations(model, q, qd, id_result)
    if so is not None:
        out["muscle_names"] = np.array(so.activations.names)
        out["activations"] = so.activations.values
    return out


def _truth_activations(model, q, qd, id_result):
    """Static optimisation of the true joint moments (None if the model has no muscles)."""
    if getattr(model, "muscles", None) is None:
        return None
    from takeoff.muscles.from_model import static_optimisation
    from takeoff.pipeline.process import SO_SETTINGS

    return static_optimisation(model, q, qd, id_result.generalized_forces, **SO_SETTINGS)
