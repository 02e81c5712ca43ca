"""Kinematics stage: gap filling, zero-lag filtering, inverse kinematics, derivatives of q.

- ``fill_gaps(data, max_gap, time, names)`` -> GapFillResult (cubic spline over short gaps; longer gaps reported)
- ``lowpass(x, rate, cutoff, order=4)``, ``residual_analysis``, ``optimal_cutoff`` (Winter), ``derivatives(q, time,
  cutoff) -> (q_f, qd, qdd)``
- ``inverse_kinematics(model, points, names, weights=None, q0=None, ..., noise_cov=None) -> IKResult``;
  ``point_weights``; ``point_noise_covariance(points, rate)`` (anisotropic triangulation noise, from the data)
- ``refit_arms_after_trunk(model, ik, points, names, shoulder_blade_markers=...) -> IKResult``: lab markers, the
  arms fitted after the trunk so their markers (and acromion markers) do not move it (``takeoff ik --arms-after-trunk``)
- ``smooth_inverse_kinematics(model, points, names, ik, rate, weights, cutoff_hz=15)``: whole-trial IK with
  a second-difference penalty (tames the directions keypoints barely see, e.g. pelvis tilt vs lumbar flexion)
- ``fit_athlete(base_model, height_m, mass_kg, points, names, weights, rate, skeleton) -> AthleteFit``
  (model, ik): anisotropic noise weighting, symmetric + pose-aware segment scaling, smoothed IK
- ``read_motion(path, model) -> (time, q)``, ``write_model_motion(path, time, q, model)``
"""
from takeoff.kinematics.athlete_fit import AthleteFit, fit_athlete
from takeoff.kinematics.filtering import (derivatives, lowpass, optimal_cutoff, point_noise_covariance,
                                         residual_analysis, sample_rate)
from takeoff.kinematics.gapfill import GapFillResult, fill_gaps
from takeoff.kinematics.ik import IKResult, inverse_kinematics, point_weights
from takeoff.kinematics.motion import read_motion, write_model_motion, write_motion
from takeoff.kinematics.smoothing import smooth_inverse_kinematics
from takeoff.kinematics.trunk_first import refit_arms_after_trunk

__all__ = ["AthleteFit", "GapFillResult", "IKResult", "derivatives", "fill_gaps", "fit_athlete",
           "inverse_kinematics", "lowpass", "optimal_cutoff", "point_noise_covariance", "point_weights",
           "read_motion", "refit_arms_after_trunk", "residual_analysis", "sample_rate", "smooth_inverse_kinematics",
           "write_model_motion", "write_motion"]
