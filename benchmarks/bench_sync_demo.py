"""Synchronisation of the real Pose2Sim demo (4 cameras, 60 fps, 100 frames): cross-correlation against 3D consistency.

    python benchmarks/bench_sync_demo.py [--data ../shared/data/pose2sim_demo] [--keypoints DIR ...]

For each keypoint set (the demo's BlazePose keypoints, plus any ``--keypoints`` folder of per-camera files, e.g.
``scripts/mediapipe_keypoints.py`` output) prints:

- ``takeoff.sync.xcorr_offsets`` on the cleaned tracks: each camera's lag behind cam01 (frames), exactly what
  ``takeoff sync --method xcorr`` prints;
- the 3D-consistency lag, independent of any 2D signal: the other three cameras triangulate (each shifted by its
  current estimate), their points are projected into the camera, and its keypoints are shifted by -3 .. +4 frames
  (steps of 0.25); the shift with the smallest median distance between projection and keypoint is that camera's
  new estimate. Three sweeps over the cameras from all-zero offsets, then relative to cam01. The last sweep's
  curve is printed at whole frames.

The issue says these cameras were recorded in sync; if the two methods agree that one of them lags, the videos
(not the method) hold the offset.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from calibration import load_cameras, triangulate  # noqa: E402
from takeoff.keypoints import load_keypoints  # noqa: E402
from takeoff.pose.cleaning import clean_track  # noqa: E402
from takeoff.sync import shift_series, xcorr_offsets  # noqa: E402

SHIFTS = np.arange(-3.0, 4.01, 0.25)
EDGE = 5          # frames left out at both ends (a shifted series is empty there)


def consistency_curve(data: dict, cameras: dict, cam: str, names, offsets: dict) -> np.ndarray:
    """Median px distance between ``cam``'s keypoints shifted by each of SHIFTS and the projection of the points
    the other cameras (shifted by ``offsets``) triangulate."""
    n = data[cam].shape[0]
    others = {c: shift_series(d, offsets[c], n) for c, d in data.items() if c != cam}
    tri = triangulate(others, cameras, keypoint_names=names)
    X = tri.points[EDGE:n - EDGE]
    uv = cameras[cam].project(X.reshape(-1, 3)).reshape(X.shape[:2] + (2,))
    out = []
    for s in SHIFTS:
        obs = shift_series(data[cam], s, n)[EDGE:n - EDGE]
        d = np.linalg.norm(uv - obs[..., :2], axis=-1)
        d[obs[..., 2] < 0.3] = np.nan
        out.append(np.nanmedian(d))
    return np.array(out)


def consistency_offsets(data: dict, cameras: dict, names, sweeps: int = 3) -> tuple[dict, dict]:
    """Lags by 3D consistency (module doc), relative to cam01 (or the first camera); and the last curves."""
    offsets = {c: 0.0 for c in data}
    curves = {}
    for _ in range(sweeps):
        for cam in sorted(data):
            curves[cam] = consistency_curve(data, cameras, cam, names, offsets)
            offsets[cam] = float(SHIFTS[int(np.nanargmin(curves[cam]))])
    ref = "cam01" if "cam01" in offsets else sorted(offsets)[0]
    return {c: o - offsets[ref] for c, o in offsets.items()}, curves


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data", type=Path, default=ROOT.parent / "shared" / "data" / "pose2sim_demo")
    ap.add_argument("--keypoints", type=Path, nargs="*", default=[], help="more keypoint folders (BlazePose-33)")
    args = ap.parse_args(argv)
    if not args.data.is_dir():
        print(f"no data at {args.data}", file=sys.stderr)
        return 2
    cameras = load_cameras(args.data / "calibration" / "Calib.qca.txt")
    sets = [("demo keypoints (keypoints_blazepose)", args.data / "keypoints_blazepose")]
    sets += [(str(p), p) for p in args.keypoints]
    for label, folder in sets:
        series = load_keypoints(folder, "blazepose")
        for s in series.values():   # as `takeoff sync` does
            s.fps = s.fps or 60.0
            s.data = clean_track(s.data, s.names, s.fps)[0]
        names = next(iter(series.values())).names
        xc = xcorr_offsets(series, reference="cam01")
        geo, curves = consistency_offsets({c: s.data for c, s in series.items()}, cameras, names)
        print(f"{label}:")
        for cam in sorted(series):
            whole = " ".join(f"{s:+.0f}:{v:.1f}" for s, v in zip(SHIFTS, curves[cam]) if float(s).is_integer())
            print(f"  {cam}: xcorr {xc.offsets[cam]:+.2f} frames | 3D consistency {geo[cam]:+.2f} frames "
                  f"(median px by shift {whole})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
