"""session.toml's keys, types and ranges, and the jump checks made before the heavy stages of `takeoff process`."""
from __future__ import annotations

import re

import numpy as np
import pytest

from takeoff.errors import InputError
from takeoff.keypoints import HALPE26, KeypointSeries, write_keypoints_csv
from takeoff.pipeline.cache import StageCache
from takeoff.pipeline.input_checks import missing_keypoint_warnings
from takeoff.pipeline.process import stage_keypoints
from takeoff.pipeline.session import TEMPLATE, check_jump_inputs, load_session

N_FRAMES = 8

BASE = """
[session]
name = "t"
[hill]
table_inclination_deg = 10.5
friction = 0.018
air_density_kg_m3 = 1.1
wind_m_s = [0.0, 0.0, 0.0]
[cameras]
names = ["cam1", "cam2"]
fps = 120.0
calibration = "calibration/cameras.toml"
lens_distortion = false
[[athletes]]
id = "A01"
name = "Anna"
height_m = 1.7
mass_kg = 60.0
[jumps]
rule = "{athlete}_{jump}_{camera}.mp4"
[processing]
pose_backend = "import"
skeleton = "halpe26"
sync = "xcorr"
min_confidence = 0.3
max_reprojection_px = 15.0
"""


def _keypoints(path, n=N_FRAMES, missing=()):
    rng = np.random.default_rng(0)
    data = np.dstack([rng.uniform(0, 60, (n, len(HALPE26), 2)), np.full((n, len(HALPE26), 1), 0.9)])
    for name in missing:
        data[:, HALPE26.index(name)] = (np.nan, np.nan, 0.0)
    path.parent.mkdir(parents=True, exist_ok=True)
    write_keypoints_csv(path, KeypointSeries(path.stem, HALPE26, data))


def _video(path, n=N_FRAMES, fps=120.0):
    import cv2

    path.parent.mkdir(parents=True, exist_ok=True)
    w = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), fps, (64, 48))
    for i in range(n):
        w.write(np.full((48, 64, 3), 20 * i % 255, np.uint8))
    w.release()


def _session(tmp_path, toml=BASE, videos=False, keypoints=True):
    """A one-jump session (A01_J1, cameras cam1 and cam2) with keypoints and optionally videos."""
    (tmp_path / "calibration").mkdir(exist_ok=True)
    (tmp_path / "calibration" / "cameras.toml").write_text("")
    for cam in ("cam1", "cam2"):
        if keypoints:
            _keypoints(tmp_path / "keypoints" / "A01_J1" / f"{cam}.csv")
        if videos:
            _video(tmp_path / "videos" / f"A01_J1_{cam}.mp4")
    (tmp_path / "session.toml").write_text(toml)
    return tmp_path


def _edit(old, new, toml=BASE):
    assert old in toml, old
    return toml.replace(old, new, 1)


def test_the_base_session_loads(tmp_path):
    s = load_session(_session(tmp_path))
    assert s.cameras.lens_distortion is False and s.hill.friction == 0.018
    assert s.processing.pose_backend == "import" and s.processing.extra == {}


def test_every_documented_key_of_the_template_works(tmp_path):
    # uncomment every key of the template: each is documented, so each must load
    text = re.sub(r"^# ((\[\[|[a-z_0-9]+ = ).*)$", r"\1", TEMPLATE.read_text(), flags=re.M)
    assert "lens_distortion = true" in text and "release_frame = 212" in text
    for f in ("cameras.toml", "frame.csv", "cam1_points.csv", "cam2_points.csv"):
        (tmp_path / "calibration").mkdir(exist_ok=True)
        (tmp_path / "calibration" / f).write_text("")
    (tmp_path / "session.toml").write_text(text)
    s = load_session(tmp_path)
    assert s.cameras.lens_distortion is True and s.processing.offsets == {"cam2": 0.5}
    assert s.processing.filter_cutoff_hz == 8.0 and s.jumps[0].release_frame == 212
    assert s.hill.air_density_kg_m3 == 1.10 and s.hill.wind_m_s == (0.0, 0.0, 0.0)


def test_free_form_processing_settings_the_stages_read_are_kept(tmp_path):
    toml = BASE + "refine_sync = false\n[processing.pose]\nmode = \"lightweight\"\nmax_people = 3\n"
    s = load_session(_session(tmp_path, toml))
    assert s.processing.extra == {"refine_sync": False, "pose": {"mode": "lightweight", "max_people": 3}}


@pytest.mark.parametrize("old, new, message", [
    # B7: typos and unknown keys, with a suggestion
    ("table_inclination_deg", "table_inclinaton_deg", "unknown key 'table_inclinaton_deg' in [hill]; "
                                                      "did you mean 'table_inclination_deg'?"),
    ("min_confidence = 0.3", "filter_cutof_hz = 4.0", "unknown key 'filter_cutof_hz' in [processing]; "
                                                      "did you mean 'filter_cutoff_hz'?"),
    ("[session]", "[sesion]", "unknown key 'sesion' at the top level; did you mean 'session'?"),
    ('name = "Anna"', 'nmae = "Anna"', "unknown key 'nmae' in [[athletes]] entry 1; did you mean 'name'?"),
    ("min_confidence = 0.3", "refine_sync = 1", "[processing] refine_sync must be true or false"),
    ("[processing]", '[processing.pose]\nmdoe = "balanced"\n[processing]', "unknown key 'mdoe' in [processing.pose]; "
                                                                          "did you mean 'mode'?"),
    ("[processing]", '[processing.pose]\nmax_people = "3"\n[processing]', "[processing.pose] max_people must be a "
                                                                        "whole number"),
    # B7: wrong types and values
    ("lens_distortion = false", 'lens_distortion = "false"', "[cameras] lens_distortion must be true or false "
                                                             "(a TOML boolean, without quotes), found 'false'"),
    ("friction = 0.018", "friction = -0.5", "[hill] friction must be >= 0 and < 1"),
    ("friction = 0.018", "friction = 1.5", "[hill] friction must be >= 0 and < 1"),
    ("mass_kg = 60.0", "mass_kg = 5200.0", "mass_kg = 5200.0 is not a plausible body mass in kilograms"),
    ("mass_kg = 60.0", 'mass_kg = "60"', "[athletes A01] mass_kg must be a number, found '60'"),
    ("fps = 120.0", "fps = 0", "[cameras] fps must be > 0"),
    ("min_confidence = 0.3", "min_confidence = 1.5", "[processing] min_confidence must be in [0, 1], found 1.5"),
    ("max_reprojection_px = 15.0", "max_reprojection_px = -15.0", "[processing] max_reprojection_px must be > 0"),
    ("min_confidence = 0.3", "filter_cutoff_hz = 0", "[processing] filter_cutoff_hz must be > 0"),
    ('pose_backend = "import"', 'pose_backend = "imprt"', "pose_backend must be one of rtmpose, import, found "
                                                          "'imprt'; did you mean 'import'?"),
    ('skeleton = "halpe26"', 'skeleton = "halpe"', "[processing] skeleton: unknown skeleton 'halpe'"),
    # C: what gave Python tracebacks
    ("wind_m_s = [0.0, 0.0, 0.0]", 'wind_m_s = "none"', "[hill] wind_m_s must be 3 numbers [x, y, z]"),
    ("wind_m_s = [0.0, 0.0, 0.0]", "wind_m_s = 2.0", "[hill] wind_m_s must be 3 numbers [x, y, z]"),
    ("wind_m_s = [0.0, 0.0, 0.0]", "wind_m_s = [1.0, 2.0]", "[hill] wind_m_s must be 3 numbers [x, y, z]"),
    ("min_confidence = 0.3", 'min_confidence = "high"', "[processing] min_confidence must be a number, found 'high'"),
    ("min_confidence = 0.3", 'offsets = { cam2 = "half" }', "[processing] offsets.cam2 must be a number"),
    ("min_confidence = 0.3", "offsets = { cam9 = 1.0 }", "offsets names cameras ['cam9'] that [cameras] names lacks"),
    ('calibration = "calibration/cameras.toml"', 'calibration = "calibration/cameras.toml"\n'
     'calibration_points = "calibration/cam1_points.csv"', "[cameras] calibration_points must be a table"),
    ("[[athletes]]", "[athletes]", "write [[athletes]] (double brackets, one block per entry), not [athletes]"),
    ('names = ["cam1", "cam2"]', 'names = "cam1"', "[cameras] names must be a list"),
    ('[session]\nname = "t"', 'session = "t"', "session must be a table [session]"),
])
def test_bad_session_toml_names_the_file_the_key_and_what_was_expected(tmp_path, old, new, message):
    _session(tmp_path, _edit(old, new))
    with pytest.raises(InputError, match=re.escape(message)) as err:
        load_session(tmp_path)
    assert err.value.path == tmp_path / "session.toml"


LISTED = _edit('rule = "{athlete}_{jump}_{camera}.mp4"', """[[jumps.list]]
athlete = "A01"
jump = "J1"
keypoints = { cam1 = "keypoints/A01_J1/cam1.csv", cam2 = "keypoints/A01_J1/cam2.csv" }
release_frame = 3
""")


def test_a_camera_without_its_video_is_warned_of_when_the_others_have_theirs(tmp_path):
    """Keypoints imported for both cameras, the video of one of them missing: a slip (a misnamed file), warned of
    with the camera and its keypoints' file; a keypoints-only jump is not warned about."""
    s = load_session(_session(tmp_path, LISTED))
    assert check_jump_inputs(s, s.jumps[0]) == []
    _session(tmp_path, _edit("keypoints = {", 'videos = { cam1 = "videos/A01_J1_cam1.mp4" }\nkeypoints = {', LISTED),
             videos=True)
    s = load_session(tmp_path)
    warnings = check_jump_inputs(s, s.jumps[0])
    assert len(warnings) == 1 and "no video of camera cam2" in warnings[0], warnings
    assert "keypoints/A01_J1/cam2.csv" in warnings[0]


@pytest.mark.parametrize("old, new, message", [
    ("release_frame = 3", 'release_frame = "abc"', "[[jumps.list]] entry 1: release_frame must be a whole number"),
    ("release_frame = 3", "release_frame = 2.5", "[[jumps.list]] entry 1: release_frame must be a whole number"),
    ("release_frame = 3", "release_frame = -1", "release_frame must be >= 0"),
    ("release_frame = 3", 'release_frame = 3\nrule = "x"', "unknown key 'rule' in [[jumps.list]] entry 1; rule "
                                                           "belongs to [jumps]: write it above the first"),
    ("[[jumps.list]]", "[jumps.list]", "write [[jumps.list]] (double brackets"),
])
def test_bad_jump_list_entries(tmp_path, old, new, message):
    _session(tmp_path, _edit(old, new, LISTED))
    with pytest.raises(InputError, match=re.escape(message)):
        load_session(tmp_path)


def test_release_frame_outside_the_clip_names_session_toml_and_the_frame_count(tmp_path):
    _session(tmp_path, LISTED)
    s = load_session(tmp_path)
    assert s.jumps[0].release_frame == 3
    check_jump_inputs(s, s.jumps[0])
    stage_keypoints(s, s.jumps[0], StageCache(None))
    # keypoints only: found when they are read, before any pose estimation
    _session(tmp_path, _edit("release_frame = 3", "release_frame = 5000", LISTED))
    s = load_session(tmp_path)
    with pytest.raises(InputError, match=r"jump A01_J1: release_frame = 5000 is outside the clip, which has 8 "
                                         r"frames") as err:
        stage_keypoints(s, s.jumps[0], StageCache(None))
    assert err.value.path == tmp_path / "session.toml"
    # with videos: found by check_jump_inputs from the videos' frame counts
    _session(tmp_path, _edit("keypoints = {", 'videos = { cam1 = "videos/A01_J1_cam1.mp4", cam2 = '
                             '"videos/A01_J1_cam2.mp4" }\nkeypoints = {', _edit("release_frame = 3",
                                                                               "release_frame = 8", LISTED)),
             videos=True)
    s = load_session(tmp_path)
    with pytest.raises(InputError, match="release_frame = 8 is outside the clip, which has 8 frames"):
        check_jump_inputs(s, s.jumps[0])


def test_videos_are_optional_with_keypoints_and_checked_when_present(tmp_path):
    s = load_session(_session(tmp_path))
    assert s.jumps[0].videos == {}
    check_jump_inputs(s, s.jumps[0])
    assert set(stage_keypoints(s, s.jumps[0], StageCache(None))) == {"cam1", "cam2"}
    _session(tmp_path, videos=True)
    s = load_session(tmp_path)
    check_jump_inputs(s, s.jumps[0])
    assert stage_keypoints(s, s.jumps[0], StageCache(None))["cam2"].n_frames == N_FRAMES


def test_a_corrupt_video_is_an_error_naming_it(tmp_path):   # B2
    _session(tmp_path, videos=True)
    bad = tmp_path / "videos" / "A01_J1_cam2.mp4"
    bad.write_bytes(np.random.default_rng(1).bytes(3000))
    s = load_session(tmp_path)
    with pytest.raises(InputError, match="OpenCV cannot open this file as a video") as err:
        check_jump_inputs(s, s.jumps[0])
    assert err.value.path == bad


def test_videos_at_different_frame_rates_are_an_error_naming_the_odd_one(tmp_path):   # B1
    _session(tmp_path, videos=True)
    _video(tmp_path / "videos" / "A01_J1_cam2.mp4", fps=60.0)
    s = load_session(tmp_path)
    with pytest.raises(InputError, match=r"run at different frame rates \(cam1: 120 fps, cam2: 60 fps\)") as err:
        check_jump_inputs(s, s.jumps[0])
    assert err.value.path == tmp_path / "videos" / "A01_J1_cam2.mp4"


def test_videos_at_another_rate_than_the_session_are_a_warning(tmp_path):   # B1, high-speed cameras
    """A high-speed camera's file stores its playback rate: session.toml's fps is what the analysis uses."""
    _session(tmp_path, _edit("fps = 120.0", "fps = 240.0"), videos=True)
    s = load_session(tmp_path)
    warnings = check_jump_inputs(s, s.jumps[0])
    assert len(warnings) == 1 and "say 120 fps, session.toml [cameras] fps = 240: the analysis uses 240" in warnings[0]
    # 0.5 % off (119.4 fps against 120) is within the tolerance
    _session(tmp_path, videos=True)
    _video(tmp_path / "videos" / "A01_J1_cam2.mp4", fps=119.4)
    s = load_session(tmp_path)
    assert check_jump_inputs(s, s.jumps[0]) == []


def test_keypoints_with_another_frame_count_than_their_video_is_an_error(tmp_path, capsys):   # B11
    _session(tmp_path, videos=True)
    _keypoints(tmp_path / "keypoints" / "A01_J1" / "cam1.csv", n=4)
    s = load_session(tmp_path)
    with pytest.raises(InputError, match="keypoints have 4 frames but the video A01_J1_cam1.mp4 has 8") as err:
        stage_keypoints(s, s.jumps[0], StageCache(None))
    assert err.value.path == tmp_path / "keypoints" / "A01_J1" / "cam1.csv"
    # a container may count a few frames that do not decode: keypoints up to 3 frames short are a warning
    _keypoints(tmp_path / "keypoints" / "A01_J1" / "cam1.csv", n=6)
    found: list[str] = []
    stage_keypoints(load_session(tmp_path), s.jumps[0], StageCache(None), found)
    assert "6 frames of keypoints, the video A01_J1_cam1.mp4 counts 8" in capsys.readouterr().err
    assert len(found) == 1 and "6 frames of keypoints" in found[0]          # for the jump's summary too


def test_import_backend_without_keypoints_names_the_expected_path(tmp_path):   # D
    _session(tmp_path, videos=True, keypoints=False)
    s = load_session(tmp_path)
    with pytest.raises(InputError, match=re.escape("needs precomputed keypoints of camera 'cam1'; expected "
                                                   "keypoints/A01_J1/cam1.csv or keypoints/A01_J1/cam1_json/")):
        check_jump_inputs(s, s.jumps[0])


def test_a_keypoint_missing_in_every_frame_is_a_warning(tmp_path, capsys):   # B3
    _session(tmp_path)
    kp = tmp_path / "keypoints" / "A01_J1" / "cam2.csv"
    _keypoints(kp, missing=("left_ankle", "right_heel"))
    s = load_session(tmp_path)
    series = stage_keypoints(s, s.jumps[0], StageCache(None))
    assert f"[A01_J1] warning: camera cam2: 2 of 26 keypoints are missing in every frame of {kp}" in \
        capsys.readouterr().err
    (w,) = missing_keypoint_warnings(series)
    assert "left_ankle, right_heel" in w and "cam2" in w


def test_the_demo_session_loads_and_passes_the_checks(tmp_path, capsys):
    from takeoff.synthetic.session import DEMO_ATHLETES, write_synthetic_session

    folder = write_synthetic_session(tmp_path / "demo", athletes=DEMO_ATHLETES[:1], jumps_per_athlete=1,
                                     videos=True, truth=False, name="takeoff demo")
    s = load_session(folder)
    for jump in s.jumps:
        assert set(jump.videos) == set(jump.keypoints) == {"cam1", "cam2"}
        check_jump_inputs(s, jump)
        stage_keypoints(s, jump, StageCache(None))
    assert "warning" not in capsys.readouterr().err



def test_a_key_written_below_a_sub_table_is_told_where_it_belongs(tmp_path):
    _session(tmp_path, BASE + '[processing.pose]\nmode = "balanced"\nrefine_sync = false\n')
    with pytest.raises(InputError, match=re.escape("unknown key 'refine_sync' in [processing.pose]; refine_sync "
                                                   "belongs to [processing]: write it above the first "
                                                   "[processing.pose]")):
        load_session(tmp_path)
