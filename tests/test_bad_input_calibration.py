"""Bad input to calibration, triangulation and synchronisation: clear errors or warnings naming the file,
the camera and what was expected (audit B5, B6, B12, B13 and its list of unclear errors)."""
from __future__ import annotations

import json
import warnings

import numpy as np
import pytest

import cli
from calibration import load_cameras, save_cameras_toml, synthetic_camera
from calibration.io_points import read_frame_csv
from takeoff.errors import CalibrationError, InputError, TakeoffError
from takeoff.keypoints import KeypointSeries, load_keypoints, write_keypoints_csv
from takeoff.sync import synchronise

NAMES = ("a", "b", "c", "d", "e")


def _cameras(n=3):
    return {f"cam{i}": synthetic_camera(f"cam{i}", 7 * np.array([np.cos(a), 0.2, np.sin(a)]), [0, 1, 0], 1800)
            for i, a in enumerate(np.deg2rad([0, 90, 180, 270][:n]))}


def _keypoints(tmp_path, cams, nan=(), n_frames=6):
    """Per-camera CSVs of 5 points seen by ``cams`` in tmp_path/kp; cameras in ``nan`` all missing."""
    X = np.random.default_rng(0).uniform([-1, 0, -1], [1, 2, 1], (n_frames, len(NAMES), 3))
    folder = tmp_path / "kp"
    for name, c in cams.items():
        data = np.concatenate([c.project(X), np.full((n_frames, len(NAMES), 1), 0.9)], axis=-1)
        if name in nan:
            data[...] = np.nan
        write_keypoints_csv(folder / f"{name}.csv", KeypointSeries(name, NAMES, data))
    return folder


def _triangulate(tmp_path, keypoints, *extra):
    cal = tmp_path / "cams.toml"
    if not cal.exists():
        save_cameras_toml(_cameras(), cal)
    return cli.main(["triangulate", "--cameras", str(cal), "--keypoints", *map(str, keypoints),
                     "--out", str(tmp_path / "out.trc"), *extra])


# ------------------------------------------------------------------------------------------ triangulation B6
def test_every_camera_nan_is_an_error_naming_the_folder(tmp_path, capsys):
    folder = _keypoints(tmp_path, _cameras(), nan=("cam0", "cam1", "cam2"))
    assert _triangulate(tmp_path, [folder]) == 1
    err = capsys.readouterr().err
    assert f"{folder}: no point could be triangulated" in err and "cam0 (cam0.csv)" in err
    assert not (tmp_path / "out.trc").exists()


def test_one_camera_nan_is_a_warning_and_in_the_summary(tmp_path, capsys):
    folder = _keypoints(tmp_path, _cameras(), nan=("cam1",))
    assert _triangulate(tmp_path, [folder], "--summary-json", str(tmp_path / "s.json")) == 0
    err = capsys.readouterr().err
    assert f"warning: camera cam1: {folder / 'cam1.csv'} has no keypoint" in err and "from 2 cameras" in err
    assert json.loads((tmp_path / "s.json").read_text())["cameras_without_data"] == ["cam1"]


def test_calibration_camera_without_keypoints_is_a_warning(tmp_path, capsys):
    cams = _cameras()
    folder = _keypoints(tmp_path, {k: c for k, c in cams.items() if k != "cam2"})
    assert _triangulate(tmp_path, [folder], "--summary-json", str(tmp_path / "s.json")) == 0
    assert f"camera cam2 of the calibration: no keypoints for it in {folder}" in capsys.readouterr().err
    (folder / "cam2_json").mkdir()       # an empty OpenPose folder
    assert _triangulate(tmp_path, [folder], "--summary-json", str(tmp_path / "s.json")) == 0
    assert f"its folder {folder / 'cam2_json'} holds no OpenPose" in capsys.readouterr().err
    summary = json.loads((tmp_path / "s.json").read_text())
    assert list(summary["calibration_cameras_without_keypoints"]) == ["cam2"]


def test_one_keypoint_input_names_it(tmp_path, capsys):
    folder = _keypoints(tmp_path, _cameras())
    assert _triangulate(tmp_path, [folder / "cam0.csv"]) == 1
    assert f"{folder / 'cam0.csv'}: triangulation needs at least 2 cameras, found 1 (cam0)" in capsys.readouterr().err


# ------------------------------------------------------------------------------------------- calibration files
def test_toml_camera_without_matrix_names_toml_camera_and_key(tmp_path):
    path = save_cameras_toml(_cameras(2), tmp_path / "nomatrix.toml")
    text = path.read_text()
    path.write_text(text.replace(text[text.index("matrix"):text.index("distortions")], "", 1))
    with pytest.raises(CalibrationError, match="camera cam0: missing key 'matrix'") as err:
        load_cameras(path)
    assert err.value.path == path


def test_toml_focal_length_zero(tmp_path):
    cams = _cameras(2)
    c = cams["cam0"]
    cams["cam0"] = type(c)("cam0", c.image_size, np.diag([0.0, 1800.0, 1.0]), c.dist, c.R, c.t)
    path = save_cameras_toml(cams, tmp_path / "f0.toml")
    with pytest.raises(InputError, match="f0.toml: camera cam0: expected focal lengths"):
        load_cameras(path)


def test_qualisys_focal_length_zero(tmp_path, pose2sim_demo):
    text = (pose2sim_demo / "calibration" / "Calib.qca.txt").read_text()
    start = text.index('focalLengthU="')
    end = text.index('"', start + len('focalLengthU="'))
    path = tmp_path / "f0.qca.txt"
    path.write_text(text[:start] + 'focalLengthU="0' + text[end:])
    with warnings.catch_warnings():
        warnings.simplefilter("error")          # no NumPy divide-by-zero warning on the way
        with pytest.raises(InputError, match="f0.qca.txt: camera cam01: focalLengthU must be > 0, found 0"):
            load_cameras(path)
    path.write_text(text[:start] + 'focalLengthU="nan' + text[end:])
    with pytest.raises(InputError, match="camera cam01: <intrinsic focalLengthU='nan'>: expected a finite"):
        load_cameras(path)


# --------------------------------------------------------------------------------------------- calibrate B5, B12
def _calibration_files(tmp_path, n_cams=2, scale=1.0, n_points=None, noise_px=0.5):
    rng = np.random.default_rng(1)
    grid = np.array(np.meshgrid(np.linspace(-2.25, 2.25, 4), [0.0, 1.2, 2.4], [-1.5, 0.0, 1.5])).reshape(3, -1).T
    frame = {f"p{i:02d}": p for i, p in enumerate(grid + rng.normal(0, 0.05, grid.shape))}
    rows = list(frame.items())[:n_points]
    (tmp_path / "frame.csv").write_text("name,x,y,z\n" + "".join(f"{k},{v[0] * scale},{v[1] * scale},{v[2] * scale}\n"
                                                                for k, v in rows))
    points = []
    for name, c in list(_cameras(4).items())[:n_cams]:
        uv = {k: c.project(v) + rng.normal(0, noise_px, 2) for k, v in frame.items()}
        (tmp_path / f"{name}.csv").write_text("name,u,v\n" + "".join(f"{k},{p[0]},{p[1]}\n" for k, p in uv.items()))
        points.append(f"{name}={tmp_path / f'{name}.csv'}")
    return ["calibrate", "--frame", str(tmp_path / "frame.csv"), "--out", str(tmp_path / "c.toml"), "--points",
            *points]


def test_frame_with_five_points_blames_frame_csv(tmp_path, capsys):
    assert cli.main(_calibration_files(tmp_path, n_points=5)) == 1
    assert f"{tmp_path / 'frame.csv'}: has 5 control points, DLT needs at least 6" in capsys.readouterr().err


def test_frame_in_millimetres_is_refused(tmp_path, capsys):
    assert cli.main(_calibration_files(tmp_path, scale=1000.0)) == 1
    err = capsys.readouterr().err
    assert f"{tmp_path / 'frame.csv'}: control points reach" in err and "millimetres" in err
    assert not (tmp_path / "c.toml").exists()
    _calibration_files(tmp_path)
    assert len(read_frame_csv(tmp_path / "frame.csv")) == 36       # the same in metres is fine


def test_large_leave_one_out_error_warns(tmp_path, capsys):
    # centimetres (the frame spans 450, under the 500 m refused) digitised to 2 px: a 3D error of about 1 m
    assert cli.main(_calibration_files(tmp_path, scale=100.0, noise_px=2.0) + ["--json"]) == 0
    out = capsys.readouterr()
    assert "leave-one-out 3D RMS" in out.err and "is frame.csv in mm rather than m" in out.err
    assert json.loads(out.out)["warnings"]
    assert cli.main(_calibration_files(tmp_path, noise_px=2.0)) == 0          # the same in metres: 1 cm
    assert "warning" not in capsys.readouterr().err


def test_calibrate_one_camera_warns_and_writes(tmp_path, capsys):
    assert cli.main(_calibration_files(tmp_path, n_cams=1)) == 0
    assert "warning: only one camera (cam0) calibrated: triangulation needs at least two" in capsys.readouterr().err
    assert list(load_cameras(tmp_path / "c.toml")) == ["cam0"]


# ----------------------------------------------------------------------------------------- keypoints and sync
def test_mixed_skeletons_name_the_odd_camera(tmp_path):
    folder = _keypoints(tmp_path, _cameras())
    write_keypoints_csv(folder / "cam1.csv", KeypointSeries("cam1", NAMES[:4], np.full((6, 4, 3), 0.5)))
    with pytest.raises(InputError, match="different skeletons: cam1 has 4 keypoints, cam0, cam2 have 5") as err:
        load_keypoints(folder)
    assert err.value.path == folder / "cam1.csv"


def _series(fps=60.0, cams=("camA", "camB"), tmp_path=None):
    data = np.random.default_rng(0).uniform(0, 100, (30, 5, 3))
    return {c: KeypointSeries(c, NAMES, data, fps, None if tmp_path is None else tmp_path / f"{c}.csv")
            for c in cams}


def test_sync_fps_must_be_positive():
    for fps in (-5.0, 0.0):
        with pytest.raises(InputError, match=rf"frame rate \(--fps\) must be > 0, found {fps:g} fps"):
            synchronise(_series(fps), "xcorr")


def test_sync_event_for_unknown_camera(tmp_path):
    with pytest.raises(InputError, match="unknown camera.*cam09; the keypoints have cameras camA, camB") as err:
        synchronise(_series(tmp_path=tmp_path), "event", events={"camA": 3.0, "camB": 4.0, "cam09": 10.0})
    assert err.value.path == tmp_path


def test_sync_one_camera_is_an_error_naming_it(tmp_path, capsys):
    folder = _keypoints(tmp_path, dict(list(_cameras().items())[:1]))
    with pytest.raises(TakeoffError, match="only one camera \\(cam0\\): nothing to synchronise") as err:
        synchronise(load_keypoints(folder), "xcorr")
    assert err.value.path == folder / "cam0.csv"
    assert cli.main(["sync", "--keypoints", str(folder), "--fps", "60"]) == 1
    assert f"{folder / 'cam0.csv'}: only one camera" in capsys.readouterr().err
