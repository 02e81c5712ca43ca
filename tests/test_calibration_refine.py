"""calibration.refine_orientations and `takeoff triangulate --refine-orientations`: synthetic recovery of
perturbed camera orientations, its gauge, its refusals, and the real Pose2Sim demo (held out)."""
from __future__ import annotations

import json

import numpy as np
import pytest

import cli
from calibration import load_cameras, refine_orientations, synthetic_camera, triangulate
from calibration.camera import matrix_to_rodrigues
from calibration.refine import rotated
from takeoff.errors import CalibrationError, InputError
from takeoff.keypoints import BLAZEPOSE, load_keypoints


def _scene(n_frames=60, n_kp=20, seed=0, noise_px=1.0):
    """4 cameras 7 m around a 'body' (n_kp points, ~1.8 m tall) walking 2 m across the volume."""
    rng = np.random.default_rng(seed)
    cams = {f"c{i}": synthetic_camera(f"c{i}", 7 * np.array([np.cos(a), 0.25, np.sin(a)]), [0, 1, 0], 1800)
            for i, a in enumerate(np.deg2rad([10, 100, 190, 280]))}
    body = rng.uniform([-0.25, 0.0, -0.15], [0.25, 1.8, 0.15], (n_kp, 3))
    s = np.linspace(-1.0, 1.0, n_frames)
    X = body[None] + np.stack([s, 0.05 * np.sin(6 * s), 0.3 * s], axis=1)[:, None, :]
    kp = {}
    for k, c in cams.items():
        uv = c.project(X) + rng.normal(0.0, noise_px, (n_frames, n_kp, 2))
        kp[k] = np.concatenate([uv, np.full((n_frames, n_kp, 1), 0.9)], axis=-1)
    return cams, X, kp


def _perturbed(cams, seed=1, deg=(0.3, 0.8)):
    rng = np.random.default_rng(seed)
    out = {}
    for k, c in cams.items():
        axis = rng.normal(size=3)
        out[k] = rotated(c, np.radians(rng.uniform(*deg)) * axis / np.linalg.norm(axis))
    return out


def _shape_error_mm(points, X):
    """RMS 3D error (mm) after removing the mean offset (the refinement keeps the reconstruction's centroid)."""
    d = points - X
    d = d - np.nanmean(d.reshape(-1, 3), axis=0)
    return 1000 * np.sqrt(np.nanmean(np.sum(d ** 2, axis=-1)))


def test_perturbed_orientations_are_recovered():
    cams, X, kp = _scene()
    bad = _perturbed(cams)
    before = triangulate(kp, bad)
    r = refine_orientations(kp, bad, folds=3)
    after = triangulate(kp, r.cameras)
    assert before.summary["mean_reprojection_error_px"] > 10.0         # 12.4 px: 0.3-0.8 deg at 7 m
    # the noise alone gives 1.0 px with the true cameras; holding the centroid where the perturbed calibration
    # put it (58 mm off) costs the rest: 1.55 px measured
    assert r.error_after_px < 1.8
    assert _shape_error_mm(after.points, X) < 0.25 * _shape_error_mm(before.points, X)   # 34.7 -> 6.3 mm
    # the held-out blocks say the same
    assert r.held_out["error_after_px"] < 0.25 * r.held_out["error_before_px"]
    assert len(r.held_out["per_fold"]) == 3
    # the gauge: the centroid of the reconstruction stays where the given calibration put it
    shift = np.nanmean((after.points - before.points).reshape(-1, 3), axis=0)
    assert np.linalg.norm(shift) < 0.003
    # centres and intrinsics untouched
    for k in cams:
        np.testing.assert_allclose(r.cameras[k].center, bad[k].center, atol=1e-9)
        np.testing.assert_allclose(r.cameras[k].K, bad[k].K)
    assert set(r.summary()) >= {"rotation_change_deg", "observations", "rounds", "held_out"}
    # with unbiased keypoints the free adjustment also undoes the shift: the true cameras back, to the noise
    free = refine_orientations(kp, bad, hold_centroid=False)
    assert free.error_after_px < 1.1
    assert max(np.degrees(np.linalg.norm(matrix_to_rodrigues(free.cameras[k].R @ cams[k].R.T))) for k in cams) < 0.05
    assert 1000 * np.sqrt(np.nanmean(np.sum((triangulate(kp, free.cameras).points - X) ** 2, axis=-1))) < 10


def test_exact_cameras_barely_move():
    cams, X, kp = _scene(seed=3)
    r = refine_orientations(kp, cams)
    assert max(r.rotation_change_deg.values()) < 0.03
    assert r.error_after_px <= r.error_before_px + 0.01
    assert r.held_out is None and r.kept
    # with the check, kept only where the held-out error falls by more than 2 %
    c = refine_orientations(kp, cams, folds=3)
    assert c.kept == (c.held_out["error_after_px"] < 0.98 * c.held_out["error_before_px"])
    assert abs(c.held_out["error_after_px"] - c.held_out["error_before_px"]) < 0.05


def test_refusals():
    cams, X, kp = _scene(n_frames=30)
    with pytest.raises(CalibrationError, match="recalibrate"):
        refine_orientations(kp, _perturbed(cams, deg=(2.0, 2.5)), max_change_deg=1.0, max_reprojection_px=1e9)
    with pytest.raises(InputError, match="folds"):
        refine_orientations(kp, cams, folds=4)                          # 4 blocks of 10 need 40 frames
    with pytest.raises(InputError, match="rounds"):
        refine_orientations(kp, cams, rounds=0)
    with pytest.raises(InputError, match="at least 3"):
        refine_orientations({k: kp[k] for k in ("c0", "c1")}, cams)
    # a camera seen for too few points is left as given
    sparse = dict(kp)
    sparse["c2"] = kp["c2"].copy()
    sparse["c2"][:, 2:, 2] = 0.0                                        # 2 points per frame usable
    bad = _perturbed(cams)
    r = refine_orientations(sparse, bad, min_observations=100)
    assert r.observations["c2"] == 0 and r.rotation_change_deg["c2"] == 0.0
    assert min(r.observations[k] for k in ("c0", "c1", "c3")) >= 100


@pytest.fixture(scope="module")
def demo(pose2sim_demo):
    return (load_cameras(pose2sim_demo / "calibration" / "Calib.qca.txt"),
            load_keypoints(pose2sim_demo / "keypoints_blazepose", "blazepose"))


def test_real_demo_held_out(demo):
    """Measured: 10.08 -> 8.41 px over the clip, 8.67 px on blocks held out of the fit, with more views kept
    (3.30 -> 3.59) and fewer implausible segment lengths (benchmarks/bench_triangulation.py)."""
    cams, kp = demo
    r = refine_orientations(kp, cams, folds=4)
    assert r.error_before_px > 10.0 and r.error_after_px < 8.6
    assert r.held_out["error_after_px"] < 9.0 and r.views_after > r.views_before + 0.2
    assert r.held_out["views_after"] > r.held_out["views_before"] + 0.2
    assert all(f["error_after_px"] < f["error_before_px"] for f in r.held_out["per_fold"])
    assert 0.2 < min(r.rotation_change_deg.values()) and max(r.rotation_change_deg.values()) < 1.5
    # 3D: segment lengths more than 30 % off their median 56 -> 22, their median deviation smaller in 11 of 14
    # segments, frame-to-frame acceleration median 15.5 -> 11.7 mm/frame^2 (measured); the SD of a few segments
    # (the right arm) grows from a handful of frames
    before, after = _plausibility(triangulate(kp, cams).points), _plausibility(triangulate(kp, r.cameras).points)
    assert after["outliers"] < 0.5 * before["outliers"]
    assert (after["mad"] < before["mad"]).sum() >= 10
    assert after["accel_median"] < 0.85 * before["accel_median"]


SEGMENTS = [("left_shoulder", "right_shoulder"), ("left_hip", "right_hip"), ("left_shoulder", "left_elbow"),
            ("right_shoulder", "right_elbow"), ("left_elbow", "left_wrist"), ("right_elbow", "right_wrist"),
            ("left_hip", "left_knee"), ("right_hip", "right_knee"), ("left_knee", "left_ankle"),
            ("right_knee", "right_ankle"), ("left_ankle", "left_heel"), ("right_ankle", "right_heel"),
            ("left_heel", "left_foot_index"), ("right_heel", "right_foot_index")]


def _plausibility(points):
    """Per segment the median absolute deviation of its length over frames (m), the count of lengths > 30 % off
    the median, and the median |second difference| of all points (m/frame^2)."""
    mad, outliers = [], 0
    for a, b in SEGMENTS:
        L = np.linalg.norm(points[:, BLAZEPOSE.index(a)] - points[:, BLAZEPOSE.index(b)], axis=-1)
        L = L[np.isfinite(L)]
        mad.append(np.median(np.abs(L - np.median(L))))
        outliers += int((np.abs(L - np.median(L)) > 0.3 * np.median(L)).sum())
    acc = np.linalg.norm(points[2:] - 2 * points[1:-1] + points[:-2], axis=-1)
    return {"mad": np.array(mad), "outliers": outliers, "accel_median": float(np.nanmedian(acc))}


def test_real_demo_centroid_held_keeps_the_feet_on_the_floor(demo):
    """Left free, the adjustment lowers the error further (8.00 px) by lifting the person off the floor (toes'
    5th-percentile height 3.5 -> 9-10 cm): the keypoints do not pin down where the subject is."""
    cams, kp = demo

    def toes(cameras):
        P = triangulate(kp, cameras).points
        return np.array([np.nanpercentile(P[:, BLAZEPOSE.index(k), 2], 5) for k in ("left_foot_index",
                                                                                      "right_foot_index")])

    base = toes(cams)
    held = refine_orientations(kp, cams)
    free = refine_orientations(kp, cams, hold_centroid=False)
    assert free.error_after_px < held.error_after_px
    assert np.all(np.abs(toes(held.cameras) - base) < 0.015)
    assert np.all(toes(free.cameras) - base > 0.04)


def test_cli_refine_orientations(tmp_path, pose2sim_demo, capsys):
    calib = pose2sim_demo / "calibration" / "Calib.qca.txt"
    kp = pose2sim_demo / "keypoints_blazepose"
    out, summary, toml = tmp_path / "r.trc", tmp_path / "r.json", tmp_path / "refined.toml"
    assert cli.main(["triangulate", "--cameras", str(calib), "--keypoints", str(kp), "--out", str(out),
                     "--summary-json", str(summary), "--refine-orientations", "--refined-cameras", str(toml)]) == 0
    s = json.loads(summary.read_text())
    ref = s["orientation_refinement"]
    assert ref["kept"] and ref["held_out"]["folds"] == 4
    assert s["mean_reprojection_error_px"] == pytest.approx(ref["mean_reprojection_error_px"]["after"], abs=1e-3)
    assert s["mean_reprojection_error_px"] < 8.6
    assert "held out (4 blocks" in capsys.readouterr().err
    # the written calibration (Y-up, as the .trc) reproduces the figure
    again = tmp_path / "again.json"
    assert cli.main(["triangulate", "--cameras", str(toml), "--keypoints", str(kp), "--out", str(tmp_path / "a.trc"),
                     "--summary-json", str(again)]) == 0
    assert json.loads(again.read_text())["mean_reprojection_error_px"] == pytest.approx(
        s["mean_reprojection_error_px"], abs=1e-3)
    # --refined-cameras alone is refused before anything is written
    code = cli.main(["triangulate", "--cameras", str(calib), "--keypoints", str(kp), "--out", str(tmp_path / "b.trc"),
                     "--refined-cameras", str(tmp_path / "b.toml")])
    assert code != 0 and not (tmp_path / "b.trc").exists() and not (tmp_path / "b.toml").exists()
    assert "--refine-orientations" in capsys.readouterr().err


def test_cli_refine_orientations_two_cameras_refused(tmp_path, pose2sim_demo, capsys):
    import shutil

    for cam in ("cam01", "cam02"):
        shutil.copytree(pose2sim_demo / "keypoints_blazepose" / f"{cam}_json", tmp_path / "kp" / f"{cam}_json")
    calib = pose2sim_demo / "calibration" / "Calib.qca.txt"
    code = cli.main(["triangulate", "--cameras", str(calib), "--keypoints", str(tmp_path / "kp"),
                     "--out", str(tmp_path / "r.trc"), "--refine-orientations"])
    err = capsys.readouterr().err
    assert code != 0 and not (tmp_path / "r.trc").exists()
    assert str(calib) in err and str(tmp_path / "kp") in err and "at least 3" in err
