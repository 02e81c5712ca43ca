"""Ground reaction forces from kinematics alone (the study's iterative inverse dynamics), with a one-step
least-squares solve of the same balance, the table variant, and contact detection from foot kinematics.

The pelvis residual of inverse dynamics is the wrench the world would have to supply for the motion to be
consistent with the applied loads. With GRF = 0 it is the whole missing ground reaction. The study's iteration:
apply GRF = 0 at the head of the 2nd metatarsal of each foot, run ID, add half of the pelvis residual to each
foot's GRF (all of it when only one foot is on the table), repeat until the mean RMS residual over the contact
frames is < ``tol`` (0.001 N / N·m).

- ``variant 'free'`` (``table=None``): force and free moment are both iterated (6 components).
- ``table variant`` (``table`` given): only the component normal to the table is iterated; the component along
  the table is friction ``-mu N`` opposing the foot's sliding direction, the lateral force and the moments are
  zero. The residuals that remain (along, lateral, moments) are reported. With ``cop='balance'`` (the default
  there) the force is then moved along the table, the same distance for both feet, to the centre of pressure
  that balances the pitch moment (a force along the table normal at a point shifted by d along it adds
  d * N about the lateral axis and nothing else, so one shift d = M_pitch / N is exact): the skis carry the load
  anywhere along their length, and a fixed point at the 2nd metatarsal head puts the ankle, knee and hip
  moments off by N times the distance to the true CoP. ``cop_range`` bounds d (m, from the met2 head; the ski
  length), frames with N below ``cop_min_normal`` (N) keep d = 0. ``cop='met2'`` leaves the force there.
- ``method='lstsq'`` solves the balance the iteration drives to zero, for all frames in one step: the residual
  is affine in the GRF unknowns x (R = R0 - B x, B a rigid wrench transfer), so x = lstsq(K B, K R0), K the
  iteration's split. Shown equal to the iteration in tests/test_grf_estimation.py.

GRF is zero outside contact (after release from the table, in flight). All vectors: world (table) frame.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin

from calibration.camera import skew
from takeoff.dynamics.external_loads import shift_moment
from takeoff.dynamics.inverse_dynamics import (IDResult, _check_arrays, _result, build_loads, model_with_gravity,
                                               rnea_with_loads, root_body)
from takeoff.dynamics.table import TableFrame
from takeoff.errors import InputError
from takeoff.results import FootLoad

SIDES = ("right", "left")


@dataclass
class GRFEstimate:
    """GRF estimated from kinematics. grf: 'right'/'left' -> FootLoad (world frame, point = 2nd metatarsal
    head, moved along the table to the balancing centre of pressure with cop='balance'; zero outside contact). id_result: inverse dynamics with these GRF (joint moments, residuals left).
    iterations: ID passes used (lstsq: 0). residual_rms: RMS over contact frames of the pelvis residual left
    (Fx..Mz, N / N·m, world axes about the pelvis origin). contact: (n, 2) bool, columns right, left.
    history: mean RMS of the iterated residual components after each pass."""

    grf: dict[str, FootLoad]
    id_result: IDResult
    iterations: int
    residual_rms: dict[str, float]
    contact: np.ndarray
    method: str
    variant: str
    converged: bool = True
    history: list[float] = field(default_factory=list)

    def total_force(self) -> np.ndarray:
        """(n, 3) N, sum of both feet's force."""
        return sum(fl.force for fl in self.grf.values())


# -- contact ---------------------------------------------------------------------------------------------------
def contact_points(model, q: np.ndarray, names=("heel", "met2", "toe")) -> np.ndarray:
    """World positions (n, 2 sides, len(names), 3) m of the model's foot contact points along q (n, nq)."""
    pm = model.pin_model
    data = pm.createData()
    fids, offs = [], []
    for side in SIDES:
        row_f, row_o = [], []
        for nm in names:
            try:
                body, off = model.contacts[side][nm]
            except (KeyError, TypeError):
                raise InputError(f"the model has no {side} {nm!r} contact point (needed for GRF)") from None
            row_f.append(model.body_frame_id(body))
            row_o.append(np.asarray(off, dtype=float))
        fids.append(row_f)
        offs.append(row_o)
    out = np.full((q.shape[0], 2, len(names), 3), np.nan)
    for k in range(q.shape[0]):
        if not np.isfinite(q[k]).all():
            continue
        pin.framesForwardKinematics(pm, data, q[k])
        for s in range(2):
            for i in range(len(names)):
                out[k, s, i] = data.oMf[fids[s][i]].act(offs[s][i])
    return out


def _drop_short_runs(mask: np.ndarray, min_len: int) -> np.ndarray:
    out = mask.copy()
    n = len(mask)
    k = 0
    while k < n:
        j = k
        while j < n and mask[j] == mask[k]:
            j += 1
        if mask[k] and j - k < min_len:
            out[k:j] = False
        k = j
    return out


def _hysteresis(height: np.ndarray, on: float, off: float) -> np.ndarray:
    """(n,) heights -> contact: starts when height < on, ends only when height > off (NaN: no contact)."""
    out = np.zeros(height.shape, dtype=bool)
    state = False
    for k, h in enumerate(height):
        if not np.isfinite(h):
            state = False
        elif state:
            state = h <= off
        else:
            state = h < on
        out[k] = state
    return out


def detect_contact(model, q: np.ndarray, time: np.ndarray, table: TableFrame | None = None,
                   height_on: float = 0.02, height_off: float = 0.04, min_duration: float = 0.03,
                   points: np.ndarray | None = None) -> np.ndarray:
    """(n, 2) bool (right, left): the foot is on the table. From kinematics only.

    A foot touches down when its lowest contact point (heel, 2nd metatarsal head, toe) comes within
    ``height_on`` (m) of the height that point has when standing on the table, and is released when all its
    points are more than ``height_off`` above it (hysteresis: a foot rolling or sliding on the table, with a few
    cm of kinematic error, stays in contact), or when its 2nd metatarsal head passes the table edge (if the
    table has one). The standing height of each point is its 5th-percentile height over the trial (shoe sole /
    ski thickness), clipped to 0-10 cm above the table surface so that a clip spent mostly in the air does not
    make the air the table. Contacts shorter than ``min_duration`` s are dropped.
    """
    table = table or TableFrame()
    pts = contact_points(model, q) if points is None else points
    h = np.einsum("nspk,k->nsp", pts, table.normal) - table.surface_height
    ref = np.nanpercentile(h, 5, axis=0) if np.isfinite(h).any() else np.zeros(h.shape[1:])
    ref = np.clip(np.nan_to_num(ref), 0.0, 0.10)
    lowest = np.nanmin(np.where(np.isfinite(h), h - ref, np.inf), axis=2)
    lowest[~np.isfinite(lowest)] = np.nan
    near = np.stack([_hysteresis(lowest[:, s], height_on, height_off) for s in range(2)], axis=1)
    if table.edge_x is not None:
        x_met2 = np.einsum("nsk,k->ns", pts[:, :, 1], table.along)
        near &= ~(x_met2 > table.edge_x)
    dt = float(np.median(np.diff(time))) if len(time) > 1 else 1.0
    min_len = max(1, int(round(min_duration / dt)))
    return np.stack([_drop_short_runs(near[:, s], min_len) for s in range(2)], axis=1)


def _contact_array(contact, n: int) -> np.ndarray:
    c = np.asarray(contact, dtype=bool)
    if c.shape == (n,):
        c = np.stack([c, c], axis=1)
    if c.shape != (n, 2):
        raise InputError(f"contact has shape {c.shape}, expected ({n}, 2) (right, left) or ({n},)")
    return c


# -- the balance --------------------------------------------------------------------------------------------
class _Problem:
    """What the iteration and the lstsq share: foot points, shares, the friction directions, ID runner."""

    def __init__(self, model, q, qd, qdd, time, table, mu, contact, body_loads, gravity, friction_speed):
        self.model, self.q, self.qd, self.qdd = model, q, qd, qdd
        self.n = q.shape[0]
        self.table = table
        self.mu = float(mu)
        self.body_loads = body_loads
        self.pm = model_with_gravity(model, gravity)
        self.root = root_body(model)
        self.met2 = contact_points(model, q, names=("met2",))[:, :, 0]             # (n, 2, 3)
        self.contact = contact & np.isfinite(self.met2).all(axis=2)
        cnt = self.contact.sum(axis=1, keepdims=True)
        self.share = np.where(cnt > 0, self.contact / np.maximum(cnt, 1), 0.0)     # (n, 2) sums to 1 or 0
        self.any = cnt[:, 0] > 0
        if table is not None:
            vel = np.gradient(self.met2, time, axis=0) if self.n > 1 else np.zeros_like(self.met2)
            v_along = np.nan_to_num(np.einsum("nsk,k->ns", vel, table.along))
            # unit force per newton of normal force on each foot: normal - mu * sliding direction
            slide = np.tanh(v_along / friction_speed)                               # (n, 2)
            self.unit = table.normal[None, None, :] - self.mu * slide[:, :, None] * table.along[None, None, :]

    def run_id(self, grf, own: bool = False):
        """(tau, residual about the root origin, root origin, residual about the world origin), and with ``own``
        the joint moments (``inverse_dynamics`` module doc) as a fifth element."""
        loads = build_loads(self.model, self.n, grf, self.body_loads)
        tau, resid, origin, *joint = rnea_with_loads(self.model, self.pm, self.q, self.qd, self.qdd, loads,
                                                     self.root, own=own)
        return (tau, shift_moment(resid, origin), origin, resid, *joint)

    def loads(self, force: np.ndarray, moment: np.ndarray) -> dict[str, FootLoad]:
        """force, moment (n, 2, 3) -> per-side FootLoads at the met2 heads (zero outside contact)."""
        out = {}
        for s, side in enumerate(SIDES):
            on = self.contact[:, s][:, None]
            point = np.where(np.isfinite(self.met2[:, s]), self.met2[:, s], 0.0)
            out[side] = FootLoad(force=np.where(on, force[:, s], 0.0), point=point,
                                 moment=np.where(on, moment[:, s], 0.0))
        return out


def _iterate(pb: _Problem, tol: float, max_iter: int):
    n = pb.n
    force = np.zeros((n, 2, 3))
    moment = np.zeros((n, 2, 3))
    normal = np.zeros((n, 2))
    history = []
    it = 0
    converged = False
    while True:
        grf = pb.loads(force, moment)
        tau, about, origin, _ = pb.run_id(grf)
        r = np.nan_to_num(about[pb.any])
        if pb.table is None:
            err = float(np.mean(np.sqrt(np.mean(r ** 2, axis=0)))) if r.size else 0.0
        else:
            rn = r[:, :3] @ pb.table.normal
            err = float(np.sqrt(np.mean(rn ** 2))) if rn.size else 0.0
        history.append(err)
        if err < tol:
            converged = True
            break
        if it >= max_iter:
            break
        it += 1
        R = np.nan_to_num(about)
        if pb.table is None:   # add the residual, shared between the feet on the table
            force += pb.share[:, :, None] * R[:, None, :3]
            moment += pb.share[:, :, None] * R[:, None, 3:]
        else:                  # only the normal component is iterated; friction follows it
            normal += pb.share * (R[:, :3] @ pb.table.normal)[:, None]
            force = normal[:, :, None] * pb.unit
    return force, moment, it, converged, history, (tau, about, origin)


def _lstsq(pb: _Problem):
    """Solve K B x = K R0 for all frames in one least-squares system (x: total force+moment, or normal)."""
    n = pb.n
    grf0 = pb.loads(np.zeros((n, 2, 3)), np.zeros((n, 2, 3)))
    _, about0, origin, _ = pb.run_id(grf0)
    R0 = np.nan_to_num(about0)
    arm = np.nan_to_num(pb.met2) - np.nan_to_num(origin)[:, None, :]              # (n, 2, 3) foot - pelvis
    idx = np.flatnonzero(pb.any)
    if pb.table is None:
        # x_k = (F, M) totals; foot s gets share*F at its met2 head and share*M: B = [[I, 0], [S, I]]
        S = skew(np.einsum("ns,nsk->nk", pb.share, arm))
        B = np.zeros((n, 6, 6))
        B[:, :3, :3] = np.eye(3)
        B[:, 3:, :3] = S
        B[:, 3:, 3:] = np.eye(3)
        K = np.broadcast_to(np.eye(6), (n, 6, 6))
        nx = 6
    else:
        # x_k = N total; foot s gets share*N*unit_s: B = [sum share*unit ; sum share*arm x unit]; K = normal row
        u = np.einsum("ns,nsk->nk", pb.share, pb.unit)
        mom = np.einsum("ns,nsk->nk", pb.share, np.cross(arm, pb.unit))
        B = np.concatenate([u, mom], axis=1)[:, :, None]
        K = np.broadcast_to(np.concatenate([pb.table.normal, np.zeros(3)])[None, None, :], (n, 1, 6))
        nx = 1
    A = np.einsum("nij,njk->nik", K, B)[idx]
    b = np.einsum("nij,nj->ni", K, R0)[idx]
    x = np.zeros((n, nx))
    if idx.size:   # the system is block-diagonal (frames independent): batched pseudo-inverse, one step
        x[idx] = np.einsum("nij,nj->ni", np.linalg.pinv(A), b)
    if pb.table is None:
        force = pb.share[:, :, None] * x[:, None, :3]
        moment = pb.share[:, :, None] * x[:, None, 3:]
    else:
        force = (pb.share * x[:, :1])[:, :, None] * pb.unit
        moment = np.zeros((n, 2, 3))
    return force, moment


COP_RANGE = (-1.2, 1.2)   # m from the 2nd metatarsal head along the table: about the ski's length either side
COP_MIN_NORMAL = 50.0     # N: below it (the last instants of contact) the CoP is not moved


def _centre_of_pressure(pb: _Problem, grf: dict[str, FootLoad], about: np.ndarray, cop_range, min_normal
                        ) -> dict[str, FootLoad]:
    """The feet's forces moved along the table by d = M_pitch / N (same d for both feet, within ``cop_range``)
    so that the pitch residual ``about`` (n, 6) leaves vanishes; N the total normal force."""
    tb = pb.table
    normal = sum(np.nan_to_num(g.force) for g in grf.values()) @ tb.normal                   # (n,)
    pitch = np.nan_to_num(about[:, 3:]) @ np.cross(tb.along, tb.normal)                       # (n,)
    with np.errstate(divide="ignore", invalid="ignore"):
        d = np.where(normal > min_normal, pitch / normal, 0.0)
    d = np.clip(np.nan_to_num(d), *cop_range)
    return {side: FootLoad(g.force, g.point + np.where(pb.contact[:, s], d, 0.0)[:, None] * tb.along[None, :],
                           g.moment) for s, (side, g) in enumerate(grf.items())}


def estimate_grf(model, q, qd, qdd, time, method: str = "iterative", table: TableFrame | None = None,
                 mu: float = 0.018, contact=None, body_loads=None, gravity=None, tol: float = 1e-3,
                 max_iter: int = 50, friction_speed: float = 0.1, cop: str | None = None,
                 cop_range: tuple[float, float] = COP_RANGE, cop_min_normal: float = COP_MIN_NORMAL
                 ) -> GRFEstimate:
    """GRF per foot from kinematics alone.

    q, qd, qdd: (n, nq) rad/m (+ rates), model coordinate order; time (n,) s.
    method: 'iterative' (the study) or 'lstsq' (one-step solve of the same balance).
    table: None = free variant (force and free moment iterated); a TableFrame = the table variant (normal
    force iterated, friction mu*N along the table, no lateral force or moment); its gravity is used.
    contact: (n, 2) bool (right, left), (n,) bool, or None = ``detect_contact`` from the kinematics.
    body_loads: known loads (e.g. aerodynamic BodyPartLoads) included in the balance.
    gravity: (3,) m/s^2 world axes; default table.gravity, else the model's.
    cop: table variant only: 'balance' (default) moves the force along the table to the centre of pressure
    that balances the pitch moment, 'met2' keeps it at the 2nd metatarsal heads (module doc).
    """
    if method not in ("iterative", "lstsq"):
        raise InputError(f"unknown GRF estimation method {method!r} (expected 'iterative' or 'lstsq')")
    cop = cop or ("balance" if table is not None else "met2")
    if cop not in ("balance", "met2") or (cop == "balance" and table is None):
        raise InputError(f"cop must be 'balance' (table variant only) or 'met2', got {cop!r}")
    q, qd, qdd = _check_arrays(model, q, qd, qdd)
    time = np.asarray(time, dtype=float)
    if time.shape != (q.shape[0],):
        raise InputError(f"time has shape {time.shape}, expected ({q.shape[0]},)")
    if gravity is None and table is not None:
        gravity = table.gravity
    c = detect_contact(model, q, time, table) if contact is None else _contact_array(contact, q.shape[0])
    pb = _Problem(model, q, qd, qdd, time, table, mu, c, body_loads, gravity, friction_speed)
    if method == "iterative":
        force, moment, it, conv, hist, (tau, about, origin) = _iterate(pb, tol, max_iter)
    else:
        force, moment = _lstsq(pb)
        it, conv, hist = 0, True, []
    grf = pb.loads(force, moment)
    if cop == "balance":   # the iteration's last pass already ran with this grf; the one-step solve has not
        if method == "lstsq":
            _, about, _, _ = pb.run_id(grf)
        grf = _centre_of_pressure(pb, grf, about, cop_range, cop_min_normal)
    tau, about, origin, _, joint = pb.run_id(grf, own=True)   # the final pass, with the joint moments
    resid_origin = shift_moment(about, -origin)      # back to about the world origin
    idr = _result(model, tau, resid_origin, origin, pb.root, joint)
    rms = {}
    on = pb.any & np.isfinite(about).all(axis=1)
    for k, lab in enumerate(("Fx", "Fy", "Fz", "Mx", "My", "Mz")):
        rms[lab] = float(np.sqrt(np.mean(about[on, k] ** 2))) if on.any() else float("nan")
    return GRFEstimate(grf=grf, id_result=idr, iterations=it, residual_rms=rms, contact=pb.contact,
                       method=method, variant="free" if table is None else "table", converged=conv,
                       history=hist)
