"""What a coach reads from a jump: drag and lift in the air flow's axes, drag area, the take-off velocity and
angle; and the warnings for a clip without a take-off or with contact before the table."""
from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from example_result import example_result
from takeoff.outputs.figures import drag_lift_side, force_area, wind_axes
from takeoff.outputs.report_csv import jump_summary, jump_timeseries, total_aero_force
from takeoff.pipeline.process import on_the_table_until_release
from takeoff.pipeline.quality import before_table_warning, release_warning


def _leaving_the_table(angle_deg=6.0, speed=24.0, wind=(0.0, 0.0, 0.0)):
    """The example result with the CoM moving ``angle_deg`` above the table at ``speed``."""
    r = example_result(n=20)
    a = np.radians(angle_deg)
    vel = np.tile([speed * np.cos(a), speed * np.sin(a), 0.0], (r.n_frames, 1))
    return replace(r, com_velocity=vel, settings={**r.settings, "wind_m_s": list(wind), "air_density_kg_m3": 1.1})


def test_drag_is_along_the_air_flow_and_lift_perpendicular_to_it():
    r = _leaving_the_table(angle_deg=6.0)
    a = np.radians(6.0)
    # a pure drag of 90 N against the motion, in the table frame: the table's X and Y both carry part of it
    drag_only = np.tile([-90 * np.cos(a), -90 * np.sin(a), 0.0], (r.n_frames, 1))
    f = drag_lift_side(r, drag_only)
    np.testing.assert_allclose(f, np.tile([90.0, 0.0, 0.0], (r.n_frames, 1)), atol=1e-9)
    # a pure lift of 10 N perpendicular to the motion, up
    lift_only = np.tile([-10 * np.sin(a), 10 * np.cos(a), 0.0], (r.n_frames, 1))
    np.testing.assert_allclose(drag_lift_side(r, lift_only), np.tile([0.0, 10.0, 0.0], (r.n_frames, 1)), atol=1e-9)
    # the table-frame "lift" (+Y) of the pure drag would read negative: -90 sin 6° = -9.4 N
    assert drag_only[0, 1] == pytest.approx(-9.41, abs=0.01)
    axes = wind_axes(r)
    np.testing.assert_allclose(np.einsum("nij,nkj->nik", axes, axes), np.tile(np.eye(3), (r.n_frames, 1, 1)),
                               atol=1e-12)
    np.testing.assert_allclose(axes[:, 2], np.tile([0, 0, 1.0], (r.n_frames, 1)), atol=1e-12)   # side = right


def test_a_head_wind_adds_to_the_air_speed_and_the_drag_area_uses_it():
    r = _leaving_the_table(angle_deg=0.0, speed=24.0, wind=(-3.0, 0.0, 0.0))
    drag = drag_lift_side(r, np.tile([-100.0, 0, 0], (r.n_frames, 1)))[:, 0]
    np.testing.assert_allclose(drag, 100.0)
    np.testing.assert_allclose(force_area(r, drag), 100.0 / (0.5 * 1.1 * 27.0 ** 2))


def test_summary_and_timeseries_carry_the_take_off_figures():
    r = _leaving_the_table(angle_deg=5.0, speed=24.0)
    row = jump_summary(r)
    assert row["takeoff_speed_m_s"] == pytest.approx(24.0)
    assert row["takeoff_velocity_normal_m_s"] == pytest.approx(24.0 * np.sin(np.radians(5.0)))
    assert row["takeoff_angle_deg"] == pytest.approx(5.0)
    total = total_aero_force(r)[r.release_index]
    a = np.radians(5.0)
    assert row["aero_drag_at_release_N"] == pytest.approx(-(total[0] * np.cos(a) + total[1] * np.sin(a)))
    assert row["aero_lift_at_release_N"] == pytest.approx(-total[0] * np.sin(a) + total[1] * np.cos(a))
    assert row["drag_area_at_release_m2"] == pytest.approx(row["aero_drag_at_release_N"] / (0.5 * 1.1 * 24.0 ** 2))
    assert row["release_frame"] == r.release_index   # the example clip starts at frame 0
    assert row["peak_ankle_dorsiflexion_r_moment_Nm_per_kg"] == pytest.approx(120 / 60, rel=0.02)
    ts = jump_timeseries(r)
    np.testing.assert_allclose(ts["grf_total_normal_N"], sum(l.force[:, 1] for l in r.grf.values()))
    np.testing.assert_allclose(ts["aero_normal_N"], total_aero_force(r)[:, 1])
    assert {"aero_drag_area_m2", "com_vy_m_s", "aero_trunk_lift_N"} <= set(ts.columns)


def test_a_clip_without_a_take_off_is_flagged():
    assert release_warning(30, 40, 120.0) is None
    w = release_warning(39, 40, 120.0)
    assert "no take-off in the clip" in w and "up to the clip's last frame of 40" in w
    assert "in no frame" in release_warning(None, 40, 120.0)
    r = replace(example_result(n=20), release_index=19)
    assert jump_summary(r)["release_frame"] == ""


def test_contact_before_the_table_is_flagged():
    contact = np.ones((10, 2), bool)
    x = np.column_stack([np.linspace(-8.0, -1.0, 10)] * 2)
    w = before_table_warning(x, contact, 6.45, 120.0)
    assert "in 2 contact frame(s)" in w and "up to 8.0 m" in w   # -8.0 and -7.2 m
    assert before_table_warning(x, contact, 10.0, 120.0) is None
    assert before_table_warning(x, np.zeros((10, 2), bool), 6.45, 120.0) is None


def test_both_skis_leave_the_table_together():
    detected = np.zeros((8, 2), bool)
    detected[:6, 0] = True
    detected[:5, 1] = True     # the left foot's last contact frame missed (a heel keypoint gap)
    detected[2, 0] = False     # and a frame missed mid-way
    on = on_the_table_until_release(detected)
    assert on[:6].all() and not on[6:].any()
    assert not on_the_table_until_release(np.zeros((4, 2), bool)).any()


def _push(n=121, fps=120.0, release=96, peak_at=90):
    """Posture curves of a push: the knee extends from 80 to 170 deg along a smooth step (logistic, steepest at
    frame ``peak_at``), hip and ankle opening along with it; the CoM moves at 24 m/s along the table."""
    t = np.arange(n) / fps
    s = 1.0 / (1.0 + np.exp(-(np.arange(n) - peak_at) / 6.0))
    knee = np.radians(80 + 90 * s)
    posture = {"knee": knee, "trunk_thigh": np.radians(60 + 100 * s), "ankle": np.radians(60 + 20 * s)}
    return t, posture, 24.0 * t, release


def test_kinematic_figures_of_a_known_push():
    from takeoff.outputs.figures import kinematic_figures

    t, posture, x, rel = _push()
    k = kinematic_figures(t, posture, x, rel, trunk_deg=np.full(len(t), 35.0))
    fps = 120.0
    # the logistic's steepest slope: 90 deg * fps / (4 * 6 frames); np.gradient's central difference of it
    knee = np.degrees(posture["knee"])
    assert k["peak_knee_velocity_deg_s"] == pytest.approx(np.gradient(knee, t)[90], rel=1e-12)
    assert k["peak_knee_velocity_deg_s"] == pytest.approx(90 * fps / 24, rel=0.01)
    assert k["peak_knee_velocity_time_to_release_s"] == pytest.approx(-6 / fps)
    assert k["peak_knee_velocity_distance_to_edge_m"] == pytest.approx(-24.0 * 6 / fps)
    assert k["release_knee_deg"] == pytest.approx(knee[rel])
    assert k["release_hip_deg"] == pytest.approx(np.degrees(posture["trunk_thigh"][rel]))
    assert k["release_ankle_deg"] == pytest.approx(np.degrees(posture["ankle"][rel]))
    assert k["release_trunk_deg"] == 35.0
    assert k["crouch_knee_deg"] == pytest.approx(knee[0])
    # under 10 % of the peak rate: the logistic's s (1 - s) < 0.025, s < 0.0257, 6 ln((1 - s) / s) = 21.8 frames
    # before the peak: frame 68, 28 frames before release
    assert k["push_s"] == pytest.approx(28 / fps, abs=1e-9)


def test_a_late_take_off_peaks_after_release_and_no_release_leaves_timing_blank():
    from takeoff.outputs.figures import kinematic_figures

    t, posture, x, _ = _push(peak_at=100)          # the legs still speeding up 4 frames after the edge
    late = kinematic_figures(t, posture, x, 96)
    assert late["peak_knee_velocity_time_to_release_s"] == pytest.approx(4 / 120.0)
    assert late["peak_knee_velocity_distance_to_edge_m"] > 0
    t, posture, x, _ = _push(peak_at=118)          # beyond the first 0.1 s of flight: the window's last frame
    very_late = kinematic_figures(t, posture, x, 96)
    assert very_late["peak_knee_velocity_time_to_release_s"] == pytest.approx(12 / 120.0)
    none = kinematic_figures(t, posture, x, None)
    assert np.isnan(none["peak_knee_velocity_time_to_release_s"]) and np.isnan(none["push_s"])
    assert none["release_knee_deg"] == pytest.approx(np.degrees(posture["knee"][-1]))


def test_a_clip_without_a_take_off_leaves_the_take_off_figures_blank():
    """The feet on the table to the last frame: no take-off speed, angle, angular momentum or release angles (they
    would be those of a frame still on the table); the peaks on the table stay."""
    from takeoff.outputs.report_csv import AT_TAKEOFF

    r = example_result(n=40)
    assert jump_summary(r)["takeoff_in_clip"]
    assert np.isfinite(jump_summary(r)["takeoff_speed_m_s"])
    for rel in (r.n_frames - 1, None):
        row = jump_summary(replace(r, release_index=rel))
        assert row["takeoff_in_clip"] is False
        assert all(np.isnan(row[k]) for k in AT_TAKEOFF), {k: row[k] for k in AT_TAKEOFF}
        assert np.isfinite(row["peak_grf_normal_BW"]) and np.isfinite(row["peak_knee_extension_r_moment_Nm_per_kg"])


def test_the_summary_carries_the_kinematic_figures():
    r = example_result(n=40)
    row = jump_summary(r)
    for key in ("crouch_knee_angle_deg", "release_knee_angle_deg", "release_hip_angle_deg", "release_ankle_angle_deg",
                "release_trunk_angle_deg", "peak_knee_extension_velocity_deg_s",
                "peak_knee_extension_velocity_time_to_release_s", "peak_knee_extension_velocity_distance_to_edge_m",
                "push_duration_s", "filter_cutoff_hz"):
        assert key in row
    rel = r.release_index
    assert row["release_knee_angle_deg"] == pytest.approx(np.degrees(r.posture_angles["knee"][rel]))
    ts = jump_timeseries(r)
    assert row["peak_knee_extension_velocity_deg_s"] == pytest.approx(ts["knee_extension_velocity_deg_s"].max())


def test_kinematic_figures_with_gaps_a_late_start_and_the_feet():
    """A knee angle missing between the push's start and its peak leaves the push blank (it was read as under 10 %
    and cut the push short); a clip that starts with the knee already extending has no crouch; with the feet's
    positions, the distance to the edge is theirs at the peak."""
    from takeoff.outputs.figures import kinematic_figures

    t, posture, x, rel = _push()
    gap = {k: v.copy() for k, v in posture.items()}
    gap["knee"][84] = np.nan
    assert np.isnan(kinematic_figures(t, gap, x, rel)["push_s"])
    assert np.isfinite(kinematic_figures(t, gap, x, rel)["peak_knee_velocity_deg_s"])
    late = {k: v[80:] for k, v in posture.items()}
    k = kinematic_figures(t[80:], late, x[80:], rel - 80)
    assert np.isnan(k["crouch_knee_deg"]) and np.isnan(k["push_s"])
    feet = x - x[rel] - 0.05                     # the balls of the feet 5 cm short of the edge at release
    k = kinematic_figures(t, posture, x, rel, feet_x=feet)
    assert k["peak_knee_velocity_distance_to_edge_m"] == pytest.approx(feet[90])
