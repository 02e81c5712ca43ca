"""Camera-orientation refinement (``calibration.refine_orientations``) on the synthetic take-off, against truth.

For 2, 3 and 4 cameras and two seeds: the synthetic session (2 px keypoint noise, cameras calibrated by DLT from
the control frame as the pipeline does, synchronised as the pipeline does), then the 3D keypoints triangulated

  - with the calibration, and after refining it;
  - with every camera of the calibration turned by 0.5 deg (random axis), and after refining that,

printing the mean reprojection error (px), the 3D RMSE against the truth (mm), the same with the mean offset
removed ("shape", mm; the refinement holds the reconstruction's centroid where the given calibration puts it,
so it cannot undo a shift), and the held-out check (3 blocks of ~20 frames) with its verdict (kept when the
held-out error falls by more than 2 %). The 2-camera rows run with ``min_cameras=2``, which takeoff itself
refuses: they show why (the reprojection error falls to the noise, the 3D error does not).

    python benchmarks/bench_refine_synthetic.py [--seeds 0 1] [--cameras 2 3 4]
"""
from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1])
    ap.add_argument("--cameras", type=int, nargs="+", default=[2, 3, 4])
    args = ap.parse_args(argv)

    import calibration
    from calibration.refine import rotated
    from takeoff.pipeline.cache import StageCache
    from takeoff.pipeline.process import stage_cameras, stage_keypoints, stage_sync
    from takeoff.pipeline.session import load_session
    from takeoff.synthetic.render import RenderSetup
    from takeoff.synthetic.session import DEMO_ATHLETES, write_synthetic_session

    print(f"{'':18s} {'calibration':>32s} | {'refined':>32s} | held out px")
    print(f"{'':18s} {'px':>8s} {'3D mm':>11s} {'shape mm':>11s} | {'px':>8s} {'3D mm':>11s} {'shape mm':>11s} |")
    for n_cams in args.cameras:
        for seed in args.seeds:
            with tempfile.TemporaryDirectory() as tmp:
                folder = write_synthetic_session(Path(tmp) / "s", athletes=DEMO_ATHLETES[:1], jumps_per_athlete=1,
                                                 setup=RenderSetup(n_cameras=n_cams, noise_px=2.0, seed=seed))
                session = load_session(folder)
                jump = session.jumps[0]
                cache = StageCache(Path(tmp) / "cache")
                series = stage_keypoints(session, jump, cache)
                cams, _ = stage_cameras(session, cache)
                synced, _ = stage_sync(session, jump, series, cams)
                truth = dict(np.load(folder / "truth" / f"{jump.key}.npz"))
            names = list(next(iter(synced.values())).names)
            tnames = list(truth["keypoint_names"])
            idx = [names.index(k) for k in tnames if k in names]
            tidx = [tnames.index(k) for k in tnames if k in names]
            n = min(len(truth["time"]), next(iter(synced.values())).n_frames)

            def figures(cameras):
                r = calibration.triangulate(synced, cameras)
                d = r.points[:n, idx] - truth["points_3d"][:n, tidx]
                shape = d - np.nanmean(d.reshape(-1, 3), axis=0)
                return (float(np.nanmean(r.reprojection_error)),
                        1000 * float(np.sqrt(np.nanmean(np.sum(d ** 2, axis=-1)))),
                        1000 * float(np.sqrt(np.nanmean(np.sum(shape ** 2, axis=-1)))))

            rng = np.random.default_rng(100 + seed)
            turned = {}
            for k, c in cams.items():
                axis = rng.normal(size=3)
                turned[k] = rotated(c, np.radians(0.5) * axis / np.linalg.norm(axis))
            for label, start in (("", cams), ("+0.5 deg", turned)):
                before = figures(start)
                row = f"{n_cams} cams seed {seed} {label:8s} {before[0]:6.2f} {before[1]:11.1f} {before[2]:11.1f} |"
                ref = calibration.refine_orientations(synced, start, folds=3, min_cameras=2)
                after = figures(ref.cameras)
                held = ref.held_out
                row += (f" {after[0]:8.2f} {after[1]:11.1f} {after[2]:11.1f} | {held['error_before_px']:.2f} -> "
                        f"{held['error_after_px']:.2f} ({'kept' if ref.kept else 'not kept'})")
                print(row, flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
