"""``takeoff validate``: run the whole chain on a synthetic take-off with ground truth and measure each stage.

Errors (RMS over frames, against ``truth/<jump>.npz``):
- 3D points (mm): triangulated + gap-filled keypoints vs the true keypoint sites;
- joint angles (deg): hip flexion/adduction/rotation, knee, ankle (both sides), lumbar and pelvis tilt;
- GRF (% body weight): sum of both feet, normal and along the table, while on the table;
- centre of pressure (mm): each foot's GRF point along the table, while on the table with more than 10 % BW;
- the peak normal GRF (body weights, result - truth);
- joint moments (N·m/kg): hip flexion, knee, ankle, both sides, while on the table; and the same in the air
  (the frames after release; with the truth's RMS there for scale);
- aerodynamic force (N): total force vector;
- activations: every muscle of the study's three groups;
- the take-off figures: speed, velocity normal to the table and angle of the CoM at release; the forward angular
  momentum; the knee at release, its peak extension velocity and the push's duration.
"""
from __future__ import annotations

import tempfile
from pathlib import Path

import numpy as np

ANGLE_COORDS = ("hip_flexion_r", "hip_adduction_r", "hip_rotation_r", "knee_angle_r", "ankle_angle_r",
                "hip_flexion_l", "hip_adduction_l", "hip_rotation_l", "knee_angle_l", "ankle_angle_l",
                "pelvis_tilt", "L5_S1_Flex_Ext")
MOMENT_COORDS = ("hip_flexion_r", "knee_angle_r", "ankle_angle_r", "hip_flexion_l", "knee_angle_l",
                 "ankle_angle_l")


def _rms(x) -> float:
    x = np.asarray(x, dtype=float)
    x = x[np.isfinite(x)]
    return float(np.sqrt(np.mean(x ** 2))) if x.size else float("nan")


def _subset(result, keep: np.ndarray):
    """The result restricted to frames ``keep`` (bool (n,)) — only the fields the errors use."""
    from dataclasses import replace

    from takeoff.results import FootLoad, NamedArray

    def na(a):
        return None if a is None else NamedArray(a.names, a.values[keep], a.units)

    return replace(result, time=result.time[keep], points_3d=result.points_3d[keep], coordinates=na(result.coordinates),
                   grf={k: FootLoad(v.force[keep], v.point[keep], v.moment[keep]) for k, v in result.grf.items()},
                   aero={k: replace(v, force=v.force[keep], point=v.point[keep], moment=v.moment[keep])
                         for k, v in result.aero.items()},
                   joint_moments=na(result.joint_moments), activations=na(result.activations),
                   angular_momentum=None if result.angular_momentum is None else result.angular_momentum[keep],
                   posture_angles=na(result.posture_angles), com_position=result.com_position[keep],
                   body_poses=result.body_poses[keep],
                   release_index=None if result.release_index is None else result.release_index)


def _truth_release(truth: dict, n: int) -> int | None:
    """The truth's release frame among its first ``n`` frames: the last with a foot on the table (None: none)."""
    on = np.flatnonzero(truth["contact"][:n].any(axis=1))
    return int(on[-1]) if on.size else None


def _angular_momentum_errors(result, truth: dict, contact: np.ndarray) -> dict:
    """Forward angular momentum errors (kg m^2/s) on the table (RMS) and at take-off (result - truth); the truth
    indexed by the result's frames."""
    from takeoff.outputs.figures import flight_frames, takeoff_rotation

    if "angular_momentum" not in truth or result.angular_momentum is None:
        return {"angular_momentum_kgm2_s": float("nan"), "takeoff_angular_momentum_error_kgm2_s": float("nan")}
    n = len(contact)
    h_true = truth["angular_momentum"][:n, 2]
    flight = flight_frames(truth["time"][:n], _truth_release(truth, n))
    true_takeoff = -float(np.median(h_true[flight])) if len(flight) >= 2 else float("nan")
    return {"angular_momentum_kgm2_s": _rms((h_true - result.angular_momentum[:n, 2])[contact]),
            "takeoff_angular_momentum_error_kgm2_s": takeoff_rotation(result)["forward_kgm2_s"] - true_takeoff}


def _takeoff_velocity_errors(result, truth: dict) -> dict:
    """The take-off velocity figures (takeoff.outputs.figures.takeoff_velocity: the CoM at release) of the result -
    the truth's at its own release: speed and velocity normal to the table (m/s), take-off angle (deg)."""
    from takeoff.outputs.figures import takeoff_velocity

    nan = float("nan")
    rel = _truth_release(truth, result.n_frames)
    if result.release_index is None or rel is None:
        return {"takeoff_speed_error_m_s": nan, "takeoff_velocity_normal_error_m_s": nan,
                "takeoff_angle_error_deg": nan}
    got, v = takeoff_velocity(result), truth["com_velocity"][rel]
    return {"takeoff_speed_error_m_s": got["speed_m_s"] - float(np.linalg.norm(v)),
            "takeoff_velocity_normal_error_m_s": got["normal_m_s"] - float(v[1]),
            "takeoff_angle_error_deg": got["angle_deg"] - float(np.degrees(np.arctan2(v[1], v[0])))}


def _kinematic_figure_errors(result, truth: dict) -> dict:
    """The take-off's kinematic figures (takeoff.outputs.figures.kinematic_figures) of the result - the truth's:
    the knee angle at release (deg), the peak knee extension velocity (%) and the push's duration (s)."""
    import aero_db

    from takeoff.outputs.figures import kinematic_figures, takeoff_kinematics

    got = takeoff_kinematics(result)
    n = result.n_frames
    posture = {a: truth["posture_angles"][:n, aero_db.ANGLE_NAMES.index(a)] for a in ("knee", "trunk_thigh", "ankle")}
    want = kinematic_figures(truth["time"][:n], posture, truth["com"][:n, 0], _truth_release(truth, n))
    return {"release_knee_angle_error_deg": got["release_knee_deg"] - want["release_knee_deg"],
            "peak_knee_velocity_error_pct": 100 * (got["peak_knee_velocity_deg_s"] / want["peak_knee_velocity_deg_s"]
                                                   - 1),
            "push_duration_error_s": got["push_s"] - want["push_s"]}


def jump_errors(result, truth: dict) -> dict:
    """Per-stage errors of one processed jump against its truth. The result's frames are the reference
    camera's frames round(time * fps) (the pipeline trims frames no camera pair covers); the truth is indexed
    by those frames."""
    frames = np.round(result.time * result.fps).astype(int)
    keep = (frames >= 0) & (frames < len(truth["time"]))
    truth = {k: (v[frames[keep]] if isinstance(v, np.ndarray) and v.ndim >= 1 and len(v) == len(truth["time"])
                 else v) for k, v in truth.items()}
    result = _subset(result, keep)
    n = int(keep.sum())
    contact = truth["contact"][:n].any(axis=1)
    names = list(result.keypoint_names)
    tnames = list(truth["keypoint_names"])
    idx = [tnames.index(k) for k in names if k in tnames]
    pts = result.points_3d[:n, [names.index(tnames[i]) for i in idx]]
    d = np.linalg.norm(pts - truth["points_3d"][:n, idx], axis=-1)
    coord_names = list(truth["coordinate_names"])
    ang = {}
    for c in ANGLE_COORDS:
        if c in coord_names and c in result.coordinates:
            ang[c] = np.degrees(result.coordinates[c][:n] - truth["q"][:n, coord_names.index(c)])
    bw = float(truth["mass"]) * 9.80665
    grf = sum(f.force for f in result.grf.values())[:n]
    grf_true = (truth["grf_right"] + truth["grf_left"])[:n]
    loaded = contact & (grf_true[:, 1] > 0.1 * bw)
    mnames = list(truth["moment_names"])
    mom, air, air_truth = {}, {}, {}
    flight = ~contact   # the truth's: the clip starts on the table
    for c in MOMENT_COORDS:
        col = f"{c}_moment"
        if col in mnames and col in result.joint_moments:
            true = truth["moments"][:n, mnames.index(col)] / float(truth["mass"])
            diff = result.joint_moments[col][:n] / float(truth["mass"]) - true
            mom[c], air[c], air_truth[c] = diff[contact], diff[flight], true[flight]
    aero = sum(np.nan_to_num(p.force) for p in result.aero.values())[:n]
    out = {
        "points_3d_mm": 1000 * _rms(d),
        "joint_angles_deg": _rms(np.concatenate(list(ang.values()))) if ang else float("nan"),
        "joint_angles_deg_per_coordinate": {k: _rms(v) for k, v in ang.items()},
        "grf_normal_pct_bw": 100 * _rms((grf[:, 1] - grf_true[:, 1])[contact]) / bw,
        "grf_along_pct_bw": 100 * _rms((grf[:, 0] - grf_true[:, 0])[contact]) / bw,
        "grf_pct_bw": 100 * _rms(np.linalg.norm(grf - grf_true, axis=1)[contact]) / bw,
        "cop_mm": 1000 * _rms(np.concatenate([(result.grf[s].point[:n, 0] - truth[f"grf_{s}_point"][:n, 0])[loaded]
                                              for s in ("right", "left") if s in result.grf] or [np.array([])])),
        # the report's peak normal GRF (both skis, on the table), result - truth, in body weights
        "peak_grf_normal_error_bw": ((float(np.nanmax(grf[contact, 1])) - float(np.max(grf_true[contact, 1]))) / bw
                                     if contact.any() else float("nan")),
        "joint_moments_nm_per_kg": _rms(np.concatenate(list(mom.values()))) if mom else float("nan"),
        "joint_moments_nm_per_kg_per_coordinate": {k: _rms(v) for k, v in mom.items()},
        # in the air (after release): the flight's few frames, low-passed apart from the push
        "joint_moments_flight_nm_per_kg": _rms(np.concatenate(list(air.values()))) if air else float("nan"),
        "joint_moments_flight_truth_rms_nm_per_kg": (_rms(np.concatenate(list(air_truth.values()))) if air_truth
                                                     else float("nan")),
        "joint_moments_flight_nm_per_kg_per_coordinate": {k: _rms(v) for k, v in air.items()},
        "joint_moments_flight_truth_rms_nm_per_kg_per_coordinate": {k: _rms(v) for k, v in air_truth.items()},
        "aero_force_n": _rms(np.linalg.norm(aero - truth["aero_total"][:n], axis=1)),
        # the forward (head towards the skis) angular momentum about the CoM, kg m^2/s: RMS on the table, and the
        # take-off's (the first 0.1 s of the flight, takeoff.outputs.figures.takeoff_rotation)
        **_angular_momentum_errors(result, truth, contact),
        **_takeoff_velocity_errors(result, truth),
        **_kinematic_figure_errors(result, truth),
        "release_frame_error": (None if result.release_index is None
                                else int(frames[result.release_index]) - int(truth["release_index"])),
    }
    if result.activations is not None and "activations" in truth:
        from takeoff.outputs.report_pdf import MUSCLE_GROUPS
        tm = list(truth["muscle_names"])
        group = {f"{m}_{s}" for ms, _ in MUSCLE_GROUPS.values() for m in ms for s in "rl"}
        diffs = [result.activations[m][:n] - truth["activations"][:n, tm.index(m)]
                 for m in result.activations.names if m in group and m in tm]
        out["activations_rms"] = _rms(np.concatenate(diffs)) if diffs else float("nan")
    return out


def validate(noise_px: float = 2.0, n_cameras: int = 2, out: str | Path | None = None, jumps: int = 1,
             quiet: bool = True, seed: int = 0, camera_nudge_deg: float = 0.0, flight_s: float = 0.10) -> dict:
    """Write a synthetic session (one athlete), process it, and return the errors of every stage per jump.
    camera_nudge_deg: every camera turned by this much after the calibration frame was filmed (so the
    calibration no longer quite fits the jumps). flight_s: seconds of flight each clip films after release.
    out: the folder that keeps the session and its results (report["out"]); None: a temporary folder, removed
    before returning (report["out"] is None)."""
    from takeoff.outputs import load_result
    from takeoff.pipeline.run import run_session
    from takeoff.synthetic.motion import TakeoffSpec
    from takeoff.synthetic.render import RenderSetup
    from takeoff.synthetic.session import DEMO_ATHLETES, write_synthetic_session

    if out is None:      # nowhere to keep it: a temporary folder, removed when done (also after an error)
        with tempfile.TemporaryDirectory(prefix="takeoff-validate-") as tmp:
            report = validate(noise_px, n_cameras, tmp, jumps, quiet, seed, camera_nudge_deg, flight_s)
        report["out"] = None
        return report
    base = Path(out)
    setup = RenderSetup(n_cameras=n_cameras, noise_px=noise_px, seed=seed, camera_nudge_deg=camera_nudge_deg)
    session = write_synthetic_session(base / "session", athletes=DEMO_ATHLETES[:1], jumps_per_athlete=jumps,
                                      setup=setup, spec=TakeoffSpec(flight_time=flight_s))
    run = run_session(session, base / "results", images=False, quiet=quiet)
    report = {"noise_px": noise_px, "cameras": n_cameras, "seed": seed, "camera_nudge_deg": camera_nudge_deg,
              "flight_s": flight_s, "jumps": {}}
    for row in run["rows"]:
        key = f"{row['athlete']}_{row['jump']}"
        if row.get("status") != "ok":
            report["jumps"][key] = {"status": row.get("status"), "error": row.get("error")}
            continue
        truth = dict(np.load(session / "truth" / f"{key}.npz"))
        report["jumps"][key] = jump_errors(load_result(row["result"]), truth)
    report["out"] = str(base)
    return report
