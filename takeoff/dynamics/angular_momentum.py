"""Whole-body angular momentum about the centre of mass, and the rotation it takes into the flight.

    H = sum over bodies [ m_i (c_i - c) x v_i + I_i w_i ]          (kg m^2/s, table frame, about the CoM c)

In the air the only moments about the CoM are the air's, so H at release is what the jumper rotates with in the
first metres of the flight, whatever the limbs do. The whole body's average angular velocity w = I_c^-1 H (I_c the
composite inertia about the CoM at that instant: the rate of the body "locked" in its posture; Orin & Goswami
2008) puts it as a rate a coach reads. Sign: Z = X x Y points to the athlete's right, so a positive H_z turns
the head backwards; the forward rotation (head towards the skis) is -H_z.

Its change over a contact is the external moments' impulse about the CoM (ground and air). In a flight it stays
constant: ``tests/test_angular_momentum.py`` checks that on the real drop jump's flight (SD 0.32 kg·m²/s), and
``takeoff validate`` compares it with the synthetic take-off's truth.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin


@dataclass
class AngularMomentum:
    """momentum: (n, 3) kg m^2/s about the whole-body CoM, table frame; inertia: (n, 3, 3) kg m^2, the composite
    inertia about the CoM; rate: (n, 3) rad/s, the average angular velocity inertia^-1 momentum."""

    momentum: np.ndarray
    inertia: np.ndarray
    rate: np.ndarray

    @property
    def forward(self) -> np.ndarray:
        """(n,) kg m^2/s, the forward (head towards the skis) component, -H_z."""
        return -self.momentum[:, 2]

    @property
    def forward_rate_deg_s(self) -> np.ndarray:
        """(n,) deg/s, the forward component of the average angular velocity, -w_z."""
        return -np.degrees(self.rate[:, 2])


def centroidal_angular_momentum(model, q: np.ndarray, qd: np.ndarray) -> AngularMomentum:
    """H, I_c and w per frame of the motion q (n, nq), qd (n, nv) on ``model`` (all its bodies, the equipment's
    point masses included). NaN rows of q or qd give NaN."""
    pm = model.pin_model
    data = model.create_data()
    q, qd = np.atleast_2d(np.asarray(q, dtype=float)), np.atleast_2d(np.asarray(qd, dtype=float))
    n = len(q)
    h, inertia = np.full((n, 3), np.nan), np.full((n, 3, 3), np.nan)
    for k in range(n):
        if np.isfinite(q[k]).all() and np.isfinite(qd[k]).all():
            pin.ccrba(pm, data, q[k], qd[k])         # hg about the CoM, world axes; Ig at the CoM
            h[k] = data.hg.angular
            inertia[k] = data.Ig.inertia
    rate = np.full((n, 3), np.nan)
    ok = np.isfinite(h).all(axis=1)
    if ok.any():
        rate[ok] = np.linalg.solve(inertia[ok], h[ok][:, :, None])[:, :, 0]
    return AngularMomentum(h, inertia, rate)
