"""GRF from kinematics alone on other drop jumps, of the drop-jump subject or of another: a held-out check of the
CLI chains whose figures were measured on DJ1 (benchmarks/bench_grf_dropjump.py).

    python benchmarks/bench_grf_dropjump_trials.py [TRIAL.trc ...] [--model MODEL.json] [--json OUT]

Each trial is a marker file TRIAL.trc with its plates TRIAL_grf.mot beside it (plate 1 = right, 2 = left), on the
subject's model (default: ../shared optimized_scale_and_markers.osim; another subject's with --model, a takeoff
model file from ``takeoff model import``). With no trial given, DJ1 of ../shared is run. Other trials are not in
../shared; nimblephysics' repository holds them:
- the same subject: data/grf/Subject4 (MarkerData/DJ2.trc with ID/DJ2_grf.mot, DJ3, DJAsym1-3, ...);
- another subject (the markers of the same lab protocol, so the same acromion marker names): data/osim/
  LaiArnoldSubject5 (DJ1.trc, DJ2.trc, their 2000 Hz DJn_forces.mot with plates named R_/L_/3_ground_force, and
  LaiArnoldModified2017_poly_withArms_weldHand_scaled.osim). Measured here with the plates taken at the markers'
  100 Hz frames and their plates renamed ground_force_1/2/3, and the model imported without its ForceSet;
- a third subject (92.9 kg): data/grf/OpenCapUnfiltered (MarkerData/DJ1.trc, DJ4.trc, DJ5.trc with ID/DJn_grf.mot as
  they are, Models/optimized_scale_and_markers.osim imported without its ForceSet).

For each trial, seven chains, each run as a user runs it (takeoff ik, then takeoff id --estimate-grf iterative
--grf ... --compare-window, figures from its summary JSON):

  default            takeoff ik --cutoff auto
  distal             the same + takeoff id --distal-motion (takeoff ik --cutoff none)
  trunk first        takeoff ik --cutoff auto --arms-after-trunk --shoulder-blade-markers R_Shoulder,L_Shoulder
  trunk first+distal the same + --distal-motion from the trunk-first IK of the raw markers
  pitch blend+distal the same with --trunk-pitch-crossover 5 in both IKs (the trunk's pitch above 5 Hz from the
                     whole-body fit)
  +upper body 1 Hz   the same + takeoff id --upper-body-cutoff 1 (the trunk's, head's and arms' share of the CoM
                     along X and Z low-passed at 1 Hz; the vertical is that of the chain before)
  +push 4 Hz         the same + takeoff id --upper-body-push-cutoff 4 (their vertical share low-passed at 4 Hz in
                     the push, from 100 ms after touchdown to 100 ms before the lift-off; X and Z as before)

Window: the first contact on the plates (total vertical force > 20 N), from 30 ms after touchdown to 20 ms before
release, as DJ1's 1.45-2.14 s is to its plates' 1.42-2.16 s. RMSE of the total GRF per axis in % body weight
(the model's mass).

Last, the timing sensitivity of the last chain (a diagnosis, not a method; benchmarks/bench_grf_dropjump.py has
it for DJ1): its vertical RMSE against the plates read 3 ms earlier, 3 and 6 ms later. At the landing impact a
few milliseconds between the markers and the plates change the figure by points.

And the momentum check of the contact (``takeoff id``'s summary ``momentum_check``, takeoff.dynamics.momentum): the
impulse the flights before and after it demand, m (v_after - v_before) - m g T, against the plates' and the last
chain's estimate's, with the floors it sets under the vertical RMSE (``momentum_floors``).
"""
from __future__ import annotations

import argparse
import json
import sys
import tempfile
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_grf_dropjump import PITCH_BLEND, TRUNK_FIRST  # noqa: E402
from bench_id_vs_opensim import DATA, dropjump_model  # noqa: E402

UPPER_BODY = ("--upper-body-cutoff", "1")
UPPER_BODY_PUSH = UPPER_BODY + ("--upper-body-push-cutoff", "4")
CHAINS = (("default", [], None, ()), ("distal", [], [], ()), ("trunk first", TRUNK_FIRST, None, ()),
          ("trunk first+distal", TRUNK_FIRST, TRUNK_FIRST, ()), ("pitch blend+distal", PITCH_BLEND, PITCH_BLEND, ()),
          ("+upper body 1 Hz", PITCH_BLEND, PITCH_BLEND, UPPER_BODY),
          ("+push 4 Hz", PITCH_BLEND, PITCH_BLEND, UPPER_BODY_PUSH))


def contact_window(grf: Path, threshold_n: float = 20.0) -> tuple[float, float]:
    """(start, end) s: the plates' first contact (total vertical > threshold), its first frame + 30 ms to its last
    frame - 20 ms."""
    from takeoff.dynamics import read_grf_mot

    t, loads = read_grf_mot(grf, "1:calcn_r,2:calcn_l")
    fy = sum(ld.force[:, 1] for ld in loads.values())
    on = fy > threshold_n
    if not on.any():
        raise SystemExit(f"{grf}: no frame with a total vertical force above {threshold_n} N")
    i0 = int(np.argmax(on))
    off = np.flatnonzero(~on[i0:])
    i1 = i0 + (int(off[0]) if off.size else len(on) - i0) - 1      # the last frame on the plates
    return float(t[i0] + 0.03), float(t[i1] - 0.02)


LAGS_MS = (-3.0, 3.0, 6.0)


def rmse_plates_later(model, est_grf: Path, grf: Path, window, lag_s: float) -> list[float]:
    """RMSE (% BW, X Y Z) of the estimated total GRF (``--grf-out``) vs the plates read ``lag_s`` later, over
    ``window``: the timing sensitivity, a diagnosis and not a method."""
    from takeoff.dynamics import read_grf_mot
    from takeoff.dynamics.grf_files import resample_loads
    from takeoff.dynamics.grf_validation import grf_rmse

    te, est = read_grf_mot(est_grf, "1:right,2:left")
    tg, meas = read_grf_mot(grf, "1:right,2:left")
    return grf_rmse(est, resample_loads(tg, meas, te + lag_s), te, tuple(window),
                    model.mass * 9.80665)["total"]["rmse_bw_pct"]


def _quiet(cli_main, argv) -> int:
    """cli_main(argv) with its summary lines kept off the table (errors still reach stderr)."""
    import contextlib
    import io

    with contextlib.redirect_stdout(io.StringIO()):
        return cli_main(argv)


def run_trial(cli_main, model, model_json: Path, trc: Path, tmp: Path) -> dict:
    grf = trc.with_name(f"{trc.stem}_grf.mot")
    if not grf.is_file():
        raise SystemExit(f"{trc}: no plates file {grf.name} beside it")
    window = contact_window(grf)
    motions: dict = {}

    def ik(cutoff, opts):
        key = (cutoff, tuple(opts))
        if key not in motions:
            out = tmp / f"{trc.stem}_{cutoff}_{len(motions)}.mot"
            if _quiet(cli_main, ["ik", "--model", str(model_json), "--markers", str(trc), "--out", str(out), "--cutoff",
                         cutoff, "--quiet"] + list(opts)) != 0:
                raise SystemExit(f"takeoff ik failed on {trc}")
            motions[key] = out
        return motions[key]

    rows = {}
    for label, ik_opts, distal_opts, id_opts in CHAINS:
        extra = [] if distal_opts is None else ["--distal-motion", str(ik("none", distal_opts))]
        extra += list(id_opts)
        summ = tmp / f"{trc.stem}_{len(rows)}.json"
        est = tmp / f"{trc.stem}_{len(rows)}_grf.mot"
        if _quiet(cli_main, ["id", "--model", str(model_json), "--motion", str(ik("auto", ik_opts)), "--grf", str(grf),
                     "--estimate-grf", "iterative", "--compare-window", f"{window[0]:.3f}", f"{window[1]:.3f}",
                     "--grf-out", str(est), "--out", str(tmp / f"{trc.stem}_{len(rows)}.sto"),
                     "--summary-json", str(summ)] + extra) != 0:
            raise SystemExit(f"takeoff id failed on {trc} ({label})")
        s = json.loads(summ.read_text())
        rows[label] = s["grf_estimate"]["vs_measured_in_contact"]["total"]["rmse_bw_pct"]
    later = {f"{lag:+.0f}": rmse_plates_later(model, est, grf, window, lag / 1000) for lag in LAGS_MS}
    return {"window_s": window, "rmse_bw_pct": rows, "last_chain_plates_read_later_ms": later,
            "momentum": momentum_floors(model, grf, s, window)}


def momentum_floors(model, grf: Path, summary: dict, window) -> dict | None:
    """The momentum check of the contact holding ``window`` (the last chain's summary, takeoff.dynamics.momentum) and
    three floors of the vertical RMSE over the window (fitted to the plates: bounds, not methods): 'momentum', the
    plates shifted by their mean offset from the flights' momentum over the contact frames (the least change over
    the contact that keeps the momentum the flights show with this mass; |offset| over a window inside it);
    'bandwidth', the plates low-passed at the chain's vertical CoM cutoff (what a CoM low-passed there can follow;
    --distal-motion adds content above it); 'both', the two together. And a diagnosis: the estimate's vertical RMSE
    against the plates made consistent with the flights' momentum, by a mean force over the contact ('shifted') or
    by a gain ('scaled': a plate gain or a body mass that is off), and scaled with the plates read 3 ms later as
    well (the timing diagnosis, ``rmse_plates_later``). None if the contact has no flight on one side."""
    from takeoff.dynamics import read_grf_mot
    from takeoff.dynamics.grf_files import resample_loads
    from takeoff.kinematics.filtering import lowpass, sample_rate

    runs = [r for r in summary["grf_estimate"]["momentum_check"]
            if r["contact_s"][0] <= window[0] <= r["contact_s"][1]]
    if not runs:
        return None
    r = runs[0]
    te, est = read_grf_mot(Path(summary["grf_estimate"]["grf_out"]), "1:right,2:left")
    tg, meas = read_grf_mot(grf, "1:right,2:left")
    fy = sum(ld.force[:, 1] for ld in resample_loads(tg, meas, te).values())
    fy_later = sum(ld.force[:, 1] for ld in resample_loads(tg, meas, te + 0.003).values())
    bw = model.mass * 9.80665
    offset = r["plates_mean_offset_bw_pct"][1] / 100 * bw
    in_contact = (te > r["contact_s"][0]) & (te < r["contact_s"][1])
    in_window = (te >= window[0] - 1e-9) & (te <= window[1] + 1e-9)

    def rmse(f, ref=fy):
        return float(100 * np.sqrt(np.mean((f[in_window] - ref[in_window]) ** 2)) / bw)

    low = lowpass(fy, sample_rate(te), summary["com_cutoff_hz"][1])
    est_y = sum(ld.force[:, 1] for ld in est.values())
    gain = r["flights_impulse_Ns"][1] / r["plates_impulse_Ns"][1]
    shift = np.where(in_contact, offset, 0.0)
    return {"contact_s": r["contact_s"], "flights_over_plates": gain,
            "plates_mean_offset_bw_pct": r["plates_mean_offset_bw_pct"][1],
            "estimate_mean_offset_bw_pct": r["estimate_mean_offset_bw_pct"][1],
            "floor_bw_pct": {"momentum": rmse(fy - shift), "bandwidth": rmse(low), "both": rmse(low - shift)},
            "estimate_vs_plates_made_consistent_bw_pct": {"shifted": rmse(est_y, fy - shift),
                                                          "scaled": rmse(est_y, fy * gain),
                                                          "scaled_read_3_ms_later": rmse(est_y, fy_later * gain)}}


def print_momentum(figs: dict) -> None:
    """The momentum table: per trial, ``momentum_floors``' figures next to the last chain's vertical RMSE."""
    print("\nMomentum check of the contact (takeoff.dynamics.momentum; the last chain's estimate), vertical: the "
          "flights'\nimpulse m (v_after - v_before) - m g T over the plates'; the mean force by which the plates and "
          "the estimate\nbreak it, % BW; floors of the vertical RMSE (fitted to the plates): momentum (any force that "
          "keeps the\nflights' momentum with this mass), bandwidth (the plates low-passed at the vertical CoM cutoff), "
          "both; the\nlast chain against the plates made consistent with the flights (a diagnosis, not a method)"
          ", also read 3 ms later")
    for name, r in figs.items():
        m = r["momentum"]
        if m is None:
            print(f"{name:10s} no flight on both sides of the contact")
            continue
        f, c = m["floor_bw_pct"], m["estimate_vs_plates_made_consistent_bw_pct"]
        print(f"{name:10s} flights/plates {m['flights_over_plates']:.3f}, "
              f"plates {m['plates_mean_offset_bw_pct']:+5.2f} %, estimate {m['estimate_mean_offset_bw_pct']:+5.2f} %; "
              f"floors {f['momentum']:4.1f} / "
              f"{f['bandwidth']:4.1f} / {f['both']:4.1f}; last chain {r['rmse_bw_pct'][CHAINS[-1][0]][1]:4.1f}, "
              f"against the plates made consistent shifted / scaled {c['shifted']:4.1f} / {c['scaled']:4.1f}, "
              f"scaled and read 3 ms later {c['scaled_read_3_ms_later']:4.1f}")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("trials", nargs="*", type=Path, help="marker files (TRIAL_grf.mot beside each)")
    ap.add_argument("--model", help="takeoff model .json of optimized_scale_and_markers.osim (else imported)")
    ap.add_argument("--json", help="write the figures here")
    args = ap.parse_args(argv)
    trials = args.trials or [DATA / "DJ1.trc"]
    from cli import main as cli_main
    from takeoff.model import save_model

    model = dropjump_model(args.model)
    figs = {}
    print(f"RMSE of the total GRF, % body weight ({model.mass * 9.80665:.0f} N), X (anterior) / vertical / Z")
    print(f"{'trial':10s} {'window s':12s} " + "".join(f"{label:>22s}" for label, *_ in CHAINS) +
          "   last chain, vertical, plates read " + " / ".join(f"{lag:+.0f}" for lag in LAGS_MS) + " ms later")
    with tempfile.TemporaryDirectory() as tmp:
        mj = save_model(model, Path(tmp) / "model.json")
        for trc in trials:
            r = run_trial(cli_main, model, mj, trc, Path(tmp))
            figs[trc.stem] = r
            print(f"{trc.stem:10s} {r['window_s'][0]:.2f}-{r['window_s'][1]:.2f}  " + "".join(
                f"{' / '.join(f'{v:4.1f}' for v in r['rmse_bw_pct'][label]):>22s}" for label, *_ in CHAINS) +
                "   " + " ".join(f"{v[1]:5.1f}" for v in r["last_chain_plates_read_later_ms"].values()), flush=True)
    if len(figs) > 1:
        mean = {label: np.mean([f["rmse_bw_pct"][label] for f in figs.values()], axis=0).tolist()
                for label, *_ in CHAINS}
        figs["mean"] = mean
        print(f"{'mean':10s} {'':12s} " + "".join(f"{' / '.join(f'{v:4.1f}' for v in mean[label]):>22s}"
                                               for label, *_ in CHAINS))
    print_momentum({k: v for k, v in figs.items() if k != "mean"})
    if args.json:
        Path(args.json).write_text(json.dumps(figs, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
