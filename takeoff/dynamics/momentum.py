"""Momentum check of a ground contact from the flights on either side of it (lab jumps: drop, counter-movement).

In flight the only external force is gravity (air drag is below 1 % of body weight at lab speeds), so the
whole-body centre of mass (CoM) moves on a parabola of known curvature. A fit of it over the flight before a
contact and over the flight after gives the CoM velocity at touchdown and at lift-off with only position and
velocity free, and then the impulse the ground gave over the contact, whatever the force did in between:

    J = m (v_after - v_before) - m g (t1 - t0)                                  (N s, per axis)

t0 and t1 are the half frames before the contact's first frame and after its last, so J compares with the sum of
a sampled force over the contact frames times the frame interval (``impulse``). It checks:

- a GRF estimated from kinematics: its impulse should be J (the low-pass and the contact handling can break it);
- plates, given the body mass: their impulse should be J as well. A mismatch is a mean force that no estimate
  from the same markers and mass can have (``ContactMomentum.mean_offset``), so it sets a floor under the RMSE
  over the contact of any such estimate against those plates (a constant is the least change that mends it).

Measured on eleven lab drop jumps of three subjects (``benchmarks/bench_grf_dropjump_trials.py``), the flights'
vertical impulse over the plates' is 1.017 on DJ1 of ``../shared``, 0.985-0.988 on five more jumps of the same
subject, 0.956-0.958 on two of a second and 0.974-0.978 on three of a third, to within 0.003 over fit windows of
0.10-0.20 s and 1-6 frames left out at the contact's edges. The estimate from kinematics keeps it to within
-0.2 to +2.8 % BW (its mean offset over the contact).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from takeoff.errors import InputError

FLIGHT_FIT_S = 0.15      # s of flight fitted on each side of a contact
EDGE_SKIP_S = 0.02       # s left out next to touchdown and lift-off (the frames a low-pass or the feet's lift smear)


@dataclass
class ContactMomentum:
    """One contact run with a flight on both sides. start_s, end_s: the half frames before its first frame and
    after its last (s); frames: (first, last) frame index; velocity_before, velocity_after: (3,) m/s, the CoM
    velocity at start_s and end_s from the flights' parabolas; impulse_Ns: (3,) the ground's impulse over the
    contact; fit_rms_m: the larger RMS of the two flights' fits (m, over the three axes)."""

    start_s: float
    end_s: float
    frames: tuple[int, int]
    velocity_before: np.ndarray
    velocity_after: np.ndarray
    impulse_Ns: np.ndarray
    fit_rms_m: float

    @property
    def duration_s(self) -> float:
        return self.end_s - self.start_s

    def mean_offset(self, impulse_Ns) -> np.ndarray:
        """(3,) N: the mean force by which a force of impulse ``impulse_Ns`` (3,) over this contact differs from
        the momentum the flights show ((impulse - J) / duration)."""
        return (np.asarray(impulse_Ns, dtype=float) - self.impulse_Ns) / self.duration_s


def ballistic_fit(time, com, t_ref, gravity):
    """Fit com (k, 3) m at time (k,) s by c + v (t - t_ref) + g (t - t_ref)^2 / 2, per axis (gravity (3,) m/s^2
    fixed). Returns (v (3,) m/s at t_ref, RMS of the fit m over the three axes)."""
    t = np.asarray(time, dtype=float) - float(t_ref)
    y = np.asarray(com, dtype=float) - 0.5 * np.asarray(gravity, dtype=float)[None, :] * t[:, None] ** 2
    A = np.c_[np.ones_like(t), t]
    coef, *_ = np.linalg.lstsq(A, y, rcond=None)
    return coef[1], float(np.sqrt(np.mean((A @ coef - y) ** 2)))


def contact_momentum(time, com, contact, mass: float, gravity, flight_s: float = FLIGHT_FIT_S,
                     skip_s: float = EDGE_SKIP_S) -> list[ContactMomentum]:
    """The momentum check of every contact run that has ``flight_s`` of flight on both sides (after ``skip_s``
    left out at its edges). time (n,) s, uniform; com (n, 3) m, the whole-body CoM (NaN frames are not used and
    may not fall in a flight window); contact (n,) or (n, 2) bool, a foot on the ground; mass kg; gravity (3,)
    m/s^2. Runs without such flights (a clip that starts or ends in contact, a take-off from a table) are left
    out, so the list may be empty."""
    from takeoff.dynamics.com_filter import _contact_frames, true_runs

    time = np.asarray(time, dtype=float)
    com = np.asarray(com, dtype=float)
    n = time.shape[0]
    if com.shape != (n, 3):
        raise InputError(f"CoM has shape {com.shape}, expected ({n}, 3) for {n} frames")
    on = _contact_frames(contact, n, "the momentum check")
    if n < 3 or not np.all(np.diff(time) > 0):
        raise InputError("the momentum check needs at least 3 frames on an increasing time")
    dt = float(np.mean(np.diff(time)))
    width, skip = int(round(flight_s / dt)), int(round(skip_s / dt))
    if width < 3:
        raise InputError(f"flight window {flight_s} s holds {width} frames at {1 / dt:g} Hz: at least 3 needed")
    g = np.asarray(gravity, dtype=float).reshape(3)
    out = []
    for k0, k1 in true_runs(on):
        before = np.arange(k0 - skip - width, k0 - skip)
        after = np.arange(k1 + 1 + skip, k1 + 1 + skip + width)
        if before[0] < 0 or after[-1] >= n:
            continue
        if on[before].any() or on[after].any() or not np.isfinite(com[np.r_[before, after]]).all():
            continue
        t0, t1 = time[k0] - dt / 2, time[k1] + dt / 2
        v0, r0 = ballistic_fit(time[before], com[before], t0, g)
        v1, r1 = ballistic_fit(time[after], com[after], t1, g)
        out.append(ContactMomentum(float(t0), float(t1), (int(k0), int(k1)), v0, v1,
                                   float(mass) * (v1 - v0 - g * (t1 - t0)), max(r0, r1)))
    return out


def impulse(time, force, run: ContactMomentum) -> np.ndarray:
    """(3,) N s: the sum of force (n, 3) N over the run's frames times the frame interval (the rectangle rule
    whose edges are the run's start_s and end_s); NaN frames count as 0."""
    time = np.asarray(time, dtype=float)
    dt = float(np.mean(np.diff(time)))
    k0, k1 = run.frames
    return np.nansum(np.asarray(force, dtype=float)[k0:k1 + 1], axis=0) * dt
