"""``takeoff so``: static optimisation from a motion and joint moments (an ID table, or GRF run through ID).

    takeoff so --model M.json --motion q.mot (--id id.sto | --grf G.mot --grf-map MAP) --out DIR
               [--summary-json S] [--start T0] [--end T1] [--filter-hz 12] [--weighting none|volume]
               [--min-activation 0] [--ignore-passive] [--solver daqp] [--reserve-threshold 1]
               [--residual-threshold F] [--reserve-limit L] [--curves degroote|millard|model]
               [--curve-properties OSIM|defaults]

MAP is an OpenSim ExternalLoads .xml (each ExternalForce is applied to its applied_to_body) or
``right=ground_force_1,left=ground_force_2`` (column prefixes of the GRF file: ``<p>_v[xyz]`` force N,
``<p>_p[xyz]`` point m, ``<p>_m[xyz]`` moment N·m, ground frame).

--curves: De Groote et al. (2016) muscle curves (default), OpenSim's Millard 2012 curves, or 'model' (Millard when
every muscle of the model is a Millard2012EquilibriumMuscle / Millard2012AccelerationMuscle, else De Groote).
Millard curve properties are those stored with the model (``takeoff model import`` keeps each muscle's), or, for
a model imported without them, those of the .osim the muscles were imported from when it is still there (else
OpenSim's defaults); --curve-properties (an .osim, or 'defaults') overrides both.
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np


def register(subparsers) -> None:
    p = subparsers.add_parser("so", help="static optimisation: muscle activations, forces, torque contributions",
                              description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    from takeoff.model.resolve import MODEL_SCALE_HINT

    p.add_argument("--model", required=True,
                   help="takeoff model file (.json) with muscles, or 'default'" + MODEL_SCALE_HINT)
    p.add_argument("--motion", required=True, help="coordinates .mot (OpenSim IK layout)")
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument("--id", dest="id_table", help="inverse dynamics .sto (generalised forces)")
    src.add_argument("--grf", help="ground reaction forces .mot (needs --grf-map)")
    p.add_argument("--grf-map", help="ExternalLoads .xml, or side=prefix pairs: right=ground_force_1,left=...")
    p.add_argument("--out", required=True, help="output folder")
    p.add_argument("--summary-json", help="write the quality summary (reserves, bounds, timing) here")
    p.add_argument("--start", type=float, default=None, help="first time, s")
    p.add_argument("--end", type=float, default=None, help="last time, s")
    p.add_argument("--filter-hz", type=float, default=12.0,
                   help="low-pass cutoff for coordinates, Hz (default 12; 0: none; not negative); use the "
                        "takeoff id --cutoff the joint moments were computed with")
    p.add_argument("--weighting", choices=("none", "volume"), default="none", help="activation cost weights")
    p.add_argument("--min-activation", type=float, default=0.0, help="lower activation bound (OpenSim: 0.01)")
    p.add_argument("--ignore-passive", action="store_true",
                   help="leave passive fibre forces out, as OpenSim 4's StaticOptimization does")
    p.add_argument("--solver", default="daqp", help="CasADi QP plugin (daqp, osqp, proxqp, qpoases, highs, qrqp)")
    p.add_argument("--reserve-threshold", type=float, default=1.0,
                   help="report reserves above this on muscle-driven coordinates, N·m")
    p.add_argument("--residual-threshold", type=float, default=None,
                   help="also report pelvis residuals above this (N, N·m)")
    p.add_argument("--reserve-limit", type=float, default=None,
                   help="bound |reserve| on muscle-driven coordinates (N·m); frames needing more are infeasible")
    p.add_argument("--curves", choices=("degroote", "millard", "model"), default="degroote",
                   help="muscle curves: De Groote 2016, Millard 2012 (OpenSim), or what the model's muscles use")
    p.add_argument("--curve-properties", default=None,
                   help="Millard curve properties: an .osim or 'defaults' (default: those stored with the "
                        "model, else its source .osim)")
    p.set_defaults(func=run_so)


def read_motion(model, path, start, end, *, warn=None):
    """(time (n,) s, q (n, model.n_coordinates) rad / m) from a .mot, within [start, end]; locked
    coordinates absent from the file are held at the model's default. ``warn`` (a callable taking one message)
    is told of columns that are no coordinate of the model (``takeoff.kinematics.motion.unknown_columns_message``)."""
    from takeoff.errors import InputError
    from takeoff.kinematics.motion import unknown_columns_message
    from takeoff.opensim_files import read_storage

    table = read_storage(path)
    if warn is not None and (msg := unknown_columns_message(table.names, model)):
        warn(msg)
    keep = np.ones(table.time.shape[0], bool)
    if start is not None:
        keep &= table.time >= start - 1e-9
    if end is not None:
        keep &= table.time <= end + 1e-9
    if keep.sum() < 6:
        raise InputError(f"fewer than 6 frames between {start} and {end} s (the file spans "
                         f"{table.time[0]:.3f}-{table.time[-1]:.3f} s)", path)
    q = np.tile(np.asarray(model.default_q, dtype=float), (int(keep.sum()), 1))
    missing = []
    for j, (name, kind) in enumerate(zip(model.coordinate_names, model.coordinate_types)):
        if name in table.names:
            col = table.column(name)[keep]
            q[:, j] = np.deg2rad(col) if table.in_degrees and str(kind).lower().startswith("rot") else col
        elif not model.locked[j]:
            missing.append(name)
    if missing:
        raise InputError(f"motion lacks the model coordinates {', '.join(missing)}", path)
    return table.time[keep], q


def resample_table(table, time, path, what):
    """Every column of ``table`` linearly interpolated at ``time`` (n,); InputError if it does not cover it."""
    from takeoff.errors import InputError

    if time[0] < table.time[0] - 1e-6 or time[-1] > table.time[-1] + 1e-6:
        raise InputError(f"{what} spans {table.time[0]:.3f}-{table.time[-1]:.3f} s but the motion needs "
                         f"{time[0]:.3f}-{time[-1]:.3f} s", path)
    return np.column_stack([np.interp(time, table.time, table.values[:, k]) for k in range(len(table.names))])


def parse_grf_map(text: str) -> dict[str, str]:
    """'right=ground_force_1,left=ground_force_2' -> {'right': prefix, 'left': prefix}; an ExternalLoads .xml ->
    {applied_to_body: prefix} (e.g. {'calcn_r': 'ground_force_1'}). Keys are what inverse dynamics takes."""
    from takeoff.errors import InputError

    if text.lower().endswith(".xml"):
        import xml.etree.ElementTree as ET

        try:
            root = ET.parse(text).getroot()
        except (OSError, ET.ParseError) as exc:
            raise InputError(f"cannot read external loads ({exc})", text) from None
        out = {}
        for ef in root.iter("ExternalForce"):
            body = (ef.findtext("applied_to_body") or "").strip()
            ident = (ef.findtext("force_identifier") or "").strip()
            if body and ident.endswith("_v"):
                out[body] = ident[:-2]          # applied to that body, as OpenSim does
        if not out:
            raise InputError("no ExternalForce with an applied_to_body and a force_identifier '<prefix>_v'", text)
        return out
    out = {}
    for part in text.split(","):
        side, _, prefix = part.partition("=")
        side = {"r": "right", "l": "left"}.get(side.strip(), side.strip())
        if side not in ("right", "left") or not prefix.strip():
            raise InputError(f"--grf-map: expected right=PREFIX,left=PREFIX or an .xml, found {text!r}")
        out[side] = prefix.strip()
    return out


def read_grf(path, mapping: dict[str, str], time: np.ndarray, *, motion=None, model=None, q=None, warn=None):
    """FootLoads per side or body (``mapping`` keys) from an OpenSim GRF .mot (ground frame), resampled at
    ``time``; moments ``<p>_m[xyz]`` are taken as free moments (zero when the columns are absent). InputError
    when the file does not cover ``time`` (``takeoff.dynamics.grf_files.check_grf_for_motion``, naming the
    ``motion`` file); ``warn`` (a callable taking one message) is told of plates and columns left out, of a GRF
    without load over the motion and (with ``model`` and ``q`` (n, nq) at ``time``) of loads far from the feet."""
    from takeoff.dynamics.grf_files import check_grf_for_motion, grf_column_warnings, resample_loads
    from takeoff.errors import InputError
    from takeoff.opensim_files import read_storage
    from takeoff.results import FootLoad

    table = read_storage(path)
    raw = {}
    for side, prefix in mapping.items():
        cols = {}
        for key in ("v", "p", "m"):
            names = [f"{prefix}_{key}{ax}" for ax in "xyz"]
            lacking = [n for n in names if n not in table.names]
            if lacking and key != "m":
                raise InputError(f"GRF file lacks {', '.join(lacking)} (for {side} = {prefix})", path)
            cols[key] = np.zeros((len(table.time), 3)) if lacking else \
                np.column_stack([table.column(n) for n in names])
        raw[side] = FootLoad(force=cols["v"], point=cols["p"], moment=cols["m"])
    bodies = {}
    if model is not None:
        from takeoff.dynamics.inverse_dynamics import foot_body

        for side in raw:
            try:
                bodies[side] = side if side in model.body_names else foot_body(model, side)
            except InputError:      # inverse dynamics names it; the check just skips it
                pass
    msgs = grf_column_warnings(table.names, table.values, set(mapping.values()))
    msgs += check_grf_for_motion(table.time, raw, time, path, motion or "the motion", model=model, q=q,
                                 bodies=bodies, labels={s: f"{s} = {p}" for s, p in mapping.items()},
                                 hint="; or analyse part of the motion with --start/--end")
    for msg in msgs if warn is not None else ():
        warn(msg)
    # the edge values held within the check's tolerance past the GRF's ends (as takeoff id)
    return resample_loads(table.time, raw, np.clip(time, table.time[0], table.time[-1]))


def read_id_table(path, model, time):
    """The joint moments of an ID table (``*_moment`` / ``*_force`` columns) at ``time``; InputError naming the
    file when it has no such columns or lacks the model's coordinates."""
    from takeoff.errors import InputError
    from takeoff.muscles.from_model import _SUFFIXES, moments_on_independent_coordinates
    from takeoff.opensim_files import read_storage
    from takeoff.results import NamedArray

    table = read_storage(path)
    from takeoff.opensim_files import JOINT_MOMENTS_TITLE

    if table.title == JOINT_MOMENTS_TITLE:
        raise InputError("this file holds a jump's joint moments (each coordinate at its own joint), not the "
                         "generalised forces static optimisation balances (they differ for a coordinate that drives "
                         "coupled joints, such as the lumbar spine): give the jump's _generalized_forces.sto", path)
    if not any(n.endswith(_SUFFIXES) for n in table.names):
        raise InputError(f"no *_moment / *_force columns (found {', '.join(table.names[:6])}"
                         f"{'...' if len(table.names) > 6 else ''}): expected the generalised forces of takeoff id "
                         "or OpenSim's inverse dynamics (knee_angle_r_moment, pelvis_ty_force, ...)", path)
    tau = NamedArray(table.names, resample_table(table, time, path, "inverse dynamics table"), "N·m")
    try:
        moments_on_independent_coordinates(model, tau)      # the model's coordinates are there
    except InputError as exc:
        raise InputError(f"{exc.message}; is it the inverse dynamics of another model?", path) from None
    return tau


def run_so(args) -> int:
    """Errors (TakeoffError) go to the CLI's main, which prints ``takeoff so: error: ...`` and returns 1."""
    return _run(args)


def _run(args) -> int:
    from takeoff.errors import InputError
    from takeoff.fileio import check_outputs, refuse_to_overwrite_input
    from takeoff.kinematics.filtering import derivatives
    from takeoff.model.resolve import load_model_arg, model_input_paths, note_if_default
    from takeoff.muscles.from_model import static_optimisation
    from takeoff.muscles.so_files import write_so_outputs

    check_outputs({"--summary-json": args.summary_json}, {"--out": args.out},
                  [*model_input_paths(args.model), args.motion, args.id_table, args.grf])
    if args.filter_hz < 0:
        raise InputError(f"--filter-hz must not be negative (0: no filter); got {args.filter_hz:g}")
    from takeoff.dynamics.cli import print_file_warning

    model = load_model_arg(args.model, osim=False)
    model.require_muscles()
    # filter the whole motion, then keep the window
    time, q = read_motion(model, args.motion, None, None, warn=lambda msg: print_file_warning(args.motion, msg))
    q_f, qd, qdd = derivatives(q, time, args.filter_hz if args.filter_hz > 0 else None)
    keep = np.ones(time.shape[0], bool)
    if args.start is not None:
        keep &= time >= args.start - 1e-9
    if args.end is not None:
        keep &= time <= args.end + 1e-9
    if not keep.any():
        raise InputError(f"no frames between {args.start} and {args.end} s (the motion spans "
                         f"{time[0]:.3f}-{time[-1]:.3f} s)", args.motion)
    time, q_f, qd, qdd = time[keep], q_f[keep], qd[keep], qdd[keep]
    if args.id_table:
        tau = read_id_table(args.id_table, model, time)
    else:
        if not args.grf_map:
            raise InputError("--grf needs --grf-map (an ExternalLoads .xml or right=PREFIX,left=PREFIX)")
        try:
            from takeoff.dynamics.inverse_dynamics import inverse_dynamics
        except ImportError as exc:
            raise InputError(f"--grf needs takeoff.dynamics.inverse_dynamics, unavailable ({exc}); use --id") from None
        grf = read_grf(args.grf, parse_grf_map(args.grf_map), time, motion=args.motion, model=model, q=q_f,
                       warn=lambda msg: print_file_warning(args.grf, msg))
        tau = inverse_dynamics(model, q_f, qd, qdd, grf=grf).generalized_forces
    out = Path(args.out)
    for name in ("activations.sto", "forces.sto", "reserves.sto"):
        refuse_to_overwrite_input(out / name, [args.motion, args.id_table or args.grf])
    result = static_optimisation(model, q_f, qd, tau, time=time, weighting=args.weighting,
                                 min_activation=args.min_activation, include_passive=not args.ignore_passive,
                                 solver=args.solver, reserve_threshold=args.reserve_threshold,
                                 residual_threshold=args.residual_threshold, reserve_limit=args.reserve_limit,
                                 curves=args.curves, curve_source=args.curve_properties)
    files = write_so_outputs(result, out, args.summary_json)
    if "not found" in result.settings["curves"]:
        print("warning: the .osim the muscles were imported from was not found; the Millard curves use OpenSim's "
              "default curve properties (give the .osim with --curve-properties, or re-import the model: takeoff "
              "model import stores them with it)", file=sys.stderr)
    s = result.summary()
    print(f"static optimisation: {s['frames']} frames, {s['muscles']} muscles, {s['mean_solve_ms']:.2f} ms/frame "
          f"({args.solver}); curves: {result.settings['curves']}; wrote {', '.join(p.name for p in files.values())} "
          f"to {out}")
    if s["infeasible_frames"]:
        print(f"INFEASIBLE: {len(s['infeasible_frames'])} frame(s) (reserve limit exceeded or solver failed; "
              f"their reserves come from an unbounded re-solve): frames {s['infeasible_frames'][:20]}")
    if result.reserve_report:
        print(f"{len(s['frames_needing_reserves'])} frame(s) need reserves above {args.reserve_threshold} N·m "
              "on muscle-driven coordinates (the muscles cannot produce these moments):")
        for r in result.reserve_report[:20]:
            print(f"  t={r['time']:.3f} s  {r['coordinate']}: reserve {r['reserve']:+.2f}")
        if len(result.reserve_report) > 20:
            print(f"  ... {len(result.reserve_report) - 20} more (see reserves.sto / the summary JSON)")
    if result.frames_at_upper_bound:
        print(f"{len(result.frames_at_upper_bound)} frame(s) with muscles at full activation")
    peak = {k: v for k, v in s["peak_abs_reserve"].items() if v > 0}
    print("peak |reserve|: " + json.dumps({k: round(v, 3) for k, v in peak.items()}))
    if s.get("peak_abs_actuator"):
        print("peak |torque actuator| (torque-driven coordinates, not reserves): "
              + json.dumps({k: round(v, 3) for k, v in s["peak_abs_actuator"].items()}))
    note_if_default(args.model, "so")
    return 0
