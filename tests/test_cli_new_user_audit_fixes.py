"""Fixes from the new-user audit of the stand-alone commands (s18): ``takeoff model scale`` (the athlete's model
for ik/id/so, scaled as ``takeoff process`` scales), ``default`` accepted by every model-taking command, the
calibration's image size from the data and its per-camera figures, ``takeoff validate``'s temporary folder,
actionable event-sync refusals without a traceback in run.log, ``takeoff sync``'s documented default method,
and the pose-weights / skeleton messages."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from cli import main
from takeoff.errors import InputError, ModelError

# ------------------------------------------------------------------------------------- model: default, scale


def test_every_model_command_accepts_default(tmp_path, capsys):
    assert main(["model", "info", "default"]) == 0
    assert "model takeoff-default" in capsys.readouterr().out
    assert main(["model", "info", "default", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["mass_kg"] == pytest.approx(84.0, abs=0.1)
    assert main(["model", "export", "default", "--out", str(tmp_path / "m.osim")]) == 0
    assert (tmp_path / "m.osim").is_file()
    capsys.readouterr()
    (tmp_path / "poses.csv").write_text("knee_angle_r\n0.5\n")
    assert main(["model", "moment-arms", "default", "--poses", str(tmp_path / "poses.csv"), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)
    # a missing file says what MODEL may be
    assert main(["model", "info", str(tmp_path / "nothing.json")]) == 1
    assert "model file not found" in capsys.readouterr().err


def test_load_model_arg_is_the_one_reading():
    from takeoff.model.resolve import is_default, load_model_arg, model_input_paths

    assert is_default(None) and is_default("default") and is_default("DEFAULT") and not is_default("./default")
    assert model_input_paths("default") == [] and model_input_paths("a.json") == [Path("a.json")]
    assert load_model_arg("default").name == load_model_arg(None).name
    with pytest.raises(ModelError, match="'default' for the shipped model"):
        load_model_arg("no_such_model.json")


def test_ik_id_so_help_point_to_model_scale(capsys):
    for cmd in ("ik", "id", "so"):
        with pytest.raises(SystemExit):
            main([cmd, "--help"])
        text = " ".join(capsys.readouterr().out.split())
        assert "takeoff model scale default --height-m H --mass-kg M" in text, cmd
        assert "unscaled (1.67 m, 84 kg)" in text


def _athlete_trc(tmp_path, factor=1.06, n=80, noise_m=0.004):
    """A .trc of BlazePose keypoints of the shipped model scaled by ``factor`` in its default pose (with noise)."""
    from takeoff.model import load_model
    from takeoff.model.evaluate import site_positions
    from takeoff.model.scaling import scale_model
    from takeoff.opensim_files import write_trc

    big = scale_model(load_model(), segment_scales={b: factor for b in load_model().body_names})
    names = list(big.sites["blazepose"])
    pos = site_positions(big, big.create_data(), big.default_q, [f"blazepose:{k}" for k in names])
    pts = pos[None] + np.random.default_rng(3).normal(0, noise_m, (n, len(names), 3))
    return write_trc(tmp_path / "athlete.trc", np.arange(n) / 100.0, names, pts), names, pts


def test_model_scale_by_height_and_mass(tmp_path, capsys):
    from takeoff.model import load_model
    from takeoff.model.scaling import model_height

    out = tmp_path / "a.json"
    assert main(["model", "scale", "default", "--height-m", "1.80", "--mass-kg", "62", "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "scaled to 1.800 m, 62.0 kg" in text and "locked as takeoff process does" in text
    m = load_model(out)
    assert m.mass == pytest.approx(62.0) and model_height(m) == pytest.approx(1.80, abs=1e-3)
    locked = {n for n, lk in zip(m.coordinate_names, m.locked) if lk}
    assert {"subtalar_angle_r", "mtp_angle_l"} <= locked and "wrist_flex_r" not in locked
    # omitted MODEL = default; --locks model keeps the model's own locks; halpe26 (no hands) locks the wrists too
    assert main(["model", "scale", "--height-m", "1.8", "--mass-kg", "62", "--locks", "model", "--json",
                 "--out", str(tmp_path / "b.json")]) == 0
    assert json.loads(capsys.readouterr().out)["locked"] == []
    assert main(["model", "scale", "--height-m", "1.8", "--mass-kg", "62", "--skeleton", "halpe26", "--json",
                 "--out", str(tmp_path / "c.json")]) == 0
    assert "wrist_flex_r" in json.loads(capsys.readouterr().out)["locked"]
    # units refused with the flag named
    assert main(["model", "scale", "--height-m", "180", "--mass-kg", "62", "--out", str(tmp_path / "d.json")]) == 1
    assert "--height-m 180: expected the athlete's height in metres" in capsys.readouterr().err
    assert main(["model", "scale", "--height-m", "1.8", "--mass-kg", "62000", "--out", str(tmp_path / "d.json")]) == 1
    assert "--mass-kg 62000" in capsys.readouterr().err
    assert main(["model", "scale", "--height-m", "1.8", "--mass-kg", "62", "--out", str(tmp_path / "d.osim")]) == 1
    assert "ending in .json" in capsys.readouterr().err


def test_model_scale_from_trc_is_the_pipelines_scaling(tmp_path, capsys):
    """Segments from the .trc as takeoff process scales them (fit_athlete: segment_scales_from_keypoints with the
    points' noise covariance on take_off_model, then scale_model by height and mass)."""
    from takeoff.kinematics.filtering import point_noise_covariance
    from takeoff.model import load_model
    from takeoff.model.scaling import scale_model, segment_scales_from_keypoints
    from takeoff.pipeline.process import take_off_model

    trc, names, pts = _athlete_trc(tmp_path)
    out = tmp_path / "athlete.json"
    assert main(["model", "scale", "default", "--height-m", "1.78", "--mass-kg", "63", "--trc", str(trc),
                 "--json", "--out", str(out)]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["skeleton"] == "blazepose" and info["noise_corrected"]
    assert info["measured_segments"]["femur_r"] == pytest.approx(1.06, abs=0.01)
    base = take_off_model(names)
    seg = segment_scales_from_keypoints(base, pts, names, "blazepose", noise_cov=point_noise_covariance(pts, 100.0))
    ref = scale_model(base, height_m=1.78, mass_kg=63, segment_scales=seg)
    got = load_model(out)
    np.testing.assert_array_equal(got.locked, ref.locked)
    for a, b in zip(got.document["bodies"], ref.document["bodies"]):
        assert a["mass"] == pytest.approx(b["mass"], rel=1e-6)
        np.testing.assert_allclose(a["com"], b["com"], atol=1e-6)
    for k, v in ref.document["provenance"]["scaling"]["segment_scales"].items():
        np.testing.assert_allclose(got.document["provenance"]["scaling"]["segment_scales"][k], v, atol=1e-6)
    # the scaled model is taken by ik as --model; the shipped one gets a note after the result
    assert main(["ik", "--model", str(out), "--markers", str(trc), "--out", str(tmp_path / "q.mot"), "--quiet"]) == 0
    got = capsys.readouterr()
    assert "mean marker RMSE" in got.out and "note:" not in got.err
    assert main(["ik", "--model", "default", "--markers", str(trc), "--out", str(tmp_path / "q0.mot"),
                 "--quiet"]) == 0
    assert "takeoff ik: note: --model default is the shipped model, unscaled" in capsys.readouterr().err


def test_model_scale_refuses_a_trc_without_keypoints(tmp_path, capsys):
    from takeoff.opensim_files import write_trc

    trc = write_trc(tmp_path / "lab.trc", np.arange(20) / 100.0, ["RASI", "LASI"],
                    np.random.default_rng(0).normal(0, 0.1, (20, 2, 3)))
    assert main(["model", "scale", "--height-m", "1.8", "--mass-kg", "62", "--trc", str(trc),
                 "--out", str(tmp_path / "a.json")]) == 1
    assert "lab.trc: no keypoint set of the model" in capsys.readouterr().err


# ------------------------------------------------------------------------------------------------- calibrate
def _portrait_files(tmp_path, n_cams=2):
    """Control points and their images in portrait 1080x1920 cameras (v up to ~1700 px)."""
    from calibration.camera import synthetic_camera

    rng = np.random.default_rng(1)
    grid = np.array(np.meshgrid(np.linspace(-0.6, 0.6, 3), np.linspace(0.0, 2.4, 4), [-0.3, 0.3])).reshape(3, -1).T
    frame = {f"p{i:02d}": p + rng.normal(0, 0.02, 3) for i, p in enumerate(grid)}
    (tmp_path / "frame.csv").write_text("name,x,y,z\n" + "".join(f"{k},{v[0]},{v[1]},{v[2]}\n"
                                                                for k, v in frame.items()))
    args = ["calibrate", "--frame", str(tmp_path / "frame.csv"), "--out", str(tmp_path / "c.toml"), "--points"]
    for i, a in enumerate(np.deg2rad([-25, 30, 70][:n_cams])):
        cam = synthetic_camera(f"cam{i}", 5 * np.array([np.sin(a), 0.25, np.cos(a)]), [0, 1.2, 0], 1500,
                               image_size=(1080, 1920))
        uv = {k: cam.project(v) + rng.normal(0, 0.3 + 0.4 * i, 2) for k, v in frame.items()}
        assert all(0 < p[0] < 1080 and 0 < p[1] < 1920 for p in uv.values())
        assert max(p[1] for p in uv.values()) > 1080        # beyond a landscape image
        (tmp_path / f"cam{i}.csv").write_text("name,u,v\n" + "".join(f"{k},{p[0]},{p[1]}\n" for k, p in uv.items()))
        args.append(f"cam{i}={tmp_path / f'cam{i}.csv'}")
    return args


def test_calibrate_refuses_points_outside_the_assumed_landscape_image(tmp_path, capsys):
    from calibration import load_cameras

    args = _portrait_files(tmp_path)
    assert main(args) == 1
    err = capsys.readouterr().err
    assert "cam0: " in err and "lie outside the 1920x1080 px image (the image size assumed" in err
    assert "A portrait camera? give --image-size cam0=1080x1920" in err
    assert not (tmp_path / "c.toml").exists()
    assert main(args + ["--image-size", "1080x1920"]) == 0
    out = capsys.readouterr().out
    assert all(c.image_size == (1080, 1920) for c in load_cameras(tmp_path / "c.toml").values())
    # per-camera lines carry per-camera figures; the joint 3D figure is printed once
    lines = [ln for ln in out.splitlines() if ln.startswith("cam")]
    assert len(lines) == 2 and all("1080x1920 px (--image-size)" in ln for ln in lines)
    loo = [ln.split("leave-one-out RMS ")[1] for ln in lines]
    assert loo[0] != loo[1] and "3D" not in " ".join(lines)
    assert out.count("leave-one-out 3D RMS") == 1 and "all cameras: leave-one-out 3D RMS" in out
    # a wrong explicit size is refused too, naming the camera
    assert main(args + ["--image-size", "cam1=1080x1000", "cam0=1080x1920"]) == 1
    assert "camera cam1: " in capsys.readouterr().err


def test_calibrate_reads_the_image_size_from_media(tmp_path, capsys):
    import cv2

    from calibration import load_cameras

    args = _portrait_files(tmp_path)
    for i in range(2):
        cv2.imwrite(str(tmp_path / f"cam{i}.png"), np.zeros((1920, 1080, 3), np.uint8))
    assert main(args + ["--media", f"cam0={tmp_path / 'cam0.png'}", f"cam1={tmp_path / 'cam1.png'}", "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["cameras"]["cam0"]["image_size"] == [1080, 1920]
    assert report["cameras"]["cam1"]["image_size_from"].startswith("--media")
    assert report["loo_3d_rms_m"] is not None and report["loo_3d_points"] == 24
    assert load_cameras(tmp_path / "c.toml")["cam1"].image_size == (1080, 1920)
    assert main(args + ["--media", f"cam0={tmp_path / 'cam0.png'}", "--image-size", "cam0=1920x1080"]) == 1
    assert "--image-size 1920x1080 but its --media is 1080x1920" in capsys.readouterr().err
    assert main(args + ["--media", f"cam9={tmp_path / 'cam0.png'}"]) == 1
    assert "no camera 'cam9'" in capsys.readouterr().err


def test_calibrate_says_when_it_assumes_the_image_size(tmp_path, capsys):
    from calibration.camera import synthetic_camera

    args = _portrait_files(tmp_path)
    # landscape points: inside 1920x1080, accepted with a note on stderr
    frame = {ln.split(",")[0]: np.array(ln.split(",")[1:], float)
             for ln in (tmp_path / "frame.csv").read_text().splitlines()[1:]}
    for i, a in enumerate(np.deg2rad([-25, 30])):
        cam = synthetic_camera(f"cam{i}", 5 * np.array([np.sin(a), 0.25, np.cos(a)]), [0, 1.2, 0], 700)
        (tmp_path / f"cam{i}.csv").write_text("name,u,v\n" + "".join(
            f"{k},{p[0]},{p[1]}\n" for k, p in ((k, cam.project(v)) for k, v in frame.items())))
    assert main(args) == 0
    assert "note: image size 1920x1080 assumed for cam0, cam1" in capsys.readouterr().err


# -------------------------------------------------------------------------------------------------- validate
def test_validate_removes_its_temporary_folder(tmp_path, monkeypatch):
    import takeoff.pipeline.run as run_mod
    import takeoff.synthetic.session as syn
    from takeoff.pipeline.validate import validate

    seen = []

    def fake_session(folder, **kwargs):
        Path(folder).mkdir(parents=True)
        (Path(folder) / "session.toml").write_text("")
        seen.append(Path(folder).parent)
        return Path(folder)

    monkeypatch.setattr(syn, "write_synthetic_session", fake_session)
    monkeypatch.setattr(run_mod, "run_session", lambda *a, **k: {"rows": []})
    report = validate()
    assert report["out"] is None and seen and not seen[-1].exists()
    kept = validate(out=tmp_path / "keep")
    assert kept["out"] == str(tmp_path / "keep") and (tmp_path / "keep" / "session").is_dir()

    def boom(*a, **k):
        raise RuntimeError("stage failed")

    monkeypatch.setattr(run_mod, "run_session", boom)
    with pytest.raises(RuntimeError):
        validate()
    assert not seen[-1].exists()            # removed after an error too


# ------------------------------------------------------------------------------------------------------ sync
def _still_heels(fps=60.0, n=30):
    """Two cameras whose heels stay behind the table edge (x < 0: a clip without a take-off)."""
    from takeoff.keypoints import HALPE26, KeypointSeries

    out = {}
    for cam in ("camA", "camB"):
        data = np.full((n, len(HALPE26), 3), np.nan)
        data[..., 2] = 0.0
        for h in ("left_heel", "right_heel"):
            data[:, HALPE26.index(h)] = [100.0, 500.0, 0.9]
        out[cam] = KeypointSeries(cam, HALPE26, data, fps)
    return out


def test_event_sync_refusal_says_what_to_set():
    from takeoff.sync import synchronise

    edges = {c: ((400.0, 0.0), (400.0, 1000.0), (1.0, 0.0)) for c in ("camA", "camB")}
    with pytest.raises(InputError) as err:
        synchronise(_still_heels(), "event", edges=edges)
    msg = err.value.message
    assert "never cross the table edge" in msg and "give the release frame by hand" not in msg
    assert 'sync = "xcorr"' in msg and 'sync = "fixed" with offsets' in msg
    assert "release_frame sets the release for the dynamics only" in msg
    with pytest.raises(InputError) as err:
        synchronise(_still_heels(), "event", edges=edges, advice="cli")
    assert "--method xcorr" in err.value.message and "--event CAM=FRAME" in err.value.message
    with pytest.raises(InputError, match='sync = "xcorr"'):
        synchronise(_still_heels(), "event")                 # no calibration, no frames


def test_cli_sync_default_method_is_said_and_follows_the_options(tmp_path, capsys):
    from takeoff.keypoints import write_keypoints_csv

    kp = tmp_path / "kp"
    for cam, s in _still_heels().items():
        s.data[:, :, 0] += np.sin(np.arange(30) / 3.0)[:, None] * 20       # some motion to correlate
        s.data[:, :, 1] += np.cos(np.arange(30) / 4.0)[:, None] * 30
        write_keypoints_csv(kp / f"{cam}.csv", s)
    assert main(["sync", "--keypoints", str(kp)]) == 0
    assert "method xcorr (the default without --method)" in capsys.readouterr().out
    assert main(["sync", "--keypoints", str(kp), "--offset", "camB=2", "--json"]) == 0
    res = json.loads(capsys.readouterr().out)
    assert res["method"] == "fixed" and res["offsets_frames"]["camB"] == 2.0       # was silently xcorr
    assert main(["sync", "--keypoints", str(kp), "--event", "camA=3", "--event", "camB=5.5", "--json"]) == 0
    res = json.loads(capsys.readouterr().out)
    assert res["method"] == "event" and res["offsets_frames"]["camB"] == 2.5
    assert main(["sync", "--keypoints", str(kp), "--method", "xcorr", "--event", "camA=3"]) == 1
    assert "--event is for --method event" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["sync", "--help"])
    assert "else xcorr" in " ".join(capsys.readouterr().out.split())


# --------------------------------------------------------------------------------------------------- run.log
def test_run_log_has_no_traceback_for_an_expected_refusal(tmp_path):
    from types import SimpleNamespace

    from takeoff.pipeline.executor import StageError, _call
    from takeoff.pipeline.run import _log

    def refused(_):
        try:
            raise InputError("the heels never cross the table edge", "cam1.csv")
        except InputError as exc:
            raise StageError("sync", str(exc)) from exc

    def bug(_):
        try:
            raise ZeroDivisionError("division by zero")
        except ZeroDivisionError as exc:
            raise StageError("ik", f"{type(exc).__name__}: {exc}") from exc

    a, b = _call("A01_J1", refused, None), _call("B02_J1", bug, None)
    c = _call("C03_J1", lambda _: (_ for _ in ()).throw(InputError("bad session")), None)
    assert a.detail is None and c.detail is None and "Traceback" in b.detail
    direct = _call("D04_J1", lambda _: (_ for _ in ()).throw(StageError("sync", "release_frame outside")), None)
    assert direct.detail is None
    session = SimpleNamespace(name="s", folder=tmp_path)
    _log(tmp_path, session, [a, b], [{}, {}], 1.0)
    log = (tmp_path / "run.log").read_text()
    a_part, b_part = log.split("== B02_J1")
    assert "cam1.csv: the heels never cross" in a_part and "Traceback" not in a_part
    assert "no traceback" in a_part and "Traceback" in b_part and "ZeroDivisionError" in b_part


# ----------------------------------------------------------------------------------------- pose, keypoints
def test_missing_pose_weights_name_both_files(tmp_path, monkeypatch):
    from takeoff.pose.weights import MODES, onnx_name, resolve_models

    monkeypatch.setenv("TAKEOFF_POSE_MODEL_DIR", str(tmp_path))
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    det, pose = (onnx_name(MODES["balanced"][k]) for k in ("det", "pose"))
    with pytest.raises(ModelError) as err:
        resolve_models("balanced", download=False)
    msg = err.value.message
    assert f"person detector file {det} not found" in msg and f"pose model file {pose} not found" in msg
    assert MODES["balanced"]["det"] in msg and MODES["balanced"]["pose"] in msg and "needs both files" in msg
    (tmp_path / pose).write_bytes(b"x")                      # the pose model alone is not enough
    with pytest.raises(ModelError) as err:
        resolve_models("balanced", download=False)
    assert f"person detector file {det} not found" in err.value.message
    assert f"pose model file {pose} not found" not in err.value.message
    (tmp_path / det).write_bytes(b"x")
    assert resolve_models("balanced", download=False) == (tmp_path / det, tmp_path / pose)


def test_skeleton_mismatch_suggests_the_skeleton_that_fits(pose2sim_demo):
    from takeoff.keypoints import load_keypoints, skeleton_mismatch

    with pytest.raises(InputError) as err:
        load_keypoints(pose2sim_demo / "keypoints_blazepose", "halpe26")
    assert "halpe26 has 26 keypoints, the files have 33" in err.value.message
    assert 'set skeleton = "blazepose"' in err.value.message and "--skeleton blazepose" in err.value.message
    assert "which no known skeleton has" in skeleton_mismatch("coco17", 21)


def test_validate_films_the_flight_it_is_asked_for(tmp_path, monkeypatch, capsys):
    """``--flight-s``: the synthetic clips film that many seconds after release (the spec's flight_time); out of
    0.05-0.5 s it is refused."""
    import takeoff.pipeline.run as run_mod
    import takeoff.synthetic.session as syn

    specs = []

    def fake_session(folder, **kwargs):
        specs.append(kwargs["spec"])
        Path(folder).mkdir(parents=True)
        return Path(folder)

    monkeypatch.setattr(syn, "write_synthetic_session", fake_session)
    monkeypatch.setattr(run_mod, "run_session", lambda *a, **k: {"rows": []})
    assert main(["validate", "--flight-s", "0.2", "--json"]) == 0
    assert specs[-1].flight_time == 0.2 and json.loads(capsys.readouterr().out)["flight_s"] == 0.2
    assert main(["validate"]) == 0
    assert specs[-1].flight_time == 0.10
    with pytest.raises(SystemExit):
        main(["validate", "--flight-s", "0.01"])
    assert "must be 0.05-0.5 s" in capsys.readouterr().err
