"""A small, internally consistent JumpResult for output tests (not a biomechanical truth: smooth curves of
plausible size, a real video file written by the test when asked)."""
from __future__ import annotations

import numpy as np

from takeoff.results import Athlete, BodyPartLoad, CameraView, FootLoad, JumpResult, NamedArray

NAMES = ("left_shoulder", "right_shoulder", "left_hip", "right_hip", "left_knee", "right_knee", "left_ankle",
         "right_ankle", "left_heel", "right_heel", "left_big_toe", "right_big_toe")
COORDS = ("hip_flexion_r", "knee_angle_r", "ankle_angle_r", "hip_flexion_l", "knee_angle_l", "ankle_angle_l",
          "lumbar_extension", "pelvis_tx")
MUSCLES = ("gasmed_r", "soleus_r", "vaslat_r", "recfem_r", "glmax1_r", "bflh_r")


def example_result(n: int = 40, jump: str = "J1", video: str | None = None, seed: int = 0,
                   athlete: Athlete | None = None) -> JumpResult:
    rng = np.random.default_rng(seed)
    fps = 120.0
    t = np.arange(n) / fps
    s = t / t[-1]
    knee = np.radians(-100 + 90 * s)
    q = np.column_stack([np.radians(80 - 60 * s), knee, np.radians(20 - 10 * s), np.radians(80 - 60 * s), knee,
                         np.radians(20 - 10 * s), np.radians(-30 + 20 * s), 23 * t - 3])
    pts = np.zeros((n, len(NAMES), 3))
    base = rng.normal(scale=0.3, size=(len(NAMES), 3))
    for i in range(n):
        pts[i] = base + [23 * t[i] - 3, 0.6, 0]
    pts[5, 2] = np.nan
    K = np.array([[1400.0, 0, 960], [0, 1400, 540], [0, 0, 1]])
    cams = [CameraView(name=f"cam{c}", K=K, dist=np.zeros(5), R=np.eye(3), t=np.array([0, -1.0, 8 + c]),
                       image_size=(1920, 1080), video=video) for c in (1, 2)]
    kp2d = {c.name: np.dstack([rng.uniform(0, 1900, (n, len(NAMES))), rng.uniform(0, 1000, (n, len(NAMES))),
                               np.full((n, len(NAMES)), 0.9)]) for c in cams}
    bw = 60 * 9.80665
    normal = bw * (1.2 + 0.5 * np.sin(np.pi * s))
    normal[-5:] = 0
    grf = {side: FootLoad(force=np.column_stack([-0.018 * normal / 2, normal / 2, np.zeros(n)]),
                          point=np.column_stack([23 * t - 3, np.zeros(n), np.full(n, z)]),
                          moment=np.zeros((n, 3))) for side, z in (("right", 0.1), ("left", -0.1))}
    aero = {part: BodyPartLoad(body, force=np.column_stack([-f * (1 + 0.5 * s), 0.2 * f * np.ones(n), np.zeros(n)]),
                               point=pts[:, 0], moment=np.zeros((n, 3)))
            for part, body, f in (("trunk", "torso", 30.0), ("thigh_r", "femur_r", 8.0), ("calf_r", "tibia_r", 6.0))}
    jm = NamedArray(tuple(f"{c}_moment" for c in COORDS[:-1]) + ("pelvis_tx_force",),
                    np.column_stack([np.sin(np.pi * s) * a for a in (150, -200, 120, 150, -200, 120, 50, 5)]),
                    ("N·m",) * 7 + ("N",))
    act = NamedArray(MUSCLES, np.clip(0.3 + 0.4 * np.sin(np.pi * s)[:, None] * rng.uniform(0.5, 1, len(MUSCLES)), 0, 1),
                     "")
    tc = {"knee_angle_r": NamedArray(("vaslat_r", "recfem_r"), np.column_stack([-120 * s, -40 * s]), "N·m"),
          "ankle_angle_r": NamedArray(("gasmed_r", "soleus_r"), np.column_stack([60 * s, 80 * s]), "N·m")}
    bodies = ("pelvis", "femur_r", "tibia_r")
    poses = np.tile(np.eye(4), (n, len(bodies), 1, 1))
    poses[:, :, 0, 3] = (23 * t - 3)[:, None]
    vel = np.tile([23.0, 0, 0], (n, 1))
    return JumpResult(
        session="test-session", athlete=athlete or Athlete("A01", "Test Athlete", 1.74, 60.0), jump=jump, time=t,
        fps=fps, release_index=n - 6, cameras=cams, keypoint_names=NAMES, keypoints_2d=kp2d, points_3d=pts,
        reprojection_error=rng.uniform(1, 5, (n, len(NAMES))),
        coordinates=NamedArray(COORDS, q, ("rad",) * 7 + ("m",)), marker_error=np.full(n, 0.025),
        body_names=bodies, body_poses=poses,
        posture_angles=NamedArray(("knee", "trunk_thigh", "legs", "skis", "arms_trunk", "ankle", "attack"),
                                  np.tile(np.radians([120, 50, 0, 0, 10, 70, 5]), (n, 1)), "rad"),
        speed=np.full(n, 23.0), com_position=pts[:, 0], com_velocity=vel, grf=grf, aero=aero, joint_moments=jm,
        residuals=NamedArray(("force_x", "force_y", "force_z", "moment_x", "moment_y", "moment_z"),
                             rng.normal(scale=1e-3, size=(n, 6)), ("N",) * 3 + ("N·m",) * 3),
        activations=act, muscle_forces=NamedArray(MUSCLES, act.values * 1000, "N"),
        reserves=NamedArray(("lumbar_extension_reserve",), np.zeros((n, 1)), "N·m"),
        torque_contributions=tc,
        quality={"residual_force_rms_N": 0.001, "residual_moment_rms_Nm": 0.001, "max_reserve_Nm": 0.0,
                 "points_filled": 2, "status": "ok"},
        settings={"filter_cutoff_hz": 8.0})
