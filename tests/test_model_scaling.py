"""Scaling the default model to an athlete: height, mass, segments from keypoints, strength."""
import numpy as np
import pytest

from takeoff.errors import InputError
from takeoff.model import load_model, point_set
from takeoff.model.scaling import model_height, scale_model, segment_scales_from_keypoints


@pytest.fixture(scope="module")
def model():
    return load_model()


def test_height_and_mass(model):
    s = scale_model(model, height_m=1.80, mass_kg=63.0)
    assert model_height(s) == pytest.approx(1.80, abs=1e-6)
    assert s.mass == pytest.approx(63.0)
    # mass distribution kept
    b0 = {b["name"]: b["mass"] for b in model.document["bodies"]}
    b1 = {b["name"]: b["mass"] for b in s.document["bodies"]}
    assert b1["femur_r"] / b1["torso"] == pytest.approx(b0["femur_r"] / b0["torso"])


def test_segments_from_keypoints_recover_a_known_scaling(model):
    true = {"femur_r": 1.10, "femur_l": 1.10, "tibia_r": 0.95, "tibia_l": 0.95}
    target = scale_model(model, segment_scales=true)
    names = [n for n in target.sites["halpe26"]]
    ps = point_set(target, [f"halpe26:{n}" for n in names])
    d = target.create_data()
    rng = np.random.default_rng(1)
    frames = []
    for k in range(30):   # a moving target: the distances between joint centres do not depend on the pose
        q = target.default_q.copy()
        q[target.coordinate_index("knee_angle_r")] = 0.3 + 0.02 * k
        q[target.coordinate_index("hip_flexion_l")] = 0.5
        frames.append(ps.positions(target, d, q) + rng.normal(scale=0.005, size=(len(names), 3)))
    pts = np.array(frames)
    pts[3] += 0.5   # an outlier frame: the median ignores it
    seg = segment_scales_from_keypoints(model, pts, names, "halpe26")
    for body, f in true.items():
        assert seg[body][0] == pytest.approx(f, abs=0.02), body


def test_strength_doubled_and_handsfield(model):
    if model.muscles is None:
        pytest.skip("default model has no muscles in this build")
    s = scale_model(model, height_m=float(model_height(model)), mass_kg=model.mass)
    np.testing.assert_allclose(s.muscles.max_isometric_force, 2 * model.muscles.max_isometric_force, rtol=1e-9)


def test_bad_arguments(model):
    with pytest.raises(InputError, match="height"):
        scale_model(model, height_m=176)
    with pytest.raises(InputError, match="unknown bodies"):
        scale_model(model, segment_scales={"wing": 1.2})


def test_pose_aware_segment_scales_recover_a_uniform_scale():
    # knee flexed and lumbar flexed: the knee-ankle and hip-shoulder distances depend on the pose, so the
    # default-pose reference is biased; measured in the pose itself the scale comes back exactly
    from takeoff.errors import InputError
    from takeoff.model import load_model, site_positions

    base = load_model()
    true = scale_model(base, segment_scales={b: 0.95 for b in base.body_names})
    n = 6
    q = np.tile(base.default_q, (n, 1))
    idx = base.coordinate_index
    for side in "rl":
        q[:, idx(f"knee_angle_{side}")] = np.linspace(0.3, 1.6, n)
        q[:, idx(f"hip_flexion_{side}")] = np.linspace(0.2, 1.4, n)
    q[:, idx("L5_S1_Flex_Ext")] = np.linspace(-0.3, 0.1, n)
    names = list(base.site_names("halpe26"))
    d = true.create_data()
    pts = np.stack([site_positions(true, d, qi, [f"halpe26:{k}" for k in names]) for qi in q])
    default_pose = segment_scales_from_keypoints(base, pts, names, "halpe26")
    posed = segment_scales_from_keypoints(base, pts, names, "halpe26", q=q)
    for body in ("tibia_r", "tibia_l", "torso", "femur_r", "pelvis"):
        assert abs(posed[body][0] - 0.95) < 2e-3, body
    assert abs(default_pose["torso"][0] - 0.95) > 5 * abs(posed["torso"][0] - 0.95)
    # symmetric: both sides share one factor (the mean of the two)
    noisy = pts.copy()
    noisy[:, names.index("left_knee")] += np.array([0.0, 0.02, 0.0])
    sym = segment_scales_from_keypoints(base, noisy, names, "halpe26", q=q, symmetric=True)
    one = segment_scales_from_keypoints(base, noisy, names, "halpe26", q=q)
    assert sym["femur_r"][0] == sym["femur_l"][0]
    assert np.isclose(sym["femur_r"][0], 0.5 * (one["femur_r"][0] + one["femur_l"][0]))
    with pytest.raises(InputError, match="q must be"):
        segment_scales_from_keypoints(base, pts, names, "halpe26", q=q[:2])


def test_noise_covariance_removes_the_lengthening_bias_of_noisy_distances(model):
    """Two-camera-like noise (12, 10, 25 mm SD) lengthens every measured segment on average (by ~2 % for the
    foot); with the noise covariance each squared distance is corrected and the factors come back to the
    truth (1.0 here) within a few per mille."""
    names = [n for n in model.sites["halpe26"]]
    ps = point_set(model, [f"halpe26:{n}" for n in names])
    clean = ps.positions(model, model.create_data(), model.default_q)
    sd = np.array([0.012, 0.010, 0.025])
    rng = np.random.default_rng(7)
    pts = clean[None] + rng.normal(size=(400, len(names), 3)) * sd
    raw = segment_scales_from_keypoints(model, pts, names, "halpe26")
    fixed = segment_scales_from_keypoints(model, pts, names, "halpe26", noise_cov=np.diag(sd ** 2))
    assert set(raw) == set(fixed) and len(raw) >= 8
    raw_err = np.array([raw[b][0] - 1.0 for b in raw])
    fixed_err = np.array([fixed[b][0] - 1.0 for b in fixed])
    assert raw_err.mean() > 0.004                                 # biased long ...
    assert abs(fixed_err.mean()) < 0.25 * raw_err.mean()          # ... and no longer
    assert np.abs(fixed_err).max() < 0.015                       # the estimate's own noise (a 0.3 m humerus)
