"""Accuracy of ``takeoff so`` against OpenSim's StaticOptimization on DJ1 (push-off, 1.50-2.10 s).

    python benchmarks/bench_so_accuracy.py --model-json DJ.json [--start 1.5 --end 2.1] [--id-source grf|opensim]

DJ.json: the imported ``optimized_scale_and_markers.osim`` with muscles (``takeoff model import``). The joint
moments come from takeoff's inverse dynamics with the measured GRF (default) or from OpenSim's ID table.
Three settings are solved: the issue's (De Groote curves with passive fibre forces, activations >= 0),
OpenSim's (passive forces left out, activations >= 0.01, which is what OpenSim 4.6 StaticOptimization does), and
OpenSim's with the Millard 2012 curves the model's muscles declare (``curves="millard"``, each muscle's curve
properties as stored with the model by ``takeoff model import``, or read from ``--osim`` when given). Prints,
for every muscle, the activation RMS against ``DJ1_so_StaticOptimization_activation.sto`` with what explains a
difference (normalised fibre length, active force-length of both curve families there, passive force,
reserves), and the joint-moment check.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
DATA = ROOT.parent / "shared" / "data" / "dropjump_subject4"
from takeoff.muscles.opensim_compare import MAJOR_LEG_MUSCLES as MAJOR  # noqa: E402


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--model-json", type=Path, required=True)
    ap.add_argument("--start", type=float, default=1.5)
    ap.add_argument("--end", type=float, default=2.1)
    ap.add_argument("--filter-hz", type=float, default=12.0)
    ap.add_argument("--id-source", choices=("grf", "opensim"), default="grf")
    ap.add_argument("--solver", default="daqp")
    ap.add_argument("--osim", type=Path, default=None,
                    help="an .osim whose Millard curve properties the Millard run uses (default: those stored with "
                         "the model)")
    args = ap.parse_args()

    from takeoff.kinematics.filtering import derivatives
    from takeoff.model.model import load_model
    from takeoff.muscles.cli import parse_grf_map, read_grf, read_motion, resample_table
    from takeoff.muscles import curves, millard
    from takeoff.muscles.from_model import (millard_curve_properties, moments_on_independent_coordinates,
                                            static_optimisation)
    from takeoff.muscles.static_optimisation import muscle_force_terms
    from takeoff.opensim_files import read_storage
    from takeoff.results import NamedArray

    model = load_model(args.model_json)
    ms = model.require_muscles()
    time, q = read_motion(model, DATA / "DJ1_ik.mot", args.start - 0.2, args.end + 0.2)   # margins for the filter
    qf, qd, qdd = derivatives(q, time, args.filter_hz)
    keep = (time >= args.start - 1e-9) & (time <= args.end + 1e-9)
    ident_table = read_storage(DATA / "opensim_reference" / "DJ1_id.sto")
    tau_os = NamedArray(ident_table.names, resample_table(ident_table, time, "DJ1_id.sto", "ID"), "N·m")
    if args.id_source == "grf":
        from takeoff.dynamics.inverse_dynamics import inverse_dynamics

        grf = read_grf(DATA / "DJ1_grf.mot", parse_grf_map(str(DATA / "opensim_reference" / "DJ1_external_loads.xml")),
                       time)
        tau = inverse_dynamics(model, qf, qd, qdd, grf=grf).generalized_forces
        a = moments_on_independent_coordinates(model, tau)
        b = moments_on_independent_coordinates(model, tau_os)
        print("takeoff ID (measured GRF) vs OpenSim ID, push-off RMS N·m: " + ", ".join(
            f"{c} {np.sqrt(np.mean((a[c][keep] - b[c][keep]) ** 2)):.1f}" for c in
            ("hip_flexion_r", "knee_angle_r", "ankle_angle_r", "hip_flexion_l", "knee_angle_l", "ankle_angle_l")))
    else:
        tau = tau_os
    tau_k = NamedArray(tau.names, tau.values[keep], tau.units)
    ref_table = read_storage(DATA / "opensim_reference" / "DJ1_so_StaticOptimization_activation.sto")
    t = time[keep]
    rows = [int(np.argmin(np.abs(ref_table.time - ti))) for ti in t]
    runs = {
        "issue (passive on, a>=0)": dict(include_passive=True, min_activation=0.0),
        "OpenSim-like (passive off, a>=0.01)": dict(include_passive=False, min_activation=0.01),
        "Millard, OpenSim-like": dict(include_passive=False, min_activation=0.01, curves="millard",
                                      curve_source=None if args.osim is None else str(args.osim)),
    }
    results = {k: static_optimisation(model, qf[keep], qd[keep], tau_k, time=t, solver=args.solver, **kw)
               for k, kw in runs.items()}
    lengths, rates = ms.lengths_and_rates(qf[keep][:, [model.coordinate_names.index(c) for c in ms.coordinate_names]],
                                          qd[keep][:, [model.coordinate_names.index(c) for c in ms.coordinate_names]])
    _, passive, state = muscle_force_terms(ms, lengths, rates)
    print(f"Millard curve properties: {results['Millard, OpenSim-like'].settings['curves']}")
    props, _ = millard_curve_properties(ms, None if args.osim is None else str(args.osim), args.model_json)
    ln_max = state["norm_fibre_length"].max(axis=0)
    fl_dg = curves.active_force_length(ln_max)
    fl_mi = millard.per_muscle("ActiveForceLengthCurve", ln_max, props)
    print(f"\n{len(t)} frames {t[0]:.2f}-{t[-1]:.2f} s; activation RMS vs OpenSim (* = major leg muscle)")
    print(f"{'muscle':14s} " + " ".join(f"{k[:22]:>22s}" for k in runs) + "   max l/lopt  f_L DG / Millard there"
          "  peak passive N (DG)")
    figures = {k: {} for k in runs}
    for i, name in enumerate(ms.names):
        if name not in ref_table.names:
            continue
        ref = ref_table.column(name)[rows]
        line = []
        for k, r in results.items():
            rms = float(np.sqrt(np.mean((r.activations[name] - ref) ** 2)))
            figures[k][name] = rms
            line.append(f"{rms:22.3f}")
        star = "*" if name.rsplit("_", 1)[0] in MAJOR else " "
        print(f"{star}{name:13s} " + " ".join(line) + f"   {ln_max[i]:10.2f}  {fl_dg[i]:10.3f} / {fl_mi[i]:.3f}"
              f"  {passive[:, i].max():19.0f}")
    for k, r in results.items():
        major = {n: v for n, v in figures[k].items() if n.rsplit("_", 1)[0] in MAJOR}
        worst = max(major, key=major.get)
        print(f"\n[{k}] major leg muscles: {sum(v <= 0.10 for v in major.values())}/{len(major)} within 0.10 RMS, "
              f"mean {np.mean(list(major.values())):.3f}, worst {worst} {major[worst]:.3f}; all muscles mean "
              f"{np.mean(list(figures[k].values())):.3f}; {np.mean(r.solve_ms):.2f} ms/frame")
        spanned = r.settings["qp_coordinates"]
        small = np.zeros_like(r.reserves.values, dtype=bool)
        # |muscles - tau| on the coordinates that have reserves (the torque-driven ones, arms, have actuators)
        cols = [list(r.muscle_moments.names).index(c) for c in r.reserves.names]
        err = np.abs(r.muscle_moments.values - r.tau.values)[:, cols]
        for j, c in enumerate(r.reserves.names):
            if c in spanned:
                small[:, j] = np.abs(r.reserves.values[:, j]) < 1.0
        print(f"  moment balance |muscles + reserve - tau| max {np.abs(r.moment_error.values).max():.2e} N·m; "
              f"where |reserve| < 1 N·m ({small.sum()} frame-coordinates): |muscles - tau| < 0.1 N·m in "
              f"{(err[small] < 0.1).mean() * 100:.1f}%, max {err[small].max() if small.any() else 0:.3f}")
        per = []
        for j, c in enumerate(r.reserves.names):
            if c in spanned and small[:, j].any():
                per.append(f"{c} {err[small[:, j], j].max():.3f}")
        print("  per coordinate, max |muscles - tau| N·m over frames with |reserve| < 1: " + ", ".join(per))
        over = [(t, c) for j, c in enumerate(r.reserves.names) if c in spanned
                for t in np.flatnonzero(small[:, j] & (err[:, j] >= 0.1))]
        names = list(r.activations.names)
        saturated = sum(any(names[i] in r.frames_at_upper_bound.get(int(t), ())
                            for i in np.flatnonzero(r.torque_contributions[c].values[t] != 0.0)) for t, c in over)
        print(f"  of the {len(over)} frame-coordinates with |muscles - tau| >= 0.1 N·m and |reserve| < 1 N·m, "
              f"{saturated} have a muscle spanning the coordinate at full activation (the reserve makes up "
              f"what the muscles cannot)")
        peaks = {c: float(np.abs(r.reserves[c]).max()) for c in spanned if np.abs(r.reserves[c]).max() > 1.0}
        print(f"  reserves > 1 N·m: {len({d['frame'] for d in r.reserve_report})} frames; peaks "
              + ", ".join(f"{c} {v:.1f}" for c, v in sorted(peaks.items(), key=lambda x: -x[1])))
    print("note: timings on a shared 2-core machine under load from other jobs")
    return 0


if __name__ == "__main__":
    sys.exit(main())
