"""``takeoff init | process | validate | demo``: the main job and its checks."""
from __future__ import annotations

import argparse


def _int_in(lo: int, hi: int | None = None):
    """An argparse type: a whole number from ``lo`` (to ``hi``), refused with the range otherwise."""
    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected a whole number, found {text!r}") from None
        if value < lo or (hi is not None and value > hi):
            raise argparse.ArgumentTypeError(f"must be {lo}-{hi}, found {value}" if hi is not None
                                             else f"must be {lo} or more, found {value}")
        return value
    return parse


def _non_negative(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, found {text!r}") from None
    if not value >= 0 or value == float("inf"):
        raise argparse.ArgumentTypeError(f"must be a finite number >= 0, found {text}")
    return value


def _flight_seconds(text: str) -> float:
    value = _non_negative(text)
    if not 0.05 <= value <= 0.5:
        raise argparse.ArgumentTypeError(f"must be 0.05-0.5 s, found {text}")
    return value


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("init", help="write a commented session.toml template into a folder")
    p.add_argument("folder")
    p.set_defaults(func=run_init)

    p = sub.add_parser("process", help="analyse every jump of a session folder",
                       description="keypoints -> sync -> triangulation -> IK -> aerodynamics -> GRF + ID -> "
                                   "static optimisation -> MCAP, CSV and PDF per athlete. Exit status 0 when every "
                                   "jump was analysed, 3 when one or more failed (see run.log), 1 for an input "
                                   "error that stops the run.")
    p.add_argument("session", help="session folder with session.toml")
    p.add_argument("--out", help="output folder (default SESSION/takeoff-results)")
    p.add_argument("--jobs", type=_int_in(1), default=1, help="jumps processed in parallel (processes)")
    p.add_argument("--only", metavar="ATHLETE", help="only this athlete's jumps")
    p.add_argument("--force", action="store_true", help="recompute every stage (ignore the cache)")
    p.add_argument("--no-images", action="store_true", help="leave the video frames out of the MCAP logs")
    p.add_argument("--executor", choices=("process", "dask"), default="process")
    p.add_argument("--scheduler", help="dask.distributed scheduler address (with --executor dask)")
    p.set_defaults(func=run_process)

    p = sub.add_parser("validate", help="run the chain on a synthetic take-off and print each stage's error")
    p.add_argument("--noise", type=_non_negative, default=2.0, help="keypoint pixel noise (SD, px)")
    p.add_argument("--cameras", type=_int_in(2, 4), default=2, help="number of synthetic cameras (2-4)")
    p.add_argument("--jumps", type=_int_in(1), default=1, help="synthetic jumps (each its own motion and noise)")
    p.add_argument("--seed", type=int, default=0, help="random seed of the noise and missing points")
    p.add_argument("--camera-nudge-deg", type=_non_negative, default=0.0,
                   help="turn every camera by this much (random axis) after the calibration frame was filmed")
    p.add_argument("--flight-s", type=_flight_seconds, default=0.10,
                   help="seconds of flight the synthetic clips film after release (0.05-0.5; default 0.10)")
    p.add_argument("--out", help="keep the synthetic session and results here")
    p.add_argument("--json", action="store_true", help="print the errors as JSON")
    p.set_defaults(func=run_validate)

    p = sub.add_parser("demo", help="process the embedded sample session (2 athletes x 2 jumps)")
    p.add_argument("--out", default="takeoff-demo", help="output folder (default ./takeoff-demo)")
    p.add_argument("--jobs", type=_int_in(1), default=1, help="jumps processed in parallel (processes)")
    p.add_argument("--force", action="store_true", help="recompute every stage (ignore the cache)")
    p.set_defaults(func=run_demo)


def run_init(args) -> int:
    from takeoff.fileio import check_outputs
    from takeoff.pipeline.session import write_template

    check_outputs(folders={"folder": args.folder})
    path = write_template(args.folder)
    print(f"wrote {path}: fill in hill, cameras, athletes; put videos into {path.parent / 'videos'}")
    return 0


def run_process(args) -> int:
    from takeoff.fileio import check_outputs
    from takeoff.pipeline.run import run_session

    check_outputs(folders={"--out": args.out})
    r = run_session(args.session, args.out, jobs=args.jobs, only=args.only, force=args.force,
                    executor=args.executor, scheduler=args.scheduler, images=not args.no_images)
    print(OUTPUTS_LINE.format(out=r["out"]))
    return 0 if r["failed"] == 0 else 3


# what a run leaves, printed at its end (process and demo)
OUTPUTS_LINE = ("outputs in {out}: jumps/*.mcap (Foxglove/Lichtblick; import takeoff_layout.json there once for a "
                "ready-made layout), athletes/*_report.pdf and *_summary.csv, session_summary.csv, run.log")


def run_validate(args) -> int:
    import json

    from takeoff.pipeline.cache import to_jsonable
    from takeoff.pipeline.validate import validate

    report = validate(args.noise, args.cameras, args.out, args.jumps, seed=args.seed,
                      camera_nudge_deg=args.camera_nudge_deg, flight_s=args.flight_s)
    if args.json:
        print(json.dumps(to_jsonable(report), indent=1))
        return 0
    print(f"synthetic take-off, {args.cameras} cameras, {args.noise} px noise, {args.flight_s:g} s of flight"
          + (f", cameras nudged {args.camera_nudge_deg} deg after calibration" if args.camera_nudge_deg else ""))
    for key, e in report["jumps"].items():
        if "error" in e:
            print(f"{key}: {e['status']}: {e['error']}")
            continue
        print(f"{key}: 3D points {e['points_3d_mm']:.1f} mm | joint angles {e['joint_angles_deg']:.2f} deg | "
              f"GRF {e['grf_pct_bw']:.1f} % BW (normal {e['grf_normal_pct_bw']:.1f}, "
              f"along {e['grf_along_pct_bw']:.1f}; peak {e.get('peak_grf_normal_error_bw', float('nan')):+.2f} BW; "
              f"CoP {e.get('cop_mm', float('nan')):.0f} mm) | "
              f"joint moments {e['joint_moments_nm_per_kg']:.2f} N·m/kg (in the air "
              f"{e.get('joint_moments_flight_nm_per_kg', float('nan')):.2f} of "
              f"{e.get('joint_moments_flight_truth_rms_nm_per_kg', float('nan')):.2f} RMS) | "
              f"aero {e['aero_force_n']:.1f} N | "
              f"activations {e.get('activations_rms', float('nan')):.3f} | release frame {e['release_frame_error']}")
        nan = float("nan")
        print(f"{' ' * len(key)}  take-off velocity normal "
              f"{e.get('takeoff_velocity_normal_error_m_s', nan):+.3f} m/s, "
              f"angle {e.get('takeoff_angle_error_deg', nan):+.2f} deg, speed "
              f"{e.get('takeoff_speed_error_m_s', nan):+.3f} m/s | "
              f"angular momentum {e.get('angular_momentum_kgm2_s', nan):.2f} kg·m²/s (take-off "
              f"{e.get('takeoff_angular_momentum_error_kgm2_s', nan):+.2f}) | knee at release "
              f"{e.get('release_knee_angle_error_deg', nan):+.1f} deg | peak knee extension velocity "
              f"{e.get('peak_knee_velocity_error_pct', nan):+.0f} % | push duration "
              f"{e.get('push_duration_error_s', nan):+.3f} s")
    return 0


def run_demo(args) -> int:
    from pathlib import Path

    from takeoff.pipeline.run import run_session
    from takeoff.synthetic.session import write_synthetic_session

    out = Path(args.out)
    session = out / "session"
    if not (session / "session.toml").exists():
        print(f"writing the sample session (2 athletes x 2 jumps, 2 cameras, 120 fps) to {session}")
        write_synthetic_session(session, videos=True, name="takeoff demo")
    r = run_session(session, out / "results", jobs=args.jobs, force=args.force)
    print(OUTPUTS_LINE.format(out=r["out"]))
    return 0 if r["failed"] == 0 else 3
