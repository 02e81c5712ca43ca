"""The SD of each IK coordinate from one frame's points (takeoff.kinematics.uncertainty) against the spread of
IK solutions of noisy copies of the same points, and the pipeline's warning for coordinates the keypoints do not
determine."""
from __future__ import annotations

import numpy as np
import pytest

from takeoff.kinematics.ik import ik_problem, inverse_kinematics
from takeoff.kinematics.solver import PointKinematics
from takeoff.kinematics.uncertainty import SD_CAP_RAD, coordinate_sd, median_sd
from takeoff.pipeline import quality as qc
from takeoff.pipeline.process import take_off_model


@pytest.fixture(scope="module")
def noisy_solutions():
    """A crouched pose, arms down (the model's default pose holds them out sideways, where the humerus' flexion
    and axial rotation turn about one axis), the right elbow bent 70 deg and the left one straight; 40 copies of
    its Halpe-26 sites with 1 cm isotropic noise, each solved by IK from the true pose; the predicted SD of each
    solution. Measured: spread / predicted knee 1.54 / 1.45 deg, hip flexion 5.8 / 5.9, elbow 3.7 / 3.6, the bent
    arm's rotation 5.5 / 5.6, the straight arm's 42 / 56 (its bounds and non-linearity narrow the spread)."""
    names = ["nose", "left_eye", "right_eye", "left_ear", "right_ear", "left_shoulder", "right_shoulder",
             "left_elbow", "right_elbow", "left_wrist", "right_wrist", "left_hip", "right_hip", "left_knee",
             "right_knee", "left_ankle", "right_ankle", "head", "neck", "hip", "left_big_toe", "right_big_toe",
             "left_small_toe", "right_small_toe", "left_heel", "right_heel"]
    model = take_off_model(names)
    q = model.default_q.copy()
    for name, deg in {"pelvis_ty": None, "hip_flexion_r": 60, "hip_flexion_l": 60, "knee_angle_r": 80,
                      "knee_angle_l": 80, "ankle_angle_r": 15, "ankle_angle_l": 15, "elbow_flex_r": 70,
                      "elbow_flex_l": 1, "arm_rot_r": 40, "arm_rot_l": 40, "arm_flex_r": -20, "arm_flex_l": -20,
                      "arm_add_r": -14, "arm_add_l": -14}.items():
        if deg is None:
            q[model.coordinate_index(name)] = 0.9
        else:
            q[model.coordinate_index(name)] = np.radians(deg)
    prob = ik_problem(model, names, skeleton="halpe26")
    truth = PointKinematics(prob.pin_model, prob.points).positions(q)
    rng = np.random.default_rng(4)
    pts = truth[None] + rng.normal(0.0, 0.01, (40,) + truth.shape)
    sols = np.array([inverse_kinematics(model, p[None], names, q0=q, skeleton="halpe26").q[0] for p in pts])
    sd = np.array([coordinate_sd(model, s[None], p[None], names, skeleton="halpe26")[0] for s, p in zip(sols, pts)])
    return model, sols, sd


def test_predicted_sd_matches_the_spread_of_noisy_solutions(noisy_solutions):
    model, sols, sd = noisy_solutions
    for name in ("knee_angle_r", "hip_flexion_r", "ankle_angle_l", "elbow_flex_r", "arm_rot_r", "pelvis_ty"):
        j = model.coordinate_index(name)
        spread, predicted = np.std(sols[:, j]), np.median(sd[:, j])
        assert predicted == pytest.approx(spread, rel=0.35), (name, np.degrees(spread), np.degrees(predicted))
    locked = model.coordinate_index("subtalar_angle_r")
    assert np.isnan(sd[:, locked]).all()


def test_a_straight_arm_leaves_the_humerus_rotation_undetermined(noisy_solutions):
    model, _, sd = noisy_solutions
    bent, straight = (np.degrees(np.median(sd[:, model.coordinate_index(c)])) for c in ("arm_rot_r", "arm_rot_l"))
    assert bent < 10.0 and straight > 40.0, (bent, straight)
    w = qc.undetermined_warning(median_sd(sd, model))
    assert w.startswith("kinematics: the keypoints hardly determine 1 coordinate(s) (median SD per frame: arm_rot_l")
    assert "arm_rot_r" not in w and qc.undetermined_warning({"deg": {"knee_angle_r": 3.0}, "mm": {}}) is None
    capped = qc.undetermined_warning({"deg": {"ankle_angle_r": 180.0, "arm_rot_l": 56.3}, "mm": {}})
    assert capped == ("kinematics: the keypoints hardly determine 1 coordinate(s) (median SD per frame: arm_rot_l "
                      "56°) and do not observe ankle_angle_r (no keypoint moves them); their curves come from the "
                      "smoothing, the joint limits and the start pose, not from the data")


def test_no_point_moves_it_gives_the_cap():
    model = take_off_model(["left_hip", "right_hip", "neck", "left_knee", "right_knee", "left_shoulder",
                            "right_shoulder"])
    names = ["left_hip", "right_hip", "neck", "left_knee", "right_knee", "left_shoulder", "right_shoulder"]
    prob = ik_problem(model, names, skeleton="halpe26")
    q = model.default_q.copy()
    pts = PointKinematics(prob.pin_model, prob.points).positions(q) + 0.003
    sd = coordinate_sd(model, q[None], pts[None], names, skeleton="halpe26")[0]
    assert sd[model.coordinate_index("knee_angle_r")] == SD_CAP_RAD       # no ankle: nothing shows the knee
    assert np.isfinite(sd[model.coordinate_index("hip_flexion_r")])
