"""Inverse dynamics with external loads (Pinocchio RNEA with ``fext``).

``inverse_dynamics(model, q, qd, qdd, grf, body_loads, gravity)`` returns the generalised force of every
coordinate (named as OpenSim's ID tool names them: ``knee_angle_r_moment``, ``pelvis_ty_force``), the same
divided by body mass, the joint moments, and the pelvis residual wrench (the force and moment the 6-DoF root
would have to supply; zero for dynamically consistent kinematics and loads), in world axes about the pelvis
origin.

Generalised force vs joint moment: a coordinate that drives other joints through coupler constraints (the
Beaucage-Gauvreau lumbar spine: L5_S1_Flex_Ext moves L4-L5 ... L1-T12 and the abdomen with slopes up to 7.1; the
patella follows the knee) has a generalised force that sums the moments of all those joints (virtual work); that
is what muscles must balance (static optimisation). OpenSim's ID tool ignores constraints and reports each
coordinate's torque at its own joint; ``joint_moments`` is that (the L5-S1 moment itself; the lumbar
generalised force is 4-14x it at random poses under gravity, ~6x in a take-off push). Both agree for every
coordinate without couplers.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from takeoff.dynamics.external_loads import LoadSet, shift_moment
from takeoff.errors import InputError
from takeoff.results import BodyPartLoad, FootLoad, NamedArray

SIDE_ALIASES = {"right": "right", "r": "right", "left": "left", "l": "left"}


@dataclass
class IDResult:
    """Result of inverse dynamics over n frames.

    generalized_forces: N·m (rotational coordinates, ``<coord>_moment``) / N (translational, ``<coord>_force``).
    moments_per_kg: the same divided by body mass (N·m/kg, N/kg).
    joint_moments: each coordinate's torque (force) at its own joint, as OpenSim's ID tool reports it (coupler
    constraints ignored; module doc); the same names; None = same as generalized_forces.
    pelvis_residual_force / pelvis_residual_moment: (n, 3) N / N·m, world axes, moment about
    ``residual_point`` (n, 3) m (the pelvis origin). residual_rms: RMS over frames of each (6 figures).
    """

    generalized_forces: NamedArray
    moments_per_kg: NamedArray
    pelvis_residual_force: np.ndarray
    pelvis_residual_moment: np.ndarray
    residual_point: np.ndarray
    residual_point_name: str = "pelvis origin"
    joint_moments: NamedArray | None = None

    def __post_init__(self):
        if self.joint_moments is None:
            self.joint_moments = self.generalized_forces

    @property
    def residual_rms(self) -> dict[str, float]:
        out = {}
        for label, arr in (("F", self.pelvis_residual_force), ("M", self.pelvis_residual_moment)):
            for k, ax in enumerate("xyz"):
                col = arr[:, k]
                col = col[np.isfinite(col)]
                out[f"{label}{ax}"] = float(np.sqrt(np.mean(col ** 2))) if col.size else float("nan")
        return out


def generalized_force_names(model) -> tuple[str, ...]:
    """OpenSim ID column names for ``model.coordinate_names``: ``_moment`` (rotational) or ``_force``."""
    types = getattr(model, "coordinate_types", None) or ("rotational",) * len(model.coordinate_names)
    return tuple(f"{c}_moment" if str(t).lower().startswith("rot") else f"{c}_force"
                 for c, t in zip(model.coordinate_names, types))


def foot_body(model, side: str) -> str:
    """The body carrying the GRF of ``side`` ('right'/'left'): the body of its 2nd-metatarsal contact point."""
    s = SIDE_ALIASES.get(side)
    contacts = getattr(model, "contacts", {}) or {}
    if s is None or s not in contacts or "met2" not in contacts[s]:
        raise InputError(f"GRF key {side!r} is neither a body of the model nor a side with a 'met2' contact "
                         f"(model contacts: {sorted(contacts)})")
    return contacts[s]["met2"][0]


def root_body(model) -> str:
    """The body whose origin the residuals are expressed about: 'pelvis' or the first body."""
    return "pelvis" if "pelvis" in model.body_names else model.body_names[0]


def build_loads(model, n: int, grf: dict | None, body_loads: list | None) -> LoadSet:
    """All external loads of a trial as a LoadSet. ``grf`` keys: 'right'/'left' (foot body from the model's
    contacts) or a body name; values FootLoad (force, point, free moment; world frame)."""
    loads = LoadSet(model, n)
    for key, fl in (grf or {}).items():
        body = key if key in model.body_names else foot_body(model, key)
        loads.add(body, fl.force, fl.point, fl.moment, what=f"GRF {key!r}")
    for bl in body_loads or ():
        loads.add(bl.body, bl.force, bl.point, bl.moment, what=f"load on {bl.body!r}")
    return loads


def _check_arrays(model, q, qd, qdd) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    nq = model.pin_model.nq
    arrs = []
    for name, a in (("q", q), ("qd", qd), ("qdd", qdd)):
        a = np.atleast_2d(np.asarray(a, dtype=float))
        if a.ndim != 2 or a.shape[1] != nq:
            raise InputError(f"{name} has shape {a.shape}, expected (n_frames, {nq}) for the model's "
                             f"{nq} coordinates ({', '.join(model.coordinate_names[:4])}, ...)")
        arrs.append(a)
    if not (arrs[0].shape == arrs[1].shape == arrs[2].shape):
        raise InputError(f"q, qd, qdd frame counts differ: {arrs[0].shape[0]}, {arrs[1].shape[0]}, "
                         f"{arrs[2].shape[0]}")
    return arrs[0], arrs[1], arrs[2]


def model_with_gravity(model, gravity) -> "pin.Model":
    """A copy of the model's Pinocchio skeleton with ``gravity`` (3,) m/s^2 (world axes); the model itself is
    left unchanged (immutable)."""
    pm = model.pin_model.copy()
    g = np.asarray(getattr(model, "gravity", (0.0, -9.80665, 0.0)) if gravity is None else gravity, dtype=float)
    pm.gravity = pin.Motion(g.reshape(3), np.zeros(3))
    return pm


def rnea_with_loads(model, pm, q, qd, qdd, loads: LoadSet, root: str, own: bool = False):
    """RNEA frame by frame. Returns tau (n, nv), residual world wrench about the world origin (n, 6),
    root-body origin (n, 3), and with ``own`` also the joint moments (n, nv) (each coordinate's torque at its own
    joint, module doc). NaN frames stay NaN."""
    data = pm.createData()
    n = q.shape[0]
    tau = np.full((n, pm.nv), np.nan)
    resid = np.full((n, 6), np.nan)
    origin = np.full((n, 3), np.nan)
    joint = np.full((n, pm.nv), np.nan) if own else None
    jids, ci, scale, S = model.own_joint_axes if own else ((),) * 4
    root_fid = model.body_frame_id(root)
    top = [j for j in range(1, pm.njoints) if pm.parents[j] == 0]
    for k in range(n):
        if not (np.isfinite(q[k]).all() and np.isfinite(qd[k]).all() and np.isfinite(qdd[k]).all()):
            continue
        pin.forwardKinematics(pm, data, q[k])
        fext = loads.fext(data, k)
        tau[k] = pin.rnea(pm, data, q[k], qd[k], qdd[k], fext)
        if own:   # tau_i = sum over the own joint's axes of scale * S^T f (f: joint frame)
            f = np.array([data.f[int(j)].vector for j in jids])
            joint[k] = np.bincount(ci, weights=scale * np.einsum("mk,mk->m", S, f), minlength=pm.nv)
        w = np.zeros(6)
        for j in top:  # what the world must supply through the root joint(s): the residual wrench
            f = data.oMi[j].act(data.f[j])
            w += np.concatenate([f.linear, f.angular])
        resid[k] = w
        pin.updateFramePlacement(pm, data, root_fid)
        origin[k] = data.oMf[root_fid].translation
    return (tau, resid, origin, joint) if own else (tau, resid, origin)


def inverse_dynamics(model, q, qd, qdd, grf: dict[str, FootLoad] | None = None,
                     body_loads: list[BodyPartLoad] | None = None, gravity=None) -> IDResult:
    """Inverse dynamics of ``model`` along q, qd, qdd (n, nq) (rad, m and their rates, coordinate order).

    grf: 'right'/'left' (or body name) -> FootLoad, world frame (N, m, N·m free moment); NaN = no load.
    body_loads: e.g. aerodynamic BodyPartLoads (force at point + moment about it, world frame).
    gravity: (3,) m/s^2 in world axes (e.g. ``TableFrame.gravity``); None = the model's.
    """
    q, qd, qdd = _check_arrays(model, q, qd, qdd)
    pm = model_with_gravity(model, gravity)
    loads = build_loads(model, q.shape[0], grf, body_loads)
    root = root_body(model)
    tau, resid, origin, joint = rnea_with_loads(model, pm, q, qd, qdd, loads, root, own=True)
    return _result(model, tau, resid, origin, root, joint)


def _result(model, tau, resid_origin, origin, root, joint=None) -> IDResult:
    names = generalized_force_names(model)
    units = tuple("N·m" if n.endswith("_moment") else "N" for n in names)
    about = shift_moment(resid_origin, origin)
    mass = float(model.mass)
    return IDResult(
        generalized_forces=NamedArray(names, tau, units),
        moments_per_kg=NamedArray(names, tau / mass, tuple(u + "/kg" for u in units)),
        pelvis_residual_force=about[:, :3], pelvis_residual_moment=about[:, 3:],
        residual_point=origin, residual_point_name=f"{root} origin",
        joint_moments=None if joint is None else NamedArray(names, joint, units),
    )
