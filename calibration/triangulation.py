"""Multi-view triangulation of 2D keypoints, vectorised over frames and keypoints.

Method (for every frame and keypoint at once):

0. Optional ``handle_lr_swap``: a view whose whole skeleton is mirrored in a frame (a frequent pose-estimation
   error) is relabelled left <-> right when the other views clearly agree with the mirror.
1. Undistort each camera's 2D points to ideal pinhole pixels; views with confidence below ``min_confidence``
   (or missing) are not used.
2. Confidence-weighted linear (DLT) triangulation from all usable views: each view adds the two rows
   ``c * (x P3 - P1)``, ``c * (y P3 - P2)`` in normalised image coordinates (P = [R | t]), and the point is
   the linear least-squares solution of the stacked rows with the homogeneous coordinate fixed to 1.
3. Reprojection error = mean over the views used of the distance (px, in the original distorted image) between
   the observed point and the projected 3D point. While it exceeds ``max_reprojection_px`` and more than
   ``min_cameras`` views are used, views are excluded (``camera_search``):
   - ``"greedy"`` (default): the view whose removal gives the smallest error is dropped and step 2 redone.
   - ``"exhaustive"``: every subset of the usable views with >= ``min_cameras`` views is tried; the one with
     the fewest views dropped that meets the threshold (smallest error among those) is kept: Pose2Sim's
     ``triangulation_from_best_cameras``. With 4 cameras it differs from greedy only when two views must go:
     it then takes the best of all pairs, greedy the best pair within the best triple. A pair has a single
     residual degree of freedom (the epipolar distance), so picking the smallest error among all pairs often
     picks a consistent-looking wrong pair: on the Pose2Sim demo it lowers the mean error by 0.08 px but
     moves 57 of the 60 points where it chooses differently by > 10 cm (up to 2 m) and triples the
     frame-to-frame spread of segment lengths (benchmarks/bench_triangulation.py).
4. Optional ``refine``: each candidate point (all views and every subset tried in step 3) is refined by
   Gauss-Newton on the confidence-weighted squared reprojection error before its error is judged, so the
   exclusion decisions are made on the estimates that are returned.
5. Points still above ``max_reprojection_px`` are rejected (NaN) when ``reject_above_threshold``; points with
   fewer than ``min_cameras`` usable views are NaN.
"""
from __future__ import annotations

import itertools
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from calibration.camera import Camera
from takeoff.errors import CalibrationError, InputError

CAMERA_SEARCHES = ("greedy", "exhaustive")
MAX_EXHAUSTIVE_CAMERAS = 10


@dataclass
class TriangulationResult:
    """3D keypoints and their quality.

    points (n_frames, n_kp, 3) m world frame (NaN = not triangulated); reprojection_error (n_frames, n_kp) px
    (mean over the cameras used; NaN where no point); cameras_used (n_frames, n_kp, n_cams) bool;
    camera_names (n_cams,); keypoint_names (n_kp,); low_confidence (n_frames, n_kp, n_cams) bool: views not
    usable because missing or below the confidence threshold; excluded: views usable but dropped by the
    reprojection check; rejected (n_frames, n_kp) bool: points dropped because the error stayed too large;
    lr_swapped (n_frames, n_cams) bool: views relabelled left <-> right (``handle_lr_swap``).
    """

    points: np.ndarray
    reprojection_error: np.ndarray
    cameras_used: np.ndarray
    camera_names: tuple[str, ...]
    keypoint_names: tuple[str, ...]
    low_confidence: np.ndarray
    excluded: np.ndarray
    rejected: np.ndarray
    lr_swapped: np.ndarray | None = None
    settings: dict[str, Any] = field(default_factory=dict)

    @property
    def cameras_without_data(self) -> list[str]:
        """Cameras that had no usable view of any point (all missing or below the confidence threshold)."""
        return [c for i, c in enumerate(self.camera_names) if self.low_confidence[..., i].all()]

    @property
    def summary(self) -> dict[str, Any]:
        """Quality figures as plain JSON-able data (px, counts)."""
        err = self.reprojection_error
        finite = np.isfinite(err)
        per_kp = {}
        for j, name in enumerate(self.keypoint_names):
            e = err[:, j][finite[:, j]]
            per_kp[name] = {
                "mean_px": _f(e.mean()) if e.size else None,
                "median_px": _f(np.median(e)) if e.size else None,
                "n_frames_triangulated": int(e.size),
            }
        n_points = err.size
        return {
            "n_frames": int(err.shape[0]),
            "n_keypoints": int(err.shape[1]),
            "cameras": list(self.camera_names),
            "cameras_without_data": self.cameras_without_data,
            "mean_reprojection_error_px": _f(err[finite].mean()) if finite.any() else None,
            "median_reprojection_error_px": _f(np.median(err[finite])) if finite.any() else None,
            "n_points": int(n_points),
            "n_points_triangulated": int(finite.sum()),
            "n_points_rejected": int(self.rejected.sum()),
            "mean_cameras_used": _f(self.cameras_used.sum(-1)[finite].mean()) if finite.any() else None,
            "camera_excluded_count": {c: int(self.excluded[..., i].sum()) for i, c in enumerate(self.camera_names)},
            "camera_low_confidence_count": {c: int(self.low_confidence[..., i].sum())
                                            for i, c in enumerate(self.camera_names)},
            "camera_lr_swapped_frames": ({c: int(self.lr_swapped[:, i].sum()) for i, c in enumerate(self.camera_names)}
                                         if self.lr_swapped is not None else None),
            "per_keypoint": per_kp,
            "settings": dict(self.settings),
        }


def _f(x) -> float:
    return round(float(x), 4)


def _normal_matrices(cams: list[Camera], xn: np.ndarray, w: np.ndarray) -> np.ndarray:
    """Per-camera 4x4 normal matrices (C, N, 4, 4) of the weighted DLT rows; xn (C, N, 2) normalised coords."""
    Rt = np.stack([np.hstack([c.R, c.t[:, None]]) for c in cams])  # (C, 3, 4)
    a = xn[..., 0:1] * Rt[:, None, 2, :] - Rt[:, None, 0, :]  # (C, N, 4)
    b = xn[..., 1:2] * Rt[:, None, 2, :] - Rt[:, None, 1, :]
    a = np.nan_to_num(a * w[..., None])
    b = np.nan_to_num(b * w[..., None])
    return a[..., :, None] * a[..., None, :] + b[..., :, None] * b[..., None, :]


def _solve_sym3(H: np.ndarray, g: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Symmetric 3x3 systems H (3, 3, ...) x = g (3, ...) by the adjugate. Returns x (3, ...) (0 where singular)
    and ok (...) bool (False where singular)."""
    a, b, c, d, e, f = H[0, 0], H[0, 1], H[0, 2], H[1, 1], H[1, 2], H[2, 2]
    A00, A01, A02 = d * f - e * e, c * e - b * f, b * e - c * d
    A11, A12, A22 = a * f - c * c, b * c - a * e, a * d - b * b
    det = a * A00 + b * A01 + c * A02
    ok = np.abs(det) > 1e-12 * np.maximum(np.abs(H).max(axis=(0, 1)) ** 3, 1e-300)
    x = np.stack([A00 * g[0] + A01 * g[1] + A02 * g[2], A01 * g[0] + A11 * g[1] + A12 * g[2],
                  A02 * g[0] + A12 * g[1] + A22 * g[2]])
    return np.where(ok, x / np.where(ok, det, 1.0), 0.0), ok


def _solve(M: np.ndarray) -> np.ndarray:
    """(..., 4, 4) normal matrices -> (..., 3) points: the linear least-squares point ``M[:3,:3] X = -M[:3,3]``
    (the inhomogeneous DLT solution; NaN where singular, i.e. fewer than 2 views)."""
    H = np.moveaxis(M[..., :3, :3], (-2, -1), (0, 1))
    x, ok = _solve_sym3(H, -np.moveaxis(M[..., :3, 3], -1, 0))
    return np.where(ok[..., None], np.moveaxis(x, 0, -1), np.nan)


def _row_median(d: np.ndarray) -> np.ndarray:
    """Median along the last axis ignoring NaN (NaN where a row has none); faster than np.nanmedian."""
    n = np.isfinite(d).sum(-1)
    srt = np.sort(np.where(np.isfinite(d), d, np.inf), axis=-1)
    lo = np.take_along_axis(srt, np.maximum((n - 1) // 2, 0)[..., None], -1)[..., 0]
    hi = np.take_along_axis(srt, np.maximum(n // 2, 0)[..., None], -1)[..., 0]
    return np.where(n > 0, 0.5 * (lo + hi), np.nan)


def _reprojection(cams: list[Camera], X: np.ndarray, uv: np.ndarray, active: np.ndarray) -> np.ndarray:
    """Mean distance (px) over active cameras between observed ``uv`` (C, ..., 2) and projected ``X`` (..., 3)."""
    d = np.stack([np.linalg.norm(c.project(X) - uv[i], axis=-1) if active[i].any() else np.zeros(active.shape[1:])
                  for i, c in enumerate(cams)])
    d = np.where(active, d, 0.0)
    n = active.sum(0)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(n > 0, d.sum(0) / n, np.nan)



def _refine(cams: list[Camera], X: np.ndarray, uv_ideal: np.ndarray, w: np.ndarray, active: np.ndarray,
            iterations: int = 5, tol_m: float = 1e-7) -> np.ndarray:
    """Gauss-Newton on the confidence-weighted squared reprojection error in ideal (undistorted) pixels.
    X (N, 3) start points; uv_ideal (C, N, 2); w, active (C, N). Points stop once their step is < ``tol_m`` (m).
    Returns the refined (N, 3)."""
    P = np.stack([c.projection_matrix for c in cams])  # (C, 3, 4)
    wt_all = np.where(active, w, 0.0)  # (C, N)
    uvt_all = np.nan_to_num(uv_ideal).transpose(0, 2, 1)  # (C, 2, N); points last for fast reductions
    X = X.copy()
    idx = np.flatnonzero(np.isfinite(X).all(-1))
    for _ in range(iterations):
        if idx.size == 0:
            break
        proj = P[:, :, :3] @ X[idx].T + P[:, :, 3:]  # (C, 3, n)
        z = np.where(np.abs(proj[:, 2]) > 1e-9, proj[:, 2], 1e-9)
        u = proj[:, :2] / z[:, None]
        J = (P[:, :2, :3, None] - u[:, :, None, :] * P[:, None, 2, :3, None]) / z[:, None, None, :]  # (C,2,3,n)
        Jw = J * wt_all[:, None, None, idx]
        H = (Jw[:, :, :, None] * J[:, :, None, :]).sum(axis=(0, 1))  # (3, 3, n)
        g = (Jw * (uvt_all[..., idx] - u)[:, :, None, :]).sum(axis=(0, 1))  # (3, n)
        dx = _solve_sym3(H, g)[0].T
        X[idx] += dx
        idx = idx[np.abs(dx).max(-1) >= tol_m]
    return X


def _fit(cams: list[Camera], Mc: np.ndarray, uvi: np.ndarray, w: np.ndarray, act: np.ndarray,
         refine: bool) -> np.ndarray:
    """3D points (N, 3) from the views ``act`` (C, N): the weighted linear solution, refined if ``refine``."""
    X = _solve((Mc * act[..., None, None]).sum(0))
    return _refine(cams, X, uvi, w, act) if refine else X


def _drop_worst(cams: list[Camera], Mc: np.ndarray, uv: np.ndarray, uvi: np.ndarray, w: np.ndarray,
                active: np.ndarray, max_px: float, min_cameras: int,
                refine: bool) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Greedy exclusion for T points: while the error exceeds ``max_px`` and more than ``min_cameras`` views are
    used, drop the view whose removal gives the smallest error. Mc (C, T, 4, 4); uv, uvi (C, T, 2) observed and
    undistorted px; w, active (C, T). Returns X (T, 3), error (T,) px, views used (C, T)."""
    C, T = active.shape
    active = active.copy()
    X = _fit(cams, Mc, uvi, w, active, refine)
    err = _reprojection(cams, X, uv, active)
    while True:
        todo = np.flatnonzero((active.sum(0) > min_cameras) & ~(err <= max_px))
        if todo.size == 0:
            break
        best_err = np.full(todo.size, np.inf)
        best_cam = np.full(todo.size, -1)
        best_X = np.full((todo.size, 3), np.nan)
        for j in range(C):
            cand = active[:, todo].copy()
            has_j = cand[j].copy()
            cand[j] = False
            Xj = _fit(cams, Mc[:, todo], uvi[:, todo], w[:, todo], cand, refine)
            ej = _reprojection(cams, Xj, uv[:, todo], cand)
            better = has_j & (ej < best_err)
            best_err[better], best_cam[better], best_X[better] = ej[better], j, Xj[better]
        moved = best_cam >= 0
        if not moved.any():
            break
        idx = todo[moved]
        active[best_cam[moved], idx] = False
        X[idx], err[idx] = best_X[moved], best_err[moved]
    return X, err, active


def _best_subset(cams: list[Camera], Mc: np.ndarray, uv: np.ndarray, uvi: np.ndarray, w: np.ndarray,
                 usable: np.ndarray, max_px: float, min_cameras: int,
                 refine: bool) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Exhaustive exclusion for T points: every subset of the usable views with >= ``min_cameras`` views is
    triangulated; the kept subset is the one with the fewest views dropped whose error is <= ``max_px`` (the
    smallest error among those), or the smallest error of all when none qualifies (as Pose2Sim's
    ``triangulation_from_best_cameras``). Arguments as ``_drop_worst`` (usable: the views available).
    Returns X (T, 3), error (T,) px, views used (C, T)."""
    C, T = usable.shape
    n_usable = usable.sum(0)
    masks = [np.isin(np.arange(C), s) for r in range(C, min_cameras - 1, -1)
             for s in itertools.combinations(range(C), r)]
    errs = np.full((len(masks), T), np.inf)
    Xs = np.full((len(masks), T, 3), np.nan)
    for i, m in enumerate(masks):
        ok = ~(m[:, None] & ~usable).any(0)  # a subset of the usable views
        if not ok.any():
            continue
        act = np.broadcast_to(m[:, None], (C, int(ok.sum())))
        Xs[i, ok] = _fit(cams, Mc[:, ok], uvi[:, ok], w[:, ok], act, refine)
        e = _reprojection(cams, Xs[i, ok], uv[:, ok], act)
        errs[i, ok] = np.where(np.isfinite(e), e, np.inf)
    dropped = n_usable[None, :] - np.array([m.sum() for m in masks])[:, None]
    score = np.where(errs <= max_px, dropped * (max_px + 1.0) + errs, np.inf)  # fewest dropped, then error
    pick = np.where(np.isfinite(score).any(0), np.argmin(score, 0), np.argmin(errs, 0))
    cols = np.arange(T)
    used = np.stack(masks)[pick].T & usable
    return Xs[pick, cols], np.where(np.isfinite(errs[pick, cols]), errs[pick, cols], np.nan), used


def lr_swap_index(keypoint_names) -> np.ndarray:
    """Index array mapping each keypoint to its left/right counterpart (itself if it has none)."""
    names = list(keypoint_names)

    def mirror(n: str) -> str:
        return n.replace("left", "\0").replace("right", "left").replace("\0", "right")

    return np.array([names.index(mirror(n)) if mirror(n) in names else i for i, n in enumerate(names)])


def _fix_lr_swaps(cams: list[Camera], obs: np.ndarray, swap: np.ndarray, min_confidence: float,
                  max_rounds: int = 4) -> tuple[np.ndarray, np.ndarray]:
    """Relabel views whose whole skeleton is mirrored (left <-> right) in a frame.

    obs (C, F, K, 3). For each frame, each view is compared with the 3D points triangulated from the other
    views: when its mirrored labels reproject with less than half the median error of its own labels, the
    view with the clearest gain is relabelled, and the test is repeated. Returns (obs, swapped (C, F) bool).
    """
    C, F, K, _ = obs.shape
    obs = obs.copy()
    swapped = np.zeros((C, F), bool)
    if C < 3:
        return obs, swapped
    for _ in range(max_rounds):
        uv = obs[..., :2].reshape(C, F * K, 2)
        conf = np.nan_to_num(obs[..., 2]).reshape(C, F * K)
        w = np.where(np.isfinite(uv).all(-1) & (conf >= min_confidence) & (conf > 0), conf, 0.0)
        xn = np.stack([c.pixels_to_normalized(c.undistort_points(uv[i])) for i, c in enumerate(cams)])
        Mc = _normal_matrices(cams, xn, w)
        Mt, n_views = Mc.sum(0), (w > 0).sum(0)
        ratio = np.full((C, F), np.inf)
        for j, cam in enumerate(cams):
            X = _solve(Mt - Mc[j])
            X[n_views - (w[j] > 0) < 2] = np.nan
            p = cam.project(X.reshape(F, K, 3))
            u = np.where((w[j] > 0).reshape(F, K)[..., None], obs[j, ..., :2], np.nan)
            e_own = _row_median(np.linalg.norm(p - u, axis=-1))
            e_mirror = _row_median(np.linalg.norm(p - u[:, swap], axis=-1))
            with np.errstate(all="ignore"):
                ratio[j] = np.where(np.isfinite(e_own) & np.isfinite(e_mirror), e_mirror / e_own, np.inf)
        best = np.argmin(ratio, axis=0)
        frames = np.flatnonzero(ratio[best, np.arange(F)] < 0.5)
        if frames.size == 0:
            break
        cams_f = best[frames]
        obs[cams_f, frames] = obs[cams_f, frames][:, swap]
        swapped[cams_f, frames] ^= True
    return obs, swapped


def _check_cameras_with_data(names: list[str], has_data: np.ndarray, sources: dict, min_cameras: int,
                             min_confidence: float) -> None:
    """InputError naming the cameras (and their keypoint files) without a usable point when fewer than
    ``min_cameras`` cameras have one: then no point can be triangulated."""
    if has_data.sum() >= min_cameras:
        return
    empty = [n for n, ok in zip(names, has_data) if not ok]
    files = [None if sources[n] is None else Path(sources[n]) for n in empty]
    parents = {f.parent for f in files if f is not None}
    where = files[0] if len(empty) == 1 else (parents.pop() if len(parents) == 1 and None not in files else None)
    listing = ", ".join(n if f is None or len(empty) == 1 else f"{n} ({f.name if where else f})"
                        for n, f in zip(empty, files))
    raise InputError(f"no point could be triangulated: camera{'s' if len(empty) > 1 else ''} {listing} "
                     f"{'have' if len(empty) > 1 else 'has'} no keypoint with confidence >= "
                     f"{min_confidence:g} (all missing or NaN); triangulation needs at least {min_cameras} cameras "
                     f"with keypoints", where)


def triangulate(keypoints: Mapping[str, Any], cameras: Mapping[str, Camera], min_confidence: float = 0.3,
                max_reprojection_px: float = 15.0, refine: bool = False, min_cameras: int = 2,
                reject_above_threshold: bool = True, keypoint_names=None,
                handle_lr_swap: bool = False, camera_search: str = "greedy") -> TriangulationResult:
    """Triangulate keypoints seen by several cameras.

    keypoints: camera name -> (n_frames, n_kp, 3) x, y px, confidence (or a ``takeoff.keypoints.KeypointSeries``),
    every camera with the same n_frames and n_kp. cameras: name -> Camera; every keypoint camera must be in it
    (extra calibrated cameras are ignored). min_confidence: views below are not used. max_reprojection_px:
    threshold for dropping cameras (and rejecting points if ``reject_above_threshold``). refine: nonlinear
    refinement of the reprojection error. keypoint_names: names (default: from the KeypointSeries, else kp0..).
    handle_lr_swap: relabel views whose skeleton is mirrored in a frame (left <-> right, judged against the
    other views; needs >= 3 cameras and left_/right_ names); ``result.lr_swapped`` (n_frames, n_cams) says where.
    camera_search: "greedy" or "exhaustive" (all view subsets, as Pose2Sim; 2**n_cams subsets, at most
    10 cameras), see the module docstring.
    """
    if not keypoints:
        raise InputError("no keypoints given")
    if camera_search not in CAMERA_SEARCHES:
        raise InputError(f"camera_search must be one of {', '.join(CAMERA_SEARCHES)}, got {camera_search!r}")
    if camera_search == "exhaustive" and len(keypoints) > MAX_EXHAUSTIVE_CAMERAS:
        raise InputError(f"camera_search='exhaustive' tries all 2**n view subsets: at most "
                         f"{MAX_EXHAUSTIVE_CAMERAS} cameras, found {len(keypoints)}; use 'greedy'")
    names = list(keypoints)
    data, sources = [], {}
    for n in names:
        kp = keypoints[n]
        sources[n] = getattr(kp, "source", None)
        if hasattr(kp, "names"):
            if keypoint_names is None:
                keypoint_names = tuple(kp.names)
            elif tuple(kp.names) != tuple(keypoint_names):
                raise InputError(f"camera {n}: keypoint names differ from the other cameras' "
                                 f"({len(kp.names)} vs {len(keypoint_names)} names)", sources[n])
        arr = np.asarray(getattr(kp, "data", kp), dtype=float)
        if arr.ndim != 3 or arr.shape[2] != 3:
            raise InputError(f"camera {n}: expected keypoints of shape (n_frames, n_kp, 3), found {arr.shape}",
                             sources[n])
        data.append(arr)
    missing = [n for n in names if n not in cameras]
    if missing:
        raise CalibrationError(f"keypoints of camera(s) {', '.join(missing)} but the calibration has only "
                               f"{', '.join(cameras) or 'no cameras'}", sources[missing[0]])
    shapes = {n: a.shape for n, a in zip(names, data)}
    if len({s[0] for s in shapes.values()}) > 1 or len({s[1] for s in shapes.values()}) > 1:
        found = ", ".join(f"{n}: {s[0]} frames x {s[1]} keypoints" for n, s in shapes.items())
        odd = next(n for n in names if shapes[n][:2] != shapes[names[0]][:2])
        raise InputError(f"all cameras need the same number of frames and keypoints (synchronise and trim "
                         f"first); found {found}", sources[odd])
    if len(names) < min_cameras:
        raise InputError(f"triangulation needs at least {min_cameras} cameras, found {len(names)} "
                         f"({', '.join(names)})", sources[names[0]] if len(names) == 1 else None)
    n_frames, n_kp, _ = data[0].shape
    keypoint_names = tuple(keypoint_names) if keypoint_names is not None else tuple(f"kp{i}" for i in range(n_kp))
    if len(keypoint_names) != n_kp:
        raise InputError(f"{len(keypoint_names)} keypoint names for {n_kp} keypoints")

    cams = [cameras[n] for n in names]
    C, N = len(cams), n_frames * n_kp
    obs = np.stack(data)
    swapped = np.zeros((C, n_frames), bool)
    if handle_lr_swap:
        obs, swapped = _fix_lr_swaps(cams, obs, lr_swap_index(keypoint_names), min_confidence)
    obs = obs.reshape(C, N, 3)
    uv = obs[..., :2]
    conf = np.nan_to_num(obs[..., 2])
    usable = np.isfinite(uv).all(-1) & (conf >= min_confidence) & (conf > 0)
    _check_cameras_with_data(names, usable.any(1), sources, min_cameras, min_confidence)
    w = np.where(usable, conf, 0.0)
    uvi = np.stack([c.undistort_points(uv[i]) for i, c in enumerate(cams)])  # ideal pinhole px
    xn = np.stack([c.pixels_to_normalized(uvi[i]) for i, c in enumerate(cams)])
    Mc = _normal_matrices(cams, xn, w)  # (C, N, 4, 4)

    active = usable.copy()
    n_active = active.sum(0)
    X = np.full((N, 3), np.nan)
    err = np.full(N, np.nan)
    enough = n_active >= min_cameras
    X[enough] = _fit(cams, Mc[:, enough], uvi[:, enough], w[:, enough], active[:, enough], refine)
    err[enough] = _reprojection(cams, X[enough], uv[:, enough], active[:, enough])

    todo = np.flatnonzero(enough & (n_active > min_cameras) & ~(err <= max_reprojection_px))
    search = _best_subset if camera_search == "exhaustive" else _drop_worst
    if todo.size:
        X[todo], err[todo], active[:, todo] = search(cams, Mc[:, todo], uv[:, todo], uvi[:, todo], w[:, todo],
                                                     active[:, todo], max_reprojection_px, min_cameras, refine)

    rejected = enough & ~(err <= max_reprojection_px) if reject_above_threshold else np.zeros(N, bool)
    drop = ~enough | rejected | ~np.isfinite(X).all(-1)
    X[drop] = np.nan
    err[drop] = np.nan
    used = active & ~drop[None]
    shape = (n_frames, n_kp)
    return TriangulationResult(
        points=X.reshape(*shape, 3),
        reprojection_error=err.reshape(shape),
        cameras_used=np.moveaxis(used, 0, -1).reshape(*shape, C),
        camera_names=tuple(names),
        keypoint_names=keypoint_names,
        low_confidence=np.moveaxis(~usable, 0, -1).reshape(*shape, C),
        excluded=np.moveaxis(usable & ~active, 0, -1).reshape(*shape, C),
        rejected=rejected.reshape(shape),
        lr_swapped=swapped.T.copy(),
        settings={"min_confidence": min_confidence, "max_reprojection_px": max_reprojection_px,
                  "refine": refine, "min_cameras": min_cameras, "reject_above_threshold": reject_above_threshold,
                  "handle_lr_swap": handle_lr_swap, "camera_search": camera_search},
    )


def point_covariance(cameras, points: np.ndarray, cameras_used: np.ndarray | None = None) -> np.ndarray:
    """Shape of the triangulation error covariance, m² per px², of points (..., 3) m seen by ``cameras``
    (objects with K (3, 3), R (3, 3), t (3,): x_cam = R X + t): the inverse of sum_c J_c^T J_c over the cameras
    that saw each point, J_c the (2, 3) pixel Jacobian of camera c (lens distortion neglected). cameras_used:
    (..., n_cams) bool (``TriangulationResult.cameras_used``), default all. Returns (..., 3, 3); NaN where the
    point is NaN or fewer than two cameras saw it. Depth errors are elongated along the rays; the trace grows
    where the rays become parallel."""
    P = np.asarray(points, dtype=float)
    shape = P.shape[:-1]
    P = P.reshape(-1, 3)
    used = (np.ones((P.shape[0], len(cameras)), bool) if cameras_used is None
            else np.asarray(cameras_used, dtype=bool).reshape(-1, len(cameras)))
    info = np.zeros((P.shape[0], 3, 3))
    for c, cam in enumerate(cameras):
        K, R, tv = (np.asarray(getattr(cam, a), dtype=float) for a in ("K", "R", "t"))
        Xc = P @ R.T + tv
        z = Xc[:, 2]
        if np.any(z[np.isfinite(z) & used[:, c]] <= 0):
            raise InputError(f"a point is behind camera {getattr(cam, 'name', '?')}: check its extrinsics")
        dp = np.zeros((P.shape[0], 2, 3))
        dp[:, 0, 0] = dp[:, 1, 1] = 1 / z
        dp[:, 0, 2] = -Xc[:, 0] / z ** 2
        dp[:, 1, 2] = -Xc[:, 1] / z ** 2
        J = np.einsum("ij,njk,kl->nil", K[:2, :2], dp, R)
        info += np.where(used[:, c, None, None], np.einsum("nij,nik->njk", J, J), 0.0)
    ok = np.isfinite(info).all(axis=(1, 2)) & (used.sum(axis=1) >= 2)
    cov = np.full_like(info, np.nan)
    cov[ok] = np.linalg.pinv(info[ok])
    return cov.reshape(shape + (3, 3))
