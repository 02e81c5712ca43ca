"""A physically consistent ski-jump take-off on a model, as a function of time.

Table frame: X along the table (direction of travel), Y normal to it, Z right; gravity g = (g sin a, -g cos a, 0).
The athlete slides from an in-run crouch to full extension in ``contact_time`` s, releases when the head of
the 2nd metatarsal passes the table edge (x = 0), then flies for ``flight_time`` s.

How the motion is made consistent with Newton's law for the centre of mass (CoM):

- Contact: the skis stay flat on the table (pelvis tilt solved so heel and 2nd-metatarsal head are level,
  pelvis height so they touch y = 0). All joint angles move along one extension path u in [0, 1]
  (in-run -> release posture); H(u) is the CoM height that the contact constraint gives. The normal force is
  prescribed, N(t) = m g cos(a) f(t/T) with f(x) = (1 - x^8)(1 + A (2x - x^2)) (one body weight in the in-run, a
  push peaking late, zero at release); the CoM height then follows h'' = N/m - g cos(a), and u(t) = H^-1(h(t)).
  A is chosen so that h(T) = H(1): the posture reaches the release posture exactly at the edge. h(t) is the
  exact polynomial and H a C2 spline inverted to round-off, so the truth GRF is the designed N(t) (it was a
  polynomial fit of u(t) before, whose last frames needed a negative normal force). The price of the geometry:
  H'(u) falls towards full extension, so the extension speeds up at the end (knee ~1000 deg/s in the last
  frames) and the pitch moment of the last ~10 ms can't be balanced by a centre of pressure on the skis.
- Along the table the CoM accelerates by g sin(a) - mu N/m + F_aero,x/m (friction and drag), reaching
  ``speed`` at release; the pelvis X is set so the CoM follows that path.
- Flight: the CoM is ballistic under gravity and the aerodynamic force; the joints keep extending with a
  decaying rate (C1 at release), so the truth GRF is zero in flight.

The aerodynamic force along the path comes from ``aero_force(t)`` (N, table frame; default constant
``spec.aero_force``); ``takeoff.synthetic.truth`` refines it from the database in a second pass.
``TakeoffMotion.q(times)`` gives (n, nq) coordinates at any times, so cameras with a time offset are rendered
at their own instants.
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
FLIGHT_EXTENSION_LIMIT = 0.15   # after release the extension goes on by at most this share of its range (no joint
                                # reaches its limit: a kink)


@dataclass(frozen=True)
class TakeoffSpec:
    """Parameters of the synthetic take-off (angles in degrees, OpenSim sign conventions)."""

    speed: float = 24.0                   # m/s CoM speed along the table at release
    contact_time: float = 0.30            # s, in-run posture to release
    flight_time: float = 0.10             # s after release
    lead_in_time: float = 0.10            # s of steady in-run filmed before the extension starts (t < 0)
    table_inclination_deg: float = 10.5
    knee_flexion_deg: tuple[float, float] = (105.0, 25.0)    # start, release (inner knee angle 75 -> 155)
    hip_flexion_deg: tuple[float, float] = (112.0, 35.0)
    ankle_dorsiflexion_deg: tuple[float, float] = (28.0, 18.0)   # shank still leaning forward at release
    lumbar_flexion_deg: tuple[float, float] = (25.0, 5.0)    # total lumbar flexion (spread over the vertebrae)
    arm_pose_deg: dict = field(default_factory=lambda: {"arm_flex": 10.0, "arm_add": -14.0, "arm_rot": 86.0,
                                                        "elbow_flex": 10.0})
    flight_extension_time: float = 0.03   # s, decay time of the joint motion after release
    aero_force: tuple[float, float, float] = (-80.0, 12.0, 0.0)   # N, table frame (first pass)
    friction: float = MU

    def gravity(self) -> np.ndarray:
        """Gravity in the table frame (m/s^2): the table descends along +X at the inclination."""
        a = np.radians(self.table_inclination_deg)
        return np.array([G * np.sin(a), -G * np.cos(a), 0.0])


def normal_force_shape(x: np.ndarray, A: float) -> np.ndarray:
    """f(x) = N / (m g cos a): 1 at the start, a late push, 0 at release (x = t / T: array or Polynomial)."""
    return (1 - x ** PUSH_POWER) * (1 + A * (2 * x - x * x))


class TakeoffMotion:
    """q(t) of the synthetic take-off on ``model`` (a takeoff Model)."""

    def __init__(self, model, spec: TakeoffSpec = TakeoffSpec(),
                 aero_force: Callable[[float], np.ndarray] | None = None, n_grid: int = 241):
        self.model = model
        self.spec = spec
        self.data = model.create_data()
        self._idx = model.coordinate_index
        self.aero_force = aero_force or (lambda t: np.asarray(spec.aero_force, dtype=float))
        self._lumbar_gain = lumbar_flexion_gain(model) or 1.0
        m, T, g = model.mass, spec.contact_time, spec.gravity()
        gn = -g[1]
        # CoM height along the extension path under the contact constraint
        self._ugrid = np.linspace(0.0, 1.0, n_grid)
        H = np.array([self._contact_pose(u)[1][1] for u in self._ugrid])
        H = np.maximum.accumulate(H)            # guard against tiny non-monotonic wiggles
        self._H = H - H[0]
        # C2 spline of H(u) (inverted exactly below, so the CoM height follows h(t) to round-off)
        self._H_spline = CubicSpline(self._ugrid, self._H)
        if np.any(self._H_spline(np.linspace(0.0, 1.0, 20 * n_grid), 1) <= 0):
            raise ValueError("the CoM height along the extension path is not increasing: no synthetic take-off "
                             "for these posture angles")
        # the normal-force profile that lifts the CoM by H(1) in T: h(x T) is a polynomial in x (exact)
        X = Polynomial([0.0, 1.0])

        def rise(A):
            return (gn * T * T) * (normal_force_shape(X, A) - 1).integ(2)

        A = brentq(lambda A: rise(A)(1.0) - self._H[-1], -0.9, 50.0)
        self.push_shape_A = A
        self._h_of_x = rise(A)
        self._t = np.linspace(0.0, T, 601)
        x = self._t / T
        self.normal_force = m * gn * normal_force_shape(x, A)      # (601,) N on the table grid
        # along the table: a = g_x - mu N / m + F_x / m, with v(T) = speed
        ax = g[0] - spec.friction * self.normal_force / m + np.array([self.aero_force(t)[0] for t in self._t]) / m
        vx = cumulative_trapezoid(ax, self._t, initial=0)
        vx += spec.speed - vx[-1]
        self._vx = vx
        self._ax0 = float(ax[0])
        self._x_poly = Polynomial.fit(self._t, cumulative_trapezoid(vx, self._t, initial=0), 12)
        # shift X so the 2nd metatarsal head reaches the edge at release
        q_rel, _ = self._contact_q_raw(T, 0.0)
        met2 = site_positions(model, self.data, q_rel, ["contact:right:met2"])[0]
        self._x_shift = -met2[0]
        self._release_q = self._contact_q(T)
        self._release_com = com(model, self._release_q, self.data)
        h = 1e-5
        self._release_com_vel = (self._release_com - com(model, self._contact_q(T - h), self.data)) / h
        self._release_rate = (self._release_q - self._contact_q(T - h)) / h
        self._u_rate_release = float(self._h_of_x.deriv()(1.0) / T / self._H_spline(1.0, 1))
        self._tilt_table = self._flight_pitch()

    # --- postures
    def _joint_q(self, u: float) -> np.ndarray:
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
        put("L5_S1_Flex_Ext", -lerp(s.lumbar_flexion_deg) / self._lumbar_gain)
        put("lumbar_extension", -lerp(s.lumbar_flexion_deg))
        return q

    def _set(self, q, name, value):
        if name in self.model.coordinate_names:
            q[self._idx(name)] = value

    def _contact_pose(self, u: float) -> tuple[np.ndarray, np.ndarray]:
        """q with skis flat on the table at y = 0 and pelvis X = 0; and the CoM there."""
        q = self._joint_q(u)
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

    def _u(self, t: float) -> float:
        """Extension path parameter at t: H(u) = h(t), 0 before the extension starts."""
        target = float(self._h_of_x(min(max(t, 0.0), self.spec.contact_time) / self.spec.contact_time))
        if target <= 0.0:
            return 0.0
        if target >= self._H[-1]:
            return 1.0
        return brentq(lambda u: float(self._H_spline(u)) - target, 0.0, 1.0, xtol=1e-14, rtol=1e-15)

    def _contact_q_raw(self, t: float, x_shift: float) -> tuple[np.ndarray, float]:
        """Before t = 0 the athlete holds the in-run posture at the initial speed."""
        u = self._u(t)
        q, c = self._contact_pose(u)
        x = self._x_poly(t) if t >= 0 else self._x_poly(0.0) + self._vx[0] * t + 0.5 * self._ax0 * t * t
        self._set(q, "pelvis_tx", float(x) + x_shift - c[0])
        return q, u

    def _contact_q(self, t: float) -> np.ndarray:
        return self._contact_q_raw(min(t, self.spec.contact_time), self._x_shift)[0]

    def _flight_joints(self, t: float) -> np.ndarray:
        """Joint angles in flight (pelvis orientation at its release value, translations 0)."""
        T = self.spec.contact_time
        tau = min(self.spec.flight_extension_time, FLIGHT_EXTENSION_LIMIT / max(self._u_rate_release, 1e-9))
        u = 1.0 + self._u_rate_release * tau * (1 - np.exp(-(t - T) / tau))
        q = self._joint_q(u)
        for name in ("pelvis_tilt", "pelvis_list", "pelvis_rotation"):
            q[self._idx(name)] = self._release_q[self._idx(name)]
        for name in ("pelvis_tx", "pelvis_ty", "pelvis_tz"):
            q[self._idx(name)] = 0.0
        return q

    def _flight_pitch(self):
        """Pelvis tilt in flight such that the whole-body angular momentum about the CoM stays at its
        release value (the joints keep extending, so the trunk counter-rotates): tabulated (t, tilt)."""
        import pinocchio as pin

        T = self.spec.contact_time
        pm, d = self.model.pin_model, self.data
        i_tilt = self._idx("pelvis_tilt")
        h = 1e-5
        q0 = self._release_q
        pin.computeCentroidalMap(pm, d, q0)
        L0 = (d.Ag[5] @ self._release_rate)
        ts = np.linspace(T, T + self.spec.flight_time + 0.05, 151)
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
            rate = (L0 - a @ qd + a[i_tilt] * qd[i_tilt]) / a[i_tilt]
            tilt[k + 1] = tilt[k] + rate * dt
        from scipy.interpolate import CubicSpline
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
