"""Figures a coach reads from a jump, derived from its result: aerodynamic drag and lift in the air flow's axes,
drag and lift areas, and the take-off velocity with its component normal to the table.

Wind axes (as the aerodynamic database's, ``docs/aero_db.md``): x = the direction of motion through the air,
-(air velocity)/|air velocity|, so drag = -F·x; y = perpendicular to x in the athlete's sagittal plane (the plane
of x and the table's normal Y; the table's X-Y plane when the athlete moves straight along the table), pointing
up, so lift = F·y; z = x × y (to the right). Air velocity = wind - CoM velocity (table frame).
"""
from __future__ import annotations

import numpy as np

from takeoff.results import JumpResult


def air_velocity(r: JumpResult) -> np.ndarray:
    """(n, 3) m/s, the air's velocity relative to the athlete's CoM, table frame (the run's wind, default 0)."""
    wind = np.asarray(r.settings.get("wind_m_s") or (0.0, 0.0, 0.0), dtype=float)
    return wind[None, :] - r.com_velocity


def wind_axes(r: JumpResult) -> np.ndarray:
    """(n, 3, 3): rows x, y, z of the wind axes per frame, in the table frame (NaN where the air speed is 0)."""
    air = air_velocity(r)
    with np.errstate(invalid="ignore", divide="ignore"):
        x = -air / np.linalg.norm(air, axis=1, keepdims=True)
        up = np.array([0.0, 1.0, 0.0])
        y = up[None, :] - (x @ up)[:, None] * x
        y /= np.linalg.norm(y, axis=1, keepdims=True)
    z = np.cross(x, y)
    return np.stack([x, y, z], axis=1)


def drag_lift_side(r: JumpResult, force: np.ndarray) -> np.ndarray:
    """(n, 3) N: drag (along the air flow), lift (perpendicular to it, up) and side force (right) of a (n, 3)
    table-frame force."""
    axes = wind_axes(r)
    f = np.einsum("nij,nj->ni", axes, np.asarray(force, dtype=float))
    f[:, 0] *= -1.0
    return f


def dynamic_pressure(r: JumpResult) -> np.ndarray:
    """(n,) Pa, ½ ρ w² with the run's air density."""
    rho = float(r.settings.get("air_density_kg_m3") or np.nan)
    return 0.5 * rho * np.sum(air_velocity(r) ** 2, axis=1)


def force_area(r: JumpResult, force_n: np.ndarray) -> np.ndarray:
    """(n,) m²: a drag or lift force over the dynamic pressure (c·A, the drag area for the drag)."""
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.asarray(force_n, dtype=float) / dynamic_pressure(r)


def takeoff_velocity(r: JumpResult) -> dict[str, float]:
    """At the release frame (the last frame if there is none): the athlete's CoM speed (m/s), its velocity along
    and normal to the table (m/s; normal = the jump's vertical take-off velocity, the push's outcome) and the
    take-off angle of the CoM's path above the table (deg). The athlete's own CoM: without the skis and boots the
    model carries (the result's ``body_com_velocity_at_release_m_s``), where the run recorded it."""
    rel = r.release_index if r.release_index is not None else r.n_frames - 1
    own = r.quality.get("body_com_velocity_at_release_m_s")
    v = np.asarray(own, dtype=float) if own is not None else r.com_velocity[rel]
    return {"speed_m_s": float(np.linalg.norm(v)), "along_m_s": float(v[0]), "normal_m_s": float(v[1]),
            "angle_deg": float(np.degrees(np.arctan2(v[1], v[0])))}


FLIGHT_WINDOW_S = 0.10   # s after release over which the take-off's angular momentum is taken


def flight_frames(time: np.ndarray, release: int | None, window_s: float = FLIGHT_WINDOW_S) -> np.ndarray:
    """Frame indices of the first ``window_s`` of the flight: after the ``release`` frame of ``time`` (n,) s, up to
    ``window_s`` after it; empty without a release or flight frames."""
    if release is None:
        return np.zeros(0, dtype=int)
    time = np.asarray(time, dtype=float)
    k = np.arange(release + 1, len(time))
    return k[time[k] - time[release] <= window_s + 1e-9]


def knee_rate(knee_rad: np.ndarray, time: np.ndarray) -> np.ndarray:
    """(n,) deg/s: the rate of an inner knee angle (rad, (n,)); positive = extending. NaN under 3 frames."""
    knee = np.degrees(np.asarray(knee_rad, dtype=float))
    return np.gradient(knee, time) if len(knee) > 2 else np.full(len(knee), np.nan)


END_EDGE_FRAMES = 2      # the clip's last frames, where the low-pass's edge bends the motion, are left out


def takeoff_rotation(r: JumpResult) -> dict[str, float]:
    """What the jumper rotates with into the flight: the forward angular momentum about the CoM (kg·m²/s, -H_z:
    head towards the skis; takeoff.dynamics.angular_momentum, the athlete's own body without skis and boots), the
    same made dimensionless, H / (m h sqrt(g h)), and the whole body's forward rotation rate (deg/s). The median
    over the first 0.1 s of the flight (without the clip's last END_EDGE_FRAMES frames), where (but for the air's
    small moment) H is conserved; ``spread_kgm2_s`` its range there (large: the flight's value is uncertain),
    ``frames`` how many frames it rests on. NaN with fewer than two such frames (a frame still on the table holds
    the push's value, not the flight's) and for a result saved without them."""
    nan = float("nan")
    out = {"forward_kgm2_s": nan, "forward_rate_deg_s": nan, "forward_dimensionless": nan, "spread_kgm2_s": nan,
           "frames": 0}
    if r.angular_momentum is None or r.rotation_rate is None:
        return out
    k = flight_frames(r.time, r.release_index)
    k = k[k < r.n_frames - END_EDGE_FRAMES]
    h_k = -r.angular_momentum[k, 2]
    k = k[np.isfinite(h_k)]
    if len(k) < 2:
        return out
    h = -float(np.median(r.angular_momentum[k, 2]))
    g, height = 9.80665, r.athlete.height_m
    out.update(forward_kgm2_s=h, forward_rate_deg_s=-float(np.degrees(np.nanmedian(r.rotation_rate[k, 2]))),
               forward_dimensionless=h / (r.athlete.mass_kg * height * np.sqrt(g * height)),
               spread_kgm2_s=float(np.ptp(r.angular_momentum[k, 2])), frames=int(len(k)))
    return out


def _trunk_to_table_deg(r: JumpResult) -> np.ndarray:
    """(n,) deg: the trunk's (the ``torso`` body's long axis, y) inclination above the table's X axis in the
    sagittal plane; 90 = upright, small = the trunk flat over the thighs. NaN without a ``torso`` body."""
    if "torso" not in r.body_names:
        return np.full(r.n_frames, np.nan)
    axis = r.body_poses[:, r.body_names.index("torso"), :3, 1]
    return np.degrees(np.arctan2(axis[:, 1], axis[:, 0]))


def knee_extension_velocity(r: JumpResult) -> np.ndarray:
    """(n,) deg/s: the rate of the posture knee angle (inner, mean of both legs); positive = extending."""
    return knee_rate(r.posture_angles["knee"], r.time)


def takeoff_kinematics(r: JumpResult, flight_s: float = FLIGHT_WINDOW_S) -> dict[str, float]:
    """The take-off's classic kinematic figures (``kinematic_figures``) of a jump's result."""
    return kinematic_figures(r.time, {n: r.posture_angles[n] for n in ("knee", "trunk_thigh", "ankle")},
                             r.com_position[:, 0], r.release_index, _trunk_to_table_deg(r), flight_s, _feet_x(r))


def _feet_x(r: JumpResult) -> np.ndarray | None:
    """(n,) m: the mean X of the two ``toes`` bodies' origins (the MTP joints, the balls of the feet) in the table
    frame, whose origin is the table edge; None where the model has no toes_r / toes_l."""
    if not {"toes_r", "toes_l"} <= set(r.body_names):
        return None
    return 0.5 * sum(r.body_poses[:, r.body_names.index(b), 0, 3] for b in ("toes_r", "toes_l"))


def kinematic_figures(time: np.ndarray, posture: dict[str, np.ndarray], com_x: np.ndarray, release: int | None,
                      trunk_deg: np.ndarray | None = None, flight_s: float = FLIGHT_WINDOW_S,
                      feet_x: np.ndarray | None = None) -> dict[str, float]:
    """The take-off's classic kinematic figures from the posture angles (rad, (n,) each: ``knee``, the inner knee
    angle, 180 deg = straight; ``trunk_thigh``; ``ankle``, shank to ski; the aerodynamic database's, mean of
    both legs), the CoM's X (n,) m and the release frame (None: not in the clip; the last frame is used):

    - crouch_knee_deg: the smallest knee angle before the peak extension velocity (the in-run's crouch; NaN when
      the clip starts with the knee already extending);
    - release_knee_deg, release_hip_deg, release_ankle_deg, release_trunk_deg (``trunk_deg`` (n,), the trunk above
      the table) at release;
    - peak_knee_velocity_deg_s: the largest knee extension velocity, on the table or in the first ``flight_s`` of
      flight (an extension still speeding up after the edge is a late take-off), its time to release (s; negative
      before) and distance to the edge (m; negative before): ``feet_x`` (n,) m at the peak, the balls of the feet
      along the table from its edge (without it, the CoM's travel from the peak to release);
    - push_s: the push's duration, from the last frame before that peak with under 10 % of it to release (NaN when
      a frame between them has no knee angle, or the clip starts after it).

    NaN where the clip lacks what a figure needs."""
    nan = float("nan")
    time = np.asarray(time, dtype=float)
    n = len(time)
    rel = release if release is not None else n - 1
    knee = np.degrees(np.asarray(posture["knee"], dtype=float))
    rate = knee_rate(posture["knee"], time)
    flight = flight_frames(time, release, flight_s)
    window = rate[: (flight[-1] if flight.size else rel) + 1]
    trunk = np.full(n, np.nan) if trunk_deg is None else np.asarray(trunk_deg, dtype=float)
    out = {"release_knee_deg": float(knee[rel]),
           "release_hip_deg": float(np.degrees(posture["trunk_thigh"][rel])),
           "release_ankle_deg": float(np.degrees(posture["ankle"][rel])), "release_trunk_deg": float(trunk[rel]),
           "crouch_knee_deg": nan, "peak_knee_velocity_deg_s": nan, "peak_knee_velocity_time_to_release_s": nan,
           "peak_knee_velocity_distance_to_edge_m": nan, "push_s": nan}
    if not np.isfinite(window).any():
        return out
    peak = int(np.nanargmax(window))
    before = rate[: peak + 1]
    below = np.flatnonzero(np.isfinite(before) & (before < 0.1 * rate[peak]))
    start = int(below[-1]) if below.size and np.isfinite(before[below[-1]:]).all() else None
    known = release is not None
    if feet_x is not None and np.isfinite(feet_x[peak]):
        edge = float(feet_x[peak])
    else:
        edge = float(com_x[peak] - com_x[rel]) if known else nan
    out.update(crouch_knee_deg=float(np.nanmin(knee[: peak + 1])) if start is not None else nan,
               peak_knee_velocity_deg_s=float(rate[peak]),
               peak_knee_velocity_time_to_release_s=float(time[peak] - time[rel]) if known else nan,
               peak_knee_velocity_distance_to_edge_m=edge if known else nan,
               push_s=float(time[rel] - time[start]) if start is not None and known else nan)
    return out
