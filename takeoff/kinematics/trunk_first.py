"""Trunk-first inverse kinematics for lab markers: the arms are fitted after the rest of the body, so that
their markers do not move the trunk.

Why: the model's shoulder is a ball joint fixed in a rigid torso, but the real one rides on the shoulder blade,
which moves several centimetres as the arms swing. In a whole-body fit the elbow and wrist markers pull the
model's torso (and through it the pelvis) after it, and markers on the acromion (a point of the shoulder blade,
placed on the model's torso) do the same directly. In a drop jump with an arm swing this moves the whole-body
CoM a few millimetres with the arms, which the GRF from kinematics, m (a_CoM - g), turns into a force of up to
0.15 BW (measured on ``../shared/data/dropjump_subject4/DJ1.trc``: its C7-acromion distances vary by 91 mm over
the trial, C7-sternum by 8 mm).

Pass 1 fits every coordinate but the arms' to the markers that are neither on an arm nor listed as shoulder-
blade markers; pass 2 fits the arms' coordinates alone to all the markers, with the rest held. Each frame starts
from the whole-body solution. The arms are the subtrees of the joints that move a coordinate named ``arm_flex...``
(OpenSim's gait and Rajagopal models).

Optionally (``pitch_crossover_hz``), between the passes, the trunk's pitch (``trunk_pitch_coordinates``:
``lumbar_extension`` in OpenSim's models) is complementary-filtered: its band below the crossover from pass 1,
its band above from the whole-body fit. The trunk's own markers left in pass 1 (C7, sternum) sit on skin that
rings after a landing impact (measured on the drop jumps: their vertical accelerations swing +-25-50 m/s^2 at
about 8 Hz in the push, the acromions' stay within +-7 m/s^2), while the acromions, in the whole-body fit, ride
on bone; the shoulder blade's travel that made them unfit for the trunk is slow (the arm swing). Only the
pitch: the lateral bending and axial rotation of the whole-body fit carry the arms' pull sideways (the lateral
GRF error rose by a quarter when they were blended too).
"""
from __future__ import annotations

from dataclasses import replace

import numpy as np

from takeoff.errors import InputError, ModelError
from takeoff.kinematics.ik import IKResult, ik_problem, noise_metric, solution_figures
from takeoff.kinematics.solver import IKSolver


def arm_coordinates(model) -> np.ndarray:
    """(nq,) bool: the coordinates of the subtree of each joint that moves a coordinate named 'arm_flex...'.
    ModelError if the model has no such coordinate."""
    pm = model.pin_model
    names = list(model.coordinate_names)
    out = np.zeros(len(names), dtype=bool)
    roots = [j for j in range(1, pm.njoints)
             if any(names[i].startswith("arm_flex") for i in range(pm.joints[j].idx_q,
                                                                   pm.joints[j].idx_q + pm.joints[j].nq))]
    if not roots:
        raise ModelError("the model has no coordinate named 'arm_flex...'; the arms cannot be fitted after the "
                         "trunk", getattr(model, "path", None))
    for r in roots:
        for j in pm.subtrees[r]:
            out[pm.joints[j].idx_q:pm.joints[j].idx_q + pm.joints[j].nq] = True
    return out


TRUNK_PITCH_NAMES = ("lumbar_extension", "L5_S1_Flex_Ext")   # OpenSim's gait/Rajagopal/Lai models; takeoff's


def trunk_pitch_coordinates(model) -> np.ndarray:
    """(nq,) bool: the trunk's pitch, the coordinates whose names start with one of ``TRUNK_PITCH_NAMES``.
    ModelError if the model has none."""
    out = np.array([n.startswith(TRUNK_PITCH_NAMES) for n in model.coordinate_names])
    if not out.any():
        raise ModelError(f"the model has no trunk-pitch coordinate (a name starting {' or '.join(TRUNK_PITCH_NAMES)}"
                         "); the trunk's pitch cannot be blended", getattr(model, "path", None))
    return out


def check_pitch_crossover(crossover_hz: float, rate: float) -> None:
    """InputError unless 0 < crossover_hz < rate / 2 (Hz)."""
    from takeoff.kinematics.filtering import check_below_nyquist

    check_below_nyquist("trunk-pitch crossover", crossover_hz, rate)


def blend_trunk_pitch(model, q_trunk: np.ndarray, q_whole: np.ndarray, rate: float, crossover_hz: float
                      ) -> np.ndarray:
    """q_trunk (n, nq) with its trunk-pitch coordinates (``trunk_pitch_coordinates``) replaced by
    lowpass(q_trunk) + q_whole - lowpass(q_whole), both zero-lag 4th-order Butterworth at ``crossover_hz``
    (rad; rate Hz). The other coordinates are q_trunk's. NaN frames split the series (``lowpass``)."""
    check_pitch_crossover(crossover_hz, rate)
    from takeoff.kinematics.filtering import lowpass

    cols = trunk_pitch_coordinates(model)
    out = np.array(q_trunk, dtype=float, copy=True)
    qw = np.asarray(q_whole, dtype=float)[:, cols]
    out[:, cols] = lowpass(out[:, cols], rate, crossover_hz) + qw - lowpass(qw, rate, crossover_hz)
    return out


def refit_arms_after_trunk(model, result: IKResult, points: np.ndarray, names, weights: np.ndarray | None = None,
                           shoulder_blade_markers=(), bounds: bool = True, skeleton: str | None = None,
                           min_points: int = 4, max_iter: int = 100, noise_cov: np.ndarray | None = None,
                           pitch_crossover_hz: float | None = None, rate: float | None = None) -> IKResult:
    """``result`` (a whole-body ``inverse_kinematics`` of ``points`` (n, k, 3) m named ``names``) refitted
    trunk first (module docstring). shoulder_blade_markers: names of measured markers left out of pass 1
    (acromion markers). weights, bounds, skeleton, noise_cov: as ``inverse_kinematics`` got them.
    pitch_crossover_hz (with the frame ``rate``, Hz): blend the trunk's pitch between the passes
    (``blend_trunk_pitch``). Returns a new IKResult (marker errors of the refit; the markers left out of pass 1
    keep their error to the model point)."""
    names = list(names)
    if pitch_crossover_hz is not None:
        if rate is None:
            raise InputError("the trunk-pitch blend needs the frame rate")
        trunk_pitch_coordinates(model)                  # ModelError before any work
    missing = [m for m in shoulder_blade_markers if m not in names]
    if missing:
        raise InputError(f"shoulder-blade marker(s) {', '.join(missing)} not among the measured points "
                         f"({', '.join(names[:6])}...)")
    prob = ik_problem(model, names, bounds=bounds, skeleton=skeleton)
    if tuple(prob.coordinate_names) != tuple(result.coordinate_names):
        raise InputError("the IK result is of another model's coordinates")
    arms = arm_coordinates(model)
    solver = IKSolver(prob.pin_model, prob.points, prob.lower, prob.upper, prob.free, max_iter=max_iter,
                      metric=noise_metric(noise_cov))
    P = np.asarray(points, dtype=float)[:, prob.columns]
    W = np.ones(P.shape[:2]) if weights is None else np.nan_to_num(np.asarray(weights, float)[:, prob.columns])
    present = ~np.isnan(P).any(axis=2) & (W > 0)
    used = list(prob.points.names)
    off_trunk = solver.kin.mask[:, arms].any(axis=1) | np.isin(used, list(shoulder_blade_markers))
    if not (~off_trunk).any():
        raise InputError("no marker is left for the trunk's fit once the arm and shoulder-blade markers are out")
    Q = result.q.copy()
    iters = result.iterations.copy()
    conv = np.ones(len(Q), dtype=bool) if result.converged is None else result.converged.copy()
    short = 0
    refit = []
    for i in np.flatnonzero(result.solved):          # pass 1: the trunk and legs
        w_trunk = np.where(off_trunk | ~present[i], 0.0, W[i])
        if np.count_nonzero(w_trunk) < min_points:
            short += 1           # too few trunk markers in this frame: keep the whole-body solution
            continue
        first = solver.solve(P[i], w_trunk, Q[i], free=~arms)
        Q[i] = first.q
        iters[i] += first.iterations
        conv[i] &= first.converged
        refit.append(i)
    if pitch_crossover_hz is not None:
        Q = blend_trunk_pitch(model, Q, result.q, rate, pitch_crossover_hz)
    for i in refit:                                   # pass 2: the arms, the rest held
        second = solver.solve(P[i], np.where(present[i], W[i], 0.0), Q[i], free=arms)
        Q[i] = second.q
        iters[i] += second.iterations
        conv[i] &= second.converged
    err, rmse, mx, at_b = solution_figures(solver, prob, Q, P, present, result.solved)
    notes = list(result.notes) + [
        f"arms fitted after the trunk ({int(off_trunk.sum())} markers left out of the trunk's fit: "
        f"{', '.join(np.asarray(used)[off_trunk])})"]
    if pitch_crossover_hz is not None:
        notes.append(f"trunk pitch blended: below {pitch_crossover_hz:g} Hz from the trunk's fit, above from the "
                     "whole-body fit")
    if short:
        notes.append(f"{short} frames had fewer than {min_points} trunk markers and keep the whole-body fit")
    return replace(result, q=Q, marker_error=err, rmse=rmse, max_error=mx, iterations=iters, converged=conv,
                   at_bounds=at_b, notes=notes)
