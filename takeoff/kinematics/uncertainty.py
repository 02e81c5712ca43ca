"""How well the measured points determine each coordinate of an IK solution: the standard deviation of weighted
least squares at the solution, frame by frame.

At a frame's solution q with point Jacobians J (3k, m) of the m free coordinates that a present point moves,
point weights w (k,) and residuals e (3k,) (both in the IK solver's metric, so anisotropic triangulation noise
counts as the fit counted it), the coordinates' covariance is s^2 (J^T W J)^-1 with the residual variance
s^2 = sum w e^2 / (3k - m). A coordinate the points hardly move (a humerus' axial rotation with the elbow
straight: only the wrist's small offset from the upper arm's axis shows it) gets a large SD, one they pin down a
small one. This is what one frame's points can tell; the pipeline's smoothing over the trial and the joint
limits narrow it, so a large SD marks a curve that those, not the data, decide.
"""
from __future__ import annotations

import numpy as np

from takeoff.errors import InputError

SD_CAP_RAD = np.pi      # an SD (rad or m) beyond this is reported as the cap: nothing in the data moves it


def coordinate_sd(model, q: np.ndarray, points: np.ndarray, names, weights: np.ndarray | None = None,
                  skeleton: str | None = None, noise_cov: np.ndarray | None = None) -> np.ndarray:
    """(n, nq) SD (rad or m) of each coordinate at each frame of the IK solution q (n, nq) of ``points``
    (n, k, 3) m named ``names`` (k,), with ``weights`` (n, k) (None: all 1), the keypoint set ``skeleton`` and the
    point ``noise_cov`` (3, 3) m^2 the IK used (``takeoff.kinematics.ik.inverse_kinematics``). NaN for locked
    coordinates and frames not solved; ``SD_CAP_RAD`` for a free coordinate no present point moves, or whose
    SD exceeds it, and for every free coordinate of a frame with no more point coordinates than coordinates to
    fit (3k <= m: no residual to estimate the noise from)."""
    from takeoff.kinematics.ik import ik_problem, noise_metric
    from takeoff.kinematics.solver import IKSolver

    q = np.asarray(q, dtype=float)
    pts = np.asarray(points, dtype=float)
    if pts.ndim != 3 or pts.shape[1:] != (len(names), 3) or q.shape != (pts.shape[0], model.n_coordinates):
        raise InputError(f"points must be (n, {len(names)}, 3) and q (n, {model.n_coordinates}) with the same n; "
                         f"got {pts.shape} and {q.shape}")
    prob = ik_problem(model, names, skeleton=skeleton)
    solver = IKSolver(prob.pin_model, prob.points, prob.lower, prob.upper, prob.free, metric=noise_metric(noise_cov))
    P = pts[:, prob.columns]
    W = np.ones(P.shape[:2]) if weights is None else np.nan_to_num(np.asarray(weights, float)[:, prob.columns])
    present = np.isfinite(P).all(axis=2) & (W > 0)
    sd = np.full(q.shape, np.nan)
    for i in np.flatnonzero(np.isfinite(q).all(axis=1) & present.any(axis=1)):
        use = present[i]
        sd[i, prob.free] = SD_CAP_RAD
        mov = np.flatnonzero(prob.free & solver.kin.mask[use].any(axis=0))
        dof = 3 * int(use.sum()) - mov.size
        if not mov.size or dof <= 0:
            continue
        p, J = solver.kin.positions_and_jacobians(q[i])
        J, e = solver._wj(J)[use][:, :, mov].reshape(-1, mov.size), solver._w(p - P[i])[use].ravel()
        sw = np.repeat(W[i, use], 3)
        s2 = float(np.sum(sw * e ** 2)) / dof
        H = (J.T * sw) @ J
        vals, vecs = np.linalg.eigh(H)
        # a direction the points do not move: its eigenvalue floored, so it gives the cap, not inf * 0
        vals = np.maximum(vals, 1e-14 * max(float(vals.max()), 1e-300))
        var = s2 * np.einsum("ij,j,ij->i", vecs, 1.0 / vals, vecs)
        sd[i, mov] = np.minimum(np.sqrt(var), SD_CAP_RAD)
    return sd


def median_sd(sd: np.ndarray, model) -> dict[str, dict[str, float]]:
    """{"deg": rotation -> median over the frames of its SD, "mm": translation -> the same}, from the SD
    (n, nq) rad or m of ``coordinate_sd``; locked coordinates left out."""
    from takeoff.kinematics.motion import rotational_mask

    out: dict[str, dict[str, float]] = {"deg": {}, "mm": {}}
    for j, (name, rot) in enumerate(zip(model.coordinate_names, rotational_mask(model))):
        col = sd[:, j][np.isfinite(sd[:, j])]
        if col.size:
            out["deg" if rot else "mm"][name] = round(float(np.median(col)) * (180 / np.pi if rot else 1e3), 2)
    return out
