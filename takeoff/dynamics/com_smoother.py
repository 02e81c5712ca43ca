"""Physically constrained centre-of-mass (CoM) trajectory for GRF estimation from noisy kinematics.

The GRF from kinematics alone is m (a_CoM - g) - F_known, so its error is the error of the CoM acceleration.
Low-pass filtering the CoM trades noise for bias and breaks down at the clip ends. Here the CoM is fitted to
the raw (IK) CoM of the whole clip by penalised least squares with the physics that is known exactly:

- The acceleration is piecewise linear between frames (the position is then a C2 cubic spline with a knot at
  every frame): unknowns are c(t0), v(t0) and a_k, positions and velocities follow by exact integration.
- Flight frames (no foot in contact): a_k is fixed to the known acceleration, gravity + known external force
  (aerodynamics) / mass. Every flight segment thus has only its entry position and velocity free, which the
  data pins down very precisely; the contact phase next to it inherits that position and velocity (C1 joint).
- Contact frames: a_k is free, with a roughness penalty lambda * integral of jerk^2 between neighbouring
  contact frames. No penalty across a contact/flight boundary: the force may start (landing) or stop (release)
  abruptly. The penalty's null space is constant acceleration, so at a clip end the fit extrapolates the
  acceleration the data shows there (no zero-acceleration assumption for an in-run).
- lambda per axis from the data: restricted maximum likelihood (REML, default; the penalty read as a random-walk
  prior on the contact acceleration), generalised cross-validation, the noise level estimated from the
  residual of the flight fits (``smoothing="noise"``, needs flight frames), or a given number.
- For the table fit also ``("jerk_sd", s)``: the penalty as a prior, jerk white noise of density s^2, so lambda
  = noise variance / s^2 with the noise variance from the residuals (it follows the data's noise level), and
  ``release_jerk=(window_s, factor[, "ramp"])``: factor times the jerk allowed in the window before release (with
  "ramp" rising from 1 to factor over the window, raised cosine), where the
  force of a push falls fastest. REML undersmoothed the synthetic take-off (12.6 dof, 24 % BW GRF over six jumps);
  the pipeline's prior (``process.TAKEOFF_JERK_SD`` = 8, ``RELEASE_JERK`` then (0.05, 3)), chosen on six jumps of
  seed 0, gave 8.6 % BW there and 8.2 % on six held-out jumps of seed 1; with the ramped window (0.08, 3, "ramp",
  chosen on seed 0 as well) 7.6 % there, 8.3 and 8.0 % on seeds 1 and 2.

For a take-off from a table (``fit_com_table``, ``physics="table"``) the contact physics of the table variant
of ``estimate_grf`` is used as well: friction mu N along the table and no lateral force, so in contact only the
normal acceleration is free and the along-table and lateral CoM have two free parameters over the whole clip.
Their residuals measure the reconstruction error, which is correlated with the normal-axis error (measured on
the synthetic take-off: corr -0.42 with X, -0.31 with Z); a generalised least-squares fit with a 3x3 noise
covariance estimated from the residuals uses it (13.7-14.1 % BW GRF RMSE vs 16.8 % for the axes alone, 20.8 %
for the best CoM cutoff: ``benchmarks/bench_grf_synthetic.py``).

``smooth_com_with_flight`` then shifts the root translations of the (joint-angle filtered) kinematics so the
model's CoM follows the fitted trajectory exactly (as ``com_filter.com_consistent_kinematics`` does), and
``estimate_grf`` on the result gives GRF = m (a_fit - g) - F_known in contact and ~0 in flight.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import minimize_scalar

from takeoff.errors import InputError

LOG_LAMBDA_RANGE = (-8.0, 8.0)       # search range of log10(lambda / scale)
HUBER_K = 1.345                      # Huber weights beyond 1.345 robust SD (95 % efficiency for Gaussian noise)


@dataclass
class ComFit:
    """One axis (or all three) of a constrained CoM fit. position/velocity/acceleration: (n,) or (n, 3) m, m/s,
    m/s^2. lam: smoothing weight(s) (jerk penalty, s^6 units relative to the data); dof: effective degrees of
    freedom tr(H); residual_rms: RMS of (raw - fit) over finite samples, m; noise_rms: noise level estimated
    from the flight fits (NaN without flight frames), m."""

    position: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray
    lam: np.ndarray
    dof: np.ndarray
    residual_rms: np.ndarray
    noise_rms: np.ndarray


@dataclass
class ComSmootherInfo:
    """What ``smooth_com_with_flight`` did: the fit (3 axes), the flight mask used, the root shift (n, 3) m."""

    fit: ComFit
    flight: np.ndarray
    shift: np.ndarray

    @property
    def shift_rms_m(self) -> float:
        return float(np.sqrt(np.nanmean(np.sum(self.shift ** 2, axis=1))))


def integration_matrices(time: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(n, n+2) matrices Cm, Vm with c = Cm @ theta, v = Vm @ theta for theta = [c0, v0, a_0 .. a_{n-1}] and
    an acceleration linear between frames (exact integration). time (n,) s, increasing."""
    t = np.asarray(time, dtype=float)
    n = t.size
    Cm = np.zeros((n, n + 2))
    Vm = np.zeros((n, n + 2))
    Cm[0, 0] = 1.0
    Vm[0, 1] = 1.0
    for k in range(n - 1):
        h = t[k + 1] - t[k]
        Vm[k + 1] = Vm[k]
        Vm[k + 1, 2 + k] += h / 2
        Vm[k + 1, 3 + k] += h / 2
        Cm[k + 1] = Cm[k] + h * Vm[k]
        Cm[k + 1, 2 + k] += h * h / 3
        Cm[k + 1, 3 + k] += h * h / 6
    return Cm, Vm


def _check(time, y, flight, known_acc):
    t = np.asarray(time, dtype=float)
    y = np.asarray(y, dtype=float)
    n = t.size
    if t.ndim != 1 or n < 4:
        raise InputError(f"time must be (n,) with n >= 4, got shape {t.shape}")
    if not np.all(np.diff(t) > 0):
        raise InputError("time must be strictly increasing")
    if y.shape != (n,):
        raise InputError(f"CoM samples have shape {y.shape}, expected ({n},)")
    flight = np.zeros(n, bool) if flight is None else np.asarray(flight, dtype=bool)
    if flight.shape != (n,):
        raise InputError(f"flight mask has shape {flight.shape}, expected ({n},)")
    ka = np.zeros(n) if known_acc is None else np.broadcast_to(np.asarray(known_acc, dtype=float), (n,)).copy()
    if flight.any() and not np.isfinite(ka[flight]).all():
        raise InputError("the known (flight) acceleration has non-finite values in flight frames")
    if np.isfinite(y).sum() < 4:
        raise InputError("fewer than 4 finite CoM samples: nothing to fit")
    return t, y, flight, ka


class _Design:
    """The linear model of one axis: c = X theta_free + offset (flight accelerations known)."""

    def __init__(self, t, y, flight, ka, weights=None, order=1, continuous_release=False, release_jerk=None):
        n = t.size
        Cm, Vm = integration_matrices(t)
        free = np.concatenate([[True, True], ~flight])
        a_known = np.where(flight, ka, 0.0)
        self.Cm, self.Vm, self.free, self.a_known, self.flight = Cm, Vm, free, a_known, flight
        self.X = Cm[:, free]
        self.offset = Cm[:, 2:] @ a_known
        self.w = np.isfinite(y).astype(float) * (1.0 if weights is None else np.asarray(weights, float))
        self.y = np.where(np.isfinite(y), y, 0.0)
        # roughness penalty sum ((a_{k+1} - a_k) / h)^2 h (order 1: jerk) over windows of contact frames; with
        # continuous_release also over contact -> flight windows (the known flight acceleration goes into b)
        cols = np.flatnonzero(free)                      # theta index of each free column
        pos = {c: i for i, c in enumerate(cols)}
        rows, b, row_t = [], [], []
        stencil = {1: (-1.0, 1.0), 2: (1.0, -2.0, 1.0)}[order]
        m = len(stencil)
        for k in range(n - m + 1):
            win = flight[k:k + m]
            if win.all():
                continue
            if win.any():
                landing = np.any(win[:-1] & ~win[1:])
                if not continuous_release or landing:
                    continue
            h = (t[k + m - 1] - t[k]) / (m - 1)
            r = np.zeros(cols.size)
            bk = 0.0
            for j, sj in enumerate(stencil):
                coef = sj / h ** (m - 1) * np.sqrt(h)
                if win[j]:
                    bk -= coef * a_known[k + j]
                else:
                    r[pos[2 + k + j]] = coef
            rows.append(r)
            b.append(bk)
            row_t.append(t[k])
        D = np.array(rows) if rows else np.zeros((0, cols.size))
        b = np.array(b)
        if release_jerk is not None and rows:
            # before a release (contact -> flight) the force falls fastest: allow `factor` times the jerk there;
            # a third entry "ramp": the factor rises from 1 to `factor` over the window (raised cosine)
            window, factor = float(release_jerk[0]), float(release_jerk[1])
            mode = release_jerk[2] if len(release_jerk) > 2 else "step"
            if not (window > 0 and factor >= 1) or mode not in ("step", "ramp") or len(release_jerk) > 3:
                raise InputError(f"release_jerk must be (window_s > 0, factor >= 1[, 'step' | 'ramp']), got "
                                 f"{release_jerk!r}")
            ramp = mode == "ramp"
            rel_t = t[np.flatnonzero(~flight[:-1] & flight[1:])]
            t_row = np.array(row_t)
            gain = np.ones(len(rows))
            for tr in rel_t:
                x = (t_row - (tr - window)) / window            # 0 at the window's start, 1 at the release
                inside = (x >= -1e-9) & (t_row <= tr + 1e-9)
                w = 0.5 - 0.5 * np.cos(np.pi * np.clip(x, 0.0, 1.0)) if ramp else np.ones_like(x)
                gain = np.where(inside, np.maximum(gain, 1.0 + (factor - 1.0) * w), gain)
            D /= gain[:, None]
            b /= gain
        self.D, self.b = D, b
        self.P = D.T @ D
        self.Db = D.T @ self.b
        self.XtWX = self.X.T @ (self.w[:, None] * self.X)
        self.XtWy = self.X.T @ (self.w * (self.y - self.offset))
        tp = np.trace(self.P)
        self.scale = np.trace(self.XtWX) / tp if tp > 0 else 1.0
        self.n_eff = float(np.isfinite(y).sum())

    def solve(self, lam):
        A = self.XtWX + lam * self.P
        theta = np.linalg.solve(A, self.XtWy + lam * self.Db)
        fit = self.X @ theta + self.offset
        rss = float(np.sum(self.w * (self.y - fit) ** 2))
        dof = float(np.trace(np.linalg.solve(A, self.XtWX)))
        return theta, fit, rss, dof

    def reml(self, lam):
        """Restricted likelihood criterion (Wood 2011; smaller is better) of the jerk penalty read as a
        random-walk prior on the contact accelerations."""
        theta, _, rss, _ = self.solve(lam)
        ev = np.linalg.eigvalsh(self.P)
        pos = ev[ev > ev.max() * 1e-10]
        null = self.P.shape[0] - pos.size
        pen = rss + lam * float(np.sum((self.D @ theta - self.b) ** 2))
        _, logdet = np.linalg.slogdet(self.XtWX + lam * self.P)
        return (self.n_eff - null) * np.log(max(pen, 1e-300)) + logdet - pos.size * np.log(lam)

    def full_theta(self, theta):
        full = np.zeros(self.Cm.shape[1])
        full[self.free] = theta
        full[2:][self.flight] = self.a_known[self.flight]
        return full


def flight_noise_rms(time, y, flight, known_acc) -> float:
    """Noise level (m) of the CoM samples from the flight segments: each segment's fit has 2 free parameters
    (entry position, velocity); RMS residual with that dof correction, pooled. NaN without enough samples."""
    from takeoff.dynamics.com_filter import true_runs

    t, y, flight, ka = _check(time, y, flight, known_acc)
    rss, dof = 0.0, 0.0
    for s, last in true_runs(flight):
        e = last + 1
        ok = np.isfinite(y[s:e])
        if ok.sum() < 4:
            continue
        ts = t[s:e]
        # exact double integral of the (linearly interpolated) known acceleration from the segment start
        d = _Design(ts, y[s:e], np.ones(e - s, bool), ka[s:e])
        theta = np.linalg.lstsq(d.X[ok], (d.y - d.offset)[ok], rcond=None)[0]
        rss += float(np.sum(((d.X @ theta + d.offset) - d.y)[ok] ** 2))
        dof += ok.sum() - 2
    return float(np.sqrt(rss / dof)) if dof > 0 else float("nan")


def fit_com_axis(time, y, flight=None, known_acc=None, smoothing="reml", robust: bool = False,
                 huber_k: float = HUBER_K, iterations: int = 4, order: int = 1,
                 continuous_release: bool = True) -> ComFit:
    """Constrained fit of one CoM axis. time (n,) s; y (n,) m raw CoM (NaN = missing); flight (n,) bool;
    known_acc (n,) m/s^2 the acceleration in flight frames (ignored elsewhere); smoothing: 'reml' (restricted
    likelihood, default), 'gcv', 'noise'
    (discrepancy principle with the flight noise level) or a number (lambda relative to the data scale).
    robust: Huber-reweight outlying samples (``iterations`` refits, threshold ``huber_k`` robust SD).
    GCV and 'noise' overfit when the IK errors are correlated in time (measured: 17 dof on 48 contact frames);
    REML does not (7 dof, at the error minimum over lambda on the synthetic take-off)."""
    t, y, flight, ka = _check(time, y, flight, known_acc)
    weights = np.ones(t.size)
    for _ in range(iterations if robust else 1):
        fit = _fit_once(t, y, flight, ka, smoothing, weights, order, continuous_release)
        r = np.where(np.isfinite(y), y - fit.position, 0.0)
        scale = 1.4826 * np.median(np.abs(r[np.isfinite(y)]))
        if not scale > 0:
            break
        weights = np.minimum(1.0, huber_k * scale / np.maximum(np.abs(r), 1e-300))
    return fit


def _fit_once(t, y, flight, ka, smoothing, weights, order=1, continuous_release=True) -> ComFit:
    if order not in (1, 2):
        raise InputError(f"penalty order must be 1 (jerk) or 2 (snap), got {order!r}")
    d = _Design(t, y, flight, ka, weights, order, continuous_release)
    noise = flight_noise_rms(t, y, flight, ka) if flight.any() else float("nan")

    def crit(loglam):
        _, _, rss, dof = d.solve(d.scale * 10 ** loglam)
        if smoothing == "reml":
            return d.reml(d.scale * 10 ** loglam)
        if smoothing == "gcv":
            return d.n_eff * rss / max(d.n_eff - dof, 1e-9) ** 2
        return (np.log(max(rss, 1e-30)) - np.log(noise ** 2 * max(d.n_eff - dof, 1e-9))) ** 2

    if isinstance(smoothing, str):
        if smoothing not in ("gcv", "reml", "noise"):
            raise InputError(f"smoothing must be 'gcv', 'noise' or a positive number, got {smoothing!r}")
        if smoothing == "noise" and not np.isfinite(noise):
            raise InputError("smoothing='noise' needs flight frames (>= 4 finite samples in a flight segment)")
        grid = np.linspace(*LOG_LAMBDA_RANGE, 33)
        vals = [crit(g) for g in grid]
        i = int(np.argmin(vals))
        lo, hi = grid[max(i - 1, 0)], grid[min(i + 1, grid.size - 1)]
        best = minimize_scalar(crit, bounds=(lo, hi), method="bounded", options={"xatol": 1e-3}).x if hi > lo \
            else grid[i]
        lam = d.scale * 10 ** best
    else:
        lam = float(smoothing)
        if not lam > 0:
            raise InputError(f"smoothing must be 'gcv', 'noise' or a positive number, got {smoothing!r}")
        lam *= d.scale
    theta, fit, rss, dof = d.solve(lam)
    full = d.full_theta(theta)
    return ComFit(position=d.Cm @ full, velocity=d.Vm @ full, acceleration=full[2:], lam=np.array(lam),
                  dof=np.array(dof), residual_rms=np.array(np.sqrt(rss / max(d.n_eff, 1))),
                  noise_rms=np.array(noise))


def fit_com(time, c_raw, flight=None, known_acc=None, smoothing="reml", order: int = 1,
            continuous_release: bool = True) -> ComFit:
    """``fit_com_axis`` for each axis of c_raw (n, 3) m; known_acc (n, 3) or (3,) m/s^2 (flight frames);
    smoothing: one setting or three (per axis). Returns a ComFit with (n, 3) arrays and (3,) figures."""
    c_raw = np.asarray(c_raw, dtype=float)
    n = np.asarray(time).size
    if c_raw.shape != (n, 3):
        raise InputError(f"CoM has shape {c_raw.shape}, expected ({n}, 3)")
    ka = np.zeros((n, 3)) if known_acc is None else np.broadcast_to(np.asarray(known_acc, float), (n, 3))
    sm = smoothing if isinstance(smoothing, (list, tuple)) else (smoothing,) * 3
    fits = [fit_com_axis(time, c_raw[:, k], flight, ka[:, k], sm[k], order=order,
                         continuous_release=continuous_release) for k in range(3)]
    return ComFit(*(np.stack([getattr(f, name) for f in fits], axis=-1) for name in
                    ("position", "velocity", "acceleration", "lam", "dof", "residual_rms", "noise_rms")))


def flight_acceleration(mass: float, gravity, external_force=None, n: int | None = None) -> np.ndarray:
    """(n, 3) m/s^2 acceleration of the CoM with no ground contact: gravity (3,) + external_force (n, 3) N / mass
    (e.g. ``AeroLoads.total_force()``; NaN = no load)."""
    g = np.asarray(gravity, dtype=float).reshape(3)
    if external_force is None:
        return np.tile(g, (n or 1, 1))
    f = np.nan_to_num(np.asarray(external_force, dtype=float))
    return g[None, :] + f / float(mass)


def smooth_com_with_flight(model, q_raw, q, qd, qdd, time, contact, known_acceleration, smoothing="reml",
                           physics: str = "free", mu: float = 0.018, noise_covariance=None, noise_scale=None,
                           start_acceleration_sd: float | None = None, release_jerk=None):
    """Kinematics whose CoM follows the physically constrained fit of the raw CoM.

    model: takeoff Model; q_raw (n, nq): unfiltered IK coordinates (their CoM is the data); q, qd, qdd (n, nq):
    the joint-angle filtered kinematics (angles kept, root translations shifted); time (n,) s; contact (n, 2)
    or (n,) bool (any foot on the ground/table; flight = none); known_acceleration (n, 3) or (3,) m/s^2 the
    CoM acceleration in flight (``flight_acceleration(model.mass, table.gravity, aero.total_force())``);
    smoothing: see ``fit_com_axis`` (one setting or three per axis). physics: 'free' (each axis on its own:
    any contact force, e.g. a lab floor) or 'table' (``fit_com_table``: friction mu N along the table, no lateral
    force, as the table variant of ``estimate_grf``; noise_covariance, noise_scale passed on; there smoothing
    may also be ("jerk_sd", s), and release_jerk (window_s, factor), see ``fit_com_table``).
    Returns (q, qd, qdd, ComSmootherInfo)."""
    from takeoff.dynamics.com_filter import com_trajectory, root_translation_indices
    import pinocchio as pin

    q_raw = np.asarray(q_raw, dtype=float)
    if q_raw.shape != np.shape(q) or np.shape(qd) != np.shape(q) or np.shape(qdd) != np.shape(q):
        raise InputError(f"q_raw {q_raw.shape}, q {np.shape(q)}, qd {np.shape(qd)}, qdd {np.shape(qdd)} "
                         "must have the same shape")
    n = q_raw.shape[0]
    c = np.asarray(contact, dtype=bool)
    if c.shape == (n, 2):
        c = c.any(axis=1)
    if c.shape != (n,):
        raise InputError(f"contact has shape {np.shape(contact)}, expected ({n}, 2) or ({n},)")
    idx = root_translation_indices(model)
    c_raw, _, _ = com_trajectory(model, q_raw)
    if physics == "free":
        fit = fit_com(time, c_raw, ~c, known_acceleration, smoothing)
    elif physics == "table":
        fit = fit_com_table(time, c_raw, c, known_acceleration, mu, noise_covariance, smoothing,
                            noise_scale=noise_scale, start_acceleration_sd=start_acceleration_sd,
                            release_jerk=release_jerk)
    else:
        raise InputError(f"physics must be 'free' or 'table', got {physics!r}")
    q, qd, qdd = (np.array(x, dtype=float, copy=True) for x in (q, qd, qdd))
    c_q, v_q, a_q = com_trajectory(model, q, qd, qdd)
    pm = model.pin_model
    k0 = int(np.flatnonzero(np.isfinite(q).all(axis=1))[0])
    Jinv = np.linalg.inv(pin.jacobianCenterOfMass(pm, pm.createData(), q[k0])[:, idx])
    shift = (fit.position - c_q) @ Jinv.T
    q[:, idx] += shift
    qd[:, idx] += (fit.velocity - v_q) @ Jinv.T
    qdd[:, idx] += (fit.acceleration - a_q) @ Jinv.T
    return q, qd, qdd, ComSmootherInfo(fit=fit, flight=~c, shift=shift)


# -- take-off table: the along-table and lateral motion in contact follow from the normal force ---------------
def fit_com_table(time, c_raw, contact, known_acceleration, mu=0.018, noise_covariance=None, smoothing="reml",
                  continuous_release=True, ar1: bool = False,
                  robust: bool = False, noise_scale=None,
                  iterations: int = 4, start_acceleration_sd: float | None = None, release_jerk=None):
    """Joint 3-axis CoM fit for a take-off from a table (table frame: X along, Y normal, Z lateral).

    In contact the table pushes with a normal force N and friction mu N against X, no lateral force (the
    table variant of ``estimate_grf``), so a_x = g_x + F_x/m - mu (a_y - g_y - F_y/m) and a_z = g_z + F_z/m:
    only the normal acceleration a_y is free (jerk penalty, as ``fit_com_axis``); in flight all three are
    known. X and Z thus have only their start position and velocity free over the whole clip, and their
    residuals measure the reconstruction error, which is correlated with the Y error (the cameras' depth
    error has components on all axes): a generalised least-squares fit with per-frame 3x3 noise covariance
    uses that. noise_covariance: (n, 3, 3) known up to a factor (``calibration.triangulation.point_covariance``),
    or None = one 3x3 covariance estimated from the residuals (``iterations`` refits), times noise_scale (n,) if given
    (relative variance per frame, e.g. the trace of ``point_covariance``: farther = noisier).
    time (n,) s; c_raw (n, 3) m (NaN = missing); contact (n,) or (n, 2) bool; known_acceleration (n, 3) or
    (3,) m/s^2 = gravity + known external force / mass (``flight_acceleration``); mu: friction coefficient.
    continuous_release: the normal force goes continuously to 0 at a take-off (jerk penalty across
    contact -> flight; landings may jump); ar1 / robust: AR(1) whitening / Huber frame weights (off: they did
    not help on the synthetic take-off). start_acceleration_sd: m/s^2, a prior that the normal CoM acceleration
    in the first frame (if it is in contact) is 0 with this standard deviation — the athlete rides the straight
    in-run in a steady crouch before the extension; the end of a clip is where a smoother knows least, and
    without the prior the estimate there drifts by up to 1 g. None = off. smoothing: 'reml', 'gcv', a number
    (lambda relative to the data scale) or ("jerk_sd", s), s in m/s^3/sqrt(s) (module doc); release_jerk:
    (window_s, factor) or None: the jerk penalty divided by factor^2 in the window before each release;
    (window_s, factor, "ramp"): by a factor rising smoothly from 1 to factor^2 over the window.
    Returns a ComFit ((n, 3) arrays;
    lam, dof of the joint fit)."""
    t = np.asarray(time, dtype=float)
    n = t.size
    c_raw = np.asarray(c_raw, dtype=float)
    if c_raw.shape != (n, 3):
        raise InputError(f"CoM has shape {c_raw.shape}, expected ({n}, 3)")
    on = np.asarray(contact, dtype=bool)
    on = on.any(axis=1) if on.shape == (n, 2) else on
    if on.shape != (n,):
        raise InputError(f"contact has shape {np.shape(contact)}, expected ({n},) or ({n}, 2)")
    known = np.broadcast_to(np.asarray(known_acceleration, dtype=float), (n, 3))
    if not np.isfinite(known).all():
        raise InputError("known_acceleration has non-finite values")
    flight = ~on
    # Y: the single-axis design (free a_y in contact); X, Z: affine in the free a_y
    dy = _Design(t, c_raw[:, 1], flight, known[:, 1], None, 1, continuous_release, release_jerk)
    Cm = dy.Cm
    py = dy.X.shape[1] - 2                                   # free a_y columns
    free_rows = np.flatnonzero(on)
    # a_x = known_x - mu (a_y - known_y) in contact  ->  a_x = const + Ax @ a_y_free
    const_x = known[:, 0] + np.where(on, mu * known[:, 1], 0.0)
    Ax = np.zeros((n, py))
    Ax[free_rows, np.arange(py)] = -mu
    p = 6 + py                                               # [x0, vx0, y0, vy0, z0, vz0, a_y free]
    X = np.zeros((n, 3, p))
    off = np.zeros((n, 3))
    X[:, 0, 0:2] = Cm[:, :2]
    X[:, 0, 6:] = Cm[:, 2:] @ Ax
    off[:, 0] = Cm[:, 2:] @ const_x
    X[:, 1, 2:4] = Cm[:, :2]
    X[:, 1, 6:] = dy.X[:, 2:]
    off[:, 1] = dy.offset
    X[:, 2, 4:6] = Cm[:, :2]
    off[:, 2] = Cm[:, 2:] @ known[:, 2]
    ok = np.isfinite(c_raw).all(axis=1)
    y = np.where(ok[:, None], c_raw, 0.0) - off
    P = np.zeros((p, p))
    P[6:, 6:] = dy.P[2:, 2:]
    Db = np.zeros(p)
    Db[6:] = dy.Db[2:]
    Dfull = np.zeros((dy.D.shape[0], p))
    Dfull[:, 6:] = dy.D[:, 2:]
    scale_S = None if noise_covariance is None else np.asarray(noise_covariance, dtype=float)
    if scale_S is not None and scale_S.shape != (n, 3, 3):
        raise InputError(f"noise_covariance has shape {scale_S.shape}, expected ({n}, 3, 3)")
    S = np.tile(np.eye(3), (n, 1, 1)) if scale_S is None else scale_S
    # noise_scale (n,): relative noise variance per frame (e.g. the triangulation covariance's trace), the 3x3
    # shape still estimated from the residuals
    vs = np.ones(n) if noise_scale is None else np.asarray(noise_scale, dtype=float)
    if vs.shape != (n,) or not np.all(vs[np.isfinite(vs)] > 0) or not np.isfinite(vs).any():
        raise InputError(f"noise_scale must be ({n},) positive (relative variances), got {vs.shape} "
                         f"with min {np.nanmin(vs) if vs.size else 'n/a'}")
    vs = np.where(np.isfinite(vs), vs / np.nanmean(vs), 1.0)
    n_eff = 3.0 * ok.sum()
    ev = np.linalg.eigvalsh(dy.P[2:, 2:]) if py else np.zeros(0)
    rank = int(np.sum(ev > (ev.max() if ev.size else 0) * 1e-10))
    X0, y0 = np.where(ok[:, None, None], X, 0.0), np.where(ok[:, None], y, 0.0)
    rho = np.zeros(3)
    frame_w = np.ones(n)
    jerk_sd = None
    if isinstance(smoothing, tuple):
        if len(smoothing) != 2 or smoothing[0] != "jerk_sd" or not float(smoothing[1]) > 0:
            raise InputError(f"smoothing ('jerk_sd', s) needs a positive jerk_sd s, got {smoothing!r}")
        jerk_sd = float(smoothing[1])
    last_sigma2 = None
    for it in range(iterations):
        Winv = np.zeros((n, 3, 3))
        good = ok & np.isfinite(S).all(axis=(1, 2))
        Winv[good] = np.linalg.pinv(S[good])
        Winv /= np.mean(np.trace(Winv[good], axis1=1, axis2=2)) / 3
        Winv *= frame_w[:, None, None]
        # AR(1) errors in time (IK errors of neighbouring frames are correlated): whiten rows k - rho (k-1)
        X, y = np.empty_like(X0), np.empty_like(y0)
        for ax in range(3):                              # per axis: whitened axis errors keep their 3x3 mix
            L = np.eye(n) - rho[ax] * np.eye(n, k=-1)
            L[0, 0] = np.sqrt(1 - rho[ax] ** 2)
            X[:, ax] = L @ X0[:, ax]
            y[:, ax] = L @ y0[:, ax]
        XtWX = np.einsum("nip,nij,njq->pq", X, Winv, X)
        XtWy = np.einsum("nip,nij,nj->p", X, Winv, y)
        if start_acceleration_sd is not None and on[0] and py:
            # the data term is in m^2 of (normalised-weight) residual: the prior's weight is noise variance / sd^2
            good_s = ok & np.isfinite(S).all(axis=(1, 2))
            sigma2 = float(np.mean(np.trace(S[good_s], axis1=1, axis2=2)) / 3) if good_s.any() else 1.0
            XtWX = XtWX.copy()
            XtWX[6, 6] += sigma2 / float(start_acceleration_sd) ** 2     # th[6] = a_y of the first frame
        scale = np.trace(XtWX) / max(np.trace(P), 1e-300)

        def solve(lam):
            A = XtWX + lam * P
            th = np.linalg.solve(A, XtWy + lam * Db)
            r = y - np.einsum("nip,p->ni", X, th)
            rss = float(np.einsum("ni,nij,nj->", r, Winv, r))
            return th, r, rss, A

        def crit(loglam):
            lam = scale * 10 ** loglam
            th, r, rss, A = solve(lam)
            if smoothing == "gcv":
                dof = float(np.trace(np.linalg.solve(A, XtWX)))
                return n_eff * rss / max(n_eff - dof, 1e-9) ** 2
            pen = rss + lam * float(np.sum((Dfull @ th - dy.b) ** 2))
            return (n_eff - (p - rank)) * np.log(max(pen, 1e-300)) + np.linalg.slogdet(A)[1] - rank * np.log(lam)

        if jerk_sd is not None:
            # a prior on the roughness of the normal acceleration: jerk white noise of density jerk_sd^2
            # (m^2/s^5), against the noise variance of the (normalised) residuals of the previous pass
            if last_sigma2 is None:       # first pass: REML, for a first noise estimate
                grid = np.linspace(*LOG_LAMBDA_RANGE, 33)
                lam = scale * 10 ** grid[int(np.argmin([crit(g) for g in grid]))]
            else:
                lam = last_sigma2 / jerk_sd ** 2
        elif isinstance(smoothing, str):
            if smoothing not in ("reml", "gcv"):
                raise InputError(f"smoothing must be 'reml', 'gcv', ('jerk_sd', s) or a positive number, "
                                 f"got {smoothing!r}")
            grid = np.linspace(*LOG_LAMBDA_RANGE, 33)
            i = int(np.argmin([crit(g) for g in grid]))
            lo, hi = grid[max(i - 1, 0)], grid[min(i + 1, grid.size - 1)]
            lam = scale * 10 ** minimize_scalar(crit, bounds=(lo, hi), method="bounded",
                                                options={"xatol": 1e-3}).x
        else:
            if not float(smoothing) > 0:
                raise InputError(f"smoothing must be 'reml', 'gcv', ('jerk_sd', s) or a positive number, "
                                 f"got {smoothing!r}")
            lam = scale * float(smoothing)
        th, _, rss, A = solve(lam)
        if jerk_sd is not None:
            last_sigma2 = rss / max(n_eff - float(np.trace(np.linalg.solve(A, XtWX))), 1.0)
        r = (y0 - np.einsum("nip,p->ni", X0, th))[ok]        # raw residuals
        if scale_S is None:
            rs = r / np.sqrt(vs[ok])[:, None]
            S = np.tile(rs.T @ rs / max(r.shape[0] - 2, 1), (n, 1, 1)) * vs[:, None, None]
        if ar1:
            rho = np.clip(np.sum(r[1:] * r[:-1], axis=0) / np.sum(r * r, axis=0), 0.0, 0.9)
        if robust:
            Sinv = np.linalg.pinv(S[0] if scale_S is None else np.mean(S[ok], axis=0))
            d = np.zeros(n)
            d[ok] = np.sqrt(np.einsum("ni,ij,nj->n", r, Sinv, r) / 3)
            d /= np.median(d[ok]) / 0.8880            # median of sqrt(chi2_3 / 3)
            frame_w = np.minimum(1.0, HUBER_K / np.maximum(d, 1e-12))
    dof = float(np.trace(np.linalg.solve(A, XtWX)))
    a = np.zeros((n, 3))
    a[:, 1] = dy.full_theta(np.r_[th[2:4], th[6:]])[2:]
    a[:, 0] = const_x + Ax @ th[6:]
    a[:, 2] = known[:, 2]
    pos, vel = np.zeros((n, 3)), np.zeros((n, 3))
    for k, (c0, v0) in enumerate(((th[0], th[1]), (th[2], th[3]), (th[4], th[5]))):
        full = np.r_[c0, v0, a[:, k]]
        pos[:, k], vel[:, k] = Cm @ full, dy.Vm @ full
    res = np.where(ok[:, None], c_raw - pos, np.nan)
    rms = np.sqrt(np.nanmean(res ** 2, axis=0))
    noise = np.array([flight_noise_rms(t, c_raw[:, k], flight, known[:, k]) if flight.sum() >= 4 else np.nan
                      for k in range(3)])
    return ComFit(position=pos, velocity=vel, acceleration=a, lam=np.array(lam), dof=np.array(dof),
                  residual_rms=rms, noise_rms=noise)
