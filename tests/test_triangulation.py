"""calibration.triangulate and `takeoff triangulate`: synthetic exactness, camera exclusion, real data."""
from __future__ import annotations

import json

import numpy as np
import pytest

import cli
from calibration import ZUP_TO_YUP, load_cameras, synthetic_camera, transform_world, triangulate
from takeoff.errors import CalibrationError, InputError
from takeoff.keypoints import BLAZEPOSE, KeypointSeries, load_keypoints
from takeoff.opensim_files import read_trc


def _scene(n_frames=20, n_kp=5, seed=0):
    rng = np.random.default_rng(seed)
    dist = [-0.05, 0.14, 0.0006, 0.0007, 0]
    cams = {f"c{i}": synthetic_camera(f"c{i}", 7 * np.array([np.cos(a), 0.2, np.sin(a)]), [0, 1, 0], 1800,
                                      dist=dist)
            for i, a in enumerate(np.deg2rad([0, 90, 180, 270]))}
    X = rng.uniform([-1, 0, -1], [1, 2, 1], (n_frames, n_kp, 3))
    kp = {k: np.concatenate([c.project(X), np.full((n_frames, n_kp, 1), 0.9)], axis=-1) for k, c in cams.items()}
    return cams, X, kp


def test_exact_without_noise_and_refinement():
    cams, X, kp = _scene()
    for refine in (False, True):
        r = triangulate(kp, cams, refine=refine)
        np.testing.assert_allclose(r.points, X, atol=1e-6)
        assert np.nanmax(r.reprojection_error) < 1e-3 and r.cameras_used.all()
    assert r.summary["n_points_triangulated"] == X.shape[0] * X.shape[1]


def test_refinement_reduces_reprojection_error_with_noise():
    cams, X, kp = _scene(n_frames=30, n_kp=8, seed=2)
    rng = np.random.default_rng(7)
    for k in kp:
        kp[k][..., :2] += rng.normal(0, 2.0, kp[k][..., :2].shape)
        kp[k][..., 2] = rng.uniform(0.4, 1.0, kp[k].shape[:2])
    lin = triangulate(kp, cams, max_reprojection_px=1e9)
    ref = triangulate(kp, cams, max_reprojection_px=1e9, refine=True)
    assert np.nanmean(ref.reprojection_error) < np.nanmean(lin.reprojection_error)
    err_lin = np.linalg.norm(lin.points - X, axis=-1).mean()
    err_ref = np.linalg.norm(ref.points - X, axis=-1).mean()
    assert err_ref < 0.012 and err_ref <= 1.05 * err_lin  # 2 px noise at 7 m, f = 1800 px: ~8 mm per view


def test_outlier_camera_is_excluded_and_low_confidence_ignored():
    cams, X, kp = _scene()
    kp["c2"][3, 1, :2] += [80.0, -60.0]  # a wrong detection in one view
    kp["c1"][5, 2, 2] = 0.1  # below min_confidence
    kp["c3"][6, 0] = [np.nan, np.nan, 0.0]  # missing
    r = triangulate(kp, cams, min_confidence=0.3, max_reprojection_px=5)
    assert not r.cameras_used[3, 1, 2] and r.cameras_used[3, 1].sum() == 3
    np.testing.assert_allclose(r.points[3, 1], X[3, 1], atol=1e-5)
    assert not r.cameras_used[5, 2, 1] and r.low_confidence[5, 2, 1]
    assert not r.cameras_used[6, 0, 3]
    s = r.summary
    assert s["camera_excluded_count"] == {"c0": 0, "c1": 0, "c2": 1, "c3": 0}
    assert s["camera_low_confidence_count"]["c1"] == 1 and s["mean_reprojection_error_px"] < 1e-3
    # without exclusion the error is large: the threshold is what removed the camera
    r_all = triangulate(kp, cams, max_reprojection_px=1e9)
    assert r_all.reprojection_error[3, 1] > 20


def test_lr_swap_relabels_a_mirrored_view():
    from takeoff.keypoints import COCO17

    cams, X, kp = _scene(n_kp=17)
    true = {k: v.copy() for k, v in kp.items()}
    mirror = [COCO17.index(n.replace("left", "@").replace("right", "left").replace("@", "right")) for n in COCO17]
    kp["c1"][4:9] = kp["c1"][4:9][:, mirror]
    r = triangulate(kp, cams, keypoint_names=COCO17, handle_lr_swap=True, max_reprojection_px=1.0)
    assert r.lr_swapped[:, 1].tolist() == [4 <= f < 9 for f in range(20)] and not r.lr_swapped[:, [0, 2, 3]].any()
    np.testing.assert_allclose(r.points, X, atol=1e-5)
    assert r.cameras_used.all() and r.summary["camera_lr_swapped_frames"]["c1"] == 5
    plain = triangulate(kp, cams, keypoint_names=COCO17, max_reprojection_px=1.0)
    assert not plain.cameras_used[4:9, 5:, 1].any()  # without relabelling the mirrored view is excluded
    assert np.array_equal(kp["c0"], true["c0"])  # inputs untouched


def test_point_seen_by_one_camera_is_nan():
    cams, X, kp = _scene()
    for k in ("c1", "c2", "c3"):
        kp[k][0, 0, 2] = 0.0
    r = triangulate(kp, cams)
    assert np.isnan(r.points[0, 0]).all() and np.isnan(r.reprojection_error[0, 0])
    assert np.isfinite(r.points[0, 1]).all()



def _five_camera_scene(n_frames=6, n_kp=4, seed=3):
    rng = np.random.default_rng(seed)
    cams = {f"c{i}": synthetic_camera(f"c{i}", 7 * np.array([np.cos(a), 0.25, np.sin(a)]), [0, 1, 0], 1800)
            for i, a in enumerate(np.deg2rad([0, 72, 144, 216, 288]))}
    X = rng.uniform([-1, 0, -1], [1, 2, 1], (n_frames, n_kp, 3))
    kp = {k: np.concatenate([c.project(X), rng.uniform(0.5, 1, (n_frames, n_kp, 1))], axis=-1)
          for k, c in cams.items()}
    return cams, X, kp


def test_exhaustive_search_removes_two_outlier_views():
    cams, X, kp = _five_camera_scene()
    kp["c1"][2, 1, :2] += [120.0, 40.0]  # two wrong views of the same point
    kp["c3"][2, 1, :2] += [-90.0, 70.0]
    r = triangulate(kp, cams, max_reprojection_px=2.0, camera_search="exhaustive")
    assert r.cameras_used[2, 1].tolist() == [True, False, True, False, True]
    np.testing.assert_allclose(r.points, X, atol=1e-6)
    assert r.summary["camera_excluded_count"] == {"c0": 0, "c1": 1, "c2": 0, "c3": 1, "c4": 0}
    assert r.settings["camera_search"] == "exhaustive"


def test_exhaustive_search_is_the_best_subset_with_fewest_views_dropped():
    """Against brute force: triangulating each candidate subset on its own gives the subset the search keeps."""
    import itertools

    cams, X, kp = _five_camera_scene(seed=5)
    rng = np.random.default_rng(11)
    for k in kp:
        kp[k][..., :2] += rng.normal(0, 1.0, kp[k][..., :2].shape)
        kp[k][..., :2] += (rng.random(kp[k].shape[:2]) < 0.25)[..., None] * rng.normal(0, 40, kp[k][..., :2].shape)
    thr = 3.0
    r = triangulate(kp, cams, max_reprojection_px=thr, camera_search="exhaustive", reject_above_threshold=False)
    names = list(cams)
    for f, j in itertools.product(range(X.shape[0]), range(X.shape[1])):
        best = None
        for size in range(5, 1, -1):
            for sub in itertools.combinations(names, size):
                e = triangulate({n: kp[n][f:f + 1, j:j + 1] for n in sub}, cams,
                                max_reprojection_px=1e9).reprojection_error[0, 0]
                if best is None or e < best[0]:
                    best = (e, sub)
            if best[0] <= thr:
                break
        assert tuple(n for n, u in zip(names, r.cameras_used[f, j]) if u) == best[1], (f, j)
        assert r.reprojection_error[f, j] == pytest.approx(best[0], rel=1e-9)
    greedy = triangulate(kp, cams, max_reprojection_px=thr, reject_above_threshold=False)
    assert np.nanmean(r.reprojection_error) <= np.nanmean(greedy.reprojection_error) + 1e-12


def test_refinement_inside_camera_exclusion():
    cams, X, kp = _scene(n_frames=30, n_kp=8, seed=4)
    rng = np.random.default_rng(9)
    for k in kp:
        kp[k][..., :2] += rng.normal(0, 2.0, kp[k][..., :2].shape)
    kp["c2"][3, 1, :2] += [80.0, -60.0]
    for search in ("greedy", "exhaustive"):
        lin = triangulate(kp, cams, max_reprojection_px=8, camera_search=search)
        ref = triangulate(kp, cams, max_reprojection_px=8, camera_search=search, refine=True)
        assert not ref.cameras_used[3, 1, 2] and ref.cameras_used[3, 1].sum() == 3
        assert np.nanmean(ref.reprojection_error) < np.nanmean(lin.reprojection_error)
        assert np.linalg.norm(ref.points - X, axis=-1).mean() < 0.012

def test_bad_inputs():
    cams, X, kp = _scene()
    extra = dict(kp, c9=kp["c0"])
    series = {k: KeypointSeries(k, tuple("abcde"), v, source=f"/data/{k}.csv") for k, v in extra.items()}
    with pytest.raises(CalibrationError, match="camera.*c9.*calibration has only") as err:
        triangulate(series, cams)
    assert str(err.value.path) == "/data/c9.csv"
    series = {k: KeypointSeries(k, tuple("abcde"), v, source=f"/data/{k}.csv") for k, v in kp.items()}
    series["c1"] = KeypointSeries("c1", tuple("abcde"), kp["c1"][:10], source="/data/c1.csv")
    with pytest.raises(InputError, match="same number of frames.*c1: 10 frames") as err:
        triangulate(series, cams)
    assert str(err.value.path) == "/data/c1.csv"
    with pytest.raises(InputError, match="at least 2 cameras"):
        triangulate({"c0": kp["c0"]}, cams)
    with pytest.raises(InputError, match="camera_search must be one of greedy, exhaustive"):
        triangulate(kp, cams, camera_search="best")
    many = {f"m{i}": synthetic_camera(f"m{i}", [7 * np.cos(i), 1.0, 7 * np.sin(i)], [0, 1, 0], 1800) for i in range(11)}
    with pytest.raises(InputError, match="at most 10 cameras, found 11"):
        triangulate({k: kp["c0"] for k in many}, many, camera_search="exhaustive")


@pytest.fixture(scope="module")
def demo_result(pose2sim_demo):
    cams = load_cameras(pose2sim_demo / "calibration" / "Calib.qca.txt")
    kp = load_keypoints(pose2sim_demo / "keypoints_blazepose", "blazepose")
    return cams, kp, triangulate(kp, cams)


def test_real_data_reprojection(demo_result):
    cams, kp, r = demo_result
    assert r.points.shape == (100, 33, 3) and r.keypoint_names == BLAZEPOSE
    s = r.summary
    assert s["n_points_triangulated"] >= 0.99 * 3300
    # measured 10.08 px (Pose2Sim's 9.4 px needs its whole-frame view dropping and pair picking, which make the
    # 3D worse: see test_real_data_exclusion_trades_plausibility and benchmarks/bench_triangulation.py)
    assert s["mean_reprojection_error_px"] <= 10.1
    assert _pose2sim_figure(r.reprojection_error) <= 9.76  # 9.75 px; Pose2Sim's triangulation step alone: 9.68
    # reprojections land on the 2D keypoints of the cameras used (per camera, robust median)
    for i, name in enumerate(r.camera_names):
        d = np.linalg.norm(cams[name].project(r.points) - kp[name].data[..., :2], axis=-1)[r.cameras_used[..., i]]
        assert np.median(d) < 15, (name, np.median(d))
    # a person standing on the floor: feet near z = 0, nose about 1.5-1.9 m up (Qualisys lab frame, Z up)
    assert 1.3 < np.nanmedian(r.points[:, BLAZEPOSE.index("nose"), 2]) < 1.9
    assert abs(np.nanmedian(r.points[:, BLAZEPOSE.index("left_heel"), 2])) < 0.25
    thigh = np.linalg.norm(r.points[:, BLAZEPOSE.index("left_hip")] - r.points[:, BLAZEPOSE.index("left_knee")], axis=-1)
    assert 0.3 < np.nanmedian(thigh) < 0.5


POSE2SIM_BLAZEPOSE_IDS = [24, 26, 28, 30, 32, 23, 25, 27, 29, 31, 0, 5, 2, 12, 14, 16, 18, 20, 22, 11, 13, 15, 17,
                          19, 21]


def _pose2sim_figure(err):
    """Pose2Sim's logged figure: mean over frames of the per-frame mean over its 25 BlazePose keypoints."""
    return np.nanmean(np.nanmean(err[:, POSE2SIM_BLAZEPOSE_IDS], axis=1))


def _segment_sd_mm(points):
    """Frame-to-frame SD of 14 limb/girdle segment lengths (mean over segments, mm): constant for a rigid body."""
    segs = [("left_shoulder", "right_shoulder"), ("left_hip", "right_hip"), ("left_shoulder", "left_elbow"),
            ("right_shoulder", "right_elbow"), ("left_elbow", "left_wrist"), ("right_elbow", "right_wrist"),
            ("left_hip", "left_knee"), ("right_hip", "right_knee"), ("left_knee", "left_ankle"),
            ("right_knee", "right_ankle"), ("left_ankle", "left_heel"), ("right_ankle", "right_heel"),
            ("left_heel", "left_foot_index"), ("right_heel", "right_foot_index")]
    sd = [np.nanstd(np.linalg.norm(points[:, BLAZEPOSE.index(a)] - points[:, BLAZEPOSE.index(b)], axis=-1))
          for a, b in segs]
    return 1000 * np.mean(sd)


def test_real_data_exclusion_trades_plausibility(demo_result):
    """The exhaustive (Pose2Sim) search lowers the reprojection error by picking, among all camera pairs, the one
    with the smallest epipolar error, and that pair is often wrong: segment lengths then jump between frames."""
    cams, kp, greedy = demo_result
    exh = triangulate(kp, cams, camera_search="exhaustive")
    e_g, e_x = greedy.summary["mean_reprojection_error_px"], exh.summary["mean_reprojection_error_px"]
    assert e_x <= 10.01 and e_x < e_g - 0.05  # 10.00 vs 10.08 px
    assert _pose2sim_figure(exh.reprojection_error) <= 9.70  # 9.69 px, Pose2Sim's own: 9.68 px
    sd_g, sd_x = _segment_sd_mm(greedy.points), _segment_sd_mm(exh.points)
    assert sd_g < 25 and sd_x > 2.5 * sd_g  # 22.5 vs 66.5 mm
    moved = np.linalg.norm(exh.points - greedy.points, axis=-1)
    assert np.nanmax(moved) > 1.0 and (moved > 0.1).sum() >= 50  # metres
    # in-loop refinement: every point kept, lower error, no less plausible
    ref = triangulate(kp, cams, refine=True)
    assert ref.summary["n_points_triangulated"] >= greedy.summary["n_points_triangulated"]
    assert ref.summary["mean_reprojection_error_px"] < e_g - 0.02  # 10.04 px
    assert _segment_sd_mm(ref.points) < sd_g + 0.5

def test_real_data_lr_swap(demo_result):
    """cam02's BlazePose labels are mirrored in frames ~41-73: relabelling lets all four cameras agree."""
    cams, kp, r = demo_result
    rs = triangulate(kp, cams, handle_lr_swap=True)
    swapped = np.flatnonzero(rs.lr_swapped[:, rs.camera_names.index("cam02")])
    assert 25 <= swapped.size <= 35 and swapped.min() >= 40 and swapped.max() <= 75
    assert rs.lr_swapped.sum() == swapped.size  # no other camera touched
    frames = slice(45, 60)
    assert rs.cameras_used[frames].sum(-1).mean() > r.cameras_used[frames].sum(-1).mean() + 0.5


def test_world_transform_is_consistent(demo_result):
    cams, kp, r = demo_result
    r_y = triangulate(kp, transform_world(cams, ZUP_TO_YUP))
    np.testing.assert_allclose(r_y.points, r.points @ ZUP_TO_YUP.T, atol=1e-6, equal_nan=True)


def test_cli_triangulate_demo(tmp_path, pose2sim_demo, capsys):
    out = tmp_path / "demo.trc"
    code = cli.main(["triangulate", "--cameras", str(pose2sim_demo / "calibration" / "Calib.qca.txt"),
                     "--keypoints", str(pose2sim_demo / "keypoints_blazepose"), "--skeleton", "blazepose",
                     "--out", str(out), "--csv", str(tmp_path / "demo.csv"),
                     "--summary-json", str(tmp_path / "s.json"), "--fps", "60"])
    assert code == 0
    trc = read_trc(out)
    assert trc.positions.shape == (100, 33, 3) and trc.names == BLAZEPOSE
    assert trc.time[1] == pytest.approx(1 / 60, abs=1e-5)
    # Y up after the Z-up -> Y-up conversion: the nose is the highest point
    assert np.nanmedian(trc.positions[:, 0, 1]) > 1.4
    summary = json.loads((tmp_path / "s.json").read_text())
    assert summary["n_frames"] == 100 and set(summary["camera_excluded_count"]) == {"cam01", "cam02", "cam03", "cam04"}
    header = (tmp_path / "demo.csv").read_text().splitlines()[0].split(",")
    assert header[:5] == ["frame", "time", "nose_x", "nose_y", "nose_z"] and len(header) == 2 + 99
    assert summary["settings"]["camera_search"] == "greedy"
    code = cli.main(["triangulate", "--cameras", str(pose2sim_demo / "calibration" / "Calib.qca.txt"),
                     "--keypoints", str(pose2sim_demo / "keypoints_blazepose"), "--out", str(tmp_path / "x.trc"),
                     "--camera-search", "exhaustive", "--summary-json", str(tmp_path / "x.json")])
    summary_x = json.loads((tmp_path / "x.json").read_text())
    assert code == 0 and summary_x["settings"]["camera_search"] == "exhaustive"
    assert summary_x["mean_reprojection_error_px"] < summary["mean_reprojection_error_px"]


def test_cli_triangulate_unknown_camera(tmp_path, pose2sim_demo, capsys):
    kp_dir = tmp_path / "kp"
    kp_dir.mkdir()
    (kp_dir / "cam07.csv").write_text("frame,keypoint,x,y,confidence\n0,nose,1,2,0.9\n")
    (kp_dir / "cam01.csv").write_text("frame,keypoint,x,y,confidence\n0,nose,1,2,0.9\n")
    code = cli.main(["triangulate", "--cameras", str(pose2sim_demo / "calibration" / "Calib.qca.txt"),
                     "--keypoints", str(kp_dir), "--out", str(tmp_path / "x.trc")])
    assert code == 1
    assert "cam07.csv: keypoints of camera(s) cam07" in capsys.readouterr().err


def test_point_covariance_matches_the_scatter_of_noisy_triangulations():
    """The covariance shape from the camera Jacobians, times the pixel noise variance, predicts the scatter of
    points triangulated from noisy pixels; a camera left out of cameras_used leaves the two-camera covariance;
    one camera alone gives NaN."""
    from calibration.triangulation import point_covariance

    cams = [synthetic_camera(f"c{i}", 8 * np.array([np.cos(a), 0.15, np.sin(a)]), [0, 1, 0], 1600)
            for i, a in enumerate((0.2, 1.6, 3.0))]
    X = np.array([0.2, 1.0, -0.1])
    cov = point_covariance(cams[:2], X[None])[0]
    rng = np.random.default_rng(1)
    sigma = 1.0
    uv = np.stack([c.project(X[None])[0] for c in cams[:2]])
    samples = []
    for _ in range(400):
        noisy = uv + rng.normal(0, sigma, uv.shape)
        kp = {c.name: np.array([[[noisy[i, 0], noisy[i, 1], 1.0]]]) for i, c in enumerate(cams[:2])}
        samples.append(triangulate(kp, {c.name: c for c in cams[:2]}, max_reprojection_px=1e9).points[0, 0])
    emp = np.cov(np.array(samples).T)
    assert np.trace(emp) == pytest.approx(sigma ** 2 * np.trace(cov), rel=0.2)
    used = np.array([[True, True, False]])
    np.testing.assert_allclose(point_covariance(cams, X[None], used)[0], cov, rtol=1e-10)
    assert np.isnan(point_covariance(cams, X[None], np.array([[True, False, False]]))).all()
