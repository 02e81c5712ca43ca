"""Approximate a joint whose motion is a non-linear function of one coordinate (OpenSim spline couplings:
Rajagopal walker knee, patellofemoral joint) by a chain of 1-DoF revolute joints whose angles are linear in
that coordinate (Pinocchio mimic joints), fitted to the exact motion over the coordinate's range.

Chain: ``X(theta) = T0 R(a1, s1 theta + o1) T1 R(a2, s2 theta + o2) T2 ...`` with fixed transforms ``Tk``.
Non-commuting revolutes driven at different rates reproduce non-linear couplings: two conjugated pairs
``R(a1, -u) R(e2, b) R(a1, u)`` make rotations that vary sinusoidally with theta, which with two linear
revolutes fit e.g. the tibial rotations that saturate with knee flexion (see ``_structured_start``).
The fit (Levenberg-Marquardt with an analytic Jacobian) minimises the position error of probe points fixed on
the child body (its centre of mass, the markers of its subtree, distal joint centres +-5 cm) over samples of
the range: first one revolute (a fixed axis through a fitted centre), then the 6-revolute structure when the
worst probe error exceeds the tolerance.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import least_squares

from calibration.camera import skew


def _rodrigues(axis: np.ndarray, angle: np.ndarray) -> np.ndarray:
    """(n, 3, 3) rotations about ``axis`` (normalised here) by ``angle`` (n,)."""
    a = axis / np.linalg.norm(axis)
    K = skew(a)
    K2 = K @ K
    s, c = np.sin(angle)[:, None, None], np.cos(angle)[:, None, None]
    return np.eye(3) + s * K + (1.0 - c) * K2


def _rotvec_matrix(v: np.ndarray) -> np.ndarray:
    th = np.linalg.norm(v)
    if th < 1e-12:
        return np.eye(3) + skew(v)
    return _rodrigues(v / th, np.array([th]))[0]


def _matrix_rotvec(R: np.ndarray) -> np.ndarray:
    from scipy.spatial.transform import Rotation

    return Rotation.from_matrix(R).as_rotvec()


def _left_jacobian_batch(r: np.ndarray) -> np.ndarray:
    """(n, 3, 3) left Jacobians of SO(3) at rotation vectors r (n, 3): exp(r + d) = exp(J d) exp(r)."""
    th = np.linalg.norm(r, axis=1)
    K = skew(r)
    small = th < 1e-8
    ths = np.where(small, 1.0, th)
    a = np.where(small, 0.5, (1 - np.cos(ths)) / ths ** 2)
    b = np.where(small, 1.0 / 6.0, (ths - np.sin(ths)) / ths ** 3)
    return np.eye(3) + a[:, None, None] * K + b[:, None, None] * (K @ K)


def _left_jacobian(r: np.ndarray) -> np.ndarray:
    return _left_jacobian_batch(np.asarray(r, dtype=float)[None])[0]


def _tf(p6: np.ndarray) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = _rotvec_matrix(p6[:3])
    T[:3, 3] = p6[3:]
    return T


@dataclass
class ChainFit:
    """Result: ``X(theta) = T[0] R(axis[0], s[0] theta + o[0]) T[1] ... R(axis[K-1], ...) T[K]``."""

    axes: list              # K unit axes
    scales: list            # K slopes
    offsets: list           # K offsets (rad)
    transforms: list        # K+1 4x4 fixed transforms
    max_error: float        # m, worst probe point over the samples
    rms_error: float        # m


class _Chain:
    """Parameter layout: T0 (6) then per revolute: axis (3), [slope, offset] (2, not for a fixed first), T (6)."""

    def __init__(self, K: int, fixed_first: bool):
        self.K, self.fixed_first = K, fixed_first

    def unpack(self, p):
        out, i = [], 6
        for k in range(self.K):
            ax = p[i:i + 3]
            i += 3
            if k == 0 and self.fixed_first:
                s, o = 1.0, 0.0
            else:
                s, o = p[i], p[i + 1]
                i += 2
            out.append((ax / np.linalg.norm(ax), float(s), float(o), p[i:i + 6]))
            i += 6
        return p[0:6], out

    def positions_and_jacobian(self, p, theta, probes):
        """Probe positions (n, P, 3) and their Jacobian (n, P, 3, len(p)) w.r.t. the parameters."""
        t0, joints = self.unpack(p)
        n, P = len(theta), len(probes)
        cols = []  # (kind, data) in parameter order, resolved after the forward pass
        R = np.broadcast_to(_rotvec_matrix(t0[:3]), (n, 3, 3))
        t = np.broadcast_to(t0[3:], (n, 3))
        cols.append(("rot0", _left_jacobian(t0[:3])))
        revs = []
        i = 6
        for k, (ax_unit, s, o, tk) in enumerate(joints):
            raw = p[i:i + 3]
            i += 3 + (0 if (k == 0 and self.fixed_first) else 2) + 6
            phi = s * theta + o
            R_pre, o_k = R, t
            R = R @ _rodrigues(ax_unit, phi)
            t = t + R @ tk[3:]
            R_post = R
            R = R @ _rotvec_matrix(tk[:3])
            revs.append((raw, ax_unit, phi, R_pre, o_k, R_post, t, tk, not (k == 0 and self.fixed_first)))
        pos = np.einsum("nij,pj->npi", R, probes) + t[:, None, :]
        jac_parts = []
        # T0: rotation vector v0 then translation t0
        d = pos - t0[3:]
        jac_parts.append(-np.einsum("npij,jk->npik", skew(d), cols[0][1]))
        jac_parts.append(np.broadcast_to(np.eye(3), (n, P, 3, 3)))
        for raw, a, phi, R_pre, o_k, R_post, t_after, tk, free_rate in revs:
            w = np.einsum("nij,j->ni", R_pre, a)                              # world axis (n, 3)
            dphi = np.cross(w[:, None, :], pos - o_k[:, None, :])              # (n, P, 3)
            norm = np.linalg.norm(raw)
            proj = (np.eye(3) - np.outer(a, a)) / norm
            Jl = _left_jacobian_batch(a[None, :] * phi[:, None])                # (n, 3, 3)
            M = np.einsum("nij,njk,n->nik", R_pre, Jl, phi) @ proj             # (n, 3, 3)
            jac_parts.append(-np.einsum("npij,njk->npik", skew(pos - o_k[:, None, :]), M))
            if free_rate:
                jac_parts.append(np.stack([dphi * theta[:, None, None], dphi], axis=-1))
            Mv = R_post @ _left_jacobian(tk[:3])
            jac_parts.append(-np.einsum("npij,njk->npik", skew(pos - t_after[:, None, :]), Mv))
            jac_parts.append(np.broadcast_to(R_post[:, None], (n, P, 3, 3)))
        return pos, np.concatenate(jac_parts, axis=-1)

    def evaluate(self, p, theta):
        """Rotations (n, 3, 3) and translations (n, 3) of the chain."""
        t0, joints = self.unpack(p)
        n = len(theta)
        R = np.broadcast_to(_rotvec_matrix(t0[:3]), (n, 3, 3))
        t = np.broadcast_to(t0[3:], (n, 3))
        for ax, s, o, tk in joints:
            R = R @ _rodrigues(ax, s * theta + o)
            t = t + R @ tk[3:]
            R = R @ _rotvec_matrix(tk[:3])
        return R, t


def _fit(theta, target, probes, chain, p0, tolerance=0.0, rounds=1, per_round=None):
    """Levenberg-Marquardt in rounds of ``per_round`` evaluations; stops once the worst error <= tolerance."""
    def residual(p):
        R, t = chain.evaluate(p, theta)
        return (np.einsum("nij,pj->npi", R, probes) + t[:, None, :] - target).ravel()

    def jacobian(p):
        _, J = chain.positions_and_jacobian(p, theta, probes)
        return J.reshape(-1, J.shape[-1])

    p = p0
    for _ in range(rounds):
        sol = least_squares(residual, p, jac=jacobian, method="lm", max_nfev=per_round, x_scale="jac")
        p = sol.x
        err = np.linalg.norm(residual(p).reshape(-1, 3), axis=1)
        if err.max() <= tolerance or sol.status != 0:
            break
    return p


def _structured_start(theta, X, a1, s1, o1):
    """Initial 6-revolute chain for ``R(theta) = R(a1, s1 theta + o1) G(theta)`` with a non-linear residual
    rotation G: to first order, rotvec(G) = linear terms + sinusoids at one rate s made by two conjugated
    pairs ``R(a1, -u) R(e2, b) R(a1, u)`` (rotvec ~ b (cos u e2 - sin u e3)) and ``R(a1, u) R(e2, b) R(a1, -u)``,
    then revolutes about e2 and e3 with linear angles. Returns the parameter vector of ``_Chain(6, ...)``."""
    a1 = a1 / np.linalg.norm(a1)
    e2 = np.cross(a1, [0.0, 0.0, 1.0]) if abs(a1[2]) < 0.9 else np.cross(a1, [1.0, 0.0, 0.0])
    e2 /= np.linalg.norm(e2)
    e3 = np.cross(a1, e2)
    R1 = _rodrigues(a1, s1 * theta + o1)
    g = np.array([_matrix_rotvec(r.T @ x) for r, x in zip(R1, X[:, :3, :3])])
    g2, g3 = g @ e2, g @ e3
    one, zero = np.ones_like(theta), np.zeros_like(theta)
    best = None
    for s in np.linspace(0.4, 3.0, 27):
        c, sn = np.cos(s * theta), np.sin(s * theta)
        A = np.r_[np.c_[one, theta, zero, zero, c, -sn, c, -sn], np.c_[zero, zero, one, theta, -sn, -c, sn, c]]
        coef, *_ = np.linalg.lstsq(A, np.r_[g2, g3], rcond=None)
        r = np.abs(A @ coef - np.r_[g2, g3]).max()
        if best is None or r < best[0]:
            best = (r, s, coef)
    _, s, (c2, b2, c3, b3, A1, B1, A2, B2) = best
    beta1, phi1 = np.hypot(A1, B1), np.arctan2(B1, A1)
    beta2, phi2 = np.hypot(A2, B2), np.arctan2(B2, A2)
    rot = lambda v: np.r_[v, np.zeros(3)]  # noqa: E731  fixed transform with rotation vector v
    joints = [(a1, s1, o1, rot(np.zeros(3))), (a1, -s, -phi1, rot(beta1 * e2)),
              (a1, 2 * s, phi1 + phi2, rot(beta2 * e2)), (a1, -s, -phi2, rot(np.zeros(3))),
              (e2, b2, c2, rot(np.zeros(3))), (e3, b3, c3, rot(np.zeros(3)))]
    return joints


def _pack(t0, joints, fixed_first):
    out = [np.asarray(t0, dtype=float)]
    for k, (ax, s, o, tk) in enumerate(joints):
        out.append(np.asarray(ax, dtype=float))
        if not (k == 0 and fixed_first):
            out.append([s, o])
        out.append(np.asarray(tk, dtype=float))
    return np.concatenate([np.ravel(x) for x in out])


def _with_translations(theta, target, probes, chain, p):
    """Set the chain's fixed translations to their least-squares optimum (they enter linearly)."""
    t0, joints = chain.unpack(p)
    n = len(theta)
    Rk = [np.broadcast_to(_rotvec_matrix(t0[:3]), (n, 3, 3))]
    R = Rk[0]
    for ax, s, o, tk in joints:
        R = R @ _rodrigues(ax, s * theta + o)
        Rk.append(R)
        R = R @ _rotvec_matrix(tk[:3])
    b = (target - np.einsum("nij,pj->npi", R, probes)).mean(axis=1)           # (n, 3)
    A = np.concatenate([np.broadcast_to(np.eye(3), (n, 3, 3))] + Rk[1:], axis=2)  # (n, 3, 3(K+1))
    c, *_ = np.linalg.lstsq(A.reshape(-1, A.shape[2]), b.ravel(), rcond=None)
    c = c.reshape(-1, 3)
    t0 = np.r_[t0[:3], c[0]]
    joints = [(ax, s, o, np.r_[tk[:3], c[k + 1]]) for k, (ax, s, o, tk) in enumerate(joints)]
    return _pack(t0, joints, chain.fixed_first)


def _farthest_points(P: np.ndarray, k: int) -> np.ndarray:
    """Subset of ``k`` points of ``P`` (m, 3) spread over its extent (farthest-point sampling)."""
    if len(P) <= k:
        return P
    chosen = [int(np.argmax(np.linalg.norm(P - P.mean(0), axis=1)))]
    d = np.linalg.norm(P - P[chosen[0]], axis=1)
    while len(chosen) < k:
        chosen.append(int(np.argmax(d)))
        d = np.minimum(d, np.linalg.norm(P - P[chosen[-1]], axis=1))
    return P[chosen]


def fit_chain(theta: np.ndarray, X: np.ndarray, probes: np.ndarray, fixed_first: bool,
              tolerance: float = 1e-3) -> ChainFit:
    """Fit a revolute chain to exact transforms ``X`` (n, 4, 4) sampled at ``theta`` (n,).

    ``probes`` (p, 3): points fixed in the child frame (m) whose error is minimised. ``fixed_first``: the
    first revolute carries the coordinate itself (slope 1, offset 0; it is the coordinate's primary joint).
    Tries one revolute (a fixed axis through a fitted centre), then, if its worst probe error exceeds
    ``tolerance`` (m), the 6-revolute structure of ``_structured_start``; returns the better fit. The fit uses
    every other sample and 12 spread probes; the errors reported are over all samples and probes.
    """
    theta = np.asarray(theta, dtype=float)
    probes = np.asarray(probes, dtype=float)
    th_fit, X_fit = theta[::2], X[::2]
    pr_fit = _farthest_points(probes, 12)
    target = np.einsum("nij,pj->npi", X_fit[:, :3, :3], pr_fit) + X_fit[:, None, :3, 3]
    # one revolute about the axis of the overall rotation over the range
    R0, R1 = X[0, :3, :3], X[-1, :3, :3]
    rv = _matrix_rotvec(R0.T @ R1)
    ang = np.linalg.norm(rv)
    ax = R0 @ (rv / ang) if ang > 1e-9 else np.array([1.0, 0.0, 0.0])
    slope = ang / (theta[-1] - theta[0]) if ang > 1e-9 else 1.0
    s0, o0 = (1.0, 0.0) if fixed_first else (slope, -slope * theta[0])
    end = np.r_[_matrix_rotvec(_rodrigues(ax, np.array([s0 * theta[0] + o0]))[0].T @ R0), np.zeros(3)]
    chain1 = _Chain(1, fixed_first)
    p1 = _with_translations(th_fit, target, pr_fit, chain1, _pack(np.zeros(6), [(ax, s0, o0, end)], fixed_first))
    p_best, chain_best = _fit(th_fit, target, pr_fit, chain1, p1), chain1
    err_best = _errors(theta, X, probes, chain_best, p_best)
    if err_best.max() > tolerance:
        t0, joints1 = chain1.unpack(p_best)
        a1 = _rotvec_matrix(t0[:3]) @ joints1[0][0]
        joints = _structured_start(th_fit, X_fit, a1, joints1[0][1], joints1[0][2])
        chain6 = _Chain(6, fixed_first)
        p6 = _with_translations(th_fit, target, pr_fit, chain6, _pack(np.zeros(6), joints, fixed_first))
        p6 = _fit(th_fit, target, pr_fit, chain6, p6, tolerance=0.5 * tolerance, rounds=40, per_round=50)
        err6 = _errors(theta, X, probes, chain6, p6)
        if err6.max() < err_best.max():
            p_best, chain_best, err_best = p6, chain6, err6
    t0, joints = chain_best.unpack(p_best)
    return ChainFit([j[0] for j in joints], [j[1] for j in joints], [j[2] for j in joints],
                    [_tf(t0)] + [_tf(j[3]) for j in joints], float(err_best.max()),
                    float(np.sqrt((err_best ** 2).mean())))


def _errors(theta, X, probes, chain, p) -> np.ndarray:
    R, t = chain.evaluate(p, theta)
    target = np.einsum("nij,pj->npi", X[:, :3, :3], probes) + X[:, None, :3, 3]
    return np.linalg.norm(np.einsum("nij,pj->npi", R, probes) + t[:, None, :] - target, axis=2)
