"""Session files, the stage cache and the jump executor."""
from __future__ import annotations

import os
import textwrap

import numpy as np
import pytest

from takeoff.errors import InputError
from takeoff.pipeline.cache import StageCache, digest
from takeoff.pipeline.executor import StageError, run_jobs
from takeoff.pipeline.session import check_jump_inputs, load_session, write_template


def _video(path, n=5, fps=120):
    """A few small frames, a video OpenCV reads (the session's checks open each one)."""
    import cv2

    w = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), fps, (64, 48))
    for _ in range(n):
        w.write(np.zeros((48, 64, 3), np.uint8))
    w.release()


def _session(tmp_path, extra_athlete="", hill=None, cameras='names = ["cam1", "cam2"]\nfps = 120'):
    (tmp_path / "calibration").mkdir(exist_ok=True)
    (tmp_path / "calibration" / "cameras.toml").write_text("")
    (tmp_path / "videos").mkdir(exist_ok=True)
    for cam in ("cam1", "cam2"):
        _video(tmp_path / "videos" / f"A01_J1_{cam}.mp4")
    hill = hill or "table_inclination_deg = 11\nair_density_kg_m3 = 1.1"
    (tmp_path / "session.toml").write_text(textwrap.dedent(f"""
        [session]
        name = "t"
        [hill]
        {hill}
        [cameras]
        {cameras}
        calibration = "calibration/cameras.toml"
        [[athletes]]
        id = "A01"
        height_m = 1.74
        mass_kg = 58
        {extra_athlete}
        """))
    return tmp_path


def test_template_loads_after_filling(tmp_path):
    write_template(tmp_path)
    with pytest.raises(InputError, match="already exists"):
        write_template(tmp_path)
    # the template names calibration/cameras.toml: the error says which file is missing
    with pytest.raises(InputError, match="cameras.toml"):
        load_session(tmp_path)


def test_rule_finds_jumps_and_checks_inputs(tmp_path):
    s = load_session(_session(tmp_path))
    assert [j.key for j in s.jumps] == ["A01_J1"]
    assert set(s.jumps[0].videos) == {"cam1", "cam2"}
    assert s.hill.table_inclination_rad == pytest.approx(np.radians(11))
    check_jump_inputs(s, s.jumps[0])
    os.remove(tmp_path / "videos" / "A01_J1_cam2.mp4")
    s = load_session(tmp_path)
    with pytest.raises(InputError, match="cam2"):
        check_jump_inputs(s, s.jumps[0])


def test_bad_sessions_name_file_and_fix(tmp_path):
    with pytest.raises(InputError, match="takeoff init"):
        load_session(tmp_path)
    _session(tmp_path, cameras='names = ["cam1"]\nfps = 120')
    with pytest.raises(InputError, match="two or more"):
        load_session(tmp_path)
    _session(tmp_path, hill="table_inclination_deg = 11")
    with pytest.raises(InputError, match="air_density"):
        load_session(tmp_path)
    _session(tmp_path, extra_athlete='[[athletes]]\nid = "B02"\nheight_m = 1.8')
    with pytest.raises(InputError, match="B02 needs height_m and mass_kg"):
        load_session(tmp_path)
    _video(tmp_path / "videos" / "Z9_J1_cam1.mp4")
    _session(tmp_path)
    with pytest.raises(InputError, match="'Z9' is not in"):
        load_session(tmp_path)


def test_cache_recomputes_only_on_change(tmp_path):
    calls = []
    cache = StageCache(tmp_path)
    f = lambda: calls.append(1) or np.arange(3)  # noqa: E731
    a = np.ones(4)
    cache.run("s", (a, {"cutoff": 6}), f)
    cache.run("s", (a, {"cutoff": 6}), f)
    assert len(calls) == 1
    cache.run("s", (a, {"cutoff": 7}), f)
    assert len(calls) == 2
    StageCache(tmp_path, force=True).run("s", (a, {"cutoff": 6}), f)
    assert len(calls) == 3
    assert digest(np.zeros(2)) != digest(np.zeros(3))


def _job(x):
    if x == 2:
        raise StageError("triangulation", "camera cam9 missing")
    if x == 3:
        raise ValueError("boom")
    return x * 10


def test_one_failing_jump_does_not_stop_the_others():
    out = run_jobs([(f"j{i}", i) for i in range(4)], _job, n_jobs=1)
    assert [o.ok for o in out] == [True, True, False, False]
    assert out[2].stage == "triangulation" and "cam9" in out[2].error
    assert out[3].stage == "unknown" and "boom" in out[3].error
    par = run_jobs([(f"j{i}", i) for i in range(4)], _job, n_jobs=2)
    assert [o.value for o in par] == [0, 10, None, None]


def test_dask_local_cluster():
    pytest.importorskip("dask.distributed")
    out = run_jobs([("a", 1), ("b", 2)], _job, n_jobs=1, executor="dask")
    assert out[0].value == 10 and out[1].stage == "triangulation"


@pytest.mark.parametrize("n_cameras, nudge_deg, flagged", [(3, 0.0, False), (3, 0.2, True), (2, 0.5, None)])
def test_calibration_check_flags_a_camera_moved_since_calibration(tmp_path, n_cameras, nudge_deg, flagged):
    """The synthetic session with every camera turned after the calibration frame was filmed: with 3 cameras the
    check flags 0.2 deg (measured: the error would fall 3.04 -> 1.42 px) and not the calibrated rig (1.43 ->
    1.40 px); with 2 cameras it does not run."""
    from takeoff.pipeline.process import stage_calibration_check, stage_cameras, stage_keypoints, stage_sync
    from takeoff.synthetic.render import RenderSetup
    from takeoff.synthetic.session import DEMO_ATHLETES, write_synthetic_session

    folder = write_synthetic_session(tmp_path / "s", athletes=DEMO_ATHLETES[:1], jumps_per_athlete=1,
                                     setup=RenderSetup(n_cameras=n_cameras, camera_nudge_deg=nudge_deg))
    session = load_session(folder)
    jump = session.jumps[0]
    cache = StageCache(tmp_path / "cache")
    series = stage_keypoints(session, jump, cache)
    cameras, _ = stage_cameras(session, cache)
    synced, _ = stage_sync(session, jump, series, cameras)
    check = stage_calibration_check(session, synced, cameras)
    if flagged is None:
        assert check is None
        return
    assert check["flagged"] is flagged
    if flagged:
        assert check["fall"] > 0.3 and "check that no camera moved" in check["message"]
    else:
        assert check["fall"] < 0.05 and "message" not in check
