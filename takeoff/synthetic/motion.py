"""A physically consistent ski-jump take-off on a model, as a function of time.

Table frame: X along the table (direction of travel), Y normal to it, Z right; gravity g = (g sin a, -g cos a, 0).
The athlete slides from an in-run crouch towards extension in ``contact_time`` s, releases when the head of the
2nd metatarsal passes the table edge (x = 0) with the legs still extending, then flies for ``flight_time`` s.

How the motion is made consistent with Newton's laws:

- Contact, height: the skis stay flat on the table (pelvis tilt solved so heel and 2nd-metatarsal head are level,
  pelvis height so they touch y = 0). All joint angles move along one extension path u (u = 0 the in-run
  posture, u = 1 the release posture); H(u) is the CoM height that the contact constraint gives. The table's
  normal force is prescribed, N(t) = (1 - x^8) (m g cos(a) (1 + A (2x - x^2)) - L(t)), x = t/T, L the
  aerodynamic lift: one body weight in the in-run, a push peaking late, zero at release. The CoM height then
  follows h'' = (N + L)/m - g cos(a), and u(t) = H^-1(h(t)); A is chosen so that h(T) = H(1).
- Contact, pitch: the whole-body angular momentum about the CoM changes by the GRF's and the air's moments, and
  the GRF acts on the skis, so the centre of pressure (CoP) the motion needs must lie under the boot. Along the
  extension path it does until the last 10-40 ms; there N falls to zero while the legs still extend, and the CoP
  would run off the ski. So from where it would leave ``COP_LIMITS`` the trunk (lumbar flexion) takes the
  difference: the motion's CoP is held within the limits (a smooth clamp), and u and the trunk solve, per
  instant, CoM height = h(t) and angular momentum = its value from that CoP's moment. The truth's pelvis
  residual moment then stays below 1 N·m up to release.
- Along the table the CoM accelerates by g sin(a) - mu N/m + F_aero,x/m (friction and drag), reaching
  ``speed`` at release; the pelvis X is set so the CoM follows that path.
- Flight: the CoM is ballistic under gravity and the aerodynamic force; the joints and the trunk go on
  extending from their release rates and accelerations (C2 at release) and slow down within a few hundredths
  of a second (u by at most ``FLIGHT_EXTENSION_LIMIT`` more; the trunk on the same time scale); the pelvis pitch
  keeps the angular momentum on its course under the aerodynamic moment. The truth GRF is zero in flight.

The aerodynamic force and pitch moment about the CoM along the path come from ``aero_force(t)`` (N, table
frame; default constant ``spec.aero_force``) and ``aero_moment(t)`` (N·m about Z; default 0);
``takeoff.synthetic.truth`` takes both from the database in a second pass. ``TakeoffMotion.q(times)`` gives
(n, nq) coordinates at any times, so cameras with a time offset are rendered at their own instants.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

import numpy as np
from numpy.polynomial import Polynomial
from scipy.integrate import cumulative_trapezoid
from scipy.interpolate import CubicSpline
from scipy.optimize import brentq

from takeoff.model import com, site_positions
from takeoff.model.model import lumbar_flexion_gain

G = 9.80665
MU = 0.018
PUSH_POWER = 8      # how abruptly the normal force falls to zero at release
FLIGHT_EXTENSION_LIMIT = 0.4    # after release the extension goes on by at most this share of its range (the
                                # knee then ends near 10 deg flexion: no joint reaches its limit)
COP_LIMITS = (-0.25, 0.05)      # m from the 2nd metatarsal head along the table: where the truth's CoP may lie
                                # (heel to the ball of the foot; never beyond the table edge)
COP_BLEND = 0.02                # m: the CoP clamp's smooth blend either side of a limit
TRUNK_STEP = 5e-4               # s, the trunk balance's integration step


@dataclass(frozen=True)
class TakeoffSpec:
    """Parameters of the synthetic take-off (angles in degrees, OpenSim sign conventions)."""

    speed: float = 24.0                   # m/s CoM speed along the table at release
    contact_time: float = 0.30            # s, in-run posture to release
    flight_time: float = 0.10             # s after release
    lead_in_time: float = 0.10            # s of steady in-run filmed before the extension starts (t < 0)
    table_inclination_deg: float = 10.5
    knee_flexion_deg: tuple[float, float] = (105.0, 35.0)    # start, release (inner knee angle 75 -> 145)
    hip_flexion_deg: tuple[float, float] = (112.0, 45.0)
    ankle_dorsiflexion_deg: tuple[float, float] = (28.0, 18.0)   # shank still leaning forward at release
    lumbar_flexion_deg: tuple[float, float] = (25.0, 5.0)    # total lumbar flexion (spread over the vertebrae)
    arm_pose_deg: dict = field(default_factory=lambda: {"arm_flex": 10.0, "arm_add": -14.0, "arm_rot": 86.0,
                                                        "elbow_flex": 10.0})
    flight_extension_time: float = 0.03   # s, longest decay time of the joint motion after release
    aero_force: tuple[float, float, float] = (-80.0, 12.0, 0.0)   # N, table frame (first pass)
    friction: float = MU

    def gravity(self) -> np.ndarray:
        """Gravity in the table frame (m/s^2): the table descends along +X at the inclination."""
        a = np.radians(self.table_inclination_deg)
        return np.array([G * np.sin(a), -G * np.cos(a), 0.0])


def normal_force_shape(x: np.ndarray, A: float) -> np.ndarray:
    """f(x) = N / (m g cos a): 1 at the start, a late push, 0 at release (x = t / T: array or Polynomial)."""
    return (1 - x ** PUSH_POWER) * (1 + A * (2 * x - x * x))


def _smooth_max(x, lo, w):
    """max(x, lo), blended quadratically over lo - w .. lo + w (C1; x itself above lo + w)."""
    x = np.asarray(x, dtype=float)
    return np.where(x >= lo + w, x, np.where(x <= lo - w, lo, lo + (x - lo + w) ** 2 / (4 * w)))


def _smooth_min(x, hi, w):
    return -_smooth_max(-np.asarray(x, dtype=float), -np.asarray(hi, dtype=float), w)


def _extension(s, r, a, tau):
    """Advance along the path s seconds after release at the rate (r + b s) exp(-s/tau), b = a + r/tau: it starts
    at rate r and acceleration a (C2 with the contact) and comes to rest; the whole advance is 2 r tau + a tau^2."""
    b = a + r / tau
    e = np.exp(-s / tau)
    return r * tau * (1 - e) + b * (tau * tau - (tau * tau + tau * s) * e)


def _decay_time(r, a, limit, longest):
    """tau of ``_extension`` whose whole advance 2 r tau + a tau^2 is ``limit`` (at most ``longest``; where no
    tau reaches it (a < 0), -r/a, the largest advance with a rate that does not turn negative). r > 0."""
    disc = r * r + a * limit
    tau = limit / (r + np.sqrt(disc)) if disc >= 0 else -r / a     # the smaller root, stable for any a
    return float(min(tau, longest))


class TakeoffMotion:
    """q(t) of the synthetic take-off on ``model`` (a takeoff Model)."""

    def __init__(self, model, spec: TakeoffSpec = TakeoffSpec(),
                 aero_force: Callable[[float], np.ndarray] | None = None,
                 aero_moment: Callable[[float], float] | None = None, n_grid: int = 241):
        self.model = model
        self.spec = spec
        self.data = model.create_data()
        self._idx = model.coordinate_index
        self.aero_force = aero_force or (lambda t: np.asarray(spec.aero_force, dtype=float))
        self.aero_moment = aero_moment or (lambda t: 0.0)
        self._lumbar_gain = lumbar_flexion_gain(model) or 1.0
        m, T, g = model.mass, spec.contact_time, spec.gravity()
        gn = -g[1]
        # CoM height along the extension path under the contact constraint
        self._ugrid = np.linspace(0.0, 1.0, n_grid)
        poses = [self._contact_pose(u) for u in self._ugrid]
        H = np.maximum.accumulate(np.array([c[1] for _, c in poses]))   # guard against tiny wiggles
        self._H = H - H[0]
        # C2 spline of H(u) (inverted exactly below, so the CoM height follows h(t) to round-off)
        self._H_spline = CubicSpline(self._ugrid, self._H)
        if np.any(self._H_spline(np.linspace(0.0, 1.0, 20 * n_grid), 1) <= 0):
            raise ValueError("the CoM height along the extension path is not increasing: no synthetic take-off "
                             "for these posture angles")
        # the table's normal force and the CoM height it gives: h(x T) = a polynomial in x + the lift's share
        self._t = np.linspace(0.0, T, 601)
        x = self._t / T
        lift = np.array([self.aero_force(t)[1] for t in self._t])
        lift_rise = cumulative_trapezoid(lift * x ** PUSH_POWER / m, self._t, initial=0)
        self._lift_h = CubicSpline(self._t, cumulative_trapezoid(lift_rise, self._t, initial=0))
        X = Polynomial([0.0, 1.0])

        def rise(A):
            return (gn * T * T) * (normal_force_shape(X, A) - 1).integ(2)

        lift_T = float(self._lift_h(T))
        A = brentq(lambda A: rise(A)(1.0) + lift_T - self._H[-1], -0.9, 50.0)
        self.push_shape_A = A
        self._h_of_x = rise(A)
        self.normal_force = (1 - x ** PUSH_POWER) * (m * gn * (1 + A * (2 * x - x * x)) - lift)   # (601,) N
        # along the table: a = g_x - mu N / m + F_x / m, with v(T) = speed
        ax = g[0] - spec.friction * self.normal_force / m + np.array([self.aero_force(t)[0] for t in self._t]) / m
        vx = cumulative_trapezoid(ax, self._t, initial=0)
        vx += spec.speed - vx[-1]
        self._vx = vx
        self._ax0 = float(ax[0])
        self._x_poly = Polynomial.fit(self._t, cumulative_trapezoid(vx, self._t, initial=0), 12)
        self._balance_trunk(poses)
        # shift X so the 2nd metatarsal head reaches the edge at release
        q_rel, _ = self._contact_q_raw(T, 0.0)
        met2 = site_positions(model, self.data, q_rel, ["contact:right:met2"])[0]
        self._x_shift = -met2[0]
        self._release_q = self._contact_q(T)
        self._release_com = com(model, self._release_q, self.data)
        h = 1e-5
        self._release_com_vel = (self._release_com - com(model, self._contact_q(T - h), self.data)) / h
        self._release_rate = (self._release_q - self._contact_q(T - h)) / h
        self._release_path = self._path(T)
        r_u, a_u, r_k, a_k = self._path_rates_at_release()
        if r_u <= 0:
            raise ValueError("the synthetic extension has stopped before release: no take-off for these posture "
                             "angles and this push")
        self._tau = _decay_time(r_u, a_u, FLIGHT_EXTENSION_LIMIT, spec.flight_extension_time)
        self._flight_rates = (r_u, a_u, r_k, a_k)
        self._tilt_table = self._flight_pitch()

    # --- the CoM height on the table
    def _height(self, t: float, nu: int = 0) -> float:
        """h(t) (m above the in-run posture's CoM) or its nu-th time derivative, 0 <= t <= T."""
        T = self.spec.contact_time
        poly = self._h_of_x.deriv(nu) if nu else self._h_of_x
        return float(poly(t / T) / T ** nu + self._lift_h(t, nu))

    def _u_nominal(self, t: float) -> float:
        """Extension path parameter at t with the trunk on its path: H(u) = h(t), 0 before the extension."""
        target = self._height(min(max(t, 0.0), self.spec.contact_time))
        if target <= 0.0:
            return 0.0
        if target >= self._H[-1]:
            return 1.0
        return brentq(lambda u: float(self._H_spline(u)) - target, 0.0, 1.0, xtol=1e-14, rtol=1e-15)

    def _path(self, t: float) -> tuple[float, float]:
        """(u, extra trunk flexion in rad) at contact time t (clamped to 0 .. T)."""
        t = min(max(t, 0.0), self.spec.contact_time)
        if t >= self._trunk[0]:
            return float(self._trunk[1](t)), float(self._trunk[2](t))
        return self._u_nominal(t), 0.0

    # --- the pitch balance on the table
    def _balance_trunk(self, poses) -> None:
        """Where the CoP that the extension path needs would leave ``COP_LIMITS`` (module doc), solve u and the
        trunk together from there to release: CoM height h(t), angular momentum from the clamped CoP. That is
        always so by release, where N = 0 (``self._trunk``: start time, u(t) and trunk(t) splines)."""
        import pinocchio as pin

        m, d, spec = self.model, self.data, self.spec
        pm, T, e = m.pin_model, spec.contact_time, 1e-5
        per_u = np.empty((len(self._ugrid), 3))     # angular momentum per unit u rate, CoM height, CoM x - met2 x
        for i, (u, (q, c)) in enumerate(zip(self._ugrid, poses)):
            q2, _ = self._contact_pose(u + e)
            pin.computeCentroidalMap(pm, d, q)
            per_u[i, 0] = d.Ag[5] @ ((q2 - q) / e)
            per_u[i, 1] = c[1]
            per_u[i, 2] = c[0] - site_positions(m, d, q, ["contact:right:met2"])[0, 0]
        tab = CubicSpline(self._ugrid, per_u)
        t = self._t
        hd = np.array([self._height(s, 1) for s in t])
        hdd = np.array([self._height(s, 2) for s in t])
        dense = np.linspace(0.0, 1.0, 20001)
        u = np.interp(np.array([self._height(s) for s in t]), self._H_spline(dense), dense)
        H1, H2 = self._H_spline(u, 1), self._H_spline(u, 2)
        ud = hd / H1
        udd = (hdd - H2 * ud * ud) / H1
        L_u, cy, cx_rel = tab(u).T
        L_nom = L_u * ud
        M_nom = tab(u, 1)[:, 0] * ud * ud + L_u * udd
        M_air = np.array([float(self.aero_moment(s)) for s in t])
        N = self.normal_force
        arm = cx_rel + spec.friction * cy                       # CoM x - met2 x + the friction's share
        lever = np.where(N > 1e-6, arm + (M_nom - M_air) / np.maximum(N, 1e-6), COP_LIMITS[0] - 1.0)
        met2_x = self._x_poly(t) - self._x_poly(T) - cx_rel + tab(1.0)[2]     # the edge at x = 0 at release
        lever_c = _smooth_min(_smooth_max(lever, COP_LIMITS[0], COP_BLEND),
                              np.minimum(COP_LIMITS[1], -met2_x), COP_BLEND)
        changed = np.flatnonzero(np.abs(lever_c - lever) > 1e-12)     # holds the last point at least (N = 0)
        i0 = max(int(changed[0]) - 2, 0)
        M_target = M_air + N * (lever_c - arm)
        L_target = CubicSpline(t[i0:], L_nom[i0] + cumulative_trapezoid(M_target[i0:], t[i0:], initial=0))

        def rate(s, y):
            qs, c = zip(*(self._contact_pose(*p) for p in ((y[0], y[1]), (y[0] + e, y[1]), (y[0], y[1] + e))))
            c = [cc[1] for cc in c]
            pin.computeCentroidalMap(pm, d, qs[0])
            ag = d.Ag[5].copy()
            J = np.array([[c[1] - c[0], c[2] - c[0]], [ag @ (qs[1] - qs[0]), ag @ (qs[2] - qs[0])]]) / e
            return np.linalg.solve(J, [self._height(s, 1), float(L_target(s))])

        ts = np.linspace(t[i0], T, max(int(np.ceil((T - t[i0]) / TRUNK_STEP)), 2) + 1)
        ys = np.empty((len(ts), 2))
        ys[0] = (u[i0], 0.0)
        for k in range(len(ts) - 1):        # classical Runge-Kutta
            s, dt, y = ts[k], ts[k + 1] - ts[k], ys[k]
            k1 = rate(s, y)
            k2 = rate(s + dt / 2, y + dt / 2 * k1)
            k3 = rate(s + dt / 2, y + dt / 2 * k2)
            k4 = rate(s + dt, y + dt * k3)
            ys[k + 1] = y + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        self._trunk = (float(ts[0]), CubicSpline(ts, ys[:, 0], bc_type=((1, float(ud[i0])), "not-a-knot")),
                       CubicSpline(ts, ys[:, 1], bc_type=((1, 0.0), "not-a-knot")))

    def _path_rates_at_release(self) -> tuple[float, float, float, float]:
        """Rate and acceleration of u and of the trunk at release (from the contact side)."""
        T = self.spec.contact_time
        _, U, K = self._trunk
        return float(U(T, 1)), float(U(T, 2)), float(K(T, 1)), float(K(T, 2))

    # --- postures
    def _joint_q(self, u: float, trunk: float = 0.0) -> np.ndarray:
        s = self.spec
        lerp = lambda ab: np.radians(ab[0] + (ab[1] - ab[0]) * u)  # noqa: E731
        q = self.model.default_q.copy()
        lo, hi = self.model.coordinate_ranges.T

        def put(name, value):
            if name in self.model.coordinate_names:
                i = self._idx(name)
                q[i] = np.clip(value, lo[i], hi[i])

        for side in ("r", "l"):
            put(f"knee_angle_{side}", lerp(s.knee_flexion_deg))
            put(f"hip_flexion_{side}", lerp(s.hip_flexion_deg))
            put(f"ankle_angle_{side}", lerp(s.ankle_dorsiflexion_deg))
            for k, v in s.arm_pose_deg.items():
                put(f"{k}_{side}", np.radians(v))
        lumbar = lerp(s.lumbar_flexion_deg) + trunk
        put("L5_S1_Flex_Ext", -lumbar / self._lumbar_gain)
        put("lumbar_extension", -lumbar)
        return q

    def _set(self, q, name, value):
        if name in self.model.coordinate_names:
            q[self._idx(name)] = value

    def _contact_pose(self, u: float, trunk: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
        """q with skis flat on the table at y = 0 and pelvis X = 0; and the CoM there."""
        q = self._joint_q(u, trunk)
        m, d = self.model, self.data
        pts = ["contact:right:heel", "contact:right:met2", "contact:left:met2"]

        def flatness(tilt):
            self._set(q, "pelvis_tilt", tilt)
            p = site_positions(m, d, q, pts[:2])
            return p[0, 1] - p[1, 1]

        self._set(q, "pelvis_tilt", brentq(flatness, -1.5, 1.2, xtol=1e-10))
        p = site_positions(m, d, q, pts)
        self._set(q, "pelvis_ty", q[self._idx("pelvis_ty")] - p[1, 1])
        self._set(q, "pelvis_tz", q[self._idx("pelvis_tz")] - 0.5 * (p[1, 2] + p[2, 2]))
        self._set(q, "pelvis_tx", 0.0)
        return q, com(m, q, d)

    def _contact_q_raw(self, t: float, x_shift: float) -> tuple[np.ndarray, float]:
        """Before t = 0 the athlete holds the in-run posture at the initial speed."""
        u, trunk = self._path(t)
        q, c = self._contact_pose(u, trunk)
        x = self._x_poly(t) if t >= 0 else self._x_poly(0.0) + self._vx[0] * t + 0.5 * self._ax0 * t * t
        self._set(q, "pelvis_tx", float(x) + x_shift - c[0])
        return q, u

    def _contact_q(self, t: float) -> np.ndarray:
        return self._contact_q_raw(min(t, self.spec.contact_time), self._x_shift)[0]

    def _flight_joints(self, t: float) -> np.ndarray:
        """Joint angles in flight (pelvis orientation at its release value, translations 0)."""
        s = t - self.spec.contact_time
        r_u, a_u, r_k, a_k = self._flight_rates
        u0, k0 = self._release_path
        q = self._joint_q(u0 + _extension(s, r_u, a_u, self._tau), k0 + _extension(s, r_k, a_k, self._tau))
        for name in ("pelvis_tilt", "pelvis_list", "pelvis_rotation"):
            q[self._idx(name)] = self._release_q[self._idx(name)]
        for name in ("pelvis_tx", "pelvis_ty", "pelvis_tz"):
            q[self._idx(name)] = 0.0
        return q

    def _flight_pitch(self):
        """Pelvis tilt in flight such that the whole-body angular momentum about the CoM changes from its release
        value by the aerodynamic moment only (the joints keep extending, so the trunk counter-rotates):
        tabulated (t, tilt)."""
        import pinocchio as pin

        T = self.spec.contact_time
        pm, d = self.model.pin_model, self.data
        i_tilt = self._idx("pelvis_tilt")
        h = 1e-5
        q0 = self._release_q
        pin.computeCentroidalMap(pm, d, q0)
        ts = np.linspace(T, T + self.spec.flight_time + 0.05, 151)
        L = (d.Ag[5] @ self._release_rate) + cumulative_trapezoid(
            [float(self.aero_moment(s)) for s in ts], ts, initial=0)
        tilt = np.empty_like(ts)
        tilt[0] = q0[i_tilt]
        for k in range(len(ts) - 1):
            dt = ts[k + 1] - ts[k]
            tm = ts[k] + dt / 2
            q = self._flight_joints(tm)
            qd = (self._flight_joints(tm + h) - self._flight_joints(tm - h)) / (2 * h)
            q[i_tilt] = tilt[k]
            pin.computeCentroidalMap(pm, d, q)
            a = d.Ag[5]
            rate = (0.5 * (L[k] + L[k + 1]) - a @ qd + a[i_tilt] * qd[i_tilt]) / a[i_tilt]
            tilt[k + 1] = tilt[k] + rate * dt
        return CubicSpline(ts, tilt)

    def _flight_q(self, t: float) -> np.ndarray:
        T = self.spec.contact_time
        q = self._flight_joints(t)
        q[self._idx("pelvis_tilt")] = float(self._tilt_table(t))
        # ballistic CoM: integrate a = g + F(t)/m from the release state
        ts = np.linspace(T, t, 25)
        acc = self.spec.gravity()[None, :] + np.array([self.aero_force(s) for s in ts]) / self.model.mass
        vel = self._release_com_vel + cumulative_trapezoid(acc, ts, axis=0, initial=0)
        target = self._release_com + np.trapezoid(vel, ts, axis=0)
        for name in ("pelvis_tx", "pelvis_ty", "pelvis_tz"):
            q[self._idx(name)] = 0.0
        c = com(self.model, q, self.data)
        for k, name in enumerate(("pelvis_tx", "pelvis_ty", "pelvis_tz")):
            q[self._idx(name)] = target[k] - c[k]
        return q

    def q(self, times) -> np.ndarray:
        """(n, nq) coordinates at ``times`` (s from the start of the take-off)."""
        times = np.atleast_1d(np.asarray(times, dtype=float))
        T = self.spec.contact_time
        return np.array([self._contact_q(t) if t <= T else self._flight_q(t) for t in times])

    def derivatives(self, times, h: float = 2e-4) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """q, qd, qdd at ``times`` by central differences of the motion (kept on one side of release)."""
        times = np.atleast_1d(np.asarray(times, dtype=float))
        T = self.spec.contact_time
        q = self.q(times)
        qd = np.empty_like(q)
        qdd = np.empty_like(q)
        for k, t in enumerate(times):
            if abs(t - T) < h:
                t = T - h if t <= T else T + h
            qm, q0, qp = self.q([t - h, t, t + h])
            qd[k] = (qp - qm) / (2 * h)
            qdd[k] = (qp - 2 * q0 + qm) / (h * h)
        return q, qd, qdd

    @property
    def release_time(self) -> float:
        return self.spec.contact_time

    @property
    def duration(self) -> float:
        """Seconds from the start of the extension (t = 0) to the end of the flight."""
        return self.spec.contact_time + self.spec.flight_time
