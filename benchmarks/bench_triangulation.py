"""Triangulation of the real Pose2Sim demo (4 Qualisys-calibrated cameras, BlazePose-33, 100 frames), ours vs Pose2Sim.

Prints: points x frames triangulated, our mean/median reprojection error after camera exclusion and the time to
triangulate the whole clip (best of 5, excluding file reading); then the same after ``--refine-orientations``
(each camera turned about its centre to fit the keypoints, ``calibration.refine``): over the whole clip, and held
out (4 blocks of 25 frames, each triangulated with the cameras refined on the other 75), with the time the
refinement takes; then Pose2Sim 0.10.49's figure on the same input from a faithful re-implementation below; then a
table of variants with the reprojection error AND 3D-plausibility figures (segment-length spread over frames: SD
and median absolute deviation, segment-length outliers, frame-to-frame acceleration), because on this data the
reprojection error falls whenever fewer or worse views are used.

How Pose2Sim gets its 9.4 px ("Mean reprojection error for all points on frames 0 to 100 is 9.4 px") here:
- personAssociation (single person) runs first. BlazePose has no 'Neck' (the configured tracked keypoint), so it
  tracks id 0, the nose: per frame the nose is triangulated from the views with likelihood >= 0.3 and, while the
  error is > 20 px, every combination with one, two ... views fewer is tried; views outside the best combination
  are emptied for the WHOLE frame (17 views of 400 here: cam01 9, cam03 5, cam02 2, cam04 1).
- triangulate_all: its BLAZEPOSE tree has 25 of the 33 keypoints; likelihood < 0.3 -> NaN; per point
  ``triangulation_from_best_cameras``: likelihood-weighted homogeneous DLT (SVD) in pixels with P = K [R|t], error =
  mean pinhole reprojection distance to the raw (distorted) points, exhaustive search over the views removed,
  threshold 15 px, NaN above. undistort_points and handle_LR_swap are off; turning them on still logs 9.7 px
  without the association (Pose2Sim divides the Qualisys distortion coefficients by 64 like the intrinsics, so its
  undistortion is almost a no-op, and its BLAZEPOSE tree names 'Lknee', so no left/right map is built).
- the logged figure is the mean over frames of the per-frame mean over the 25 keypoints, rounded to 0.1 px.
Without the association step Pose2Sim logs 9.7 px (9.677). Both were checked against Pose2Sim's own code
(``--pose2sim-src``): identical to 1e-11 px.

    python benchmarks/bench_triangulation.py [--data ../shared/data/pose2sim_demo] [--pose2sim-src DIR]

``--pose2sim-src``: a folder holding the ``Pose2Sim`` package of the 0.10.49 wheel (``pip download pose2sim==0.10.49
--no-deps`` and unzip); its triangulation and association functions are then run as well (the modules they import
but these functions do not use -- rtoml, c3d, anytree, lxml -- are stubbed when not installed).
"""
from __future__ import annotations

import argparse
import itertools
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from calibration import load_cameras, refine_orientations, triangulate  # noqa: E402
from takeoff.keypoints import BLAZEPOSE, load_keypoints  # noqa: E402

# Keypoints of Pose2Sim's BLAZEPOSE skeleton tree, in its order (mediapipe indices)
POSE2SIM_BLAZEPOSE_IDS = [24, 26, 28, 30, 32, 23, 25, 27, 29, 31, 0, 5, 2, 12, 14, 16, 18, 20, 22, 11, 13, 15, 17,
                          19, 21]
SEGMENTS = [("left_shoulder", "right_shoulder"), ("left_hip", "right_hip"), ("left_shoulder", "left_elbow"),
            ("right_shoulder", "right_elbow"), ("left_elbow", "left_wrist"), ("right_elbow", "right_wrist"),
            ("left_hip", "left_knee"), ("right_hip", "right_knee"), ("left_knee", "left_ankle"),
            ("right_knee", "right_ankle"), ("left_ankle", "left_heel"), ("right_ankle", "right_heel"),
            ("left_heel", "left_foot_index"), ("right_heel", "right_foot_index")]


# --- Pose2Sim 0.10.49, re-implemented (vectorised over points) ---------------------------------------------------
def p2s_triangulate(P, uv, lik, active):
    """common.weighted_triangulation + reprojection + euclidean_distance. P (C,3,4) = K [R|t]; uv (C,N,2) px;
    lik, active (C,N). Returns X (N,3) and the mean reprojection error (N,) px over the active views."""
    w = np.where(active, lik, 0.0)
    x, y = np.where(active, uv[..., 0], 0.0), np.where(active, uv[..., 1], 0.0)
    a = (P[:, None, 0] - x[..., None] * P[:, None, 2]) * w[..., None]
    b = (P[:, None, 1] - y[..., None] * P[:, None, 2]) * w[..., None]
    A = np.concatenate([a, b], axis=0).transpose(1, 0, 2)  # (N, 2C, 4); zero rows change nothing in the SVD
    n = active.sum(0)
    X = np.full((uv.shape[1], 3), np.nan)
    ok = n >= 2
    if ok.any():
        V = np.linalg.svd(A[ok])[2][:, -1]  # cv2.SVDecomp's V[:, 3]
        X[ok] = V[:, :3] / V[:, 3:]
    proj = np.einsum("cij,nj->cni", P, np.concatenate([X, np.ones((len(X), 1))], axis=1))
    d = np.linalg.norm(proj[..., :2] / proj[..., 2:] - uv, axis=-1)
    with np.errstate(invalid="ignore", divide="ignore"):
        err = np.where(active, d, 0.0).sum(0) / n
    return X, np.where(ok, err, np.inf)


def p2s_best_cameras(P, uv, lik, threshold=15.0, min_cameras=2):
    """triangulation.triangulation_from_best_cameras (no LR swap, no undistortion): views with NaN likelihood
    are off; for k = 0, 1, ... every combination of k of all cameras is removed and the smallest error kept,
    while the error is > threshold and no combination leaves fewer than min_cameras views. NaN above."""
    C, N = lik.shape
    usable = np.isfinite(lik) & (np.nan_to_num(lik) != 0) & np.isfinite(uv).all(-1)
    err = np.full(N, np.inf)
    X = np.full((N, 3), np.nan)
    used = np.zeros((C, N), bool)
    todo = np.ones(N, bool)
    for k in range(C - min_cameras + 1):
        todo &= (err > threshold) & (C - usable.sum(0) + k <= C - min_cameras)
        if not todo.any():
            break
        i = np.flatnonzero(todo)
        cands = []
        for off in itertools.combinations(range(C), k):
            act = usable[:, i].copy()
            act[list(off)] = False
            cands.append((act,) + p2s_triangulate(P, uv[:, i], lik[:, i], act))
        e = np.array([c[2] for c in cands])
        best = np.argmin(e, axis=0)  # first minimum, as np.nanargmin
        cols = np.arange(len(i))
        err[i] = e[best, cols]
        X[i] = np.array([c[1] for c in cands])[best, cols]
        used[:, i] = np.array([c[0] for c in cands])[best, :, cols].T
    bad = ~(err <= threshold)
    X[bad], used[:, bad] = np.nan, False
    return X, np.where(bad, np.nan, err), used


def p2s_person_association(P, uv, lik, threshold=20.0, likelihood_threshold=0.3, min_cameras=2):
    """personAssociation.best_persons_and_cameras_combination, single person, one detection per view: the
    tracked keypoint uv (C,F,2), lik (C,F). Returns keep (C,F): the views Pose2Sim leaves in each frame."""
    C, F = lik.shape
    missing = ~np.isfinite(uv).all(-1)
    active0 = ~missing & ~(lik < likelihood_threshold)
    keep = np.zeros((C, F), bool)
    for f in range(F):
        act = np.flatnonzero(active0[:, f])
        best_err, best, k, err_min = np.inf, None, 0, np.inf
        while err_min > threshold and C - (missing[:, f].sum() + k) >= min_cameras:
            if len(act) >= min_cameras:
                subsets = [[c for c in act if c not in off] for off in itertools.combinations(act, k)]
                errs = []
                for s in subsets:
                    a = np.zeros((C, 1), bool)
                    a[s] = True
                    errs.append(p2s_triangulate(P, uv[:, f:f + 1], lik[:, f:f + 1], a)[1][0])
                if subsets:
                    err_min = np.min(errs)
                    if err_min < best_err:
                        best_err, best = err_min, subsets[int(np.argmin(errs))]
            k += 1
        if best is not None:
            keep[best, f] = True
    return keep


def pose2sim_run(cams, kp, names, association=True, threshold=15.0, likelihood_threshold=0.3):
    """Pose2Sim's personAssociation (optional) + triangulate_all on 33-point BlazePose series.
    Returns X (F,25,3), error (F,25) px, views used (C,F,25), views kept by the association (C,F)."""
    obs = np.stack([kp[n].data for n in names])  # (C, F, 33, 3)
    C, F = obs.shape[:2]
    P = np.stack([cams[n].K @ np.hstack([cams[n].R, cams[n].t[:, None]]) for n in names])
    keep = p2s_person_association(P, obs[:, :, 0, :2], obs[:, :, 0, 2]) if association else np.ones((C, F), bool)
    o = obs[:, :, POSE2SIM_BLAZEPOSE_IDS].copy()
    o[~keep] = np.nan
    lik = np.where(o[..., 2] < likelihood_threshold, np.nan, o[..., 2])
    X, e, used = p2s_best_cameras(P, o[..., :2].reshape(C, -1, 2), lik.reshape(C, -1), threshold)
    K = len(POSE2SIM_BLAZEPOSE_IDS)
    return X.reshape(F, K, 3), e.reshape(F, K), used.reshape(C, F, K), keep


def pose2sim_figure(err) -> float:
    """What Pose2Sim logs: mean over frames of the per-frame mean over keypoints (NaN skipped)."""
    return float(np.nanmean(np.nanmean(err, axis=1)))


def pose2sim_original(src: Path, cams, kp, names, data: Path):
    """Run Pose2Sim's own functions from the unpacked wheel at ``src``. Returns (error (F,25), keep (C,F))."""
    import importlib.metadata as md
    import types

    for mod in ("rtoml", "c3d", "anytree", "anytree.importer", "lxml", "lxml.etree"):
        try:
            __import__(mod)
        except ImportError:
            stub = types.ModuleType(mod)

            class Node:
                def __init__(self, name, children=(), id=None, **_):
                    self.name, self.children, self.id = name, list(children), id

            stub.Node = stub.RenderTree = stub.PreOrderIter = stub.DictImporter = Node
            sys.modules[mod] = stub
    version = md.version
    md.version = lambda n: "0.10.49" if n.lower() == "pose2sim" else version(n)
    sys.path.insert(0, str(src))
    import matplotlib

    matplotlib.use("Agg")
    from Pose2Sim.personAssociation import best_persons_and_cameras_combination
    from Pose2Sim.triangulation import triangulation_from_best_cameras

    P = [cams[n].K @ np.hstack([cams[n].R, cams[n].t[:, None]]) for n in names]
    cfg = {"triangulation": {"reproj_error_threshold_triangulation": 15, "min_cameras_for_triangulation": 2,
                             "likelihood_threshold_triangulation": 0.3},
           "personAssociation": {"single_person": {"reproj_error_threshold_association": 20,
                                                   "likelihood_threshold_association": 0.3}}}
    obs = np.stack([kp[n].data for n in names])
    C, F = obs.shape[:2]
    keep = np.zeros((C, F), bool)
    for f in range(F):
        files = [sorted((data / "keypoints_blazepose" / f"{n}_json").glob("*.json"))[f] for n in names]
        comb = best_persons_and_cameras_combination(cfg, files, np.zeros((1, C)), P, 0, None)[1][0]
        keep[:, f] = ~np.isnan(comb)
    err = np.full((F, len(POSE2SIM_BLAZEPOSE_IDS)), np.nan)
    for f in range(F):
        for j, k in enumerate(POSE2SIM_BLAZEPOSE_IDS):
            x, y, lik = (obs[:, f, k, i].copy() for i in range(3))
            off = (lik < 0.3) | ~keep[:, f]
            x[off] = y[off] = lik[off] = np.nan
            err[f, j] = triangulation_from_best_cameras(cfg, np.array((x, y, lik)), np.array((x, y, lik)), P, None)[1]
    return err, keep


# --- 3D plausibility ------------------------------------------------------------------------------------------------
def plausibility(points: np.ndarray) -> dict[str, float]:
    """points (F, 33, 3) m. Segment-length spread over frames (mean over 14 segments of the SD and of the median
    absolute deviation, mm), segment lengths more than 30 % off that segment's median (count), median and mean
    |x[t+1] - 2x[t] + x[t-1]| (mm/frame^2)."""
    sd, mad, outliers = [], [], 0
    for a, b in SEGMENTS:
        L = np.linalg.norm(points[:, BLAZEPOSE.index(a)] - points[:, BLAZEPOSE.index(b)], axis=-1)
        L = L[np.isfinite(L)]
        sd.append(L.std())
        mad.append(np.median(np.abs(L - np.median(L))))
        outliers += int((np.abs(L - np.median(L)) > 0.3 * np.median(L)).sum())
    acc = np.linalg.norm(points[2:] - 2 * points[1:-1] + points[:-2], axis=-1)
    return {"segment_sd_mm": 1000 * float(np.mean(sd)), "segment_mad_mm": 1000 * float(np.mean(mad)),
            "segment_outliers": outliers,
            "accel_median_mm": 1000 * float(np.nanmedian(acc)), "accel_mean_mm": 1000 * float(np.nanmean(acc))}


def _row(label, err33, err25, points, views, seconds=None):
    q = plausibility(points)
    e33 = f"{np.nanmean(err33):6.2f}" if err33 is not None else "     -"
    t = f"{seconds:6.3f}" if seconds is not None else "     -"
    n = int(np.isfinite(err25).sum())
    print(f"  {label:44s} {e33} {pose2sim_figure(err25):6.2f} {n:5d} {views:5.2f} {q['segment_sd_mm']:7.1f} "
          f"{q['segment_mad_mm']:6.1f} {q['segment_outliers']:5d} {q['accel_median_mm']:5.1f} "
          f"{q['accel_mean_mm']:6.1f} {t}")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", type=Path, default=ROOT.parent / "shared" / "data" / "pose2sim_demo")
    ap.add_argument("--pose2sim-src", type=Path, default=None,
                    help="folder with the unpacked pose2sim 0.10.49 wheel: also run Pose2Sim's own functions")
    args = ap.parse_args()
    t0 = time.perf_counter()
    cams = load_cameras(args.data / "calibration" / "Calib.qca.txt")
    kp = load_keypoints(args.data / "keypoints_blazepose", "blazepose")
    names = list(kp)
    print(f"read calibration + {len(kp)} x {kp[names[0]].n_frames} JSON frames in {time.perf_counter() - t0:.3f} s")

    times = []
    for _ in range(5):
        t = time.perf_counter()
        r = triangulate(kp, cams, min_confidence=0.3, max_reprojection_px=15.0)
        times.append(time.perf_counter() - t)
    assert r.keypoint_names == BLAZEPOSE
    s = r.summary
    ids = POSE2SIM_BLAZEPOSE_IDS
    print(f"points x frames: {r.points.shape[1]} x {r.points.shape[0]} "
          f"({s['n_points_triangulated']}/{s['n_points']} triangulated, {s['n_points_rejected']} rejected > 15 px)")
    print(f"ours (greedy exclusion, 15 px, likelihood 0.3): mean reprojection error after camera exclusion "
          f"{s['mean_reprojection_error_px']:.2f} px on 33 points (median {s['median_reprojection_error_px']:.2f} px,"
          f" mean cameras used {s['mean_cameras_used']:.2f}); Pose2Sim's figure on its 25 points: "
          f"{pose2sim_figure(r.reprojection_error[:, ids]):.2f} px")
    print(f"triangulation time, whole clip: {min(times):.3f} s (best of 5; median {np.median(times):.3f} s)")
    print(f"cameras excluded: {s['camera_excluded_count']}")

    t = time.perf_counter()
    ref = refine_orientations(kp, cams, folds=4, min_confidence=0.3, max_reprojection_px=15.0)
    t_ref = time.perf_counter() - t
    r_ref = triangulate(kp, ref.cameras, min_confidence=0.3, max_reprojection_px=15.0)
    held = ref.held_out
    print("with --refine-orientations (cameras turned by "
          + ", ".join(f"{n} {d:.2f}" for n, d in ref.rotation_change_deg.items()) + " deg, "
          f"{ref.rounds} rounds, {t_ref:.1f} s with the held-out check): mean reprojection error after camera "
          f"exclusion {r_ref.summary['mean_reprojection_error_px']:.2f} px on 33 points (median "
          f"{r_ref.summary['median_reprojection_error_px']:.2f} px, mean cameras used "
          f"{r_ref.summary['mean_cameras_used']:.2f}); held out (4 blocks, each triangulated with the cameras "
          f"refined on the other 75 frames) {held['error_before_px']:.2f} -> {held['error_after_px']:.2f} px, "
          f"views {held['views_before']:.2f} -> {held['views_after']:.2f}; per block "
          + ", ".join(f"{f['error_before_px']:.2f} -> {f['error_after_px']:.2f}" for f in held["per_fold"]))
    t_alone = []
    for _ in range(3):
        t = time.perf_counter()
        refine_orientations(kp, cams, min_confidence=0.3, max_reprojection_px=15.0)
        t_alone.append(time.perf_counter() - t)
    print(f"refinement alone (no held-out check): {min(t_alone):.2f} s (best of 3); then the clip triangulates with "
          f"the refined cameras like any calibration (above)")
    held_points, held_err, held_used = (ref.held_out_result[k] for k in ("points", "reprojection_error",
                                                                         "cameras_used"))

    p2s = {a: pose2sim_run(cams, kp, names, association=a) for a in (True, False)}
    for a, (X, e, used, keep) in p2s.items():
        step = "personAssociation + triangulation" if a else "triangulation step alone"
        print(f"Pose2Sim 0.10.49 ({step}, re-implemented): {pose2sim_figure(e):.4f} px -> logs "
              f"{np.round(pose2sim_figure(e), 1)} px; {int(np.isfinite(e).sum())}/2500 points"
              + (f"; views emptied by the association: {int((~keep).sum())}" if a else ""))
    if args.pose2sim_src:
        t = time.perf_counter()
        err, keep = pose2sim_original(args.pose2sim_src, cams, kp, names, args.data)
        _, e_ref, _, keep_ref = p2s[True]
        same_nan = np.array_equal(np.isnan(err), np.isnan(e_ref))
        print(f"Pose2Sim's own code ({time.perf_counter() - t:.0f} s): {pose2sim_figure(err):.4f} px; "
              f"re-implementation max |difference| {np.nanmax(np.abs(err - e_ref)):.1e} px, same NaNs {same_nan}, "
              f"same views emptied {np.array_equal(keep, keep_ref)}")

    print("\nvariants (error: mean over our 33 points | Pose2Sim's figure on its 25; n = points of the 25 kept;"
          " views = mean views used; 3D plausibility: segment-length SD and median absolute deviation over frames"
          " (mean of 14, mm), segment lengths > 30 % off their median, |acceleration| median / mean mm/frame^2;"
          " seconds)")
    print(f"  {'':44s} {'err33':>6s} {'P2S25':>6s} {'n':>5s} {'views':>5s} {'segSD':>7s} {'segMAD':>6s} "
          f"{'>30%':>5s} {'acc50':>5s} {'accMean':>6s} {'s':>6s}")
    keep = p2s[True][3]
    kp_assoc = {}
    for i, n in enumerate(names):
        d = kp[n].data.copy()
        d[~keep[i]] = np.nan
        kp_assoc[n] = d
    variants = [("ours greedy (default)", {}), ("ours greedy, refine", dict(refine=True)),
                ("ours greedy, lr swap", dict(handle_lr_swap=True)),
                ("ours greedy, lr swap + refine", dict(handle_lr_swap=True, refine=True)),
                ("ours exhaustive (as Pose2Sim)", dict(camera_search="exhaustive")),
                ("ours exhaustive, refine", dict(camera_search="exhaustive", refine=True)),
                ("ours greedy + Pose2Sim's association", dict(kp=kp_assoc)),
                ("ours exhaustive + Pose2Sim's association", dict(kp=kp_assoc, camera_search="exhaustive")),
                ("ours greedy, threshold 10 px", dict(max_reprojection_px=10.0)),
                ("ours greedy, min_cameras 3", dict(min_cameras=3)),
                ("ours, no camera exclusion", dict(max_reprojection_px=1e9))]
    for label, v in variants:
        v = dict(v)
        data = v.pop("kp", kp)
        t = time.perf_counter()
        rv = triangulate(data, cams, keypoint_names=BLAZEPOSE, **v)
        dt = time.perf_counter() - t
        views = rv.cameras_used.sum(-1)[np.isfinite(rv.reprojection_error)].mean()
        _row(label, rv.reprojection_error, rv.reprojection_error[:, ids], rv.points, views, dt)
    _row("refined orientations (whole clip)", r_ref.reprojection_error, r_ref.reprojection_error[:, ids],
         r_ref.points, r_ref.cameras_used.sum(-1)[np.isfinite(r_ref.reprojection_error)].mean())
    _row("refined orientations, held out (4 blocks)", held_err, held_err[:, ids], held_points,
         held_used.sum(-1)[np.isfinite(held_err)].mean())
    for a, (X, e, used, _) in p2s.items():
        full = np.full((X.shape[0], 33, 3), np.nan)
        full[:, ids] = X
        _row(f"Pose2Sim {'with' if a else 'without'} association", None, e, full,
             used.sum(0)[np.isfinite(e)].mean())
    worst = sorted(s["per_keypoint"].items(), key=lambda kv: -(kv[1]["mean_px"] or 0))[:3]
    print("worst keypoints (ours, default): " + ", ".join(f"{k} {v['mean_px']:.1f} px" for k, v in worst))
    return 0


if __name__ == "__main__":
    sys.exit(main())
