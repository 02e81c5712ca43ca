"""The whole chain on a synthetic take-off with ground truth, and bad sessions that stop one jump only."""
from __future__ import annotations

import json
import os
import re
import time

import numpy as np
import pandas as pd
import pytest

from takeoff.errors import InputError
from takeoff.pipeline.run import run_session
from takeoff.pipeline.session import load_session
from takeoff.pipeline.validate import validate
from takeoff.synthetic.render import RenderSetup
from takeoff.synthetic.session import DEMO_ATHLETES, write_synthetic_session


@pytest.fixture(scope="module")
def validation(tmp_path_factory):
    out = tmp_path_factory.mktemp("validate")
    return validate(noise_px=2.0, n_cameras=2, out=out, jumps=1)


def test_validation_errors_stay_at_their_measured_level(validation):
    """The issue's targets (2 cameras, 2 px): GRF <= 10 % BW RMS (measured 4.1 %) and joint angles <= 3 deg
    (measured 2.53 deg); moments, activations and the CoP guarded near their measured level (0.31 N·m/kg, 0.076,
    29 mm)."""
    (key, e), = validation["jumps"].items()
    assert "error" not in e, e
    assert e["grf_pct_bw"] <= 10.0, e
    assert e["joint_angles_deg"] <= 3.0, e
    assert e["joint_moments_nm_per_kg"] < 0.6, e
    assert e["activations_rms"] < 0.2, e
    # in the air (12 frames after release) the moments are less reliable: 0.71 N·m/kg RMS against the truth's 1.14
    # (0.81 with the flight's frames low-passed apart from the push: the guard is that they are not)
    assert e["joint_moments_flight_nm_per_kg"] < 0.76 < 1.0 < e["joint_moments_flight_truth_rms_nm_per_kg"], e
    assert e["cop_mm"] < 50.0, e
    assert abs(e["peak_grf_normal_error_bw"]) < 0.25, e           # measured -0.002 BW of 2.1
    assert e["points_3d_mm"] < 60.0
    assert e["aero_force_n"] < 15.0
    assert abs(e["release_frame_error"]) <= 1
    # the take-off velocity of the CoM at release: normal to the table -0.026 m/s of 1.99, angle -0.06 deg, speed
    # -0.017 m/s
    assert abs(e["takeoff_velocity_normal_error_m_s"]) < 0.15
    assert abs(e["takeoff_angle_error_deg"]) < 0.5
    assert abs(e["takeoff_speed_error_m_s"]) < 0.3
    # the forward angular momentum about the CoM (kg·m²/s): on the table RMS 0.35, at take-off -0.06 of 5.1 (-0.36
    # when the flight's frames were low-passed apart from the push: the guard is that they are not)
    assert e["angular_momentum_kgm2_s"] < 2.0
    assert abs(e["takeoff_angular_momentum_error_kgm2_s"]) < 0.25
    # the knee at release (measured +3.0 deg) and the push's duration (+0.033 s); the peak knee extension velocity
    # 7 % low (-16 to +9 % over 18 jumps), from the posture of the smoothed IK. Taken from the kinematics low-passed
    # for the dynamics it read 20 % low (11-29 %): the truth's knee extends fastest, ~900 deg/s, at the edge, and the
    # 4-6 Hz low-pass rounds that peak off. A guard that the figures do not go back to that motion
    assert abs(e["release_knee_angle_error_deg"]) < 8.0
    assert abs(e["push_duration_error_s"]) < 0.08
    assert abs(e["peak_knee_velocity_error_pct"]) < 12.0


def test_no_joint_moment_or_reserve_spikes_around_the_release(validation):
    """Around the release the low-pass and the splines run on the contact and the flight apart. One spline
    across that break rang: lumbar moments of +-17 000 N·m and reserves of 16 000 N·m in the frames next to the
    release (now ~800 N·m and ~40 N·m at most). No coordinate's moment may exceed 20 N·m/kg, no reserve 150 N·m."""
    from pathlib import Path

    from takeoff.outputs import load_result

    res = load_result(Path(validation["out"]) / "results" / "jumps" / "A01_J1.result.npz")
    mass = DEMO_ATHLETES[0].mass_kg
    assert np.nanmax(np.abs(res.joint_moments.values)) / mass < 20.0
    assert np.nanmax(np.abs(res.reserves.values)) < 150.0
    # the coupled spine: the report plots the whole lumbar curve (7.14 x L5-S1 in the default model)
    assert res.settings["lumbar_flexion_gain"] == pytest.approx(7.1429, abs=1e-3)


def test_outputs_of_a_run(validation):
    from pathlib import Path

    out = Path(validation["out"]) / "results"
    jump = out / "jumps"
    for suffix in (".mcap", ".csv", ".trc", "_ik.mot", "_id.sto", "_generalized_forces.sto", "_grf.mot",
                   ".result.npz", "_model.json", "_model.osim", "_external_loads.mot", "_external_loads.xml"):
        assert (jump / f"A01_J1{suffix}").is_file(), suffix
    # _id.sto: the joint moments of the CSV (OpenSim ID's convention); _generalized_forces.sto: what SO balances,
    # which differs for the lumbar coordinate that drives the whole spine
    from takeoff.opensim_files import read_storage

    csv = pd.read_csv(jump / "A01_J1.csv")
    jm, gf = read_storage(jump / "A01_J1_id.sto"), read_storage(jump / "A01_J1_generalized_forces.sto")
    for name in ("knee_angle_r_moment", "L5_S1_Flex_Ext_moment"):
        assert np.allclose(jm.column(name), csv[f"{name}_Nm"], rtol=1e-5, atol=1e-4), name
    lumbar = np.abs(gf.column("L5_S1_Flex_Ext_moment")).max() / np.abs(jm.column("L5_S1_Flex_Ext_moment")).max()
    assert lumbar > 2.0
    header = (jump / "A01_J1_ik.mot").read_text().split("endheader")[0]
    assert "frame=table" in header and "gravity=1.78712 -9.64244 0" in header   # the demo's 10.5 deg table
    from takeoff.kinematics.motion import read_motion
    from takeoff.model import load_model

    model = load_model(jump / "A01_J1_model.json")      # the scaled model reads the motion it was fitted with
    t, q = read_motion(jump / "A01_J1_ik.mot", model)
    assert q.shape == (len(t), model.n_coordinates) and np.isfinite(q).all()
    assert (out / "athletes" / "A01_report.pdf").stat().st_size > 10_000
    assert (out / "session_summary.csv").is_file() and (out / "run.log").is_file()
    rows = json.loads((out / "session_summary.json").read_text())
    assert rows[0]["status"] == "ok"
    # cam2's frame f shows the instant (f + 0.37) / fps (RenderSetup.offsets_frames): read 0.37 frames earlier
    ref, cam2 = rows[0]["sync_offsets_frames"].split()
    assert ref == "cam1:+0.00" and cam2.startswith("cam2:") and float(cam2[5:]) == pytest.approx(-0.37, abs=0.05)


@pytest.fixture(scope="module")
def small_session(tmp_path_factory):
    folder = tmp_path_factory.mktemp("bad") / "session"
    write_synthetic_session(folder, athletes=DEMO_ATHLETES, jumps_per_athlete=1, setup=RenderSetup(n_cameras=2),
                            truth=False)
    return folder


def test_a_failing_jump_does_not_stop_the_others(small_session, tmp_path):
    # break B02's keypoints of cam2: its jump fails in the keypoints stage, A01's still runs
    bad = small_session / "keypoints" / "B02_J1" / "cam2.csv"
    text = bad.read_text()
    bad.write_text(text.replace("frame,keypoint", "frame,kp"))
    try:
        r = run_session(small_session, tmp_path / "out", images=False, quiet=True)
    finally:
        bad.write_text(text)
    status = {row["athlete"]: row["status"] for row in r["rows"]}
    assert status["A01"] == "ok"
    assert status["B02"].startswith("failed: keypoints")
    log = (tmp_path / "out" / "run.log").read_text()
    assert "B02_J1: FAILED in stage keypoints" in log and "cam2.csv" in log


def test_a_rerun_of_one_athlete_keeps_the_others_and_drops_stale_files(small_session, tmp_path):
    """``--only B02`` after a full run: the session summary keeps A01's row, run.log keeps the first run; a
    jump that now fails loses the earlier run's outputs; a killed write's temporary file is removed."""
    out = tmp_path / "out"
    first = run_session(small_session, out, images=False, quiet=True)
    assert [r["status"] for r in first["rows"]] == ["ok", "ok"]
    jumps = out / "jumps"
    assert (jumps / "B02_J1.mcap").is_file() and (jumps / "B02_J1_ik.mot").is_file()
    killed = jumps / ".A01_J1.result.npz.6zy2xl5b.tmp.npz"
    killed.write_bytes(b"partial")
    os.utime(killed, (time.time() - 7200, time.time() - 7200))      # two hours old: no running write's
    running = jumps / ".A01_J1.csv.k3j9x0qa.tmp.csv"                   # a concurrent run's, just begun
    running.write_bytes(b"partial")
    bad = small_session / "keypoints" / "B02_J1" / "cam2.csv"
    text = bad.read_text()
    bad.write_text(text.replace("frame,keypoint", "frame,kp"))
    try:
        again = run_session(small_session, out, images=False, quiet=True, only="B02")
    finally:
        bad.write_text(text)
    assert again["rows"][0]["status"].startswith("failed: keypoints")
    assert "output files of an earlier run" in again["rows"][0]["error"]
    assert not any(jumps.glob("B02_J1*")) and (jumps / "A01_J1.mcap").is_file()
    assert not killed.exists() and running.exists()
    rows = json.loads((out / "session_summary.json").read_text())
    assert [(r["athlete"], r["status"][:6]) for r in rows] == [("A01", "ok"), ("B02", "failed")]
    summary = pd.read_csv(out / "session_summary.csv")
    assert list(summary["athlete"]) == ["A01", "B02"]
    log = (out / "run.log").read_text()
    assert log.count("takeoff run of session") == 2 and "A01_J1: ok" in log and "B02_J1: FAILED" in log


def test_bad_sessions_name_the_file_and_the_fix(small_session, tmp_path):
    import shutil

    s = tmp_path / "s"
    shutil.copytree(small_session, s)
    toml = (s / "session.toml").read_text()
    (s / "session.toml").write_text(toml.replace('names = ["cam1", "cam2"]', 'names = ["cam1", "cam2", "cam7"]'))
    with pytest.raises(InputError, match=re.escape("calibration_points lacks cameras ['cam7']")):
        load_session(s)
    (s / "session.toml").write_text(re.sub(r"mass_kg = [0-9.]+\n", "", toml, count=1))
    with pytest.raises(InputError, match="needs height_m and mass_kg"):
        load_session(s)
    (s / "session.toml").write_text(toml)
    (s / "calibration" / "cam2_points.csv").unlink()
    with pytest.raises(InputError, match="cam2_points.csv"):
        load_session(s)


def test_a_rerun_uses_the_cache_and_gives_the_same_result(small_session, tmp_path, capsys):
    """Every cached stage must survive a round trip through the cache (a Pinocchio model does not pickle), and
    the progress lines say which stages came from it."""
    from takeoff.outputs import load_result
    from takeoff.pipeline.process import JumpJob, process_jump

    first = process_jump(JumpJob(str(small_session), "A01_J1", str(tmp_path), images=False))
    assert "(from the cache)" not in capsys.readouterr().err
    again = process_jump(JumpJob(str(small_session), "A01_J1", str(tmp_path), images=False))
    err = capsys.readouterr().err
    for stage in ("keypoints", "calibration", "triangulation", "scaling + inverse kinematics", "static optimisation"):
        assert re.search(rf"\] {re.escape(stage)} done in [0-9.]+ s \(from the cache\)", err), stage
    assert not re.search(r"\] GRF \+ inverse dynamics done in [0-9.]+ s \(from the cache\)", err)
    assert again["stage_seconds"]["scaling + inverse kinematics"] < first["stage_seconds"]["scaling + inverse kinematics"]
    a, b = load_result(first["result"]), load_result(again["result"])
    np.testing.assert_allclose(a.coordinates.values, b.coordinates.values)
    np.testing.assert_allclose(a.grf["right"].force, b.grf["right"].force)


OSIM_PROBE = """
import json, sys
import opensim as osim
model, mot, rows = osim.Model(sys.argv[1]), osim.TimeSeriesTable(sys.argv[2]), json.loads(sys.argv[3])
state = model.initSystem()
cs, labels = model.getCoordinateSet(), list(mot.getColumnLabels())
out = {"labels": labels, "coordinates": [cs.get(i).getName() for i in range(cs.getSize())],
       "gravity": [model.getGravity().get(i) for i in range(3)], "bodies": [], "markers": []}
for k in rows:
    row = mot.getRowAtIndex(k)
    for i, name in enumerate(labels):
        cs.get(name).setValue(state, row[i], False)
    model.realizePosition(state)
    bs, ms = model.getBodySet(), model.getMarkerSet()
    p = lambda v: [v.get(0), v.get(1), v.get(2)]
    out["bodies"].append({bs.get(i).getName(): p(bs.get(i).getPositionInGround(state)) for i in range(bs.getSize())})
    out["markers"].append({ms.get(i).getName(): p(ms.get(i).getLocationInGround(state)) for i in range(ms.getSize())})
print("PROBE " + json.dumps(out))
"""


def test_the_osim_model_places_every_body_from_the_ik_mot_and_carries_the_trc_keypoints(validation):
    """OpenSim (in its own process: it cannot share one with casadi) reads the jump's _model.osim and _ik.mot:
    setting each coordinate from the file alone (no assembly) puts every body where takeoff's skeleton has it,
    gravity is the inclined table's, and the .trc's keypoints sit on their markers within the fit's error."""
    import importlib.util
    import subprocess
    import sys
    from pathlib import Path

    import pinocchio as pin

    from takeoff.kinematics.motion import read_motion
    from takeoff.model import load_model
    from takeoff.opensim_files import read_trc

    if importlib.util.find_spec("opensim") is None:
        pytest.skip("opensim is not installed")
    jump = Path(validation["out"]) / "results" / "jumps"
    model = load_model(jump / "A01_J1_model.json")
    t, q = read_motion(jump / "A01_J1_ik.mot", model)
    rows = [0, len(t) // 2, len(t) - 1]
    run = subprocess.run([sys.executable, "-c", OSIM_PROBE, str(jump / "A01_J1_model.osim"),
                          str(jump / "A01_J1_ik.mot"), json.dumps(rows)], capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stderr[-3000:]
    got = json.loads(next(x for x in run.stdout.splitlines() if x.startswith("PROBE "))[6:])
    assert sorted(got["labels"]) == sorted(got["coordinates"])           # the .mot sets every coordinate
    assert got["gravity"] == pytest.approx([1.78712, -9.64244, 0.0], abs=1e-5)
    trc = read_trc(jump / "A01_J1.trc")
    data = model.create_data()
    marker_err = []
    for k, bodies, markers in zip(rows, got["bodies"], got["markers"]):
        pin.framesForwardKinematics(model.pin_model, data, q[k])
        for b in model.body_names:
            assert np.allclose(bodies[b], data.oMf[model.body_frame_id(b)].translation, atol=1e-6), (k, b)
        for j, name in enumerate(trc.names):
            if name in markers and np.isfinite(trc.positions[k, j]).all():
                marker_err.append(np.linalg.norm(np.asarray(markers[name]) - trc.positions[k, j]))
    assert len(marker_err) > 40 and np.sqrt(np.mean(np.square(marker_err))) < 0.06
