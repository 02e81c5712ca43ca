"""The synthetic take-off is physically consistent: skis on the table until the edge, GRF only in contact,
Newton's law satisfied by the truth GRF (no residual force), realistic force and speed."""
from __future__ import annotations

import numpy as np
import pytest

from takeoff.keypoints import skeleton_names
from takeoff.model import load_model, site_positions
from takeoff.synthetic.motion import TakeoffSpec
from takeoff.synthetic.session import SyntheticAthlete
from takeoff.synthetic.truth import build_motion, clip_times, jump_truth


@pytest.fixture(scope="module")
def truth():
    model = load_model()
    athlete = SyntheticAthlete("T", "Test", 1.75, float(model.mass))
    motion = build_motion(model, TakeoffSpec(), athlete, 1.1)
    times = clip_times(motion, 120.0)
    return model, motion, jump_truth(model, motion, athlete, times, "halpe26", skeleton_names("halpe26"), 1.1)


def test_skis_stay_on_the_table_until_the_edge(truth):
    model, motion, t = truth
    d = model.create_data()
    contact = t["contact"][:, 0]
    feet = np.array([site_positions(model, d, q, ["contact:right:heel", "contact:right:met2", "contact:left:met2"])
                     for q in t["q"]])
    assert np.abs(feet[contact][:, :2, 1]).max() < 1e-6         # on the surface (the right foot is placed;
    assert np.abs(feet[contact][:, 2, 1]).max() < 1e-5          # the left by symmetry: the fitted knees differ by um)
    rel = int(t["release_index"])
    assert feet[rel, 1, 0] <= 0 < feet[rel + 1, 1, 0]          # the 2nd metatarsal crosses the edge at release
    assert feet[~contact][:, :, 1].min() > 0.0                  # airborne after


def test_truth_grf_balances_the_motion(truth):
    model, motion, t = truth
    contact = t["contact"][:, 0]
    bw = model.mass * 9.80665
    normal = (t["grf_right"][:, 1] + t["grf_left"][:, 1]) / bw
    assert np.all(normal[~contact] == 0)
    assert 1.8 < normal[contact].max() < 2.6                    # a take-off push, not a landing
    assert np.all(normal[contact] >= 0.0)                       # the table pushes, never pulls
    design = t["normal_force_design"] / bw
    assert np.abs(normal - design)[contact].max() < 0.01         # the motion follows the designed table force
    assert np.abs(t["residual_force"][contact]).max() < 10.0    # N: Newton's law holds with GRF + aero + gravity
    # N·m: a CoP under the boot balances the pitch moment up to release (the trunk takes the last 10-40 ms, where
    # the normal force falls to zero while the legs still extend)
    assert np.abs(t["residual_moment"][contact]).max() < 1.0
    met2 = np.array([site_positions(model, model.create_data(), q, ["contact:right:met2"])[0] for q in t["q"]])
    lever = (t["grf_right_point"] - met2)[contact][:, 0]
    assert -0.26 < lever.min() and lever.max() < 0.06
    assert np.abs(t["residual_force"][~contact]).max() < 10.0   # ballistic flight
    assert np.abs(t["residual_moment"][~contact]).max() < 2.0   # the pitch follows the aerodynamic moment
    speed = t["speed"][int(t["release_index"])]
    assert 23.0 < speed < 25.5
    vy = t["com_velocity"][int(t["release_index"]), 1]
    assert 1.5 < vy < 3.0                                       # perpendicular take-off velocity, m/s


def test_posture_follows_the_spec(truth):
    model, motion, t = truth
    i = list(t["coordinate_names"]).index("knee_angle_r")
    knee = np.degrees(t["q"][:, i])
    spec = motion.spec
    assert knee[0] == pytest.approx(spec.knee_flexion_deg[0], abs=0.5)
    # the spec's release posture at the release instant (the trunk's pitch balance moves the path by < 0.01);
    # the last contact frame is half a frame (4 ms) before it, while the knee extends at ~800 deg/s
    at_release = np.degrees(motion.q([motion.release_time])[0])
    for c, want in (("knee_angle_r", spec.knee_flexion_deg[1]), ("hip_flexion_r", spec.hip_flexion_deg[1])):
        assert at_release[model.coordinate_index(c)] == pytest.approx(want, abs=0.5), c
    assert 0 < knee[int(t["release_index"])] - spec.knee_flexion_deg[1] < 7


def test_the_extension_goes_on_smoothly_into_the_flight(truth):
    """No joint stops dead at release: the knee's extension velocity is continuous there, peaks within a frame
    or two of it and then slows over several frames (it went from 1180 deg/s to rest in two frames before)."""
    model, motion, t = truth
    i = list(t["coordinate_names"]).index("knee_angle_r")
    rate = -np.degrees(t["qd"][:, i])
    rel = int(t["release_index"])
    assert 500 < rate[rel] < 1000 and abs(rate[rel + 1] - rate[rel]) < 0.25 * rate[rel]
    assert int(np.argmax(rate)) in (rel - 1, rel, rel + 1, rel + 2)
    assert rate[rel + 3] > 0.4 * rate.max() and rate[rel + 8] < 0.3 * rate.max()
    T = motion.release_time        # the acceleration is continuous at release (each side extrapolated to it)
    qdd = motion.derivatives(T + np.array([-1.5e-3, -0.5e-3, 0.5e-3, 1.5e-3]))[2][:, i]
    before, after = 2 * qdd[1] - qdd[0], 2 * qdd[2] - qdd[3]
    assert abs(after - before) < 0.15 * abs(before)
    drag = -t["aero_total"][:, 0]
    assert 40 < drag[0] < 80 and 80 < drag[int(t["release_index"])] < 130


def test_ik_finds_the_in_run_crouch_from_a_standing_default(truth):
    """The clip starts in a deep crouch, far from the model's standing default: the first-frame search must
    not settle in a bent-backwards local minimum (it did with confidence weights before multi-start)."""
    from takeoff.kinematics import inverse_kinematics

    model, motion, t = truth
    rng = np.random.default_rng(3)
    pts = t["points_3d"] + rng.normal(scale=0.01, size=t["points_3d"].shape)
    weights = rng.uniform(0.6, 0.95, size=pts.shape[:2])
    ik = inverse_kinematics(model, pts, list(t["keypoint_names"]), weights, skeleton="halpe26")
    assert np.nanmean(ik.rmse) < 0.02
    names = list(t["coordinate_names"])
    for c in ("knee_angle_r", "hip_flexion_r", "pelvis_tilt"):
        j = names.index(c)
        assert np.sqrt(np.mean((ik.q[:, j] - t["q"][:, j]) ** 2)) < np.radians(5), c


def test_nudged_rig_turns_each_camera_about_its_centre():
    from calibration.camera import matrix_to_rodrigues
    from takeoff.synthetic.render import RenderSetup, camera_rig, nudged_rig

    setup = RenderSetup(n_cameras=4, camera_nudge_deg=0.5, seed=3)
    cams = camera_rig(setup)
    assert nudged_rig(cams, RenderSetup(n_cameras=4)) == cams           # no nudge: the calibrated rig
    moved = nudged_rig(cams, setup)
    axes = []
    for k, c in cams.items():
        rv = matrix_to_rodrigues(moved[k].R @ c.R.T)
        assert np.degrees(np.linalg.norm(rv)) == pytest.approx(0.5, abs=1e-9)
        np.testing.assert_allclose(moved[k].center, c.center, atol=1e-12)
        axes.append(rv / np.linalg.norm(rv))
    assert min(np.linalg.norm(a - b) for i, a in enumerate(axes) for b in axes[i + 1:]) > 0.1   # own axis each
    assert all(np.allclose(nudged_rig(cams, setup)[k].R, moved[k].R) for k in cams)           # seeded
