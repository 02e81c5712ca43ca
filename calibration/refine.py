"""Refinement of the camera orientations from the keypoints of the trial itself (a bundle adjustment of the
rotations and the points).

A calibration made with a frame or a wand can be a few tenths of a degree off by the time the trial is filmed:
a camera nudged, a tripod settling, a calibration converted between frames. At 8 m, 0.5 deg is 7 cm, which the
triangulation shows as reprojection error and as camera exclusions. Here each camera is turned about its own
centre to fit the keypoints: 3 parameters per camera. Centres, intrinsics and distortion are kept.

    repeat (at most ``rounds``): triangulate with the current cameras (which views each point uses: camera
    exclusion as ``triangulate``); then Gauss-Newton on all camera rotations and all points together (the
    point blocks eliminated by the Schur complement), soft-L1 weights on the confidence-weighted residuals
    (IRLS, scale 1.4826 x their median), with the centroid of the points held where the given calibration
    puts it; stop when the mean reprojection error after camera exclusion falls by less than ``tol_px`` in a
    round (the best round's cameras are kept). On the demo the error settles after 2-3 rounds while some
    rotations still move by ~0.2 deg: the keypoints determine the orientations to about that.

Why the centroid is held: a shift of the whole reconstruction is close to a rotation of every camera (the
subject fills a small part of each view), so the keypoints only weakly say where the subject is, and a detector's
view-dependent bias can move it. Measured on the Pose2Sim demo: left free (``hold_centroid=False``), the
adjustment moves the person 7.6 cm, 4.7 cm of it upwards (the toes' 5th-percentile height above the floor goes
from 3.5 to 9-10 cm), for 8.00 px against 8.41; held, the toes stay at 3-4 cm. The calibration object thus keeps defining where the world (the table) is; the refinement
corrects how the views agree. With simulated cameras and unbiased keypoints the free adjustment would also undo
the shift that the calibration error caused; the held one leaves it (``tests/test_calibration_refine.py``).

At least 3 cameras: with 2, turned cameras make the two rays meet as well as the right ones do. Measured on the
simulated take-off (``benchmarks/bench_refine_synthetic.py``, every camera 0.5 deg off): with 3 or 4 cameras the
error without the mean offset falls from 60-155 to 32-40 mm (the calibrated cameras: 21-29 mm), the 3D error
itself from 89-165 to 65-73 mm (the offset that the turned cameras caused stays, as the centroid is held); with 2
the reprojection error falls to the noise while the 3D error does not.

View-dependent biases of the 2D detector can look like rotations too. ``folds`` tells the two apart on the trial
itself: the clip is cut into contiguous blocks; each block is triangulated with the cameras refined on the other
blocks, and its error is compared with that of the given calibration (``OrientationRefinement.held_out``).
"""
from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any, Mapping

import numpy as np

from calibration.camera import Camera, distort_normalized, matrix_to_rodrigues, rodrigues_to_matrix, skew
from calibration.triangulation import triangulate
from takeoff.errors import CalibrationError, InputError

MIN_FOLD_FRAMES = 10
MIN_CAMERAS = 3


@dataclass
class OrientationRefinement:
    """cameras: the refined cameras (every calibrated camera; those without keypoints unchanged);
    rotation_change_deg: per camera, the angle between the refined and the original orientation;
    observations: per camera, the 2D points its last fit used (0: left unchanged, too few); rounds: rounds run;
    error_before_px / error_after_px: mean reprojection error after camera exclusion over the whole clip, with
    the original / refined cameras; views_before / views_after: mean views per triangulated point;
    held_out: None, or the cross-validation (``folds``): per fold and pooled, the mean error and views of each
    block with the original cameras and with the cameras refined on the other blocks; held_out_result: each
    block's triangulation with those cameras, in frame order (``points``, ``reprojection_error``,
    ``cameras_used``, as ``TriangulationResult``'s); kept: whether to use the
    refined cameras: True without a check, else only if the pooled held-out error fell by more than min_gain."""

    cameras: dict[str, Camera]
    rotation_change_deg: dict[str, float]
    observations: dict[str, int]
    rounds: int
    error_before_px: float
    error_after_px: float
    views_before: float
    views_after: float
    held_out: dict[str, Any] | None = None
    held_out_result: dict[str, np.ndarray] | None = None
    kept: bool = True

    def summary(self) -> dict[str, Any]:
        """Plain JSON-able figures (degrees, px, counts)."""
        out = {"rotation_change_deg": {k: round(v, 4) for k, v in self.rotation_change_deg.items()},
               "observations": dict(self.observations), "rounds": self.rounds,
               "mean_reprojection_error_px": {"before": round(self.error_before_px, 4),
                                              "after": round(self.error_after_px, 4)},
               "mean_cameras_used": {"before": round(self.views_before, 4), "after": round(self.views_after, 4)},
               "kept": self.kept}
        if self.held_out is not None:
            out["held_out"] = self.held_out
        return out


def rotated(camera: Camera, rvec: np.ndarray) -> Camera:
    """``camera`` turned about its own centre: ``R = Rodrigues(rvec) @ camera.R`` (rvec rad, camera axes)."""
    R = rodrigues_to_matrix(rvec) @ camera.R
    return replace(camera, R=R, t=-R @ camera.center)


def _angle_deg(a: Camera, b: Camera) -> float:
    return float(np.degrees(np.linalg.norm(matrix_to_rodrigues(a.R @ b.R.T))))


def _data(k) -> np.ndarray:
    """The (n_frames, n_kp, 3) array of one camera's keypoints: a KeypointSeries' ``data`` or the array itself."""
    return np.asarray(k if isinstance(k, np.ndarray) else k.data, dtype=float)


def _arrays(keypoints: Mapping[str, Any]) -> dict[str, np.ndarray]:
    return {n: _data(k) for n, k in keypoints.items()}


def _frames(keypoints: Mapping[str, Any], index: np.ndarray) -> dict[str, Any]:
    """The keypoints of the frames ``index``, each camera as given (KeypointSeries or array)."""
    return {n: k[index] if isinstance(k, np.ndarray) else replace(k, data=k.data[index])
            for n, k in keypoints.items()}


def _figures(r) -> tuple[float, float]:
    """Mean reprojection error (px) and mean views per point of a TriangulationResult (NaN if empty)."""
    ok = np.isfinite(r.reprojection_error)
    err = float(r.reprojection_error[ok].mean()) if ok.any() else float("nan")
    views = float(r.cameras_used.sum(-1)[ok].mean()) if ok.any() else float("nan")
    return err, views


def _projection_jacobians(camera: Camera, X: np.ndarray):
    """Pixels u (m, 2) of X (m, 3) and their Jacobians: du/dX (m, 2, 3) and du/d delta (m, 2, 3) for the camera
    turned by a small rotation delta (camera axes). Lens distortion by central differences."""
    pc = camera.to_camera(X)
    z = pc[:, 2]
    xy = pc[:, :2] / z[:, None]
    dxy_dpc = np.zeros((len(X), 2, 3))
    dxy_dpc[:, 0, 0] = dxy_dpc[:, 1, 1] = 1.0 / z
    dxy_dpc[:, :, 2] = -xy / z[:, None]
    if camera.has_distortion:
        h = 1e-7
        J = np.stack([(distort_normalized(xy + h * e, camera.dist) - distort_normalized(xy - h * e, camera.dist))
                      / (2 * h) for e in np.eye(2)], axis=-1)                           # (m, 2, 2)
        xy_d = distort_normalized(xy, camera.dist)
    else:
        J = np.broadcast_to(np.eye(2), (len(X), 2, 2))
        xy_d = xy
    K2 = camera.K[:2, :2]
    u = xy_d @ K2.T + camera.K[:2, 2]
    du_dpc = K2 @ J @ dxy_dpc                                                          # (m, 2, 3)
    # pc = R (X - C): d pc / dX = R; turned by delta: pc -> pc + delta x pc, d pc / d delta = -[pc]x
    return u, du_dpc @ camera.R, -du_dpc @ skew(pc)


def _accumulate(index: np.ndarray, values: np.ndarray, n: int) -> np.ndarray:
    """Sum of values (m, ...) into n rows by ``index`` (m,): out[k] = sum of values[index == k]."""
    flat = values.reshape(len(values), -1)
    out = np.stack([np.bincount(index, weights=flat[:, i], minlength=n) for i in range(flat.shape[1])], axis=1)
    return out.reshape((n,) + values.shape[1:])


def _bundle_adjust(cameras: list[Camera], free: np.ndarray, X: np.ndarray, oc, oj, uv, conf,
                   hold_centroid: bool = True, iterations: int = 4) -> tuple[list[Camera], np.ndarray]:
    """Gauss-Newton on the camera rotations (the cameras with ``free``) and the points X (n, 3), the points'
    centroid held fixed (Lagrange multiplier), soft-L1 weights re-computed each iteration (IRLS) on the
    confidence-weighted residuals. Observations: camera oc (m,), point oj (m,), pixels uv (m, 2), confidence
    conf (m,). The camera block is reduced by the Schur complement of the 3x3 point blocks. Returns the cameras
    and the points."""
    C, n = len(cameras), len(X)
    cams, X = list(cameras), X.copy()
    centroid = X.mean(axis=0)
    scale = None
    for _ in range(iterations):
        r = np.zeros((len(oc), 2))
        Jx = np.zeros((len(oc), 2, 3))
        Jd = np.zeros((len(oc), 2, 3))
        for c in range(C):
            m = oc == c
            u, Jx[m], Jd[m] = _projection_jacobians(cams[c], X[oj[m]])
            r[m] = uv[m] - u
        e = np.linalg.norm(r, axis=1) * np.sqrt(conf)
        if scale is None:
            scale = max(1.4826 * float(np.median(e)), 0.5)
        w = conf / np.sqrt(1.0 + (e / scale) ** 2)                                      # soft-L1 IRLS weights
        # normal equations: point blocks D (n, 3, 3), camera blocks A (3C, 3C), coupling Bt (n, 3, 3C)
        JxT = w[:, None, None] * Jx.transpose(0, 2, 1)                                  # (m, 3, 2)
        D = _accumulate(oj, JxT @ Jx, n)
        gx = _accumulate(oj, (JxT @ r[:, :, None])[:, :, 0], n)
        A = np.zeros((3 * C, 3 * C))
        gc = np.zeros(3 * C)
        Bt = np.zeros((n, 3, 3 * C))
        for c in range(C):
            m = oc == c
            sl = slice(3 * c, 3 * c + 3)
            JdT = w[m, None, None] * Jd[m].transpose(0, 2, 1)
            A[sl, sl] = (JdT @ Jd[m]).sum(axis=0)
            gc[sl] = (JdT @ r[m][:, :, None]).sum(axis=0)[:, 0]
            Bt[:, :, sl] = _accumulate(oj[m], JxT[m] @ Jd[m], n)
        fixed = np.repeat(~free, 3)
        A[fixed] = 0.0
        A[:, fixed] = 0.0
        A[fixed, fixed] = 1.0
        gc[fixed] = 0.0
        Bt[:, :, fixed] = 0.0
        Dinv = np.linalg.inv(D + 1e-9 * np.eye(3))
        # point step dX_j = Dinv_j (gx_j - Bt_j dc - mu), mu the multiplier that keeps sum_j dX_j = 0
        DB = Dinv @ Bt                                                                  # (n, 3, 3C)
        Dg = (Dinv @ gx[:, :, None])[:, :, 0]                                           # (n, 3)
        M = np.zeros((3 * C + 3, 3 * C + 3))
        M[:3 * C, :3 * C] = A - Bt.reshape(-1, 3 * C).T @ DB.reshape(-1, 3 * C)
        M[:3 * C, 3 * C:] = -DB.sum(axis=0).T
        M[3 * C:, :3 * C] = -DB.sum(axis=0)
        M[3 * C:, 3 * C:] = -Dinv.sum(axis=0)
        rhs = np.concatenate([gc - Bt.reshape(-1, 3 * C).T @ Dg.ravel(),
                              n * (centroid - X.mean(axis=0)) - Dg.sum(axis=0)])
        if hold_centroid:
            sol = np.linalg.solve(M, rhs)
            dc, mu = sol[:3 * C], sol[3 * C:]
        else:
            dc, mu = np.linalg.solve(M[:3 * C, :3 * C], rhs[:3 * C]), np.zeros(3)
        dX = Dg - (DB @ dc) - (Dinv @ mu)
        X += dX
        for c in range(C):
            if free[c]:
                cams[c] = rotated(cams[c], dc[3 * c:3 * c + 3])
        if np.abs(dc).max() < 1e-7:
            break
    return cams, X


def _refine(keypoints, cameras, rounds, tol_px, min_observations, kw, hold_centroid=True):
    """Rounds of triangulation (which views each point uses) and bundle adjustment, until the mean reprojection
    error after camera exclusion falls by less than ``tol_px`` in a round (the cameras of the best round are
    kept). Returns (cameras, observations per camera, rounds run, the triangulation with the given cameras,
    the triangulation with the returned ones)."""
    data = _arrays(keypoints)
    names = list(keypoints)
    current = dict(cameras)
    best, best_err, best_r, first_r = dict(cameras), np.inf, None, None
    best_obs = obs_count = {n: 0 for n in names}
    centroid = None
    done = 0
    for done in range(1, rounds + 2):
        r = triangulate(keypoints, current, **kw)
        pts = r.points.reshape(-1, 3)
        finite = np.isfinite(pts).all(-1)
        if not finite.any():
            raise InputError("no keypoint could be triangulated: nothing to refine the cameras on")
        if first_r is None:
            first_r = r
        err = float(np.nanmean(r.reprojection_error))
        if err < best_err:
            improved = best_err - err
            best, best_err, best_r = dict(current), err, r
            if done > 1:
                best_obs = obs_count
            if improved < tol_px or done == rounds + 1:
                break
        else:
            break
        X = pts[finite]
        if centroid is None:
            centroid = X.mean(axis=0)
        if hold_centroid:
            X = X - X.mean(axis=0) + centroid      # the gauge (module docstring)
        index = -np.ones(len(pts), int)
        index[finite] = np.arange(int(finite.sum()))
        oc, oj, uv, conf = [], [], [], []
        obs_count = {n: 0 for n in names}
        for ci, name in enumerate(r.camera_names):
            used = np.flatnonzero(r.cameras_used[..., ci].reshape(-1) & finite)
            obs_count[name] = int(used.size)
            oc.append(np.full(used.size, ci))
            oj.append(index[used])
            uv.append(data[name][..., :2].reshape(-1, 2)[used])
            conf.append(data[name][..., 2].reshape(-1)[used])
        free = np.array([obs_count[nm] >= min_observations for nm in r.camera_names])
        for nm, f in zip(r.camera_names, free):
            if not f:
                obs_count[nm] = 0
        cams, _ = _bundle_adjust([current[nm] for nm in r.camera_names], free, X,
                                 *map(np.concatenate, (oc, oj, uv, conf)), hold_centroid=hold_centroid)
        current = dict(current)
        current.update(dict(zip(r.camera_names, cams)))
    return best, best_obs, done - 1, first_r, best_r


def refine_orientations(keypoints: Mapping[str, Any], cameras: Mapping[str, Camera], *, rounds: int = 10,
                        tol_px: float = 0.01, min_observations: int = 30, max_change_deg: float = 3.0,
                        folds: int = 0, min_gain: float = 0.02, hold_centroid: bool = True,
                        min_cameras: int = MIN_CAMERAS, **triangulate_kwargs) -> OrientationRefinement:
    """Turn each camera about its centre to fit the keypoints (module docstring).

    keypoints, cameras: as ``triangulate`` (its other settings in ``triangulate_kwargs``, e.g.
    min_confidence, max_reprojection_px). min_observations: a camera used for fewer 2D points is left unchanged.
    max_change_deg: a camera that would turn further is an error (CalibrationError): refinement corrects small
    errors, a camera that moved needs a new calibration. folds: 0 = no cross-validation, else k >= 2 contiguous
    blocks of at least 10 frames each (see ``OrientationRefinement.held_out``); min_gain: the refinement is kept
    only if the pooled held-out error falls by more than this fraction. hold_centroid: keep the points' centroid
    where the given calibration puts it (default; see the module docstring for why). min_cameras: below 3 the
    reprojection error cannot tell turned cameras from right ones (module docstring); 2 only for experiments.
    """
    if rounds < 1:
        raise InputError(f"rounds must be >= 1, got {rounds}")
    shared = [n for n in keypoints if n in cameras]
    if len(shared) < max(min_cameras, 2):
        raise InputError(f"refining camera orientations needs at least {min_cameras} calibrated cameras with "
                         f"keypoints, found {len(shared)}: with 2 the reprojection error only measures how well "
                         f"the two rays meet, which turned cameras satisfy as well as right ones")
    kw = dict(triangulate_kwargs)
    refined, obs, done, r0, r1 = _refine(keypoints, cameras, rounds, tol_px, min_observations, kw, hold_centroid)
    change = {n: _angle_deg(refined[n], cameras[n]) for n in r0.camera_names}
    worst = max(change, key=change.get)
    if change[worst] > max_change_deg:
        raise CalibrationError(f"camera {worst} would turn by {change[worst]:.2f} deg to fit the keypoints (limit "
                               f"{max_change_deg} deg): its calibration is not for this recording; recalibrate it")
    (before, views0), (after, views1) = _figures(r0), _figures(r1)
    held, held_result = None, None
    if folds:
        held, held_result = _cross_validate(keypoints, cameras, folds, rounds, tol_px, min_observations, kw,
                                            hold_centroid)
    out = dict(cameras)
    out.update({n: refined[n] for n in r0.camera_names})
    kept = held is None or (held["error_after_px"] is not None and held["error_before_px"] is not None
                            and held["error_after_px"] < (1.0 - min_gain) * held["error_before_px"])
    return OrientationRefinement(cameras=out, rotation_change_deg=change, observations=obs, rounds=done,
                                 error_before_px=before, error_after_px=after, views_before=views0,
                                 views_after=views1, held_out=held, held_out_result=held_result, kept=bool(kept))


def _cross_validate(keypoints, cameras, folds, rounds, tol_px, min_observations, kw,
                    hold_centroid) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
    """The held-out check: (figures, the blocks' triangulation with the cameras refined on the other blocks,
    put back in frame order: points (F, K, 3), reprojection_error (F, K), cameras_used (F, K, C))."""
    n_frames = next(iter(_arrays(keypoints).values())).shape[0]
    if folds < 2 or n_frames < folds * MIN_FOLD_FRAMES:
        raise InputError(f"cross-validation needs folds >= 2 blocks of at least {MIN_FOLD_FRAMES} frames; "
                         f"{n_frames} frames, {folds} folds asked (ask for fewer, or 0 for no check)")
    blocks = np.array_split(np.arange(n_frames), folds)
    rows, pooled = [], {"before": [], "after": [], "views_before": [], "views_after": []}
    held = []
    for k, test in enumerate(blocks):
        train = np.concatenate([b for j, b in enumerate(blocks) if j != k])
        refined = _refine(_frames(keypoints, train), cameras, rounds, tol_px, min_observations, kw,
                          hold_centroid)[0]
        test_kp = _frames(keypoints, test)
        row = {"frames": [int(test[0]), int(test[-1])]}
        for label, cams in (("before", cameras), ("after", refined)):
            r = triangulate(test_kp, cams, **kw)
            ok = np.isfinite(r.reprojection_error)
            pooled[label].append(r.reprojection_error[ok])
            pooled["views_" + label].append(r.cameras_used.sum(-1)[ok])
            row[f"error_{label}_px"] = round(float(r.reprojection_error[ok].mean()), 4) if ok.any() else None
        held.append(r)
        rows.append(row)

    def mean(parts):
        v = np.concatenate(parts)
        return round(float(v.mean()), 4) if v.size else None

    figures = {"folds": folds, "per_fold": rows, "error_before_px": mean(pooled["before"]),
               "error_after_px": mean(pooled["after"]), "views_before": mean(pooled["views_before"]),
               "views_after": mean(pooled["views_after"])}
    result = {name: np.concatenate([getattr(r, name) for r in held])
              for name in ("points", "reprojection_error", "cameras_used")}
    return figures, result
