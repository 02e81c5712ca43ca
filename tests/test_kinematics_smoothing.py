"""Anisotropic noise weighting (point_noise_covariance, noise_cov) and whole-trial smoothed IK on the real
default model: a known take-off-like motion seen through its Halpe-26 keypoint sites with two-camera-like
noise (depth 2.5x worse than the image plane)."""
import numpy as np
import pytest

from takeoff.errors import InputError
from takeoff.kinematics import (inverse_kinematics, point_noise_covariance, smooth_inverse_kinematics)
from takeoff.model import load_model, site_positions

RATE = 120.0
ANGLES = ("hip_flexion_r", "hip_flexion_l", "knee_angle_r", "knee_angle_l", "pelvis_tilt", "L5_S1_Flex_Ext",
          "hip_rotation_r", "hip_rotation_l")


@pytest.fixture(scope="module")
def case():
    model = load_model()
    n = 36
    s = 0.5 - 0.5 * np.cos(np.pi * np.linspace(0, 1, n))          # smooth 0 -> 1 over 0.3 s
    q = np.tile(model.default_q, (n, 1))
    idx = model.coordinate_index
    q[:, idx("pelvis_tx")] = 7.0 * np.linspace(0, 0.3, n)
    q[:, idx("pelvis_ty")] = 0.7 + 0.3 * s
    q[:, idx("pelvis_tilt")] = -0.6 + 0.4 * s
    q[:, idx("L5_S1_Flex_Ext")] = -0.06 + 0.05 * s
    for side in "rl":
        q[:, idx(f"hip_flexion_{side}")] = 1.9 - 1.5 * s
        q[:, idx(f"knee_angle_{side}")] = 1.2 - 1.0 * s
        q[:, idx(f"ankle_angle_{side}")] = 0.3 - 0.3 * s
        q[:, idx(f"arm_flex_{side}")] = -0.3
    names = list(model.site_names("halpe26"))
    data = model.create_data()
    pts = np.stack([site_positions(model, data, qi, [f"halpe26:{k}" for k in names]) for qi in q])
    rng = np.random.default_rng(3)
    noisy = pts + rng.normal(size=pts.shape) * np.array([0.012, 0.012, 0.030])
    return model, q, names, pts, noisy


def _err(model, q_est, q_true):
    cols = [model.coordinate_index(c) for c in ANGLES]
    return float(np.degrees(np.sqrt(np.mean((q_est[:, cols] - q_true[:, cols]) ** 2))))


def test_point_noise_covariance_finds_the_poor_depth(case):
    _, _, _, _, noisy = case
    cov = point_noise_covariance(noisy, RATE)
    sd = np.sqrt(np.diag(cov))
    assert sd[2] / sd[0] > 1.8 and sd[2] / sd[1] > 1.8        # true ratio 2.5
    assert 0.5 * 0.012 < sd[0] < 0.012 * 1.1                    # high-pass residual keeps most of white noise
    with pytest.raises(ValueError):
        point_noise_covariance(noisy[:, :, :2], RATE)
    with pytest.raises(ValueError):
        point_noise_covariance(np.full((5, 2, 3), np.nan), RATE)


def test_whitening_and_smoothing_reduce_the_angle_error(case):
    model, q, names, _, noisy = case
    plain = inverse_kinematics(model, noisy, names, skeleton="halpe26")
    cov = point_noise_covariance(noisy, RATE)
    white = inverse_kinematics(model, noisy, names, skeleton="halpe26", noise_cov=cov)
    smooth = smooth_inverse_kinematics(model, noisy, names, white, RATE, skeleton="halpe26", noise_cov=cov)
    e_plain, e_white, e_smooth = _err(model, plain.q, q), _err(model, white.q, q), _err(model, smooth.q, q)
    assert e_white < e_plain
    assert e_smooth < 0.75 * e_white
    assert smooth.q.shape == plain.q.shape and np.isfinite(smooth.rmse).all()
    assert any("smoothed" in n for n in smooth.notes)


def test_smoothing_bias_on_exact_data_is_small_and_falls_with_the_cutoff(case):
    # a take-off-fast extension (hip 86 deg in 0.3 s): the penalty's price on noise-free data
    model, q, names, pts, _ = case
    ik = inverse_kinematics(model, pts, names, skeleton="halpe26", q0=q[0])
    assert _err(model, ik.q, q) < 1e-3
    e15 = _err(model, smooth_inverse_kinematics(model, pts, names, ik, RATE, skeleton="halpe26").q, q)
    sm = smooth_inverse_kinematics(model, pts, names, ik, RATE, cutoff_hz=25.0, skeleton="halpe26")
    e25 = _err(model, sm.q, q)
    assert e25 < e15 < 1.5
    assert np.nanmax(sm.rmse) < 5e-3


def test_bad_inputs(case):
    model, q, names, pts, _ = case
    ik = inverse_kinematics(model, pts[:8], names, skeleton="halpe26", q0=q[0])
    with pytest.raises(InputError, match="frames"):
        smooth_inverse_kinematics(model, pts, names, ik, RATE, skeleton="halpe26")
    with pytest.raises(InputError, match="cutoff"):
        smooth_inverse_kinematics(model, pts[:8], names, ik, RATE, cutoff_hz=70.0, skeleton="halpe26")
    with pytest.raises(InputError, match="positive definite"):
        inverse_kinematics(model, pts[:3], names, skeleton="halpe26", noise_cov=np.diag([1e-4, 1e-4, 0.0]))
    with pytest.raises(InputError, match="symmetric"):
        inverse_kinematics(model, pts[:3], names, skeleton="halpe26", noise_cov=np.eye(2))


def test_fit_athlete_scales_and_fits(case):
    from takeoff.kinematics import fit_athlete

    model, q, names, pts, noisy = case
    w = np.ones(pts.shape[:2])
    from takeoff.model.scaling import model_height

    fa = fit_athlete(model, model_height(model), 60.0, noisy, names, w, RATE, "halpe26", passes=2, symmetric=True)
    assert fa.noise_cov is not None and fa.noise_cov[2, 2] > 2 * fa.noise_cov[0, 0]
    for body in ("femur_r", "tibia_l", "torso"):        # (the 17 cm hip width is too noisy at 30 mm depth SD)
        assert abs(fa.segment_scales[body][0] - 1.0) < 0.03, body
    assert fa.segment_scales["femur_r"][0] == fa.segment_scales["femur_l"][0]
    plain = inverse_kinematics(model, noisy, names, skeleton="halpe26")
    assert _err(model, fa.ik.q, q) < 0.8 * _err(model, plain.q, q)


def test_penalty_scale_lets_the_motion_kink_at_release(case):
    """A push that stops dead (hip and knee extension at full speed, then held: the joint velocity jumps at
    frame K, as at the release from the table), seen without noise: smoothing across K rounds the corner;
    relaxing the penalty within 2 frames of K follows it. A scale of ones is the default smoothing."""
    model, _, names, _, _ = case
    n, K = 36, 24
    s = np.minimum(np.arange(n) / K, 1.0)                           # velocity 1/K per frame, then 0
    q = np.tile(model.default_q, (n, 1))
    idx = model.coordinate_index
    q[:, idx("pelvis_tx")] = 7.0 * np.linspace(0, 0.3, n)
    q[:, idx("pelvis_ty")] = 0.8
    for side in "rl":
        q[:, idx(f"hip_flexion_{side}")] = 1.6 - 1.2 * s
        q[:, idx(f"knee_angle_{side}")] = 1.2 - 0.9 * s
    data = model.create_data()
    pts = np.stack([site_positions(model, data, qi, [f"halpe26:{k}" for k in names]) for qi in q])
    ik = inverse_kinematics(model, pts, names, skeleton="halpe26", q0=q[0])
    near = slice(K - 3, K + 4)
    plain = smooth_inverse_kinematics(model, pts, names, ik, RATE, skeleton="halpe26")
    ones = smooth_inverse_kinematics(model, pts, names, ik, RATE, skeleton="halpe26", penalty_scale=np.ones(n))
    np.testing.assert_allclose(ones.q, plain.q, atol=1e-12)
    scale = np.ones(n)
    scale[K - 2:K + 3] = 0.01
    kinked = smooth_inverse_kinematics(model, pts, names, ik, RATE, skeleton="halpe26", penalty_scale=scale)
    e_plain, e_kinked = _err(model, plain.q[near], q[near]), _err(model, kinked.q[near], q[near])
    assert e_plain > 0.3                    # the corner is rounded by a visible amount ...
    assert e_kinked < 0.5 * e_plain         # ... and mostly kept with the relaxed penalty
    with pytest.raises(InputError, match="penalty_scale"):
        smooth_inverse_kinematics(model, pts, names, ik, RATE, skeleton="halpe26", penalty_scale=np.ones(n - 1))
    with pytest.raises(InputError, match="penalty_scale"):
        smooth_inverse_kinematics(model, pts, names, ik, RATE, skeleton="halpe26", penalty_scale=-scale)
