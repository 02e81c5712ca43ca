"""Scaling + inverse kinematics of one trial from 3D keypoints, the way that measured best on the synthetic
take-off with ground truth (``benchmarks/bench_angles_synthetic.py``):

1. point noise covariance from the data (``point_noise_covariance``): two cameras see depth worse than the
   image plane, so the fit weighs each direction by its precision (``noise_cov``);
2. segment scales from the keypoints in the model's default pose (``symmetric``: both sides pooled); per-frame
   IK, then whole-trial smoothing (``smooth_inverse_kinematics``);
3. optional (``passes=2``): segment scales measured again in the poses of step 2 (pose-dependent distances
   such as knee-ankle and hip-shoulder compared like with like), the model rescaled, IK + smoothing again.
   It removes the scaling bias exactly on noise-free data, but with 2 px noise it moved the angle error by
   -0.11 / +0.19 deg on two synthetic jumps (noise-limited), so it is off by default.

Returns the scaled model and the final IKResult; the caller low-passes q (``derivatives``) as before, with the
cutoff from Winter's residual analysis of the *per-frame* IK (``AthleteFit.per_frame.q``): the smoothed q has
lost its white noise, so the analysis on it picks ~12 Hz instead of ~5 Hz, which leaves q-double-dot too rough
for the GRF (synthetic take-off: 36 vs 15 % BW normal-force error, joint angles 2.87 vs 2.92 deg).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from takeoff.kinematics.filtering import point_noise_covariance
from takeoff.kinematics.ik import IKResult, inverse_kinematics
from takeoff.kinematics.smoothing import DEFAULT_SMOOTHING_HZ, smooth_inverse_kinematics


@dataclass
class AthleteFit:
    """model: the scaled model; ik: IK on it (smoothed); noise_cov (3, 3) m² or None; segment_scales:
    body -> (3,) used; per_frame: the final model's per-frame IK before smoothing (for the filter cutoff);
    first_pass: the (smoothed) IK on the default-pose scaling (= ik when passes == 1)."""

    model: object
    ik: IKResult
    noise_cov: np.ndarray | None
    segment_scales: dict
    per_frame: IKResult
    first_pass: IKResult


def fit_athlete(base_model, height_m: float, mass_kg: float, points: np.ndarray, names, weights: np.ndarray,
                rate: float, skeleton: str, smoothing_hz: float | None = DEFAULT_SMOOTHING_HZ,
                anisotropic: bool = True, passes: int = 1, symmetric: bool = False,
                penalty_scale=None) -> AthleteFit:
    """Scale ``base_model`` to the athlete and solve IK for ``points`` (n, k, 3) m named ``names`` with
    ``weights`` (n, k) at ``rate`` frames/s (module doc). smoothing_hz: None for per-frame IK only;
    anisotropic: estimate and use the point noise covariance; passes: 1 = default-pose scaling only, 2 = then
    pose-aware rescaling; symmetric: pool right and left segment factors. penalty_scale: for the smoothing,
    the factor on the second-difference penalty per frame (n,), or a callable (model, per-frame q (n, nq)) ->
    (n,) or None, e.g. to let the joint accelerations change abruptly at an event found in the per-frame IK
    (``smooth_inverse_kinematics``). Raises InputError / ModelError as ``inverse_kinematics`` does."""
    from takeoff.model.scaling import scale_model, segment_scales_from_keypoints

    names = list(names)
    cov = None
    if anisotropic:
        try:
            cov = point_noise_covariance(points, rate)
        except ValueError:
            cov = None

    def solve(model):
        raw = inverse_kinematics(model, points, names, weights, skeleton=skeleton, noise_cov=cov)
        ik = raw
        if smoothing_hz is not None:
            scale = penalty_scale(model, raw.q) if callable(penalty_scale) else penalty_scale
            ik = smooth_inverse_kinematics(model, points, names, raw, rate, weights, smoothing_hz,
                                           skeleton=skeleton, noise_cov=cov, penalty_scale=scale)
        return ik, raw

    seg = segment_scales_from_keypoints(base_model, points, names, skeleton, symmetric=symmetric,
                                        noise_cov=cov)
    model = scale_model(base_model, height_m=height_m, mass_kg=mass_kg, segment_scales=seg)
    ik, raw = solve(model)
    first = ik
    for _ in range(max(passes, 1) - 1):
        seg = segment_scales_from_keypoints(base_model, points, names, skeleton, q=ik.q, symmetric=symmetric,
                                            noise_cov=cov)
        model = scale_model(base_model, height_m=height_m, mass_kg=mass_kg, segment_scales=seg)
        ik, raw = solve(model)
    return AthleteFit(model, ik, cov, seg, raw, first)
