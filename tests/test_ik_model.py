"""IK on the real default model: exact recovery of a known motion through keypoint sites, and the real
Pose2Sim-demo BlazePose keypoints triangulated by the calibration package (CLI included)."""
import json

import numpy as np
import pytest

import cli
from takeoff.errors import InputError, ModelError
from takeoff.kinematics.ik import inverse_kinematics, root_coordinates
from takeoff.kinematics.motion import read_motion
from takeoff.model import load_model, site_positions
from takeoff.opensim_files import write_trc


@pytest.fixture(scope="module")
def model():
    return load_model()


@pytest.fixture(scope="module")
def demo_points(pose2sim_demo):
    """Real BlazePose keypoints of the demo, triangulated, Y up (first 30 frames)."""
    from calibration import ZUP_TO_YUP, load_cameras, triangulate
    from takeoff.keypoints import load_keypoints

    cams = load_cameras(pose2sim_demo / "calibration" / "Calib.qca.txt")
    kps = load_keypoints(pose2sim_demo / "keypoints_blazepose")
    kps = {k: v.data[:30] for k, v in kps.items()}
    names = load_keypoints(pose2sim_demo / "keypoints_blazepose")["cam01"].names
    tri = triangulate(kps, cams, keypoint_names=names)
    return tri.points @ ZUP_TO_YUP.T, list(names), tri


def _motion(model, n=12):
    q = np.tile(model.default_q, (n, 1))
    idx = model.coordinate_index
    s = np.linspace(0, 1, n)
    q[:, idx("pelvis_tx")] = 0.5 * s
    q[:, idx("pelvis_rotation")] = 0.3
    for side in "rl":
        q[:, idx(f"hip_flexion_{side}")] = 0.6 * s
        q[:, idx(f"knee_angle_{side}")] = 0.3 + 0.8 * s
        q[:, idx(f"ankle_angle_{side}")] = 0.2 * s
        q[:, idx(f"elbow_flex_{side}")] = 0.5 + 0.5 * s
    return q


@pytest.mark.parametrize("skeleton", ["halpe26", "blazepose", "coco17"])
def test_recovers_known_motion_from_keypoint_sites(model, skeleton):
    q = _motion(model, n=8 if skeleton != "halpe26" else 12)
    names = list(model.site_names(skeleton))
    data = model.create_data()
    pts = np.stack([site_positions(model, data, qi, [f"{skeleton}:{n}" for n in names]) for qi in q])
    res = inverse_kinematics(model, pts, names)           # the keypoint set is recognised from the names
    assert res.marker_names == tuple(names)
    assert res.solved.all() and np.max(res.rmse) < 1e-4
    for c in ("hip_flexion_r", "knee_angle_l", "pelvis_tx", "pelvis_rotation"):
        j = model.coordinate_index(c)
        assert np.max(np.abs(res.q[:, j] - q[:, j])) < 2e-3, c
    lo, hi = model.coordinate_ranges.T
    clamped = ~root_coordinates(model.pin_model)
    assert np.all(res.q[:, clamped] >= lo[clamped] - 1e-9) and np.all(res.q[:, clamped] <= hi[clamped] + 1e-9)


def test_in_run_arms_held_straight_are_found_in_their_rotation_basin(model):
    """The synthetic in-run arm pose (arms along the body, elbows nearly straight, humerus rotated +86 deg):
    from the default start the humerus rotation converged to the opposite bound (a 5 mm keypoint misfit that
    tilted the pelvis by 2.5 deg); the first frame's restarts of the rotation find the true basin."""
    q = np.tile(model.default_q, (4, 1))
    idx = model.coordinate_index
    q[:, idx("pelvis_tilt")] = -0.9
    for side in "rl":
        q[:, idx(f"hip_flexion_{side}")] = 1.95
        q[:, idx(f"knee_angle_{side}")] = 1.83
        q[:, idx(f"ankle_angle_{side}")] = 0.49
        q[:, idx(f"arm_flex_{side}")] = np.radians(10.0)
        q[:, idx(f"arm_add_{side}")] = np.radians(-14.0)
        q[:, idx(f"arm_rot_{side}")] = np.radians(86.0)
        q[:, idx(f"elbow_flex_{side}")] = np.radians(10.0)
    names = list(model.site_names("halpe26"))
    data = model.create_data()
    pts = np.stack([site_positions(model, data, qi, [f"halpe26:{n}" for n in names]) for qi in q])
    res = inverse_kinematics(model, pts, names, skeleton="halpe26")
    assert np.max(res.rmse) < 1e-4
    for c in ("pelvis_tilt", "hip_flexion_r", "hip_flexion_l"):
        assert abs(res.q[0, idx(c)] - q[0, idx(c)]) < 2e-3, c
    for c in ("arm_rot_r", "arm_rot_l"):   # the basin (the other one is at -90 deg); within it the rotation of
        assert abs(res.q[0, idx(c)] - q[0, idx(c)]) < 0.15, c   # a 10-deg elbow stays weakly seen


def test_real_pose2sim_keypoints(model, demo_points):
    pts, names, tri = demo_points
    conf_w = np.where(np.isfinite(tri.reprojection_error), 1.0 / (1.0 + (tri.reprojection_error / 10.0) ** 2), 0)
    res = inverse_kinematics(model, pts, names, weights=conf_w, skeleton="blazepose")
    assert res.solved.all()
    assert 0.01 < np.mean(res.rmse) < 0.05           # unscaled model on a real person: centimetres, not decimetres
    knee = np.rad2deg(res.q[:, model.coordinate_index("knee_angle_r")])
    assert 0 <= knee.min() and knee.max() < 120


def test_errors_for_nan_keypoints_and_unknown_names(model, demo_points):
    pts, names, _ = demo_points
    with pytest.raises(InputError, match="no frame has"):
        inverse_kinematics(model, np.full_like(pts, np.nan), names, skeleton="blazepose")
    with pytest.raises(ModelError, match="none of the"):
        inverse_kinematics(model, pts, [f"LASI{i}" for i in range(len(names))])
    with pytest.raises(ModelError, match="no keypoint sites for skeleton"):
        inverse_kinematics(model, pts, names, skeleton="openpose25")


def test_cli_ik_on_triangulated_keypoints(model, demo_points, tmp_path, capsys):
    pts, names, _ = demo_points
    trc = tmp_path / "demo.trc"
    write_trc(trc, np.arange(len(pts)) / 60.0, names, pts)
    out, summ = tmp_path / "q.mot", tmp_path / "s.json"
    rc = cli.main(["ik", "--model", "default", "--markers", str(trc), "--out", str(out), "--summary-json",
                   str(summ), "--skeleton", "blazepose", "--cutoff", "8", "--quiet"])
    assert rc == 0
    s = json.loads(summ.read_text())
    assert s["frames_solved"] == len(pts) and s["mean_rmse_m"] < 0.05 and s["cutoff_hz"] == 8
    t, q = read_motion(out, model)
    assert q.shape == (len(pts), model.n_coordinates) and np.isfinite(q).all()
    assert "mean marker RMSE" in capsys.readouterr().out
    # a time window, marker errors table, gaps: a short one filled, a long one reported
    gappy = pts.copy()
    gappy[5:7, names.index("left_knee")] = np.nan
    gappy[10:25, names.index("right_wrist")] = np.nan
    trc2 = tmp_path / "gappy.trc"
    write_trc(trc2, np.arange(len(pts)) / 60.0, names, gappy)
    err = tmp_path / "err.sto"
    assert cli.main(["ik", "--model", "default", "--markers", str(trc2), "--out", str(tmp_path / "q2.mot"),
                     "--summary-json", str(summ), "--marker-errors", str(err), "--start", "0.05", "--end", "0.45",
                     "--max-gap", "0.05", "--quiet"]) == 0
    s = json.loads(summ.read_text())
    assert s["frames"] == 25 and s["time_range_s"][0] == pytest.approx(3 / 60)
    assert s["gap_fill"]["gaps_filled"] >= 1 and s["gap_fill"]["unfilled"][0]["point"] == "right_wrist"
    from takeoff.opensim_files import read_storage
    table = read_storage(err)
    assert "left_knee" in table.names and np.isnan(table.column("right_wrist")[10 - 3:25 - 3]).all()
    capsys.readouterr()
    # bad input: errors with the file name, exit code 1, no traceback
    nan_trc = tmp_path / "nan.trc"
    write_trc(nan_trc, np.arange(len(pts)) / 60.0, names, np.full_like(pts, np.nan))
    assert cli.main(["ik", "--model", "default", "--markers", str(nan_trc), "--out", str(tmp_path / "x.mot"),
                     "--quiet"]) == 1
    err_text = capsys.readouterr().err
    assert "no frame has" in err_text and str(nan_trc) in err_text
    other = tmp_path / "other_names.trc"
    write_trc(other, np.arange(len(pts)) / 60.0, [f"x_{n}" for n in names], pts)
    assert cli.main(["ik", "--model", "default", "--markers", str(other), "--out", str(tmp_path / "x.mot"),
                     "--quiet"]) == 1
    err_text = capsys.readouterr().err
    assert "none of the" in err_text and str(other) in err_text
    assert cli.main(["ik", "--model", "default", "--markers", str(trc), "--out", str(trc)]) == 1
    assert "overwrite" in capsys.readouterr().err
    assert cli.main(["ik", "--model", "default", "--markers", str(trc), "--out", str(tmp_path / "y.mot"),
                     "--cutoff", "fast"]) == 1


def test_full_turn_shoulder_ranges_do_not_trap_the_ik(dropjump_model):
    """OpenSim's shoulders span -180..180 deg (clamped): no joint limit but an angle's span. An arm swung on past
    overhead takes arm_flex across 180 deg; bounded there, IK stuck in a wrong pose (a real drop jump: all three
    shoulder angles at the bound for 0.2 s, the arm's CoM 41 mm off). Now the markers are followed exactly."""
    from takeoff.kinematics.ik import full_turn_coordinates

    model = dropjump_model
    arms = {c for c, f in zip(model.coordinate_names, full_turn_coordinates(model)) if f and c.startswith("arm_")}
    assert arms == {f"{b}_{s}" for b in ("arm_flex", "arm_add", "arm_rot") for s in "rl"}
    q = np.tile(model.default_q, (10, 1))
    j = model.coordinate_index("arm_flex_r")
    q[:, j] = np.linspace(2.8, 3.6, 10)                 # 160 -> 206 deg: up and on towards the back
    q[:, model.coordinate_index("elbow_flex_r")] = 0.4
    names = list(model.markers)
    data = model.create_data()
    pts = np.stack([site_positions(model, data, qi, names) for qi in q])
    res = inverse_kinematics(model, pts, names, q0=q[0])
    assert res.solved.all() and np.max(res.rmse) < 1e-4
    np.testing.assert_allclose(res.q[:, j], q[:, j], atol=1e-3)   # continuous through 180 deg, not wrapped
