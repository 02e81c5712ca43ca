"""CSV tables: a tidy time series per jump (one row per frame, columns named with units) and summaries per
athlete and per session. All loadable with ``pandas.read_csv``. Forces in the table frame: ``along`` = X
(direction of travel), ``normal`` = Y (up from the table), ``lateral`` = Z (right); aerodynamic ``drag``,
``lift`` and ``side`` in the air flow's axes (``takeoff.outputs.figures``). The GRF's split between the feet is the
method's (the study's): each foot takes half of the balance."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from takeoff.fileio import atomic_write_text
from takeoff.outputs.figures import (drag_lift_side, force_area, knee_extension_velocity, takeoff_kinematics,
                                     takeoff_rotation, takeoff_velocity)
from takeoff.results import JumpResult

AXES = ("along", "normal", "lateral")


def total_aero_force(r: JumpResult) -> np.ndarray:
    """(n, 3) N, the sum over body parts."""
    total = np.zeros((r.n_frames, 3))
    for load in r.aero.values():
        total += np.nan_to_num(load.force)
    return total


def total_grf(r: JumpResult) -> np.ndarray:
    """(n, 3) N, both feet."""
    total = np.zeros((r.n_frames, 3))
    for load in r.grf.values():
        total += np.nan_to_num(load.force)
    return total


def jump_timeseries(r: JumpResult) -> pd.DataFrame:
    """One row per frame; column names carry units (``knee_angle_r_deg``, ``grf_right_normal_BW``...)."""
    # frame: the synchronised video frame (the reference camera's), which a clip trimmed to the frames every
    # camera covers does not start at 0
    cols: dict[str, np.ndarray] = {"frame": np.round(r.time * r.fps).astype(int), "time_s": r.time}
    if r.release_index is not None:
        cols["time_to_release_s"] = r.time - r.time[r.release_index]
    for i, (n, u) in enumerate(zip(r.coordinates.names, r.coordinates.units)):
        v = r.coordinates.values[:, i]
        cols[f"{n}_deg" if u == "rad" else f"{n}_{u}"] = np.degrees(v) if u == "rad" else v
    for i, n in enumerate(r.posture_angles.names):
        cols[f"posture_{n}_deg"] = np.degrees(r.posture_angles.values[:, i])
    cols["knee_extension_velocity_deg_s"] = knee_extension_velocity(r)   # the posture knee's rate, + = extending
    cols["com_x_m"], cols["com_y_m"], cols["com_z_m"] = r.com_position.T
    cols["speed_m_s"] = r.speed
    bw = r.body_weight
    for side, load in r.grf.items():
        for k, ax in enumerate(AXES):
            cols[f"grf_{side}_{ax}_N"] = load.force[:, k]
            cols[f"grf_{side}_{ax}_BW"] = load.force[:, k] / bw
    grf = total_grf(r)
    for k, ax in enumerate(AXES):
        cols[f"grf_total_{ax}_N"] = grf[:, k]
    cols["grf_total_normal_BW"] = grf[:, 1] / bw
    cols["com_vx_m_s"], cols["com_vy_m_s"], cols["com_vz_m_s"] = r.com_velocity.T
    if r.angular_momentum is not None:
        # about the CoM (table frame: x along, y normal, z to the right; -z is the forward rotation)
        for k, ax in enumerate("xyz"):
            cols[f"angular_momentum_{ax}_kgm2_s"] = r.angular_momentum[:, k]
        cols["forward_rotation_rate_deg_s"] = -np.degrees(r.rotation_rate[:, 2])
    aero = total_aero_force(r)
    # drag, lift, side: the air flow's axes (takeoff.outputs.figures); along, normal, lateral: the table's
    wind = drag_lift_side(r, aero)
    cols["aero_drag_N"], cols["aero_lift_N"], cols["aero_side_N"] = wind.T
    cols["aero_drag_area_m2"], cols["aero_lift_area_m2"] = force_area(r, wind[:, 0]), force_area(r, wind[:, 1])
    for k, ax in enumerate(AXES):
        cols[f"aero_{ax}_N"] = aero[:, k]
    for part, load in r.aero.items():
        part_wind = drag_lift_side(r, np.nan_to_num(load.force))
        cols[f"aero_{part}_drag_N"] = part_wind[:, 0]
        cols[f"aero_{part}_lift_N"] = part_wind[:, 1]
    mass = r.athlete.mass_kg
    for i, (n, u) in enumerate(zip(r.joint_moments.names, r.joint_moments.units)):
        v = r.joint_moments.values[:, i]
        if u == "N":
            cols[f"{n}_N"] = v
        else:
            cols[f"{n}_Nm"] = v
            cols[f"{n}_Nm_per_kg"] = v / mass
    for i, (n, u) in enumerate(zip(r.residuals.names, r.residuals.units)):
        cols[f"residual_{n}_{u.replace('·', '')}"] = r.residuals.values[:, i]
    if r.activations is not None:
        for i, n in enumerate(r.activations.names):
            cols[f"activation_{n}"] = r.activations.values[:, i]
    if r.reserves is not None:
        for i, (n, u) in enumerate(zip(r.reserves.names, r.reserves.units)):
            cols[f"reserve_{n}_{u.replace('·', '')}"] = r.reserves.values[:, i]
    if r.actuators is not None:
        for i, (n, u) in enumerate(zip(r.actuators.names, r.actuators.units)):
            cols[f"actuator_{n}_{u.replace('·', '')}"] = r.actuators.values[:, i]
    cols["marker_rmse_m"] = r.marker_error
    finite = np.isfinite(r.reprojection_error)
    count = finite.sum(axis=1)
    cols["reprojection_mean_px"] = np.where(count > 0, np.where(finite, r.reprojection_error, 0).sum(axis=1)
                                            / np.maximum(count, 1), np.nan)
    return pd.DataFrame(cols)


# the extensor moments of the push, as the largest of minus the coordinate's moment up to release (the models'
# hip_flexion, knee_angle and ankle_angle are positive in flexion and dorsiflexion): coordinate, action
PEAK_MOMENTS = (("hip_flexion", "hip_extension"), ("knee_angle", "knee_extension"),
                ("ankle_angle", "ankle_plantarflexion"))


# the summary's figures of the take-off itself (at and after release): blank for a clip that shows none
AT_TAKEOFF = ("takeoff_speed_m_s", "takeoff_velocity_normal_m_s", "takeoff_angle_deg",
              "takeoff_forward_angular_momentum_kgm2_s", "takeoff_forward_angular_momentum_dimensionless",
              "takeoff_forward_rotation_rate_deg_s", "takeoff_angular_momentum_spread_kgm2_s",
              "air_speed_at_release_m_s", "release_knee_angle_deg", "release_hip_angle_deg", "release_ankle_angle_deg",
              "release_trunk_angle_deg", "peak_knee_extension_velocity_deg_s",
              "peak_knee_extension_velocity_time_to_release_s", "peak_knee_extension_velocity_distance_to_edge_m",
              "push_duration_s", "aero_drag_at_release_N", "aero_lift_at_release_N", "drag_area_at_release_m2")


def _num(v) -> float:
    """A quality figure as float (NaN where absent; saved results store NaN as null)."""
    return float("nan") if v is None else float(v)


def jump_summary(r: JumpResult) -> dict:
    """One row of figures for the summary tables (peaks, take-off speed, quality)."""
    bw = r.body_weight
    grf = total_grf(r)
    aero = total_aero_force(r)
    rel = r.release_index if r.release_index is not None else r.n_frames - 1
    q = r.quality
    v = takeoff_velocity(r)
    spin = takeoff_rotation(r)
    kin = takeoff_kinematics(r)
    wind_all = drag_lift_side(r, aero)
    wind, drag_area = wind_all[rel], force_area(r, wind_all[:, 0])[rel]
    with np.errstate(all="ignore"):
        row = {
            "athlete": r.athlete.id, "name": r.athlete.name, "jump": r.jump,
            "recorded_at": r.recorded_at or "",   # ISO 8601 UTC of time 0 (session.toml or the video's container)
            "equipment_kg": r.athlete.equipment_kg,   # skis, bindings and boots the model carried at the feet
            "frames": r.n_frames,
            "cameras": len(r.cameras),
            # each camera's time offset against the reference (frames; see takeoff.sync)
            "sync_offsets_frames": " ".join(f"{c}:{float(o):+.2f}" for c, o in
                                            (q.get("sync_offsets_frames") or {}).items()),
            "reprojection_mean_px": float(np.nanmean(r.reprojection_error)) if np.isfinite(r.reprojection_error).any()
            else np.nan,
            "marker_rmse_mean_m": float(np.nanmean(r.marker_error)),
            # the release frame (synchronised video frame; empty when the clip shows none, see the warnings)
            "release_frame": (int(round(r.time[r.release_index] * r.fps))
                              if r.release_index is not None and r.release_index < r.n_frames - 1 else ""),
            # False: the feet are on the table to the clip's last frame (or in none); the take-off figures are blank
            "takeoff_in_clip": bool(r.release_index is not None and r.release_index < r.n_frames - 1),
            "takeoff_speed_m_s": v["speed_m_s"],                  # the CoM's, at release
            "takeoff_velocity_normal_m_s": v["normal_m_s"],      # normal to the table: the push's outcome
            "takeoff_angle_deg": v["angle_deg"],                 # the CoM's path above the table
            # about the CoM, the first 0.1 s of the flight: what the jumper rotates with (+: head towards the skis)
            "takeoff_forward_angular_momentum_kgm2_s": spin["forward_kgm2_s"],
            "takeoff_forward_angular_momentum_dimensionless": spin["forward_dimensionless"],   # H / (m h sqrt(g h))
            "takeoff_forward_rotation_rate_deg_s": spin["forward_rate_deg_s"],
            "takeoff_angular_momentum_spread_kgm2_s": spin["spread_kgm2_s"],    # its range over those frames
            "takeoff_angular_momentum_frames": spin["frames"],
            "air_speed_at_release_m_s": float(r.speed[rel]),
            # the push (takeoff.outputs.figures.kinematic_figures; knee 180 = straight, mean of both legs)
            "crouch_knee_angle_deg": kin["crouch_knee_deg"],
            "release_knee_angle_deg": kin["release_knee_deg"],
            "release_hip_angle_deg": kin["release_hip_deg"],             # trunk-thigh
            "release_ankle_angle_deg": kin["release_ankle_deg"],         # shank-ski
            "release_trunk_angle_deg": kin["release_trunk_deg"],         # trunk above the table
            "peak_knee_extension_velocity_deg_s": kin["peak_knee_velocity_deg_s"],
            "peak_knee_extension_velocity_time_to_release_s": kin["peak_knee_velocity_time_to_release_s"],
            "peak_knee_extension_velocity_distance_to_edge_m": kin["peak_knee_velocity_distance_to_edge_m"],
            "push_duration_s": kin["push_s"],
            "filter_cutoff_hz": _num(r.settings.get("filter_cutoff_hz")),   # the motion's low-pass
            "peak_grf_normal_BW": float(np.nanmax(grf[:, 1]) / bw),
            "mean_grf_normal_BW": float(np.nanmean(grf[: rel + 1, 1]) / bw),
            "aero_drag_at_release_N": float(wind[0]),            # along the air flow
            "aero_lift_at_release_N": float(wind[1]),            # perpendicular to it, up
            "drag_area_at_release_m2": float(drag_area),
            "residual_force_rms_N": _num(q.get("residual_force_rms_N")),
            "residual_moment_rms_Nm": _num(q.get("residual_moment_rms_Nm")),
            "residual_force_rms_flight_N": _num(q.get("residual_force_rms_flight_N")),
            "residual_moment_rms_flight_Nm": _num(q.get("residual_moment_rms_flight_Nm")),
            "max_reserve_Nm": _num(q.get("max_reserve_Nm")),
            "points_filled": int(q.get("points_filled") or 0),
            "status": q.get("status", "ok"),
            "warnings": "; ".join(q.get("warnings") or []),
        }
    on_table = slice(0, rel + 1)
    for side in ("r", "l"):
        for coord, action in PEAK_MOMENTS:
            name = f"{coord}_{side}_moment"
            if name in r.joint_moments:
                extensor = -np.asarray(r.joint_moments[name])[on_table] / r.athlete.mass_kg
                row[f"peak_{action}_{side}_moment_Nm_per_kg"] = float(np.nanmax(extensor))
                if coord == "ankle_angle":   # the in-run crouch's (the ski boot's forward lean supplies part)
                    row[f"peak_ankle_dorsiflexion_{side}_moment_Nm_per_kg"] = float(np.nanmax(-extensor))
    if not row["takeoff_in_clip"]:      # on the table to the last frame: no take-off to give figures of
        row.update({k: float("nan") for k in AT_TAKEOFF})
    return row


def _write_csv(df: pd.DataFrame, path: Path) -> Path:
    return atomic_write_text(path, df.to_csv(index=False, float_format="%.6g"))


def write_jump_csv(r: JumpResult, path: str | Path) -> Path:
    return _write_csv(jump_timeseries(r), Path(path))


def write_summary_csv(rows: list[dict], path: str | Path) -> Path:
    """Summary table (per athlete or per session) from ``jump_summary`` rows (failed jumps may add rows with
    only athlete, jump, status and error)."""
    return _write_csv(pd.DataFrame(rows), Path(path))
