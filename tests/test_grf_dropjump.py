"""GRF from kinematics alone on the real drop jump (../shared DJ1) vs the measured force plates.

Figures (printed by benchmarks/bench_grf_dropjump.py): on OpenSim's IK (DJ1_ik.mot) the takeoff default gives
17.1 % BW vertical RMSE over the whole contact (the best zero-phase linear filter of this kinematics, fitted to the
plates, still gives 13.6 %); takeoff's own chain from the markers (``takeoff ik --cutoff auto`` of DJ1.trc, then
the default estimate) gives 13.5 % (7.8 % after the landing impact), and 10.6 % with ``takeoff id
--distal-motion`` (in contact, the CoM acceleration above the cutoff of the shanks, the feet and each thigh's
share of its knee, from the IK of the unfiltered markers), 9.6 % with both IKs run trunk first (takeoff ik
--arms-after-trunk --shoulder-blade-markers R_Shoulder,L_Shoulder), 8.9 % with --trunk-pitch-crossover 5 in both
as well. On seven other drop jumps, five more of the subject and two of another subject
(benchmarks/bench_grf_dropjump_trials.py; not in ../shared), that last chain gives 9.4-16.2 %: the 10 % target is
reached on one of them.
The asserted bounds guard those figures against regressions.
"""
from __future__ import annotations

import numpy as np
import pytest

from conftest import requires_opensim

WHOLE = (1.45, 2.14)


@pytest.fixture(scope="module")
def dj(dropjump_model, dropjump):
    from takeoff.dynamics import read_grf_mot
    from takeoff.dynamics.filtering import opensim_coordinate_filter
    from takeoff.dynamics.grf_files import resample_loads
    from takeoff.kinematics.motion import read_motion

    time, q = read_motion(dropjump / "DJ1_ik.mot", dropjump_model)
    q_f, qd, qdd = opensim_coordinate_filter(q, time, 12.0)
    t_grf, loads = read_grf_mot(dropjump / "DJ1_grf.mot", "1:calcn_r,2:calcn_l")
    loads = resample_loads(t_grf, loads, time)
    meas = {"right": loads["calcn_r"], "left": loads["calcn_l"]}
    return dropjump_model, time, q, q_f, qd, qdd, meas


def _total_rmse_bw(est, meas, time, model):
    from takeoff.dynamics.grf_validation import grf_rmse

    return np.array(grf_rmse(est.grf, meas, time, WHOLE, model.mass * 9.80665)["total"]["rmse_bw_pct"])


@requires_opensim
def test_default_estimate_vs_plates(dj):
    from takeoff.dynamics import estimate_grf
    from takeoff.dynamics.com_filter import com_consistent_kinematics

    model, time, q, q_f, qd, qdd, meas = dj
    q2, qd2, qdd2, info = com_consistent_kinematics(model, q, q_f, qd, qdd, time, cutoff="auto")
    est = estimate_grf(model, q2, qd2, qdd2, time)
    assert est.converged and max(est.residual_rms.values()) < 1e-3
    x, y, z = _total_rmse_bw(est, meas, time, model)
    print(f"default: RMSE % BW x {x:.1f} y {y:.1f} z {z:.1f}; CoM cutoffs {info.cutoff_hz}")
    assert y < 18.0 and x < 13.0 and z < 8.0
    # the study's iteration on 12 Hz joint angles alone is worse vertically: the CoM filtering is what helps
    plain = estimate_grf(model, q_f, qd, qdd, time)
    assert _total_rmse_bw(plain, meas, time, model)[1] > y + 1.0
    # the net vertical impulse over the contact agrees with the plates within 5 %
    dt = float(np.diff(time).mean())
    w = (time >= WHOLE[0]) & (time <= WHOLE[1] + 1e-9)
    bw = model.mass * 9.80665
    imp_est = np.sum(est.total_force()[w, 1] - bw) * dt
    imp_meas = np.sum((meas["right"].force + meas["left"].force)[w, 1] - bw) * dt
    assert abs(imp_est - imp_meas) < 0.05 * abs(imp_meas)


@requires_opensim
def test_contact_detected_from_kinematics_matches_plates(dj):
    from takeoff.dynamics import detect_contact

    model, time, q, q_f, qd, qdd, meas = dj
    c = detect_contact(model, q_f, time)
    for s, side in enumerate(("right", "left")):
        on = meas[side].force[:, 1] > 20.0
        first = int(np.argmax(on[100:])) + 100       # landing (the box before 1 s is not a plate)
        last = first + int(np.argmin(on[first:])) - 1
        d_on = int(np.argmax(c[100:, s])) + 100
        d_off = d_on + int(np.argmin(c[d_on:, s])) - 1
        assert abs(d_on - first) <= 2 and abs(d_off - last) <= 2, (side, time[[first, last, d_on, d_off]])


@requires_opensim
def test_lstsq_equals_iteration_on_real_data_and_table_variant(dj):
    from takeoff.dynamics import TableFrame, estimate_grf

    model, time, q, q_f, qd, qdd, meas = dj
    it = estimate_grf(model, q_f, qd, qdd, time, method="iterative")
    ls = estimate_grf(model, q_f, qd, qdd, time, method="lstsq")
    for side in ("right", "left"):
        np.testing.assert_allclose(ls.grf[side].force, it.grf[side].force, atol=1e-4)
        np.testing.assert_allclose(ls.grf[side].moment, it.grf[side].moment, atol=1e-4)
    tb = estimate_grf(model, q_f, qd, qdd, time, table=TableFrame(), mu=0.018)
    F = tb.total_force()
    np.testing.assert_allclose(F[:, 1], it.total_force()[:, 1], atol=1e-6)   # same normal balance
    assert np.all(np.abs(F[:, 0]) <= 0.018 * np.abs(F[:, 1]) + 1e-9) and np.all(F[:, 2] == 0)
    assert tb.residual_rms["Fy"] < 1e-3 and tb.residual_rms["Fx"] > 10.0     # the along residual is reported


@requires_opensim
def test_own_chain_from_markers_vs_plates(dj, dropjump, tmp_path):
    """takeoff ik --cutoff auto of the markers, then the default estimate: what a user of the CLI gets."""
    from cli import main as takeoff_main
    from takeoff.dynamics import estimate_grf
    from takeoff.dynamics.com_filter import com_consistent_kinematics
    from takeoff.dynamics.filtering import opensim_coordinate_filter
    from takeoff.kinematics.motion import read_motion
    from takeoff.model import save_model

    model, time_ref, _, _, _, _, meas = dj
    mj = save_model(model, tmp_path / "m.json")
    ik = tmp_path / "DJ1_ik.mot"
    assert takeoff_main(["ik", "--model", str(mj), "--markers", str(dropjump / "DJ1.trc"), "--out", str(ik),
                         "--cutoff", "auto", "--quiet"]) == 0
    time, q = read_motion(ik, model)
    np.testing.assert_allclose(time, time_ref)
    q_f, qd, qdd = opensim_coordinate_filter(q, time, 12.0)
    q2, qd2, qdd2, _ = com_consistent_kinematics(model, q, q_f, qd, qdd, time, cutoff="auto")
    est = estimate_grf(model, q2, qd2, qdd2, time)
    x, y, z = _total_rmse_bw(est, meas, time, model)
    print(f"own chain: RMSE % BW x {x:.1f} y {y:.1f} z {z:.1f}")
    assert y < 14.5 and x < 11.5 and z < 7.5


@requires_opensim
def test_distal_motion_chain_via_cli(dj, dropjump, tmp_path, capsys):
    """takeoff id --estimate-grf --distal-motion (in contact, the CoM acceleration above the cutoff of the shanks,
    the feet and each thigh's share of its knee, from the IK of the unfiltered markers): measured 10.6 % BW
    vertical against 13.5 % without it, X 10.4 against 10.7 % (benchmarks/bench_grf_dropjump.py); with both IKs
    run trunk first (takeoff ik --arms-after-trunk --shoulder-blade-markers R_Shoulder,L_Shoulder) 9.6 %
    vertical, X 11.3, Z 5.5; with --trunk-pitch-crossover 5 as well 8.9 %, X 11.0, Z 5.4; and with
    takeoff id --upper-body-cutoff 1 (the upper body's share of the CoM along X and Z at 1 Hz) X 6.0, Z 3.3, the
    vertical unchanged; with --upper-body-push-cutoff 4 too (its vertical share at 4 Hz in the push) vertical 8.2,
    X and Z unchanged. Bad input: other frames, no estimate, an upper-body cutoff above half the frame rate."""
    import json

    from cli import main as takeoff_main
    from takeoff.model import save_model
    from takeoff.opensim_files import read_storage, write_storage

    model = dj[0]
    mj = save_model(model, tmp_path / "m.json")
    q_auto, q_raw = tmp_path / "q_auto.mot", tmp_path / "q_raw.mot"
    tf_auto, tf_raw = tmp_path / "tf_auto.mot", tmp_path / "tf_raw.mot"
    pb_auto, pb_raw = tmp_path / "pb_auto.mot", tmp_path / "pb_raw.mot"
    trunk_first = ["--arms-after-trunk", "--shoulder-blade-markers", "R_Shoulder,L_Shoulder"]
    pitch_blend = trunk_first + ["--trunk-pitch-crossover", "5"]
    for out, cutoff, opts in ((q_auto, "auto", []), (q_raw, "none", []), (tf_auto, "auto", trunk_first),
                              (tf_raw, "none", trunk_first), (pb_auto, "auto", pitch_blend),
                              (pb_raw, "none", pitch_blend)):
        assert takeoff_main(["ik", "--model", str(mj), "--markers", str(dropjump / "DJ1.trc"), "--out", str(out),
                             "--cutoff", cutoff, "--quiet"] + opts) == 0
    figs = {}
    for label, motion, extra in (("default", q_auto, []), ("distal", q_auto, ["--distal-motion", str(q_raw)]),
                                 ("trunk_first", tf_auto, ["--distal-motion", str(tf_raw)]),
                                 ("pitch_blend", pb_auto, ["--distal-motion", str(pb_raw)]),
                                 ("upper_body", pb_auto, ["--distal-motion", str(pb_raw), "--upper-body-cutoff", "1"]),
                                 ("push", pb_auto, ["--distal-motion", str(pb_raw), "--upper-body-cutoff", "1",
                                                    "--upper-body-push-cutoff", "4"])):
        summ = tmp_path / f"{label}.json"
        assert takeoff_main(["id", "--model", str(mj), "--motion", str(motion), "--grf", str(dropjump / "DJ1_grf.mot"),
                             "--estimate-grf", "iterative", "--compare-window", str(WHOLE[0]), str(WHOLE[1]),
                             "--grf-out", str(tmp_path / f"{label}_grf.mot"),
                             "--out", str(tmp_path / f"{label}.sto"), "--summary-json", str(summ)] + extra) == 0
        s = json.loads(summ.read_text())
        figs[label] = s["grf_estimate"]["vs_measured_in_contact"]["total"]["rmse_bw_pct"]
    assert s["distal_motion"] == str(pb_raw) and s["upper_body_cutoff_hz"] == 1.0
    assert s["upper_body_push_cutoff_hz"] == 4.0 and s["upper_body_push_window_s"]["after_touchdown"] == 0.1
    # the momentum check of the landing contact (flights fitted before and after it): measured, the flights'
    # vertical impulse 1.017 x the plates' (the plates 2.7 % BW below it on average), the estimate 1.3 % above
    (mc,) = s["grf_estimate"]["momentum_check"]
    assert mc["contact_s"][0] == pytest.approx(1.415, abs=0.011)
    assert mc["contact_s"][1] == pytest.approx(2.175, abs=0.03)
    assert mc["flight_fit_rms_m"] < 1e-3
    assert mc["flights_impulse_Ns"][1] / mc["plates_impulse_Ns"][1] == pytest.approx(1.017, abs=0.004)
    assert -3.5 < mc["plates_mean_offset_bw_pct"][1] < -2.0 and abs(mc["estimate_mean_offset_bw_pct"][1]) < 2.0
    # the trials bench's floors from it: momentum = |the plates' offset| (the window lies in the contact),
    # bandwidth 8.8 (the plates low-passed at the CoM's vertical cutoff), both 9.2; the estimate against the plates
    # made consistent with the flights 8.0 (shifted) / 8.1 (scaled), 5.5 scaled and read 3 ms later
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
    from bench_grf_dropjump_trials import momentum_floors

    mf = momentum_floors(model, dropjump / "DJ1_grf.mot", s, WHOLE)
    assert mf["floor_bw_pct"]["momentum"] == pytest.approx(abs(mc["plates_mean_offset_bw_pct"][1]), abs=1e-6)
    assert 8.3 < mf["floor_bw_pct"]["bandwidth"] < 9.3 and mf["floor_bw_pct"]["both"] > mf["floor_bw_pct"]["bandwidth"]
    consistent = mf["estimate_vs_plates_made_consistent_bw_pct"]
    assert consistent["shifted"] < figs["push"][1] and consistent["scaled"] < figs["push"][1]
    assert consistent["scaled_read_3_ms_later"] < consistent["scaled"] - 1.5      # measured 5.5
    print(f"vertical % BW: default {figs['default'][1]:.1f}, --distal-motion {figs['distal'][1]:.1f}, with both IKs "
          f"--arms-after-trunk {figs['trunk_first'][1]:.1f}")
    # measured 10.4 / 10.6 / 6.9
    assert figs["distal"][1] < 11.2 and figs["distal"][1] < figs["default"][1] - 2.5
    assert figs["distal"][0] < 11.0 and figs["distal"][2] < 7.5
    # the arms fitted after the trunk (acromion markers out of the trunk's fit): measured 11.3 / 9.6 / 5.5
    assert figs["trunk_first"][1] < 10.0 and figs["trunk_first"][1] < figs["distal"][1] - 0.6
    assert figs["trunk_first"][0] < 12.0 and figs["trunk_first"][2] < 6.0
    # the trunk's pitch above 5 Hz from the whole-body fit as well: measured 11.0 / 8.9 / 5.4
    assert figs["pitch_blend"][1] < 9.3 and figs["pitch_blend"][1] < figs["trunk_first"][1] - 0.4
    assert figs["pitch_blend"][0] < 11.6 and figs["pitch_blend"][2] < 6.0
    # the upper body's share of the CoM along X and Z at 1 Hz: measured 6.0 / 8.9 / 3.3, the vertical unchanged
    assert figs["upper_body"][1] == pytest.approx(figs["pitch_blend"][1], abs=1e-6)
    assert figs["upper_body"][0] < 7.0 and figs["upper_body"][0] < figs["pitch_blend"][0] - 3.5
    assert figs["upper_body"][2] < 4.0 and figs["upper_body"][2] < figs["pitch_blend"][2] - 1.5
    # its vertical share at 4 Hz in the push as well: measured 6.0 / 8.2 / 3.3, X and Z unchanged
    assert figs["push"][1] < 8.5 and figs["push"][1] < figs["upper_body"][1] - 0.5
    np.testing.assert_allclose(figs["push"][::2], figs["upper_body"][::2], atol=1e-6)
    # bad input: a distal motion of other frames, or no estimate to use it for: the file is named
    table = read_storage(q_raw)
    short = tmp_path / "short.mot"
    write_storage(short, table.time[:100], table.names, table.values[:100])
    capsys.readouterr()
    base = ["id", "--model", str(mj), "--motion", str(q_auto), "--out", str(tmp_path / "x.sto")]
    assert takeoff_main(base + ["--estimate-grf", "iterative", "--distal-motion", str(short)]) == 1
    err = capsys.readouterr().err
    assert str(short) in err and "expected the same frames" in err
    assert takeoff_main(base + ["--distal-motion", str(q_raw)]) == 1
    assert "--distal-motion needs --estimate-grf" in capsys.readouterr().err
    assert takeoff_main(base + ["--upper-body-cutoff", "1"]) == 1
    assert "--upper-body-cutoff needs --estimate-grf" in capsys.readouterr().err
    assert takeoff_main(base + ["--estimate-grf", "iterative", "--upper-body-cutoff", "80"]) == 1
    err = capsys.readouterr().err
    assert str(q_auto) in err and "half the frame rate" in err
    assert takeoff_main(base + ["--upper-body-push-cutoff", "4"]) == 1
    assert "--upper-body-push-cutoff needs --estimate-grf" in capsys.readouterr().err
    assert takeoff_main(base + ["--estimate-grf", "iterative", "--upper-body-push-cutoff", "-1"]) == 1
    err = capsys.readouterr().err
    assert str(q_auto) in err and "--upper-body-push-cutoff" in err


def test_held_out_trials_window_rule_gives_the_issues_window_on_dj1(dropjump, tmp_path):
    """benchmarks/bench_grf_dropjump_trials.py scores other drop jumps over their first plate contact, +30 ms /
    -20 ms: on DJ1 that is the issue's 1.45-2.14 s. A file without contact is refused, naming it."""
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
    from bench_grf_dropjump_trials import contact_window

    np.testing.assert_allclose(contact_window(dropjump / "DJ1_grf.mot"), WHOLE, atol=1e-9)
    from takeoff.opensim_files import read_storage, write_storage

    table = read_storage(dropjump / "DJ1_grf.mot")
    flat = tmp_path / "flat_grf.mot"
    write_storage(flat, table.time, table.names, np.zeros_like(table.values))
    with pytest.raises(SystemExit, match="flat_grf.mot"):
        contact_window(flat)


def test_trials_bench_timing_sensitivity_reads_the_plates_later(dj, dropjump, tmp_path):
    """The trials bench's timing diagnosis (rmse_plates_later): an 'estimate' that is the plates themselves
    scores 0 read as they are and some % BW read 3 ms later; against a copy of the plates delayed by 20 ms it
    scores 0 read 20 ms later."""
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
    from bench_grf_dropjump_trials import rmse_plates_later
    from takeoff.dynamics import read_grf_mot
    from takeoff.dynamics.grf_files import write_grf_mot
    from takeoff.opensim_files import read_storage, write_storage

    model = dj[0]
    grf = dropjump / "DJ1_grf.mot"
    t, loads = read_grf_mot(grf, "1:calcn_r,2:calcn_l")
    est, plate_map = write_grf_mot(tmp_path / "est_grf.mot", t, {"right": loads["calcn_r"], "left": loads["calcn_l"]})
    assert plate_map == "1:right,2:left"
    assert rmse_plates_later(model, est, grf, WHOLE, 0.0) == pytest.approx([0, 0, 0], abs=1e-6)
    assert rmse_plates_later(model, est, grf, WHOLE, 0.003)[1] > 5.0
    table = read_storage(grf)
    late = tmp_path / "late_grf.mot"
    write_storage(late, table.time + 0.02, table.names, table.values)
    assert rmse_plates_later(model, est, late, WHOLE, 0.02) == pytest.approx([0, 0, 0], abs=1e-6)
