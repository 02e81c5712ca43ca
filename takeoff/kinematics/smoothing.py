"""Smoothed (whole-trial) inverse kinematics: all frames fitted together with a penalty on the coordinates'
second differences.

Per-frame IK leaves directions that the keypoints barely see (with Halpe-26 keypoints: the split of the trunk's
inclination between pelvis tilt and the coupled lumbar flexion, whose only clue is the few-cm lever between
the hip axis and L5-S1; femur axial rotation near full knee extension) free to follow the noise frame by
frame; a low-pass of q afterwards treats each coordinate alone and cannot tell those directions from the
well-seen ones. Here the trial is one least-squares problem

    0.5 sum_t sum_i w_ti |L (p_i(q_t) - m_ti)|^2 + 0.5 sum_t sum_j c_j (q_{t+1,j} - 2 q_tj + q_{t-1,j})^2

(L: the noise whitening of ``inverse_kinematics``), a Whittaker smoother on the coordinates whose data term
is the marker fit. ``c_j = h_j / (2 sin(pi fc / rate))^4`` with h_j the median (over frames) information of
coordinate j alone: a coordinate measured alone would be smoothed with a -3 dB cutoff of ``fc`` Hz (the same
response as the 4th-order zero-lag Butterworth); in the joint problem directions the data pin down weakly are
smoothed more, well-seen combinations as the cutoff says. Solved by Levenberg-Marquardt on the banded
normal equations (bandwidth 2 nq), with coordinate bounds by projection and an active set.
"""
from __future__ import annotations

import time as _time
from dataclasses import replace

import numpy as np
from scipy.linalg import solveh_banded

from takeoff.errors import InputError
from takeoff.kinematics.gapfill import nan_runs
from takeoff.kinematics.ik import IKResult, ik_problem, noise_metric
from takeoff.kinematics.solver import IKSolver

DEFAULT_SMOOTHING_HZ = 15.0


def _second_difference(X: np.ndarray) -> np.ndarray:
    return X[2:] - 2.0 * X[1:-1] + X[:-2]


def _second_difference_t(Y: np.ndarray, n: int) -> np.ndarray:
    out = np.zeros((n,) + Y.shape[1:])
    out[2:] += Y
    out[1:-1] -= 2.0 * Y
    out[:-2] += Y
    return out


def smooth_segment(solver: IKSolver, P: np.ndarray, W: np.ndarray, Q0: np.ndarray, cutoff_hz: float, rate: float,
                   max_iter: int = 8, rtol: float = 1e-6, row_scale: np.ndarray | None = None
                   ) -> tuple[np.ndarray, int]:
    """Smoothed IK of one run of frames. P (n, k, 3) m measured points (NaN: missing), W (n, k) weights,
    Q0 (n, nq) start (the per-frame solution); row_scale (n - 2,): factor on the penalty of the second
    difference centred on each inner frame (default 1; < 1 allows a kink there). Returns (Q (n, nq),
    iterations)."""
    kin = solver.kin
    n = Q0.shape[0]
    present = np.isfinite(P).all(axis=2) & (W > 0)
    Wm = np.where(present, W, 0.0)
    T = np.where(present[..., None], P, 0.0)
    mov = np.flatnonzero(solver.free & kin.mask[present.any(axis=0)].any(axis=0))
    m = mov.size
    if n < 5 or m == 0:
        return Q0.copy(), 0
    lo, hi = np.tile(solver.lower[mov], n), np.tile(solver.upper[mov], n)
    sw = np.repeat(Wm, 3, axis=1)                                    # (n, 3k)

    def terms(Q):
        E = np.empty((n, 3 * P.shape[1]))
        J = np.empty((n, 3 * P.shape[1], m))
        for t in range(n):
            p, Jt = kin.positions_and_jacobians(Q[t])
            E[t] = solver._w(p - T[t]).ravel()
            J[t] = solver._wj(Jt[:, :, mov]).reshape(-1, m)
        J[np.abs(J) < 1e-150] = 0.0              # no subnormal numbers (they slow products 100-fold)
        return E, J

    Q = Q0.copy()
    E, J = terms(Q)
    info = np.median(np.einsum("ta,taj->tj", sw, J ** 2), axis=0)
    c = np.maximum(info, 1e-12) / (2.0 * np.sin(np.pi * cutoff_hz / rate)) ** 4

    rs = (np.ones(n - 2) if row_scale is None else np.asarray(row_scale, dtype=float)).reshape(-1, 1)
    if rs.shape != (n - 2, 1) or np.any(~(rs >= 0)):
        raise InputError(f"row_scale must be (n_frames - 2,) = ({n - 2},) and >= 0; got {np.shape(row_scale)}")

    def cost(Q, E):
        return 0.5 * float(np.sum(sw * E ** 2)) + 0.5 * float(np.sum(rs * c * _second_difference(Q[:, mov]) ** 2))

    f = cost(Q, E)
    N, u = n * m, 2 * m
    # D^T S D of the second difference (S = diag(row_scale)): its diagonals at lags 0, 1, 2
    r = rs[:, 0]
    d0, d1 = np.zeros(n), np.zeros(n - 1)
    for a, w in ((0, 1.0), (1, 4.0), (2, 1.0)):
        d0[a:n - 2 + a] += w * r
    d1[:n - 2] -= 2.0 * r
    d1[1:n - 1] -= 2.0 * r
    bands = ((0, d0), (1, d1), (2, r))
    ii, jj = np.triu_indices(m)
    rows = u - (jj - ii)
    pen = np.zeros((u + 1, N))
    for lag, vals in bands:
        cols = (np.arange(lag, n)[:, None] * m + np.arange(m)[None, :]).ravel()
        pen[u - lag * m, cols] += (vals[:, None] * c[None, :]).ravel()
    lam = 1e-3
    it = 0
    for it in range(1, max_iter + 1):
        X = Q[:, mov]
        JW = np.swapaxes(J * sw[:, :, None], 1, 2)                  # (n, m, 3k)
        H = JW @ J
        g = ((JW @ E[:, :, None])[:, :, 0] + c * _second_difference_t(rs * _second_difference(X), n)).ravel()
        ab = pen.copy()
        for t in range(n):
            ab[rows, t * m + jj] += H[t, ii, jj]
        ab[np.abs(ab) < 1e-150] = 0.0           # no subnormal numbers: they slow the banded Cholesky 100-fold
        x = X.ravel()
        active = ((x <= lo + 1e-10) & (g > 0)) | ((x >= hi - 1e-10) & (g < 0))
        g = np.where(active, 0.0, g)
        dg = ab[u].copy()
        accepted = False
        for _ in range(10):
            trial = ab.copy()
            trial[u] += lam * dg + 1e-9 + active * 1e12
            try:
                step = -solveh_banded(trial, g, check_finite=False)
            except np.linalg.LinAlgError:
                lam *= 10.0
                continue
            Qn = Q.copy()
            Qn[:, mov] = np.clip(x + step, lo, hi).reshape(n, m)
            En, Jn = terms(Qn)
            fn = cost(Qn, En)
            if fn < f:
                small = f - fn <= rtol * f
                Q, E, J, f = Qn, En, Jn, fn
                lam = max(lam / 5.0, 1e-9)
                accepted = True
                break
            lam *= 8.0
        if not accepted or small:
            break
    return Q, it


def smooth_inverse_kinematics(model, points: np.ndarray, names, ik: IKResult, rate: float,
                              weights: np.ndarray | None = None, cutoff_hz: float = DEFAULT_SMOOTHING_HZ, *,
                              skeleton: str | None = None, noise_cov: np.ndarray | None = None,
                              bounds: bool = True, max_iter: int = 8,
                              penalty_scale: np.ndarray | None = None) -> IKResult:
    """Whole-trial smoothed IK (module doc), started from the per-frame result ``ik`` of
    ``inverse_kinematics`` on the same ``points`` (n, k, 3) m, ``names``, ``weights`` (n, k) and
    ``noise_cov`` (3, 3) m². rate: frames per second; cutoff_hz: the smoothing's -3 dB cutoff for a
    coordinate seen alone (default 15 Hz: light for well-seen coordinates, leave the final low-pass to
    ``derivatives``). penalty_scale (n,): factor on the penalty of the second difference centred on each frame
    (default 1; e.g. < 1 at the release from the table, where the joint accelerations change abruptly). Each
    run of solved frames (>= 5) is smoothed on its own. Returns a new IKResult (q,
    marker errors, rmse of the smoothed fit; iterations per frame = the run's iterations)."""
    pts = np.asarray(points, dtype=float)
    names = list(names)
    if pts.ndim != 3 or pts.shape[2] != 3 or pts.shape[1] != len(names):
        raise InputError(f"points must be (n_frames, {len(names)}, 3); got {pts.shape}")
    if ik.q.shape[0] != pts.shape[0]:
        raise InputError(f"the IK result has {ik.q.shape[0]} frames but points have {pts.shape[0]}")
    if not (np.isfinite(rate) and rate > 0 and 0 < cutoff_hz < 0.5 * rate):
        raise InputError(f"need rate > 0 and 0 < cutoff_hz < rate / 2 (got rate {rate}, cutoff {cutoff_hz})")
    prob = ik_problem(model, names, bounds=bounds, skeleton=skeleton)
    if tuple(prob.coordinate_names) != tuple(ik.coordinate_names):
        raise InputError("the IK result is not of this model (coordinates differ)")
    P = pts[:, prob.columns]
    if weights is None:
        W = np.ones(P.shape[:2])
    else:
        weights = np.asarray(weights, dtype=float)
        if weights.shape != pts.shape[:2] or np.any(weights < 0):
            raise InputError(f"weights must be >= 0 with shape {pts.shape[:2]}; got {weights.shape}")
        W = np.nan_to_num(weights[:, prob.columns], nan=0.0)
    solver = IKSolver(prob.pin_model, prob.points, prob.lower, prob.upper, prob.free,
                      metric=noise_metric(noise_cov))
    if penalty_scale is not None:
        scale = np.asarray(penalty_scale, dtype=float)
        if scale.shape != (len(pts),) or np.any(~(scale >= 0)):
            raise InputError(f"penalty_scale must be ({len(pts)},) and >= 0; got shape {scale.shape}")
    t0 = _time.perf_counter()
    Q = ik.q.copy()
    iters = np.zeros(len(Q), dtype=int)
    for s, e in nan_runs(ik.solved):
        if e - s >= 5:
            rows = None if penalty_scale is None else scale[s + 1:e - 1]
            Q[s:e], iters[s:e] = smooth_segment(solver, P[s:e], W[s:e], ik.q[s:e], cutoff_hz, rate, max_iter,
                                                row_scale=rows)
    seconds = _time.perf_counter() - t0
    present = ~np.isnan(P).any(axis=2) & (W > 0)
    err = np.full(P.shape[:2], np.nan)
    for i in np.flatnonzero(ik.solved):
        d = np.linalg.norm(solver.kin.positions(Q[i]) - P[i], axis=1)
        err[i] = np.where(present[i], d, np.nan)
    rmse, mx = np.full(len(Q), np.nan), np.full(len(Q), np.nan)
    ok = ik.solved & present.any(axis=1)
    rmse[ok] = np.sqrt(np.nanmean(err[ok] ** 2, axis=1))
    mx[ok] = np.nanmax(err[ok], axis=1)
    tol = 1e-6
    at_b = np.zeros_like(ik.at_bounds)
    at_b[ik.solved] = prob.free & (np.isfinite(prob.lower) & (Q[ik.solved] <= prob.lower + tol) |
                                   np.isfinite(prob.upper) & (Q[ik.solved] >= prob.upper - tol))
    notes = list(ik.notes) + [f"smoothed over the trial (second-difference penalty, {cutoff_hz:g} Hz)"]
    return replace(ik, q=Q, marker_error=err, rmse=rmse, max_error=mx, iterations=iters, at_bounds=at_b,
                   seconds=ik.seconds + seconds, notes=notes)
