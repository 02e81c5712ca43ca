"""``takeoff id``: inverse dynamics of a motion with measured or estimated ground reaction forces.

    takeoff id --model M --motion q.mot [--grf G.mot --grf-map 1:calcn_r,2:calcn_l]
               [--estimate-grf iterative|lstsq --grf-out EST.mot [--distal-motion Q_RAW.mot]
                [--upper-body-cutoff HZ] [--upper-body-push-cutoff HZ]]
               [--table-inclination DEG]
               [--cutoff HZ] --out id.sto [--summary-json S]

Output: an OpenSim-style generalised-force .sto (``knee_angle_r_moment``, ``pelvis_ty_force``, ...; N·m / N):
what the muscles balance, so ``takeoff so --id`` can use it. For a coordinate driving coupled joints (the lumbar
spine) that is more than its own joint's moment, which OpenSim's ID reports; the summary's
``joint_moment_peak_abs`` gives those (``takeoff.dynamics.inverse_dynamics`` module doc).
With ``--estimate-grf`` the GRF comes from the kinematics alone (unless ``--grf`` is also given: then the ID
uses the measured GRF and the summary compares the estimate with it). For every contact with a flight on both
sides (a drop jump, not a take-off from a table) the summary's ``momentum_check`` gives the ground's impulse from
the flights' parabolas, the estimate's (and the plates') and the mean force by which each breaks it
(``takeoff.dynamics.momentum``).
"""
from __future__ import annotations

import argparse
import json
import sys


def register(subparsers) -> None:
    from takeoff.model.resolve import MODEL_SCALE_HINT

    p = subparsers.add_parser("id", help="inverse dynamics (measured or kinematics-estimated GRF)",
                              description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--model", required=True,
                   help="takeoff model .json, an OpenSim .osim (imported) or 'default'" + MODEL_SCALE_HINT)
    p.add_argument("--motion", required=True, help="coordinates .mot/.sto (OpenSim IK output or takeoff ik)")
    p.add_argument("--grf", help="measured GRF .mot (OpenSim ExternalLoads columns, ground frame)")
    p.add_argument("--grf-map", default="1:calcn_r,2:calcn_l",
                   help="plate-to-body mapping for --grf (default 1:calcn_r,2:calcn_l), or foot side to plate as "
                        "takeoff so takes it (right=ground_force_1,left=ground_force_2)")
    p.add_argument("--estimate-grf", choices=("iterative", "lstsq"),
                   help="estimate the GRF from the kinematics alone (the study's iteration, or one-step lstsq)")
    p.add_argument("--grf-variant", choices=("free", "table"), default="free",
                   help="free: force and free moment iterated; table: normal force iterated, friction mu*N")
    p.add_argument("--mu", type=float, default=0.018, help="friction coefficient of the table variant")
    p.add_argument("--grf-out", help="write the estimated GRF as an OpenSim GRF .mot")
    p.add_argument("--com-cutoff", default="auto",
                   help="GRF estimation: filter the whole-body CoM on its own at this cutoff (Hz; 'auto' = "
                        "Winter's residual analysis per axis, the default; 'off' = CoM of the filtered angles)")
    p.add_argument("--distal-motion", metavar="Q_RAW.mot",
                   help="GRF estimation from lab markers: the IK of the unfiltered markers (takeoff ik --cutoff "
                        "none; same frames as --motion). While a foot is on the ground, the CoM acceleration above "
                        "--com-cutoff of the shanks, the feet and the thighs' knee ends is taken from it (the "
                        "impact). Not for video keypoints")
    p.add_argument("--upper-body-cutoff", type=float, metavar="HZ",
                   help="GRF estimation from lab markers: the trunk's, head's and arms' share of the CoM along the "
                        "table plane (X, Z) low-passed at HZ instead of --com-cutoff (1 on lab drop jumps: the "
                        "anterior-posterior error is mostly that share); the normal force is unchanged")
    p.add_argument("--upper-body-push-cutoff", type=float, metavar="HZ",
                   help="GRF estimation from lab markers: the trunk's, head's and arms' share of the CoM normal to "
                        "the table low-passed at HZ instead of --com-cutoff in the push, i.e. from 100 ms after "
                        "each touchdown to 100 ms before the lift-off (4 on lab drop jumps: their skin markers "
                        "ring after the landing); the impact and the release keep their bandwidth")
    p.add_argument("--release-time", type=float, help="GRF = 0 from this time on (s; default: detected)")
    p.add_argument("--table-inclination", type=float, default=0.0,
                   help="table inclination in degrees (positive: descending in +X); gravity is rotated by it")
    p.add_argument("--table-edge-x", type=float, help="X of the table edge (m): feet past it are off the table")
    p.add_argument("--cutoff", type=float, default=12.0,
                   help="low-pass cutoff for the coordinates in Hz (default 12; 0 = no filtering; not negative). "
                        "takeoff process picks it by Winter's residual analysis of the per-frame IK (or [processing] "
                        "filter_cutoff_hz), often 3-8 Hz; a processed jump's cutoff is its "
                        "result's filter_cutoff_hz setting")
    p.add_argument("--filter", choices=("opensim", "butterworth"), default="opensim",
                   help="opensim: as OpenSim's ID tool (3rd-order, padded); butterworth: takeoff.kinematics")
    p.add_argument("--compare-window", type=float, nargs=2, metavar=("T0", "T1"),
                   help="with --grf and --estimate-grf: compare over this time window (default: the contact)")
    p.add_argument("--out", required=True, help="generalised forces .sto")
    p.add_argument("--summary-json", help="write figures (residuals, GRF comparison) as JSON")
    p.set_defaults(func=run_id)


def _intervals(time, mask):
    """[[t_start, t_end], ...] s of the True runs of ``mask`` (n,)."""
    from takeoff.dynamics.com_filter import true_runs

    return [[float(time[a]), float(time[b])] for a, b in true_runs(mask)]


def _momentum_check(model, q, time, estimate, measured, table) -> list[dict]:
    """Per contact run with a flight on both sides (takeoff.dynamics.momentum): the ground's impulse from the
    flights' parabolas (CoM of the motion as read), the estimate's and (with --grf) the plates', and the mean
    force by which each breaks the flights' momentum, % BW. One line per run is printed."""
    import numpy as np

    from takeoff.dynamics.com_filter import com_trajectory
    from takeoff.dynamics.momentum import contact_momentum, impulse
    from takeoff.errors import InputError

    bw = model.mass * float(np.linalg.norm(table.gravity))
    try:
        runs = contact_momentum(time, com_trajectory(model, q)[0], estimate.contact, model.mass, table.gravity)
    except InputError as exc:      # a record too short or too coarse for the flights' fits: no check, the rest stands
        print(f"momentum check skipped: {exc.message}", file=sys.stderr)
        return []
    est_force = estimate.total_force()
    plates_force = None if measured is None else sum(ld.force for ld in measured.values())
    out = []
    for run in runs:
        j_est = impulse(time, est_force, run)
        item = {"contact_s": [run.start_s, run.end_s], "flight_fit_rms_m": run.fit_rms_m,
                "flights_impulse_Ns": run.impulse_Ns.tolist(), "estimate_impulse_Ns": j_est.tolist(),
                "estimate_mean_offset_bw_pct": (100 * run.mean_offset(j_est) / bw).tolist()}
        line = (f"momentum check, contact {run.start_s:.3f}-{run.end_s:.3f} s: impulse along Y from the flights "
                f"{run.impulse_Ns[1]:.1f} N·s, the estimate {j_est[1]:.1f} "
                f"({item['estimate_mean_offset_bw_pct'][1]:+.1f} % BW on average)")
        if plates_force is not None:
            j_pl = impulse(time, plates_force, run)
            item["plates_impulse_Ns"] = j_pl.tolist()
            item["plates_mean_offset_bw_pct"] = (100 * run.mean_offset(j_pl) / bw).tolist()
            line += f", the plates {j_pl[1]:.1f} ({item['plates_mean_offset_bw_pct'][1]:+.1f} % BW)"
        out.append(item)
        print(line + f"; flight fits {1000 * run.fit_rms_m:.1f} mm RMS")
    return out


def sides_to_bodies(mapping, model):
    """``--grf-map`` as ``takeoff so`` spells it (``right=ground_force_1,left=ground_force_2``: foot side = plate
    prefix) turned into this command's PLATE:BODY form, each side's body that of its 2nd-metatarsal contact (the
    body the GRF estimate loads); any other text unchanged."""
    if not isinstance(mapping, str) or "=" not in mapping or ":" in mapping:
        return mapping
    from takeoff.dynamics.inverse_dynamics import foot_body
    from takeoff.errors import InputError

    out = []
    for item in (i.strip() for i in mapping.split(",") if i.strip()):
        side, _, prefix = item.partition("=")
        if side.strip() not in ("right", "left") or not prefix.strip():
            raise InputError(f"--grf-map item {item!r}: expected PLATE:BODY (e.g. 1:calcn_r) or SIDE=PLATE "
                             "(e.g. right=ground_force_1)")
        out.append(f"{prefix.strip()}:{foot_body(model, side.strip())}")
    return ",".join(out)


def check_grf_span(t_grf, loads, time, mapping, path, *, motion="the motion", model=None, q=None) -> None:
    """InputError (naming both files) when the GRF file ``path`` does not cover the motion's frames; warnings
    (stderr) when it carries no load over the motion, a mapped plate is zero throughout, or (with ``model`` and
    ``q``) a loaded plate's centre of pressure is far from its foot (``grf_files.check_grf_for_motion``)."""
    from takeoff.dynamics.grf_files import check_grf_for_motion, parse_grf_map

    plates = parse_grf_map(mapping)
    labels = {body: f"plate {', '.join(k for k, b in plates.items() if b == body)} (--grf-map to {body})"
              for body in loads}
    for msg in check_grf_for_motion(t_grf, loads, time, path, motion, labels=labels, model=model, q=q):
        print_file_warning(path, msg)


def print_file_warning(path, msg: str) -> None:
    """Print ``warning: <file>: <message>`` to stderr (a CLI's warning about one of its input files)."""
    print(f"warning: {path}: {msg}", file=sys.stderr)


def run_id(args) -> int:
    import numpy as np

    from takeoff.dynamics import TableFrame, estimate_grf, inverse_dynamics, read_grf_mot, write_grf_mot
    from takeoff.dynamics.filtering import opensim_coordinate_filter
    from takeoff.dynamics.grf_files import resample_loads
    from takeoff.dynamics.grf_validation import grf_rmse
    from takeoff.dynamics.inverse_dynamics import foot_body
    from takeoff.errors import InputError
    from takeoff.fileio import atomic_write_text, check_outputs
    from takeoff.kinematics.motion import read_motion
    from takeoff.opensim_files import write_storage

    from takeoff.model.resolve import model_input_paths, note_if_default

    inputs = [*model_input_paths(args.model)] + [p for p in (args.motion, args.grf, args.distal_motion) if p]
    check_outputs({"--out": args.out, "--grf-out": args.grf_out, "--summary-json": args.summary_json},
                  inputs=inputs)
    if not args.grf and not args.estimate_grf:
        print("takeoff id: no --grf and no --estimate-grf: inverse dynamics without ground reaction "
              "(the pelvis residual carries all of it)", file=sys.stderr)
    if args.grf_out and not args.estimate_grf:
        raise InputError("--grf-out needs --estimate-grf")
    if args.distal_motion and (not args.estimate_grf or str(args.com_cutoff).lower() == "off"):
        raise InputError("--distal-motion needs --estimate-grf and a --com-cutoff (not 'off')", args.distal_motion)
    for flag, value in (("--upper-body-cutoff", args.upper_body_cutoff),
                        ("--upper-body-push-cutoff", args.upper_body_push_cutoff)):
        if value is not None and (not args.estimate_grf or str(args.com_cutoff).lower() == "off"):
            raise InputError(f"{flag} needs --estimate-grf and a --com-cutoff (not 'off')")
    for flag, value in (("--cutoff", args.cutoff), ("--mu", args.mu)):     # the upper-body ones: below
        if not value >= 0:
            raise InputError(f"{flag} must not be negative; got {value:g}")
    from takeoff.kinematics.cli import load_any_model

    model = load_any_model(args.model)
    time, q = read_motion(args.motion, model, warn=lambda msg: print_file_warning(args.motion, msg))
    for flag, what, value in (("--upper-body-cutoff", "upper-body cutoff", args.upper_body_cutoff),
                              ("--upper-body-push-cutoff", "upper-body push cutoff", args.upper_body_push_cutoff)):
        if value is not None:
            from takeoff.kinematics.filtering import check_below_nyquist, sample_rate

            try:
                check_below_nyquist(what, value, sample_rate(time))   # before any work
            except InputError as exc:
                raise InputError(f"{flag}: {exc.message}", args.motion) from None
    q_distal = None
    if args.distal_motion:
        t_d, q_distal = read_motion(args.distal_motion, model)
        if t_d.shape != time.shape or not np.allclose(t_d, time, atol=1e-6):
            raise InputError(f"{len(t_d)} frames ({t_d[0]:g}-{t_d[-1]:g} s) where --motion {args.motion} has "
                             f"{len(time)} ({time[0]:g}-{time[-1]:g} s): expected the same frames",
                             args.distal_motion)
    cutoff = args.cutoff if args.cutoff and args.cutoff > 0 else None
    if args.filter == "opensim":
        q_f, qd, qdd = opensim_coordinate_filter(q, time, cutoff)
    else:
        from takeoff.kinematics.filtering import derivatives

        q_f, qd, qdd = derivatives(q, time, cutoff)
    table = TableFrame.from_degrees(args.table_inclination, edge_x=args.table_edge_x)
    summary: dict = {"model": str(args.model), "motion": str(args.motion), "frames": int(len(time)),
                     "mass_kg": float(model.mass), "cutoff_hz": cutoff, "filter": args.filter,
                     "gravity": [float(v) for v in table.gravity]}
    measured = None
    if args.grf:
        args.grf_map = sides_to_bodies(args.grf_map, model)
        t_grf, loads = read_grf_mot(args.grf, args.grf_map, warn=lambda msg: print_file_warning(args.grf, msg))
        for body in loads:
            if body not in model.body_names:
                raise InputError(f"--grf-map body {body!r} is not a body of the model "
                                 f"({', '.join(model.body_names[:8])}...)", args.grf)
        check_grf_span(t_grf, loads, time, args.grf_map, args.grf, motion=args.motion, model=model, q=q_f)
        # within the check's tolerance past the GRF's ends, its edge values (not zero)
        measured = resample_loads(t_grf, loads, np.clip(time, t_grf[0], t_grf[-1]))
    estimate = None
    if args.estimate_grf:
        from takeoff.dynamics.grf_estimation import detect_contact

        contact = detect_contact(model, q_f, time, table)     # table edge and surface from the flags
        if args.release_time is not None:
            contact &= (time < args.release_time)[:, None]
        q_e, qd_e, qdd_e = q_f, qd, qdd
        if str(args.com_cutoff).lower() != "off":
            from takeoff.dynamics.com_filter import com_consistent_kinematics

            try:
                cut = "auto" if str(args.com_cutoff).lower() == "auto" else float(args.com_cutoff)
            except ValueError:
                raise InputError(f"--com-cutoff {args.com_cutoff!r}: expected a number (Hz), auto or off") from None
            if cut != "auto" and not cut > 0:
                raise InputError(f"--com-cutoff must be > 0 Hz (or auto / off); got {args.com_cutoff}")
            try:
                q_e, qd_e, qdd_e, info = com_consistent_kinematics(model, q, q_f, qd, qdd, time, cutoff=cut,
                                                                   q_distal=q_distal, contact=contact,
                                                                   upper_body_cutoff=args.upper_body_cutoff,
                                                                   upper_body_push_cutoff=args.upper_body_push_cutoff)
            except InputError as exc:
                if q_distal is None or exc.path is not None:
                    raise
                raise InputError(exc.message, args.distal_motion) from None
            summary["com_cutoff_hz"] = list(info.cutoff_hz)
            if q_distal is not None:
                summary["distal_motion"] = str(args.distal_motion)
            if args.upper_body_cutoff is not None:
                summary["upper_body_cutoff_hz"] = float(args.upper_body_cutoff)
            if args.upper_body_push_cutoff is not None:
                from takeoff.dynamics.com_filter import PUSH_AFTER_TOUCHDOWN_S, PUSH_BEFORE_LIFTOFF_S, PUSH_RAMP_S

                summary["upper_body_push_cutoff_hz"] = float(args.upper_body_push_cutoff)
                summary["upper_body_push_window_s"] = {"after_touchdown": PUSH_AFTER_TOUCHDOWN_S,
                                                       "before_liftoff": PUSH_BEFORE_LIFTOFF_S, "ramp": PUSH_RAMP_S}
            summary["com_root_shift_rms_m"] = info.shift_rms_m
        estimate = estimate_grf(model, q_e, qd_e, qdd_e, time, method=args.estimate_grf,
                                table=table if args.grf_variant == "table" else None, mu=args.mu,
                                contact=contact, gravity=table.gravity)
        summary["grf_estimate"] = {
            "method": estimate.method, "variant": estimate.variant, "iterations": estimate.iterations,
            "converged": estimate.converged, "residual_rms_in_contact": estimate.residual_rms,
            "contact_intervals_s": {s: _intervals(time, estimate.contact[:, i])
                                    for i, s in enumerate(("right", "left"))}}
        if args.grf_out:
            est_loads = {foot_body(model, s): fl for s, fl in estimate.grf.items()}
            path, plate_map = write_grf_mot(args.grf_out, time, est_loads)
            summary["grf_estimate"]["grf_out"] = str(path)
            summary["grf_estimate"]["grf_map"] = plate_map
            print(f"estimated GRF -> {path} (plates {plate_map})")
        if measured is not None:
            by_side = {s: measured[foot_body(model, s)] for s in ("right", "left")
                       if foot_body(model, s) in measured}
            on = tuple(args.compare_window) if args.compare_window else estimate.contact.any(axis=1)
            summary["grf_estimate"]["vs_measured_in_contact"] = grf_rmse(
                estimate.grf, by_side, time, on, model.mass * 9.80665)
        summary["grf_estimate"]["momentum_check"] = _momentum_check(model, q, time, estimate, measured, table)
    if measured is not None:
        result = inverse_dynamics(model, q_f, qd, qdd, grf=measured, gravity=table.gravity)
    elif estimate is not None:
        result = estimate.id_result
    else:
        result = inverse_dynamics(model, q_f, qd, qdd, gravity=table.gravity)
    gf = result.generalized_forces
    write_storage(args.out, time, gf.names, gf.values, title="Inverse Dynamics Generalized Forces")
    summary["out"] = str(args.out)
    summary["pelvis_residual_rms"] = result.residual_rms
    summary["residual_point"] = result.residual_point_name
    peaks = {n: float(np.nanmax(np.abs(gf.values[:, i]))) for i, n in enumerate(gf.names)}
    summary["peak_abs"] = peaks
    jm = result.joint_moments   # at each coordinate's own joint (OpenSim ID's convention); differs for couplers
    summary["joint_moment_peak_abs"] = {n: float(np.nanmax(np.abs(jm.values[:, i]))) for i, n in enumerate(jm.names)}
    rr = result.residual_rms
    print(f"inverse dynamics: {len(time)} frames, {len(gf.names)} coordinates -> {args.out}; pelvis residual "
          f"RMS F=({rr['Fx']:.1f}, {rr['Fy']:.1f}, {rr['Fz']:.1f}) N, M=({rr['Mx']:.1f}, {rr['My']:.1f}, "
          f"{rr['Mz']:.1f}) N·m about the {result.residual_point_name}")
    if args.summary_json:
        atomic_write_text(args.summary_json, json.dumps(summary, indent=2, default=float) + "\n")
    note_if_default(args.model, "id")
    return 0
