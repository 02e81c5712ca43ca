"""IK on the real Pose2Sim demo: BlazePose keypoints of 4 cameras, triangulated by ``calibration``, on the
default model scaled to the subject. Prints the mean marker (keypoint) RMSE; target <= 3.5 cm (the study:
3.13 cm markerless; Pose2Sim's OpenSim IK on the same keypoints: 4.75 cm).

Pipeline: triangulate (Qualisys calibration, Z up -> Y up) -> gap fill (<= 0.1 s) -> zero-lag Butterworth
(cutoff by Winter's residual analysis unless --cutoff) -> scale_model(segment_scales_from_keypoints) -> IK
with weights = mean 2D confidence x reprojection-error factor.

    python benchmarks/bench_ik_pose2sim.py [--cutoff HZ|auto|none] [--no-scale] [--refine-orientations] [--json OUT]

``--refine-orientations``: the cameras first turned about their centres to fit the keypoints
(``calibration.refine_orientations``, as ``takeoff triangulate --refine-orientations``).
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
DEMO = ROOT.parent / "shared" / "data" / "pose2sim_demo"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cutoff", default="auto", help="Hz, 'auto' (residual analysis) or 'none'")
    ap.add_argument("--no-scale", action="store_true", help="use the unscaled default model")
    ap.add_argument("--refine-orientations", action="store_true",
                    help="refine the camera orientations on the keypoints before triangulating")
    ap.add_argument("--json", help="write the figures here")
    args = ap.parse_args(argv)

    from calibration import ZUP_TO_YUP, load_cameras, refine_orientations, triangulate
    from takeoff.keypoints import load_keypoints
    from takeoff.kinematics.filtering import lowpass, optimal_cutoff
    from takeoff.kinematics.gapfill import fill_gaps
    from takeoff.kinematics.ik import inverse_kinematics, point_weights
    from takeoff.model import load_model

    cams = load_cameras(DEMO / "calibration" / "Calib.qca.txt")
    series = load_keypoints(DEMO / "keypoints_blazepose")
    names = list(next(iter(series.values())).names)
    fps = next(iter(series.values())).fps or 60.0
    if args.refine_orientations:
        cams = refine_orientations(series, cams).cameras
    tic = time.perf_counter()
    tri = triangulate(series, cams)
    t_tri = time.perf_counter() - tic
    pts = tri.points @ ZUP_TO_YUP.T
    n = len(pts)
    # weights: mean 2D confidence over the cameras used x reprojection-error factor
    conf = np.stack([series[c].data[..., 2] for c in tri.camera_names], axis=-1)       # (n, k, cams)
    used = tri.cameras_used
    mean_conf = np.where(used.any(-1), (conf * used).sum(-1) / np.maximum(used.sum(-1), 1), np.nan)
    weights = point_weights(tri.reprojection_error, mean_conf)
    gaps = fill_gaps(pts, max_gap=int(0.1 * fps), names=names)
    pts = gaps.data
    if args.cutoff == "auto":
        cutoff = optimal_cutoff(pts, fps, min_range=0.01)
    elif args.cutoff == "none":
        cutoff = None
    else:
        cutoff = float(args.cutoff)
    if cutoff is not None:
        pts = lowpass(pts, fps, cutoff)
    filled = np.isnan(tri.points).any(-1) & ~np.isnan(pts).any(-1)
    weights = np.where(filled, 0.5, weights)          # gap-filled points count, with less trust
    model = load_model()
    scaled = "unscaled (--no-scale)"
    if not args.no_scale:
        try:
            from takeoff.model import scale_model, segment_scales_from_keypoints

            seg = segment_scales_from_keypoints(model, pts, names, "blazepose")
            model = scale_model(model, segment_scales=seg)
            scaled = "scaled (segment_scales_from_keypoints)"
        except (ImportError, ModuleNotFoundError) as exc:
            scaled = f"UNSCALED: scaling not available ({exc})"
    tic = time.perf_counter()
    res = inverse_kinematics(model, pts, names, weights=weights, skeleton="blazepose")
    t_ik = time.perf_counter() - tic
    unweighted = float(np.nanmean(res.rmse))
    figs = {"frames": n, "keypoints": len(res.marker_names), "model": scaled, "cutoff_hz": cutoff,
            "mean_reprojection_error_px": tri.summary["mean_reprojection_error_px"],
            "mean_rmse_m": unweighted, "median_rmse_m": float(np.nanmedian(res.rmse)),
            "max_rmse_m": float(np.nanmax(res.rmse)), "frames_solved": int(res.solved.sum()),
            "ik_seconds": t_ik, "ms_per_frame": 1e3 * t_ik / n, "triangulation_seconds": t_tri,
            "gaps_filled": len(gaps.filled), "gaps_left": len(gaps.unfilled),
            "frames_at_bound": res.summary()["frames_at_bound"],
            "per_keypoint_rmse_cm": {k: round(100 * v, 2) for k, v in res.marker_rmse().items()}}
    print(f"Pose2Sim demo, {n} frames, {len(res.marker_names)} BlazePose keypoints, default model {scaled}, "
          f"cutoff {'none' if cutoff is None else f'{cutoff:.1f} Hz'}")
    print(f"triangulation: mean reprojection error {figs['mean_reprojection_error_px']:.2f} px"
          + (" (camera orientations refined on the keypoints)" if args.refine_orientations else ""))
    print(f"IK: mean marker RMSE {100 * unweighted:.2f} cm (median {100 * figs['median_rmse_m']:.2f}, max "
          f"{100 * figs['max_rmse_m']:.2f}); target <= 3.5 cm; {figs['ms_per_frame']:.1f} ms/frame")
    worst = sorted(figs["per_keypoint_rmse_cm"].items(), key=lambda kv: -kv[1])[:5]
    print("worst keypoints (cm):", ", ".join(f"{k} {v:.1f}" for k, v in worst))
    if args.json:
        Path(args.json).write_text(json.dumps(figs, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
