"""``takeoff pose`` (videos -> the athlete's 2D keypoints per camera) and ``takeoff sync`` (camera offsets)."""
from __future__ import annotations

import argparse
import json
from pathlib import Path


def register(subparsers) -> None:
    p = subparsers.add_parser("pose", help="2D keypoints of the athlete in each video",
                              description="Estimate (rtmpose) or import 2D keypoints for each video, keep the "
                                          "athlete, flag weak points, write <out>/<camera>.csv.")
    p.add_argument("videos", metavar="VIDEO|DIR", help="a video file or a folder of videos (one per camera)")
    p.add_argument("--backend", choices=("rtmpose", "import"), default="rtmpose")
    p.add_argument("--keypoints", metavar="DIR", help="import: keypoints per camera (<cam>_json/, <cam>.csv, "
                                                      "<cam>DLC*.csv) or one file/folder for a single video")
    p.add_argument("--skeleton", choices=("blazepose", "halpe26", "coco17"),
                   help="import: skeleton of the files (default: recognised by the point count)")
    p.add_argument("--pose-model", metavar="PATH", help="RTMPose .onnx file or folder with both models "
                                                        "(default: $TAKEOFF_POSE_MODEL_DIR, rtmlib cache/download)")
    p.add_argument("--det-model", metavar="PATH", help="person detector .onnx (YOLOX) file")
    p.add_argument("--mode", choices=("lightweight", "balanced", "performance"), default="balanced")
    p.add_argument("--no-download", action="store_true", help="never download weights")
    p.add_argument("--calibration", metavar="FILE", help="cameras (.toml / .qca.txt): table direction in each "
                                                         "image and the 3D check of the athlete rule")
    p.add_argument("--min-confidence", type=float, default=0.3)
    p.add_argument("--no-clean", action="store_true", help="keep the points as estimated/imported (no "
                                                           "left/right swap repair, no jump flagging)")
    p.add_argument("--cache", metavar="DIR", help="keypoint cache folder (default: OUT/.pose_cache)")
    p.add_argument("--out", required=True, metavar="DIR")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=run_pose)

    s = subparsers.add_parser("sync", help="frame offset of each camera",
                              description="Synchronise cameras from their keypoints; prints each offset "
                                          "(frames the camera lags the reference by). The method: --method, else "
                                          "event when --event or --calibration is given, fixed when --offset is "
                                          "given, else xcorr "
                                          "(takeoff process reads [processing] sync in session.toml instead, whose "
                                          "template says event, and then refines the offsets in 3D).")
    s.add_argument("--keypoints", required=True, metavar="DIR", help="per-camera keypoints (CSV or JSON folders)")
    s.add_argument("--method", choices=("event", "xcorr", "fixed"), default=None,
                   help="event: the frame the heels leave the table edge (--calibration to find it, or --event by "
                        "hand); xcorr: cross-correlation of the keypoints' vertical image speeds; fixed: --offset. "
                        "Default: event with --event or --calibration, fixed with --offset, else xcorr")
    s.add_argument("--signal", choices=("robust", "pose2sim"), default="robust", help="xcorr curve")
    s.add_argument("--fps", type=float, help="frame rate (default: from pose_summary.json, else 60)")
    s.add_argument("--reference", metavar="CAM")
    s.add_argument("--max-lag", type=int, metavar="FRAMES")
    s.add_argument("--calibration", metavar="FILE", help="event: cameras (.toml / .qca.txt) to project the "
                                                         "table edge")
    s.add_argument("--event", action="append", default=[], metavar="CAM=FRAME",
                   help="event: release frame given by hand (repeat per camera)")
    s.add_argument("--offset", action="append", default=[], metavar="CAM=FRAMES", help="fixed offsets")
    s.add_argument("--skeleton", choices=("blazepose", "halpe26", "coco17"))
    s.add_argument("--raw", action="store_true", help="use the points as they are (default: low-confidence "
                                                      "points, left/right swaps and jumps flagged first)")
    s.add_argument("--out", metavar="DIR", help="also write the resampled keypoints (<cam>.csv) here")
    s.add_argument("--json", action="store_true", help="print JSON")
    s.set_defaults(func=run_sync)


def _pairs(items: list[str], what: str) -> dict[str, float]:
    from takeoff.errors import InputError

    out = {}
    for it in items:
        cam, sep, val = it.partition("=")
        try:
            out[cam.strip()] = float(val)
        except ValueError:
            raise InputError(f"{what} {it!r}: expected CAM=NUMBER") from None
        if not sep:
            raise InputError(f"{what} {it!r}: expected CAM=NUMBER")
    return out


def run_pose(args: argparse.Namespace) -> int:
    import numpy as np

    from takeoff.errors import InputError
    from takeoff.fileio import atomic_write_text, check_outputs, refuse_to_overwrite_input
    from takeoff.keypoints import write_keypoints_csv
    from takeoff.pose.backends import estimate_cameras
    from takeoff.pose.cleaning import CleaningSettings
    from takeoff.pose.video import list_videos

    videos = {v.stem: v for v in list_videos(args.videos)}
    check_outputs(folders={"--out": args.out}, inputs=[*videos.values(), args.keypoints])
    if args.backend == "import" and not args.keypoints:
        raise InputError("--backend import needs --keypoints DIR")
    settings = ({"keypoints": args.keypoints, "skeleton": args.skeleton} if args.backend == "import" else
                {"mode": args.mode, "pose_model": args.pose_model, "det_model": args.det_model,
                 "download": not args.no_download})
    out = Path(args.out)
    cache = Path(args.cache) if args.cache else out / ".pose_cache"
    cameras = None
    if args.calibration:
        from calibration import load_cameras

        cameras = load_cameras(args.calibration)
    series, runs = estimate_cameras(videos, args.backend, settings, cache, cameras=cameras,
                                    cleaning=CleaningSettings(min_confidence=args.min_confidence,
                                                              max_speed_heights_per_s=0 if args.no_clean else 40.0,
                                                              fix_swaps=not args.no_clean),
                                    show_progress=not args.quiet)
    summary = {}
    for cam, s in series.items():
        target = out / f"{cam}.csv"
        refuse_to_overwrite_input(target, [videos[cam]] + ([args.keypoints] if args.keypoints else []))
        write_keypoints_csv(target, s)
        r = runs[cam]
        missing = float(np.mean(~np.isfinite(s.data[..., 0])))
        summary[cam] = {"video": str(videos[cam]), "frames": s.n_frames, "fps": r.info.fps,
                        "size": [r.info.width, r.info.height], "rotation_deg": r.info.rotation_deg,
                        "keypoints": len(s.names), "missing_fraction": round(missing, 4),
                        "cached": r.cached, "frames_per_second_achieved": r.frames_per_second}
        how = "cached" if r.cached else f"{r.frames_per_second:.1f} frames/s"
        print(f"{cam}: {s.n_frames} frames, {len(s.names)} keypoints, {missing:.1%} missing ({how}) -> {target}")
    atomic_write_text(out / "pose_summary.json", json.dumps({"backend": args.backend, "cameras": summary},
                                                            indent=2))
    return 0


def run_sync(args: argparse.Namespace) -> int:
    import sys

    from takeoff.errors import InputError
    from takeoff.fileio import check_outputs
    from takeoff.keypoints import load_keypoints, write_keypoints_csv
    from takeoff.sync import apply_offsets, synchronise_report

    check_outputs(folders={"--out": args.out}, inputs=[args.keypoints])
    src = Path(args.keypoints)
    csvs = sorted(src.glob("*.csv")) if src.is_dir() else []
    # a folder written by `takeoff pose` holds <cam>.csv files beside pose_summary.json
    series = load_keypoints(csvs if csvs else src, args.skeleton)
    fps = args.fps
    summary_file = Path(args.keypoints) / "pose_summary.json"
    if fps is None and summary_file.is_file():
        cams = json.loads(summary_file.read_text()).get("cameras", {})
        rates = {c: v.get("fps") for c, v in cams.items() if c in series}
        if len(set(rates.values())) > 1:
            raise InputError(f"cameras have different frame rates {rates}", summary_file)
        fps = next(iter(rates.values()), None)
    fps = 60.0 if fps is None else fps   # 0 or less is refused by the synchronisation
    for s in series.values():
        s.fps = fps
    if not args.raw:
        from takeoff.pose.cleaning import clean_track

        for s in series.values():
            s.data = clean_track(s.data, s.names, fps)[0]
    method = args.method or ("event" if args.event or args.calibration else "fixed" if args.offset else "xcorr")
    if args.event and args.offset:
        raise InputError("--event (event sync) and --offset (fixed offsets) exclude each other: give one")
    if args.event and method != "event":
        raise InputError(f"--event is for --method event, not --method {method}")
    if args.offset and method != "fixed":
        raise InputError(f"--offset is for --method fixed, not --method {method}")
    if args.calibration and method != "event":
        raise InputError(f"--calibration (to find the release in each camera) is for --method event, not "
                         f"--method {method}")
    chosen = "--method" if args.method else ("--event" if args.event else "--calibration" if args.calibration
                                             else "--offset" if args.offset else "the default without --method")
    args.method = method
    kwargs = {}
    if args.max_lag is not None and args.max_lag < 1:
        raise InputError(f"--max-lag is the largest offset searched, in frames (1 or more), found {args.max_lag}")
    if args.method == "xcorr":
        kwargs = {"signal": args.signal, "max_lag": args.max_lag}
    elif args.method == "event":
        kwargs = {"events": _pairs(args.event, "--event"), "advice": "cli"}
        for cam, frame in kwargs["events"].items():
            n = series[cam].n_frames if cam in series else None
            if n is not None and not 0 <= frame < n:
                raise InputError(f"--event {cam}={frame:g}: the frame lies outside {cam}'s clip, which has {n} frames "
                                 f"(0-{n - 1})")
        if args.calibration:
            from calibration import load_cameras
            kwargs["cameras"] = load_cameras(args.calibration)
    else:
        kwargs = {"offsets": _pairs(args.offset, "--offset")}
    result = synchronise_report(series, args.method, reference=args.reference, **kwargs)
    if args.out:
        for cam, s in apply_offsets(series, result.offsets).items():
            write_keypoints_csv(Path(args.out) / f"{cam}.csv", s)
    for w in result.warnings:   # e.g. a camera whose keypoints cover fewer frames than the others'
        print(f"warning: {w}", file=sys.stderr, flush=True)
    if args.json:
        print(json.dumps({"method": result.method, "reference": result.reference, "fps": fps,
                          "offsets_frames": result.offsets, "quality": result.quality,
                          "warnings": result.warnings}, indent=2))
    else:
        print(f"method {result.method} ({chosen}), reference {result.reference}, {fps:g} fps")
        label = {"xcorr": "peak correlation", "event": "release frame", "fixed": ""}[result.method]
        for cam, off in result.offsets.items():
            q = result.quality.get(cam)
            extra = f"  ({label} {q:.2f})" if q is not None and label else ""
            print(f"{cam}: {off:+.2f} frames ({off / fps * 1000:+.1f} ms){extra}")
    return 0
