"""GRF from kinematics alone vs the measured force plates, real drop jump (../shared, DJ1).

    python benchmarks/bench_grf_dropjump.py [--model MODEL.json] [--json OUT]

Kinematics: OpenSim's IK of DJ1 (DJ1_ik.mot) on the imported optimized_scale_and_markers.osim. Measured:
DJ1_grf.mot (plate 1 = right, 2 = left), resampled to the motion's 100 Hz. Prints the RMSE per axis (world
X anterior, Y vertical, Z lateral) in N and % body weight of the total GRF (both feet) and per foot, over the
whole contact (1.45-2.14 s) and after the landing impact (1.55-2.14 s), for:

  naive           m (a_CoM + g), CoM of the raw coordinates low-passed at 12 Hz (4th-order zero-lag Butterworth),
                  accelerations by central differences applied twice (the issue's reference figure, 16 % BW)
                  or from a quintic spline (the exact 2nd derivative of the filtered CoM)
  study 12 Hz     the study's iterative ID (GRF at the 2nd metatarsal heads, half the pelvis residual per
                  foot), joint angles filtered at 12 Hz, contact detected from the foot kinematics
  study lstsq     the same balance solved in one step (max difference to the iteration printed)
  table variant   normal force iterated, friction mu N (mu = 0.018), no lateral force or moments
  takeoff default CoM-consistent kinematics (CoM filtered on its own, cutoff from Winter's residual analysis
                  per axis; root translations shifted to follow it) + the study's iteration
  CoM cutoff  N   the same with a fixed CoM cutoff (sensitivity, not a tuned setting)

and two oracle floors (fitted to the measured force, so not methods): the best zero-phase linear filter of the
kinematic CoM acceleration, and the best linear filter allowed a time shift; then the timing sensitivity: the
default estimate against the plates read a few milliseconds earlier or later.

Then takeoff's own chain from the markers, as a user runs it: ``takeoff ik --cutoff auto`` on DJ1.trc (markers
low-passed at the cutoff Winter's residual analysis picks, then takeoff's IK) and the default estimate, with the
same rows, the same with ``--distal-motion`` (in contact, the CoM acceleration above the cutoff of the shanks,
the feet and each thigh's share of its knee, from ``takeoff ik --cutoff none``; on OpenSim's IK the row
"default, distal raw" takes it from DJ1_ik.mot), both again with the two IKs run trunk first
(``--arms-after-trunk --shoulder-blade-markers R_Shoulder,L_Shoulder``: the arms fitted after the rest of the
body, the acromion markers out of the trunk's fit), the last with ``--trunk-pitch-crossover 5`` as well (the
trunk's pitch above 5 Hz from the whole-body fit) and then with ``takeoff id --upper-body-cutoff 1`` too (the
trunk's, head's and arms' share of the CoM along X and Z low-passed at 1 Hz), then with
``--upper-body-push-cutoff 4`` too (their vertical share at 4 Hz in the push: from 100 ms after touchdown to
100 ms before the lift-off), the timing sensitivity,
a per-window breakdown (landing impact 1.45-1.54 s, push, release) and the second landing (2.57-2.64 s),
next to the same breakdown of the plates' own force low-passed at the vertical CoM cutoff the default chose (what
an estimate of that bandwidth that made no other error would score).

Last, two diagnostics of how much of the landing impact the kinematics hold (measured, not bounds):
- the unfiltered kinematics: m (a_CoM + g) from the central second difference of the CoM of OpenSim's IK and of
  takeoff's IK of the raw markers (``--cutoff none``), frame by frame, against the plates over the landing impact
  (1.45-1.54 s);
- the bandwidth an estimate needs: the plates' own force low-passed at 8 / 10 / 12 / 15 Hz by the filter the
  estimate's CoM gets (4th-order zero-lag Butterworth, ``takeoff.kinematics.filtering.lowpass``) against the
  plates, over the whole contact.

Second trial (``--static``): static1 (quiet standing on both plates), takeoff's own IK of static1.trc, then the
takeoff default; its vertical error is the model's mass vs the plates' weight.
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_id_vs_opensim import DATA, dropjump_model  # noqa: E402

WHOLE = (1.45, 2.14)
AFTER_IMPACT = (1.55, 2.14)
SIDES = ("right", "left")


def _rmse(est, meas, mask):
    e = (est - meas)[mask]
    return np.sqrt(np.mean(e ** 2, axis=0))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--model", help="takeoff model .json of optimized_scale_and_markers.osim (else imported)")
    ap.add_argument("--json", help="write the figures here")
    ap.add_argument("--static", action="store_true", help="also run static1 (takeoff ik + estimate, ~10 s)")
    args = ap.parse_args(argv)
    if not DATA.is_dir():
        print(f"no data at {DATA}", file=sys.stderr)
        return 2
    from takeoff.dynamics import TableFrame, estimate_grf, read_grf_mot
    from takeoff.dynamics.com_filter import com_consistent_kinematics, com_trajectory
    from takeoff.dynamics.grf_estimation import detect_contact
    from takeoff.dynamics.filtering import opensim_coordinate_filter
    from takeoff.dynamics.grf_files import resample_loads
    from takeoff.kinematics.filtering import derivatives
    from takeoff.kinematics.motion import read_motion

    model = dropjump_model(args.model)
    bw = model.mass * 9.80665
    time, q = read_motion(DATA / "DJ1_ik.mot", model)
    t_grf, loads = read_grf_mot(DATA / "DJ1_grf.mot", "1:calcn_r,2:calcn_l")
    loads = resample_loads(t_grf, loads, time)
    meas = {"right": loads["calcn_r"].force, "left": loads["calcn_l"].force}
    meas_total = meas["right"] + meas["left"]
    masks = {name: (time >= a - 1e-9) & (time <= b + 1e-9) for name, (a, b) in
             (("whole", WHOLE), ("after_impact", AFTER_IMPACT))}
    figs: dict = {"body_weight_N": bw, "windows_s": {"whole": WHOLE, "after_impact": AFTER_IMPACT}, "rows": {}}

    def row(label, total, per_foot=None, extra=""):
        r = {}
        for wname, m in masks.items():
            rt = _rmse(total, meas_total, m)
            r[wname] = {"total_N": rt.tolist(), "total_bw_pct": (100 * rt / bw).tolist()}
            if per_foot is not None:
                r[wname]["per_foot_bw_pct"] = {s: (100 * _rmse(per_foot[s], meas[s], m) / bw).tolist()
                                               for s in SIDES}
        figs["rows"][label] = r
        wh, ai = r["whole"], r["after_impact"]
        pf = ""
        if per_foot is not None:
            pf = "  per foot Y %BW R {:.1f} L {:.1f}".format(wh["per_foot_bw_pct"]["right"][1],
                                                            wh["per_foot_bw_pct"]["left"][1])
        print(f"{label:22s} " + " ".join(f"{v:6.1f}" for v in wh["total_N"]) + "  |"
              + " ".join(f"{v:5.1f}" for v in wh["total_bw_pct"]) + "  |"
              + " ".join(f"{v:5.1f}" for v in ai["total_bw_pct"]) + pf + extra)

    print(f"DJ1 GRF from kinematics vs force plates; body weight {bw:.0f} N; RMSE of the total GRF (X Y Z)")
    print(f"{'':22s} {'whole contact, N':>20s}  | {'whole, % BW':>17s} | {'after impact, % BW':>17s}")
    # naive: m (a_CoM + g), CoM of the raw coordinates filtered at 12 Hz
    c_raw, _, _ = com_trajectory(model, q)
    dt = float(np.diff(time).mean())
    c12 = np.stack([derivatives(c_raw[:, k], time, 12.0)[0] for k in range(3)], axis=1)
    acc_fd = np.gradient(np.gradient(c12, dt, axis=0), dt, axis=0)
    row("naive 12 Hz, diff.", model.mass * (acc_fd - np.asarray(model.gravity)))
    acc = np.stack([derivatives(c_raw[:, k], time, 12.0)[2] for k in range(3)], axis=1)
    row("naive 12 Hz, spline", model.mass * (acc - np.asarray(model.gravity)))
    # the study's iteration on 12 Hz joint angles
    q_f, qd, qdd = opensim_coordinate_filter(q, time, 12.0)
    it = estimate_grf(model, q_f, qd, qdd, time, method="iterative")
    row("study 12 Hz", it.total_force(), {s: it.grf[s].force for s in SIDES}, f"  ({it.iterations} ID passes)")
    ls = estimate_grf(model, q_f, qd, qdd, time, method="lstsq")
    diff = max(float(np.max(np.abs(ls.grf[s].force - it.grf[s].force))) for s in SIDES)
    row("study lstsq", ls.total_force(), {s: ls.grf[s].force for s in SIDES}, f"  (max |lstsq - iter| {diff:.1e} N)")
    tb = estimate_grf(model, q_f, qd, qdd, time, table=TableFrame(), mu=0.018)
    row("table variant", tb.total_force(), {s: tb.grf[s].force for s in SIDES},
        "  (residual left: Fx {:.0f} N, Mz {:.0f} N·m RMS)".format(tb.residual_rms["Fx"], tb.residual_rms["Mz"]))
    # takeoff default: CoM-consistent kinematics, data-driven cutoff
    q2, qd2, qdd2, info = com_consistent_kinematics(model, q, q_f, qd, qdd, time, cutoff="auto")
    de = estimate_grf(model, q2, qd2, qdd2, time)
    row("takeoff default", de.total_force(), {s: de.grf[s].force for s in SIDES},
        "  (CoM cutoff {:.1f}/{:.1f}/{:.1f} Hz)".format(*info.cutoff_hz))
    figs["default_com_cutoff_hz"] = info.cutoff_hz
    figs["default_iterations"] = de.iterations
    figs["default_residual_rms_in_contact"] = de.residual_rms
    qx, qdx, qddx, _ = com_consistent_kinematics(model, q, q_f, qd, qdd, time, cutoff="auto", q_distal=q,
                                                 contact=detect_contact(model, q_f, time))
    dx = estimate_grf(model, qx, qdx, qddx, time, contact=de.contact)
    row("default, distal raw", dx.total_force(), {s: dx.grf[s].force for s in SIDES},
        "  (in contact, the shanks' + feet's CoM acceleration above the cutoff from DJ1_ik.mot)")
    for fc in (6.0, 8.0, 10.0, 12.0):
        q3, qd3, qdd3, _ = com_consistent_kinematics(model, q, q_f, qd, qdd, time, cutoff=fc)
        e3 = estimate_grf(model, q3, qd3, qdd3, time, contact=de.contact)
        row(f"CoM cutoff {fc:.0f} Hz", e3.total_force(), {s: e3.grf[s].force for s in SIDES})
    # oracle floors on the vertical axis (fitted to the measurement: bounds, not methods)
    a_raw = np.zeros_like(c_raw)
    a_raw[1:-1] = (c_raw[2:] - 2 * c_raw[1:-1] + c_raw[:-2]) / np.diff(time).mean() ** 2
    y = model.mass * (a_raw[:, 1] + 9.80665)
    idx = np.flatnonzero(masks["whole"])
    L = 10
    X = np.stack([y[idx + k] for k in range(-L, L + 1)], axis=1)
    Xs = np.column_stack([X[:, L]] + [X[:, L + j] + X[:, L - j] for j in range(1, L + 1)])
    floors = {}
    for name, A in (("zero_phase", Xs), ("with_shift", X)):
        h = np.linalg.lstsq(A, meas_total[idx, 1], rcond=None)[0]
        floors[name] = float(100 * np.sqrt(np.mean((A @ h - meas_total[idx, 1]) ** 2)) / bw)
    figs["oracle_vertical_floor_bw_pct"] = floors
    print(f"oracle floor, vertical, whole contact: best zero-phase linear filter of the kinematic CoM "
          f"acceleration {floors['zero_phase']:.1f} % BW; allowing a time shift {floors['with_shift']:.1f} % BW")
    # contact detection vs the plates (> 20 N)
    on_meas = meas_total[:, 1] > 20.0
    def edges(mask):
        d = np.diff(mask.astype(int))
        return [float(time[i + 1]) for i in np.flatnonzero(d == 1)], [float(time[i]) for i in np.flatnonzero(d == -1)]
    det = de.contact.any(axis=1)
    figs["contact"] = {"detected_on_off_s": edges(det), "plates_on_off_s": edges(on_meas)}
    print("contact (any foot) detected from kinematics: on {} off {}; plates > 20 N: on {} off {}".format(
        *edges(det), *edges(on_meas)))
    imp_est = float(np.sum(de.total_force()[masks["whole"], 1] - bw) * np.diff(time).mean())
    imp_meas = float(np.sum(meas_total[masks["whole"], 1] - bw) * np.diff(time).mean())
    figs["vertical_impulse_whole_Ns"] = {"estimated": imp_est, "measured": imp_meas}
    print(f"net vertical impulse 1.45-2.14 s: estimated {imp_est:.1f} N·s, measured {imp_meas:.1f} N·s")
    # timing sensitivity (a diagnosis, not a method): the default estimate against the plates read tau later
    sens = _timing_sensitivity(de.total_force()[:, 1], time, masks["whole"], bw)
    figs["default_vertical_bw_pct_plates_read_later_s"] = sens
    print("timing sensitivity, default vertical % BW with the plates read tau later: "
          + ", ".join(f"{1000 * t:+.0f} ms {v:.1f}" for t, v in sens.items()) + " (a diagnosis, not a method)")
    figs["own_chain"] = own_chain(model, masks, meas_total, bw, time)
    if args.static:
        figs["static1"] = static_trial(model)
    if args.json:
        Path(args.json).write_text(json.dumps(figs, indent=2, default=float))
    return 0


def _timing_sensitivity(vertical, time, mask, bw, taus=(-0.006, -0.003, 0.003, 0.006, 0.010)) -> dict:
    """% BW RMSE of the estimated vertical force (n,) N over ``mask`` against the plates read tau s later."""
    from takeoff.dynamics import read_grf_mot
    from takeoff.dynamics.grf_files import resample_loads

    t_grf, loads = read_grf_mot(DATA / "DJ1_grf.mot", "1:calcn_r,2:calcn_l")
    out = {}
    for tau in taus:
        shifted = resample_loads(t_grf, loads, time + tau)
        y = shifted["calcn_r"].force[:, 1] + shifted["calcn_l"].force[:, 1]
        out[tau] = float(100 * _rmse(vertical, y, mask) / bw)
    return out


IMPACT = (1.45, 1.54)
PUSH = (1.55, 2.04)
RELEASE = (2.05, 2.14)
LANDING2 = (2.57, 2.64)
TRUNK_FIRST = ("--arms-after-trunk", "--shoulder-blade-markers", "R_Shoulder,L_Shoulder")   # acromion markers
PITCH_BLEND = TRUNK_FIRST + ("--trunk-pitch-crossover", "5")
UPPER_BODY_HZ = 1.0   # takeoff id --upper-body-cutoff: the upper body's share of the CoM along X and Z at 1 Hz
UPPER_BODY_PUSH_HZ = 4.0   # takeoff id --upper-body-push-cutoff: its vertical share at 4 Hz in the push
PHASES = (("impact", IMPACT), ("push", PUSH), ("release", RELEASE))


def _lowpassed(x, time, fc):
    """x (n,) low-passed at fc Hz on the uniform ``time`` (n,) s by the filter the estimate's CoM gets
    (takeoff.kinematics.filtering.lowpass: 4th-order zero-lag Butterworth, two 2nd-order passes with Winter's
    cutoff correction)."""
    from takeoff.kinematics.filtering import lowpass, sample_rate

    return lowpass(x, sample_rate(time), fc)


def _by_phase(vertical, meas_vertical, time, bw) -> dict:
    """Vertical RMSE % BW and share of the squared error in the impact, push and release windows."""
    phases = {}
    for name, (a, b) in PHASES:
        m = (time >= a - 1e-9) & (time <= b + 1e-9)
        e = vertical[m] - meas_vertical[m]
        phases[name] = {"rmse_bw_pct": float(100 * np.sqrt(np.mean(e ** 2)) / bw),
                        "share_of_squared_error": float(np.sum(e ** 2))}
    tot = sum(p["share_of_squared_error"] for p in phases.values())
    for p in phases.values():
        p["share_of_squared_error"] /= tot
    return phases


def _takeoff_ik(model, trc: Path, cutoff: str, extra=()):
    """takeoff ik of ``trc`` (CLI, markers low-passed at ``cutoff``, ``extra`` options) -> (time, q)."""
    import tempfile

    from cli import main as takeoff_main
    from takeoff.kinematics.motion import read_motion
    from takeoff.model import save_model

    with tempfile.TemporaryDirectory() as tmp:
        mj = save_model(model, Path(tmp) / "m.json")
        ik = Path(tmp) / f"{trc.stem}_ik.mot"
        takeoff_main(["ik", "--model", str(mj), "--markers", str(trc), "--out", str(ik), "--cutoff", cutoff,
                      "--quiet", *extra])
        return read_motion(ik, model)


def own_chain(model, masks, meas_total, bw, time_ref) -> dict:
    """takeoff ik --cutoff auto of DJ1.trc, then the default estimate (and the CoM cutoff rows), the timing
    sensitivity, a breakdown by phase, and the two impact diagnostics (see the module docstring)."""
    from takeoff.dynamics import estimate_grf
    from takeoff.dynamics.com_filter import com_consistent_kinematics, com_trajectory
    from takeoff.dynamics.filtering import opensim_coordinate_filter
    from takeoff.dynamics.grf_estimation import detect_contact
    from takeoff.kinematics.motion import read_motion

    time, q = _takeoff_ik(model, DATA / "DJ1.trc", "auto")
    if time.shape != time_ref.shape or not np.allclose(time, time_ref):
        raise SystemExit("takeoff ik of DJ1.trc gave other frames than DJ1_ik.mot")
    out: dict = {"rows": {}}
    q_f, qd, qdd = opensim_coordinate_filter(q, time, 12.0)
    print("\ntakeoff's own chain: takeoff ik --cutoff auto of DJ1.trc, then the estimate (windows as above)")

    def rmse_row(label, F):
        r = {w: (100 * _rmse(F, meas_total, m) / bw).tolist() for w, m in masks.items()}
        out["rows"][label] = r
        print(f"{label:22s} {'':20s}  |" + " ".join(f"{v:5.1f}" for v in r["whole"]) + "  |"
              + " ".join(f"{v:5.1f}" for v in r["after_impact"]))
        return r

    q2, qd2, qdd2, info = com_consistent_kinematics(model, q, q_f, qd, qdd, time, cutoff="auto")
    de = estimate_grf(model, q2, qd2, qdd2, time)
    rmse_row("takeoff ik + default", de.total_force())
    out["default_com_cutoff_hz"] = info.cutoff_hz
    for fc in (6.0, 8.0, 10.0):
        q3, qd3, qdd3, _ = com_consistent_kinematics(model, q, q_f, qd, qdd, time, cutoff=fc)
        rmse_row(f"  CoM cutoff {fc:.0f} Hz", estimate_grf(model, q3, qd3, qdd3, time, contact=de.contact).total_force())
    # --distal-motion: in contact, the distal CoM acceleration above the cutoff from the raw-marker IK
    _, q_none = _takeoff_ik(model, DATA / "DJ1.trc", "none")
    q4, qd4, qdd4, _ = com_consistent_kinematics(model, q, q_f, qd, qdd, time, cutoff="auto", q_distal=q_none,
                                                 contact=detect_contact(model, q_f, time))
    dd = estimate_grf(model, q4, qd4, qdd4, time, contact=de.contact)
    rmse_row("  + --distal-motion", dd.total_force())
    def chains(ik_opts, upper_body=False):
        """takeoff ik with ``ik_opts`` of the low-passed and of the raw markers, then the default estimate without
        and with --distal-motion (and, with ``upper_body``, with --upper-body-cutoff as well, then with
        --upper-body-push-cutoff too)."""
        _, q_a = _takeoff_ik(model, DATA / "DJ1.trc", "auto", ik_opts)
        _, q_n = _takeoff_ik(model, DATA / "DJ1.trc", "none", ik_opts)
        filtered = opensim_coordinate_filter(q_a, time, 12.0)
        on = detect_contact(model, filtered[0], time)
        kws = [{}, {"q_distal": q_n, "contact": on}]
        if upper_body:
            kws.append({"q_distal": q_n, "contact": on, "upper_body_cutoff": UPPER_BODY_HZ})
            kws.append({**kws[-1], "upper_body_push_cutoff": UPPER_BODY_PUSH_HZ})
        return [estimate_grf(model, *com_consistent_kinematics(model, q_a, *filtered, time, cutoff="auto", **kw)[:3],
                             time, contact=on) for kw in kws]

    # takeoff ik --arms-after-trunk --shoulder-blade-markers (both IKs), then the default and --distal-motion
    te, td = chains(TRUNK_FIRST)
    print("takeoff ik " + " ".join(TRUNK_FIRST) + ":")
    rmse_row("  + default", te.total_force())
    rmse_row("  + --distal-motion", td.total_force())
    # the same with the trunk's pitch blended (--trunk-pitch-crossover 5) in both IKs
    tp, tu, tw = chains(PITCH_BLEND, upper_body=True)[1:]
    print("takeoff ik " + " ".join(PITCH_BLEND) + ":")
    rmse_row("  + --distal-motion", tp.total_force())
    rmse_row(f"    + upper body {UPPER_BODY_HZ:g} Hz", tu.total_force())
    rmse_row(f"    + push {UPPER_BODY_PUSH_HZ:g} Hz", tw.total_force())
    second = (time >= LANDING2[0] - 1e-9) & (time <= LANDING2[1] + 1e-9)
    out["second_landing_vertical_bw_pct"] = {}
    for label, est in (("default", de), ("distal", dd), ("trunk-first", te), ("trunk-first distal", td),
                       ("pitch-blend distal", tp), ("upper-body push", tw)):
        out[f"{label}_by_phase"] = _by_phase(est.total_force()[:, 1], meas_total[:, 1], time, bw)
        out["second_landing_vertical_bw_pct"][label] = float(
            100 * np.sqrt(np.mean((est.total_force()[second, 1] - meas_total[second, 1]) ** 2)) / bw)
        phases = out[f"{label}_by_phase"]
        print(f"  {label}, vertical by phase: " + ", ".join(
            f"{n} {a:.2f}-{b:.2f} s {phases[n]['rmse_bw_pct']:.1f} % BW ({100 * phases[n]['share_of_squared_error']:.0f} % "
            f"of the squared error)" for n, (a, b) in PHASES))
    sl = out["second_landing_vertical_bw_pct"]
    print(f"  second landing {LANDING2[0]:.2f}-{LANDING2[1]:.2f} s (the record ends 40 ms later, so both suffer the "
          f"filter's end effects): vertical default {sl['default']:.1f}, --distal-motion {sl['distal']:.1f}, "
          f"trunk-first {sl['trunk-first']:.1f}, trunk-first with --distal-motion {sl['trunk-first distal']:.1f}, "
          f"with the pitch blend too {sl['pitch-blend distal']:.1f}, with the upper body's push cutoff too "
          f"{sl['upper-body push']:.1f} % BW")
    # the bandwidth floor by phase: the plates' own force low-passed at the vertical CoM cutoff the default chose
    fc_y = float(info.cutoff_hz[1])
    plates_lp = _lowpassed(meas_total[:, 1], time, fc_y)
    floor = {}
    for name, (lo, hi) in PHASES + (("whole", WHOLE),):
        m = (time >= lo - 1e-9) & (time <= hi + 1e-9)
        floor[name] = float(100 * np.sqrt(np.mean((plates_lp[m] - meas_total[m, 1]) ** 2)) / bw)
    out["plates_low_passed_at_default_cutoff_by_phase_bw_pct"] = {"cutoff_hz": fc_y, **floor}
    print(f"  the plates' own vertical force low-passed at the default's vertical CoM cutoff ({fc_y:.1f} Hz), by phase: "
          + ", ".join(f"{k} {v:.1f}" for k, v in floor.items())
          + " % BW (what an estimate of that bandwidth with no other error would score)")
    sens = _timing_sensitivity(de.total_force()[:, 1], time, masks["whole"], bw)
    out["default_vertical_bw_pct_plates_read_later_s"] = sens
    print("  timing sensitivity, default vertical % BW with the plates read tau later: "
          + ", ".join(f"{1000 * t:+.0f} ms {v:.1f}" for t, v in sens.items()))
    # how much of the impact the kinematics hold
    imp = (time >= IMPACT[0] - 1e-9) & (time <= IMPACT[1] + 1e-9)
    raw = {}
    for label, qq in (("OpenSim IK (DJ1_ik.mot)", read_motion(DATA / "DJ1_ik.mot", model)[1]),
                      ("takeoff ik --cutoff none", q_none)):
        c, _, _ = com_trajectory(model, qq)
        a = np.full(len(time), np.nan)
        a[1:-1] = (c[2:, 1] - 2 * c[1:-1, 1] + c[:-2, 1]) / np.diff(time).mean() ** 2
        F = model.mass * (a - np.asarray(model.gravity)[1])
        raw[label] = float(100 * np.sqrt(np.mean((F[imp] - meas_total[imp, 1]) ** 2)) / bw)
    out["unfiltered_kinematics_impact_bw_pct"] = raw
    print("unfiltered kinematics (raw CoM, central 2nd difference) vs the plates over the landing impact "
          f"{IMPACT[0]:.2f}-{IMPACT[1]:.2f} s: " + "; ".join(f"{k} {v:.1f} % BW" for k, v in raw.items()))
    lp = {}
    for fc in (8.0, 10.0, 12.0, 15.0):
        f = _lowpassed(meas_total[:, 1], time, fc)
        lp[fc] = float(100 * _rmse(f, meas_total[:, 1], masks["whole"]) / bw)
    out["plates_low_passed_whole_bw_pct"] = lp
    print("the plates' own vertical force low-passed vs the plates, whole contact: "
          + ", ".join(f"{k:.0f} Hz {v:.1f} % BW" for k, v in lp.items()))
    return out


def static_trial(model) -> dict:
    """static1: takeoff IK of the markers, CoM-consistent kinematics, estimate; RMSE vs the plates."""
    from takeoff.dynamics import estimate_grf, read_grf_mot
    from takeoff.dynamics.com_filter import com_consistent_kinematics
    from takeoff.dynamics.filtering import opensim_coordinate_filter
    from takeoff.dynamics.grf_files import resample_loads
    from takeoff.dynamics.grf_validation import grf_rmse

    time, q = _takeoff_ik(model, DATA / "static1.trc", "none")
    q_f, qd, qdd = opensim_coordinate_filter(q, time, 6.0)
    q2, qd2, qdd2, info = com_consistent_kinematics(model, q, q_f, qd, qdd, time)
    est = estimate_grf(model, q2, qd2, qdd2, time)
    t_grf, loads = read_grf_mot(DATA / "static1_grf.mot", "1:calcn_r,2:calcn_l")
    loads = resample_loads(t_grf, loads, time)
    meas = {"right": loads["calcn_r"], "left": loads["calcn_l"]}
    r = grf_rmse(est.grf, meas, time, None, model.mass * 9.80665)
    weight = float(np.mean((meas["right"].force + meas["left"].force)[:, 1]))
    print("static1 (quiet standing, {} frames, contact detected in {:.0f} % of frames): total RMSE % BW "
          "X {:.1f} Y {:.1f} Z {:.1f}; per foot Y R {:.1f} L {:.1f}; plates weigh {:.0f} N vs model {:.0f} N".format(
              len(time), 100 * est.contact.all(axis=1).mean(), *r["total"]["rmse_bw_pct"],
              r["right"]["rmse_bw_pct"][1], r["left"]["rmse_bw_pct"][1], weight, model.mass * 9.80665))
    return r


if __name__ == "__main__":
    sys.exit(main())
