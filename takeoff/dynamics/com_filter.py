"""Centre-of-mass consistent kinematics for GRF estimation: the whole-body CoM trajectory is filtered on its
own (its cutoff from Winter's residual analysis by default), and the root translations are shifted so that the
model's CoM follows that trajectory exactly; joint angles are untouched.

Why: the GRF from kinematics alone is m (a_CoM - g) (minus known loads). The CoM of low-passed joint angles is
not the low-passed CoM: during the landing impact the joint angles change fast and their filtered values move
the CoM in ways the real body did not (on the drop jump, 12 Hz joint-angle filtering gives ~22 % BW vertical
RMSE, filtering the CoM itself at the same cutoff ~16 %). Shifting only the root translations keeps the
inverse dynamics consistent: the pelvis residual, hence the estimated GRF, is m (a_CoM_filtered - g) exactly,
and the joint moments follow from that GRF.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from takeoff.errors import InputError, ModelError


@dataclass
class ComFilterInfo:
    """cutoff_hz: per world axis (x, y, z); shift: (n, 3) m, the root translation added (RMS in info)."""

    cutoff_hz: tuple[float, float, float]
    shift: np.ndarray

    @property
    def shift_rms_m(self) -> float:
        return float(np.sqrt(np.nanmean(np.sum(self.shift ** 2, axis=1))))


def root_translation_indices(model) -> list[int]:
    """q indices of the three root translations (prismatic joints chained from the world, before any
    rotation), as OpenSim's ground_pelvis has them. ModelError if the model has no such root."""
    pm = model.pin_model
    out, parent = [], 0
    for j in range(1, pm.njoints):
        if pm.parents[j] != parent or "Prismatic" not in pm.joints[j].shortname() and \
                not pm.joints[j].shortname().startswith("JointModelP"):
            break
        out.append(pm.joints[j].idx_q)
        parent = j
        if len(out) == 3:
            break
    if len(out) != 3:
        raise ModelError("the model's root does not start with three translations from the world; CoM-consistent "
                         "kinematics need them", getattr(model, "path", None))
    return out


def com_trajectory(model, q, qd=None, qdd=None):
    """CoM position (n, 3) m (and velocity, acceleration if qd/qdd given), world frame."""
    pm = model.pin_model
    data = pm.createData()
    n = q.shape[0]
    c = np.full((n, 3), np.nan)
    v = np.full((n, 3), np.nan)
    a = np.full((n, 3), np.nan)
    for k in range(n):
        if not np.isfinite(q[k]).all():
            continue
        if qd is None:
            c[k] = pin.centerOfMass(pm, data, q[k])
        else:
            pin.centerOfMass(pm, data, q[k], qd[k], qdd[k])
            c[k], v[k], a[k] = data.com[0], data.vcom[0], data.acom[0]
    return c, v, a


def _knee_joints(model) -> list[int]:
    """Pinocchio ids of the joints that move each leg's (right, left) knee coordinate (a coordinate named
    'knee...'), found by walking up from the foot's GRF body. ModelError if a leg has none above its foot."""
    from takeoff.dynamics.inverse_dynamics import foot_body

    pm = model.pin_model
    out: list[int] = []
    for side in ("right", "left"):
        body = foot_body(model, side)
        j = int(pm.frames[model.body_frame_id(body)].parentJoint)
        while j > 0:
            jm = pm.joints[j]
            if any(model.coordinate_names[i].startswith("knee") for i in range(jm.idx_q, jm.idx_q + jm.nq)):
                break
            j = pm.parents[j]
        if j <= 0:
            raise ModelError(f"no joint with a knee coordinate ('knee...') above the {side} foot body {body!r}; "
                             "the distal (shank and foot) CoM needs one", getattr(model, "path", None))
        out.append(j)
    return out


def shank_and_foot_joints(model) -> list[int]:
    """Pinocchio joint ids of both legs' shank and foot: the subtree of each leg's knee joint (``_knee_joints``).
    ModelError if a leg has no knee joint above its foot."""
    pm = model.pin_model
    return [int(k) for j in _knee_joints(model) for k in pm.subtrees[j]]


def thigh_knee_shares(model) -> list[tuple[int, float]]:
    """Per leg (right, left): (shank body frame id, m_thigh * lam). The shank body is the first body at or below
    the knee joint that carries mass (an OpenSim knee imported as a chain of coupled joints has its tibia at the
    end of that chain); its frame's origin is the knee centre (OpenSim's tibia origin). The thigh is the bodies
    from the leg's hip joint (the topmost joint above the knee whose parent does not carry the other leg) down
    to, not including, the knee joint; m_thigh their mass (kg); lam the position of their CoM along the hip-knee
    line in the neutral pose (0 at the hip joint centre, 1 at the knee centre; 0.42 in the Rajagopal and Lai
    models). The thigh's CoM moves as (1 - lam) hip + lam knee, plus its small offset from that line.
    ModelError if a leg has no knee, no hip joint or no massive body below its knee."""
    pm = model.pin_model
    data = pm.createData()
    knees = _knee_joints(model)
    pin.framesForwardKinematics(pm, data, pin.neutral(pm))
    out = []
    for jk, other in zip(knees, knees[::-1]):
        jh = jk
        while pm.parents[jh] > 0 and other not in pm.subtrees[pm.parents[jh]]:
            jh = pm.parents[jh]
        js = jk
        while pm.inertias[js].mass <= 0 and len(pm.subtrees[js]) > 1:
            js = pm.subtrees[js][1]                  # the next joint down the chain
        below = set(pm.subtrees[jk])
        thigh = [j for j in pm.subtrees[jh] if j not in below]
        mass = sum(pm.inertias[j].mass for j in thigh)
        if jh == jk or mass <= 0 or pm.inertias[js].mass <= 0:
            raise ModelError("no hip joint with a thigh, or no shank body, at a knee joint; the thigh's share of "
                             "the knee's motion needs both", getattr(model, "path", None))
        frame = next((i for i, f in enumerate(pm.frames) if f.type == pin.FrameType.BODY and f.parentJoint == js),
                     None)
        if frame is None:
            raise ModelError(f"no body frame on the shank joint {pm.names[js]!r}", getattr(model, "path", None))
        c = sum(pm.inertias[j].mass * data.oMi[j].act(pm.inertias[j].lever) for j in thigh) / mass
        h, k = data.oMi[jh].translation, data.oMf[frame].translation
        lam = float(np.dot(c - h, k - h) / np.dot(k - h, k - h))
        out.append((int(frame), float(mass * lam)))
    return out


def frame_origins(model, q, frames) -> np.ndarray:
    """World positions (n, len(frames), 3) m of the origins of the pinocchio frames ``frames`` (ids) at each
    frame of q (NaN where q is not finite)."""
    pm = model.pin_model
    data = pm.createData()
    out = np.full((q.shape[0], len(frames), 3), np.nan)
    for k in range(q.shape[0]):
        if np.isfinite(q[k]).all():
            pin.forwardKinematics(pm, data, q[k])
            out[k] = [pin.updateFramePlacement(pm, data, f).translation for f in frames]
    return out


def bodies_com(model, q, joints) -> tuple[np.ndarray, float]:
    """CoM (n, 3) m of the bodies of ``joints`` (pinocchio joint ids) at each frame of q, and their mass kg."""
    pm = model.pin_model
    data = pm.createData()
    masses = np.array([pm.inertias[j].mass for j in joints])
    levers = [pm.inertias[j].lever for j in joints]
    c = np.full((q.shape[0], 3), np.nan)
    for k in range(q.shape[0]):
        if np.isfinite(q[k]).all():
            pin.forwardKinematics(pm, data, q[k])
            c[k] = sum(m * data.oMi[j].act(lv) for j, m, lv in zip(joints, masses, levers)) / masses.sum()
    return c, float(masses.sum())


def _central_acceleration(x, time):
    """d2x/dt2 (n,) of the samples x (n,) on a uniform time (n,) s by the 3-point central difference (the end
    frames copy their neighbour's): the most local estimate, so a kink (touchdown) stays within one frame either
    side, where an interpolating spline through it rings over several."""
    dt = float(np.mean(np.diff(time)))
    a = np.full_like(x, np.nan)
    a[1:-1] = (x[2:] - 2 * x[1:-1] + x[:-2]) / dt ** 2
    a[0], a[-1] = a[1], a[-2]
    return a


def _contact_frames(contact, n: int, what: str) -> np.ndarray:
    """(n,) bool: the frames in which a foot is on the ground, from ``contact`` (n,) or (n, 2) bool; InputError
    naming ``what`` (the option that needs them) if it is missing or of another length."""
    if contact is None:
        raise InputError(f"{what} needs the contact frames (contact=...)")
    on = np.asarray(contact, dtype=bool)
    on = on.any(axis=1) if on.ndim == 2 else on
    if on.shape != (n,):
        raise InputError(f"contact has {on.shape[0]} frames, the motion {n}")
    return on


def true_runs(mask) -> list[tuple[int, int]]:
    """(first, last) frame index of each run of True in ``mask`` (n,) bool, in order (contact runs, flights)."""
    edges = np.flatnonzero(np.diff(np.r_[0, np.asarray(mask, dtype=bool).astype(int), 0]))
    return [(int(a), int(b) - 1) for a, b in zip(edges[::2], edges[1::2])]


def _with_distal_impact(model, q_distal, contact, q_raw, time, cut, target):
    """``target`` (per axis: CoM position, velocity, acceleration, each (n,)) with the content above ``cut`` (Hz
    per axis) of the shanks, the feet and the thighs' knee shares added to the acceleration in contact frames
    (com_consistent_kinematics)."""
    from takeoff.kinematics.filtering import derivatives

    q_distal = np.asarray(q_distal, dtype=float)
    if q_distal.shape != q_raw.shape:
        raise InputError(f"q_distal shape {q_distal.shape} differs from q {q_raw.shape}")
    on = _contact_frames(contact, q_raw.shape[0], "q_distal")
    bad = np.flatnonzero(~np.isfinite(q_distal).all(axis=1) & np.isfinite(q_raw).all(axis=1))
    if bad.size:
        raise InputError(f"q_distal has {bad.size} frame(s) not solved (first at t = {time[bad[0]]:g} s); the "
                         "unfiltered shank and foot CoM needs every frame the motion has")
    c_d, m_d = bodies_com(model, q_distal, shank_and_foot_joints(model))
    knees, shares = zip(*thigh_knee_shares(model))
    # kg m: the shanks and feet, plus each thigh's share of its knee
    moment = m_d * c_d + np.einsum("l,nlk->nk", shares, frame_origins(model, q_distal, knees))
    out = []
    for k in range(3):
        high = _central_acceleration(moment[:, k], time) - derivatives(moment[:, k], time, cut[k])[2]
        out.append((target[k][0], target[k][1], target[k][2] + np.where(on, high / model.mass, 0.0)))
    return out


def upper_body_joints(model) -> list[int]:
    """Pinocchio joint ids of the upper body: the trunk, head and arms, i.e. the subtree of the lowest joint that
    moves a trunk-pitch coordinate (``lumbar_extension``; ``L5_S1_Flex_Ext`` in takeoff's own model, whose
    subtree holds the lumbar vertebrae too). ModelError if the model has none."""
    from takeoff.kinematics.trunk_first import trunk_pitch_coordinates

    pm = model.pin_model
    try:
        pitch = np.flatnonzero(trunk_pitch_coordinates(model))
    except ModelError:
        raise ModelError("the model has no trunk-pitch coordinate (lumbar_extension or L5_S1_Flex_Ext); the upper "
                         "body (the bodies above it) cannot be found", getattr(model, "path", None)) from None
    joints = [j for j in range(1, pm.njoints)
              if any(pm.joints[j].idx_q <= i < pm.joints[j].idx_q + pm.joints[j].nq for i in pitch)]
    top = min(joints, key=lambda j: len(pm.supports[j]))
    return [int(j) for j in pm.subtrees[top]]


def _with_slow_upper_body(model, q_raw, time, cut, cutoff_hz, target, axes=(0, 2), weight=1.0,
                          what="upper-body cutoff"):
    """``target`` (per axis: CoM position, velocity, acceleration, each (n,)) with the upper body's
    (``upper_body_joints``) share along ``axes`` (default x and z) low-passed at ``cutoff_hz`` instead of ``cut``
    (Hz per axis): weight (m_upper / m) (d(c_upper; cutoff_hz) - d(c_upper; cut)) added, d = takeoff's filtered
    derivatives, weight a number or (n,) (``push_weight``). The other axes are left as they are
    (com_consistent_kinematics). ``what`` names the cutoff in the range check's error."""
    from takeoff.kinematics.filtering import check_below_nyquist, derivatives, sample_rate

    check_below_nyquist(what, cutoff_hz, sample_rate(np.asarray(time, dtype=float)))
    c_u, m_u = bodies_com(model, q_raw, upper_body_joints(model))
    share = weight * m_u / model.mass
    out = list(target)
    for k in axes:
        slow, usual = derivatives(c_u[:, k], time, cutoff_hz), derivatives(c_u[:, k], time, cut[k])
        out[k] = tuple(t + share * (a - b) for t, a, b in zip(target[k], slow, usual))
    return out


PUSH_AFTER_TOUCHDOWN_S = 0.10   # the landing impact: the GRF's impact peak, and the upper body stopped with the legs
PUSH_BEFORE_LIFTOFF_S = 0.10    # the release: the unloading, in which the trunk's upward acceleration ends
PUSH_RAMP_S = 0.03              # raised-cosine ramps into and out of the push


def push_weight(time, contact, after_touchdown=PUSH_AFTER_TOUCHDOWN_S, before_liftoff=PUSH_BEFORE_LIFTOFF_S,
                ramp=PUSH_RAMP_S) -> np.ndarray:
    """(n,) weight in [0, 1] of the push within each run of contact frames (contact: (n,) bool, a foot on the
    ground; time (n,) s): 0 up to ``after_touchdown`` s after the run's first frame and from ``before_liftoff`` s
    before its last, 1 in between except for raised-cosine ramps of ``ramp`` s at both ends inside; 0 outside
    contact. A run shorter than after_touchdown + before_liftoff has no push."""
    time = np.asarray(time, dtype=float)
    on = np.asarray(contact, dtype=bool)
    w = np.zeros(time.shape)

    def rise(x):
        return np.where(x <= 0, 0.0, np.where(x >= ramp, 1.0, 0.5 - 0.5 * np.cos(np.pi * np.clip(x, 0, ramp) / ramp)))

    for k0, k1 in true_runs(on):
        t0, t1 = time[k0] + after_touchdown, time[k1] - before_liftoff
        inside = np.arange(k0, k1 + 1)
        w[inside] = rise(time[inside] - t0) * rise(t1 - time[inside])
    return w


def _cutoffs(c_raw, rate, cutoff):
    if cutoff is None or (isinstance(cutoff, str) and cutoff == "auto"):
        from takeoff.kinematics.filtering import residual_analysis

        return tuple(float(residual_analysis(c_raw[:, k], rate).cutoff) for k in range(3))
    arr = np.broadcast_to(np.asarray(cutoff, dtype=float), (3,))
    if not np.all(arr > 0):
        raise InputError(f"CoM cutoff must be positive (Hz), got {cutoff!r}")
    return tuple(float(x) for x in arr)


def com_consistent_kinematics(model, q_raw, q, qd, qdd, time, cutoff="auto", q_distal=None, contact=None,
                              upper_body_cutoff=None, upper_body_push_cutoff=None):
    """Shift the root translations of (q, qd, qdd) so that the model CoM follows the CoM of ``q_raw``
    low-passed at ``cutoff`` (Hz: a number, three numbers for x, y, z, or 'auto' = Winter's residual analysis
    per axis). q_raw: (n, nq) unfiltered (or lightly filtered) coordinates; q, qd, qdd: the filtered ones used
    for the joint angles. Returns (q, qd, qdd, ComFilterInfo) - new arrays, inputs unchanged.

    q_distal: (n, nq) coordinates from IK of the unfiltered lab markers, with contact: (n,) or (n, 2) bool, the
    frames a foot is on the ground. Given, the CoM acceleration gets back, in contact frames, what the low-pass
    took from the distal mass moment d(t) = m_distal c_distal + sum over legs of m_thigh lam p_knee (kg m):
    the shanks and feet (``shank_and_foot_joints``) and each thigh's share of its knee centre
    (``thigh_knee_shares``: the thigh's CoM moves as (1 - lam) hip + lam knee). That is (1 / m) (d'' - d''
    low-passed at the same cutoff), d'' of q_distal by central differences. The floor stops the feet and shanks
    within a frame or two at touchdown and their markers sit on bone, so that content is the impact, and the
    thigh's knee end stops with them; the other segments' markers (and the thigh's hip end, which moves with the
    pelvis) sit on soft tissue that rings after it. In the air the whole body's CoM acceleration is gravity, so
    the distal content there is cancelled by the rest of the body and is left out. Positions and velocities stay
    those of the low-passed CoM (the root translations' velocity does not enter the dynamics). Measured on the
    drop jump (benchmarks/bench_grf_dropjump.py), takeoff's IK of the markers: vertical GRF RMSE over the
    landing impact 30 -> 20 % BW, whole contact 13.5 -> 10.6 % (11.0 % with the shanks and feet alone),
    anterior-posterior 10.7 -> 10.4 %; on OpenSim's IK of the same markers worse (17.1 -> 19.1 %). Hence an
    option, not the default. Meant for lab markers: the noise of video keypoints would pass into the GRF
    unfiltered.

    upper_body_cutoff: Hz, or None. Given, the upper body's (trunk, head and arms: ``upper_body_joints``) share of
    the CoM along x and z (the table plane; horizontal on level ground) is low-passed at this cutoff instead; the
    normal axis y, hence the normal force, is unchanged. On lab drop jumps the anterior-posterior GRF error is
    almost all in that share: above 1 Hz it correlates with the error at r = 0.76-0.95 on the six jumps of the
    first subject (regression slope -0.8 to -1.3: the plates show next to none of it); low-passing the trunk's
    motion relative to the lumbar joint instead makes the vertical worse and X at best 0.8 points better. At
    1 Hz (chosen on DJ1 from 0.5-4 Hz) X goes 11.0 -> 6.0 % BW and Z 5.4 -> 3.3 % there, and on ten other jumps
    of three subjects X 14.9 -> 9.3 % (seven jumps of two subjects) and 16.1 -> 12.6 % (three of a third), lower
    on nine of the ten, Z lower on all ten (benchmarks/bench_grf_dropjump*.py). Meant for lab markers; which
    artefact it is (thorax skin, shoulder blades, the arms' soft tissue, the model's mass distribution) the data
    cannot tell apart. What the upper body's horizontal motion really does above the cutoff is lost.

    upper_body_push_cutoff: Hz, or None; needs ``contact``. Given, the upper body's share of the CoM along the
    normal axis y is low-passed at this cutoff instead, weighted by ``push_weight`` of the contact frames: in each
    contact's push, from 100 ms after its first frame to 100 ms before its last (30 ms ramps inside), not at the
    landing impact (the upper body stops with the legs, fast) or the release (the unloading, in which the trunk's
    upward acceleration ends). Positions and velocities get the same weighted share, so at the ramps the three are
    consistent only to within it. On lab drop jumps the trunk's skin markers (C7, the sternum) ring for the whole
    push after the landing, at about 8 Hz, while the plates' push is smooth; over the whole trial the same low-pass
    costs the impact (see upper_body_cutoff above for the horizontal axes). At 4 Hz (chosen on DJ1 from 3 / 4 / 5 /
    6 / 8 Hz with the windows set beforehand) the vertical GRF RMSE goes 8.9 -> 8.2 % BW on DJ1 (push 6.0 -> 4.5)
    and lower on all ten other jumps of three subjects: 12.2 -> 11.3 % on seven of two subjects, 20.8 -> 19.0 % on
    three of a third (benchmarks/bench_grf_dropjump*.py). Meant for lab markers; what the upper body's vertical
    motion really does above the cutoff in the push is lost."""
    from takeoff.kinematics.filtering import derivatives, sample_rate

    q_raw = np.asarray(q_raw, dtype=float)
    if q_raw.shape != np.shape(q):
        raise InputError(f"q_raw shape {q_raw.shape} differs from q {np.shape(q)}")
    idx = root_translation_indices(model)
    c_raw, _, _ = com_trajectory(model, q_raw)
    rate = sample_rate(np.asarray(time, dtype=float))
    cut = _cutoffs(c_raw, rate, cutoff)
    target = [derivatives(c_raw[:, k], time, cut[k]) for k in range(3)]
    if upper_body_cutoff is not None:
        target = _with_slow_upper_body(model, q_raw, time, cut, float(upper_body_cutoff), target)
    if upper_body_push_cutoff is not None:
        w = push_weight(time, _contact_frames(contact, q_raw.shape[0], "upper_body_push_cutoff"))
        target = _with_slow_upper_body(model, q_raw, time, cut, float(upper_body_push_cutoff), target, axes=(1,),
                                       weight=w, what="upper-body push cutoff")
    if q_distal is not None:
        target = _with_distal_impact(model, q_distal, contact, q_raw, time, cut, target)
    c_f = np.stack([t[0] for t in target], axis=1)
    v_f = np.stack([t[1] for t in target], axis=1)
    a_f = np.stack([t[2] for t in target], axis=1)
    q, qd, qdd = (np.array(x, dtype=float, copy=True) for x in (q, qd, qdd))
    c_q, v_q, a_q = com_trajectory(model, q, qd, qdd)
    # d CoM / d (root translations): constant (translations come first); identity for world-aligned axes
    pm, data = model.pin_model, model.pin_model.createData()
    k0 = int(np.flatnonzero(np.isfinite(q).all(axis=1))[0])
    J = pin.jacobianCenterOfMass(pm, data, q[k0])[:, idx]
    Jinv = np.linalg.inv(J)
    shift = (c_f - c_q) @ Jinv.T
    q[:, idx] += shift
    qd[:, idx] += (v_f - v_q) @ Jinv.T
    qdd[:, idx] += (a_f - a_q) @ Jinv.T
    return q, qd, qdd, ComFilterInfo(cutoff_hz=cut, shift=shift)
