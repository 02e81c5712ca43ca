"""A jump's quality figures and warnings (takeoff.pipeline.quality), and the summary's figures that carry them."""
from __future__ import annotations

from dataclasses import replace
from types import SimpleNamespace

import numpy as np
from example_result import example_result

from takeoff.kinematics.gapfill import Gap, GapFillResult
from takeoff.outputs.report_csv import jump_summary, jump_timeseries
from takeoff.pipeline import quality as qc
from takeoff.results import NamedArray


def test_residuals_on_the_table_and_in_the_flight_apart():
    n = 10
    force = np.zeros((n, 3))
    moment = np.zeros((n, 3))
    force[:6] = 2.0            # contact frames 0-5
    moment[7:] = 30.0          # flight after release (frame 6)
    contact = np.arange(n) < 6
    r = qc.residual_figures(force, moment, contact, release=6)
    assert r["residual_force_rms_N"] == 2.0 and r["residual_moment_rms_Nm"] == 0.0
    assert r["residual_force_rms_flight_N"] == 0.0 and r["residual_moment_rms_flight_Nm"] == 30.0
    assert np.isnan(qc.residual_figures(force, moment, contact, release=None)["residual_moment_rms_flight_Nm"])


def test_aero_warning_names_the_angles_outside_and_counts_contact_frames_only():
    n = 8
    clamp = np.zeros((n, 7))
    clamp[2:5, 0] = np.radians(13.0)     # knee 13 deg beyond the database
    clamp[6, 6] = np.radians(20.0)       # attack, but in the flight
    loads = SimpleNamespace(outside=np.abs(clamp).max(axis=1) > np.radians(5), clamp=clamp)
    contact = np.arange(n) < 6
    names = ("knee", "trunk_thigh", "legs", "skis", "arms_trunk", "ankle", "attack")
    w = qc.aero_outside_warning(loads, contact, names)
    assert "3 of 6 contact frames" in w and "knee by up to 13°" in w and "attack" not in w
    assert qc.aero_outside_warning(SimpleNamespace(outside=np.zeros(n, bool), clamp=clamp * 0), contact, names) is None


def test_calibration_warning_lists_the_points_reconstructed_far_off():
    report = {"cam1": {"loo_3d_error_m": {"P1": 0.01, "P2": 0.25}}, "cam2": {"loo_3d_error_m": {"P2": 0.2, "P3": 0.08}}}
    w = qc.calibration_warning(report)
    assert "P2 25 cm, P3 8 cm" in w and "P1" not in w
    assert qc.calibration_warning({}) is None and qc.calibration_warning({"c": {"loo_3d_error_m": {"P": 0.01}}}) is None


def test_saturated_muscles_and_their_warning():
    act = NamedArray(tuple(f"m{k}" for k in range(9)), np.full((5, 9), 0.5), "")
    act.values[:3, 0] = 1.0
    act.values[:, 1:8] = 0.995
    sat = qc.saturated_muscles(act)
    assert sat["m0"] == 3 and sat["m1"] == 5 and "m8" not in sat
    w = qc.saturation_warning(sat, 5)
    assert w.startswith("static optimisation: 8 muscles reach full activation") and "and 2 more" in w
    assert qc.saturation_warning({}, 5) is None and qc.saturated_muscles(None) == {}


def test_gaps_warning_names_the_points_left_unfilled():
    gaps = GapFillResult(data=np.zeros((3, 2, 3)), filled=[], unfilled=[Gap(0, 2, 20, "left_knee"), Gap(1, 5, 18)])
    w = qc.gaps_warning(gaps)
    assert w.startswith("keypoints: 2 gap(s) left unfilled, too long or at the clip's ends (31 keypoint-frames "
                        "in all; 1, left_knee)")
    assert qc.gaps_warning(GapFillResult(data=np.zeros((3, 2, 3)))) is None


def test_summary_peaks_are_the_signed_extensor_moments_on_the_table():
    r = example_result()
    n = r.n_frames
    values = np.zeros_like(r.joint_moments.values)
    i = r.joint_moments.names.index("hip_flexion_r_moment")
    values[:, i] = 0.9 * 60
    values[10, i] = -1.75 * 60          # the extension peak, on the table
    values[n - 2, i] = -5.0 * 60        # after release: not a take-off figure
    r = replace(r, joint_moments=NamedArray(r.joint_moments.names, values, r.joint_moments.units))
    row = jump_summary(r)
    assert row["peak_hip_extension_r_moment_Nm_per_kg"] == 1.75
    assert not any(k.startswith("peak_hip_flexion") for k in row)


def test_timeseries_frame_is_the_video_frame_and_reserves_carry_their_units():
    r = example_result()
    r = replace(r, time=r.time + 3 / r.fps,
                reserves=NamedArray(("pelvis_tx", "knee_angle_r"), np.zeros((r.n_frames, 2)), ("N", "N·m")))
    df = jump_timeseries(r)
    assert list(df["frame"][:3]) == [3, 4, 5]
    assert "reserve_pelvis_tx_N" in df and "reserve_knee_angle_r_Nm" in df and "reserve_pelvis_tx_Nm" not in df


def test_sync_text_names_the_corrections_and_the_warning_the_offsets_left_at_the_search_edge():
    offsets = {"cam1": 0.0, "cam2": -0.38, "cam3": 0.53, "cam4": -6.2}
    assert qc.sync_text(offsets, "cam1") == "cam2 -0.38, cam3 +0.53, cam4 -6.20 frames against cam1"
    # the synthetic 4-camera take-off: cross-correlation locked cam3 onto +4.76, the 3D fit found the truth
    first = {"cam1": 0.0, "cam2": -0.2, "cam3": 4.76, "cam4": -1.2}
    assert qc.sync_text(offsets, "cam1", first).endswith("against cam1 (the 3D fit moved cam3 from +4.76, cam4 "
                                                          "from -1.20)")
    w = qc.sync_warning(offsets, first, search_frames=5.0)
    assert w.startswith("sync: cam4 -6.20 frames at the edge of the 3D search (5 frames either side")
    assert "cam3" not in w                                       # a correction is not a warning
    assert qc.sync_warning({**offsets, "cam4": -1.0}, first, search_frames=5.0) is None
    assert qc.sync_warning(offsets, None, search_frames=5.0) is None                         # fixed, not refined


def test_summary_and_cover_give_the_cameras_sync_offsets():
    from takeoff.outputs.report_pdf import _largest_offset

    r = example_result()
    r = replace(r, quality={**r.quality, "sync_offsets_frames": {"cam1": 0.0, "cam2": -0.384, "cam3": 0.21}})
    row = jump_summary(r)
    assert row["sync_offsets_frames"] == "cam1:+0.00 cam2:-0.38 cam3:+0.21"
    assert _largest_offset(r.quality["sync_offsets_frames"]) == "cam2 -0.38"
    assert _largest_offset({}) == "–" and _largest_offset(None) == "–"
