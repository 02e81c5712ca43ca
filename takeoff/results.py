"""The plain-data result of one analysed jump, shared by the pipeline (which fills it) and the outputs.

Conventions: time is the first axis; SI units; every 3D quantity is in the table frame (origin at the centre
of the table edge, X along the table in the direction of travel, Y normal to the table surface, up, Z = X x Y
to the athlete's right). Missing values are NaN.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np


@dataclass
class NamedArray:
    """Columns addressed by name. ``values``: (n_frames, len(names)); ``units``: one unit per column."""

    names: tuple[str, ...]
    values: np.ndarray
    units: tuple[str, ...]

    def __post_init__(self) -> None:
        self.names = tuple(self.names)
        self.values = np.asarray(self.values, dtype=float)
        if isinstance(self.units, str):
            self.units = (self.units,) * len(self.names)
        self.units = tuple(self.units)
        if self.values.ndim != 2 or self.values.shape[1] != len(self.names):
            raise ValueError(f"values shape {self.values.shape} does not match {len(self.names)} names")
        if len(self.units) != len(self.names):
            raise ValueError("one unit per column expected")

    def __getitem__(self, name: str) -> np.ndarray:
        return self.values[:, self.names.index(name)]

    def __contains__(self, name: str) -> bool:
        return name in self.names


@dataclass
class Athlete:
    id: str
    name: str
    height_m: float
    mass_kg: float              # body mass (BW = mass_kg * g); the model also carries equipment_kg at the feet
    equipment_kg: float = 0.0   # skis, bindings and boots


@dataclass
class CameraView:
    """What the outputs need of one camera: intrinsics, distortion (OpenCV order k1,k2,p1,p2,k3),
    pose (world -> camera: x_cam = R x_world + t, metres), image size and optional video path."""

    name: str
    K: np.ndarray            # (3, 3) pixels
    dist: np.ndarray         # (5,)
    R: np.ndarray            # (3, 3)
    t: np.ndarray            # (3,) m
    image_size: tuple[int, int]  # (width, height) px
    video: str | None = None
    frame_offset: float = 0.0    # frames this camera's video is shifted by synchronisation


@dataclass
class FootLoad:
    """Ground reaction on one foot, table frame. force (n,3) N; point (n,3) m; free moment (n,3) N·m."""

    force: np.ndarray
    point: np.ndarray
    moment: np.ndarray


@dataclass
class BodyPartLoad:
    """Aerodynamic load on one body part, table frame: force (n,3) N at point (n,3) m, moment (n,3) N·m
    about that point; ``body`` is the model body it is applied to."""

    body: str
    force: np.ndarray
    point: np.ndarray
    moment: np.ndarray


@dataclass
class JumpResult:
    """Everything the analysis of one jump produced, with its quality figures.

    time: (n,) s, synchronised video time of each analysed frame (the MCAP log time).
    release_index: frame index of the release from the table (None if not in the clip).
    """

    session: str
    athlete: Athlete
    jump: str
    time: np.ndarray
    fps: float
    release_index: int | None
    cameras: list[CameraView]
    keypoint_names: tuple[str, ...]
    keypoints_2d: dict[str, np.ndarray]       # camera -> (n, n_kp, 3): x px, y px, confidence
    points_3d: np.ndarray                     # (n, n_kp, 3) m
    reprojection_error: np.ndarray            # (n, n_kp) px
    coordinates: NamedArray                   # q(t): rad / m
    marker_error: np.ndarray                  # (n,) m RMS per frame
    body_names: tuple[str, ...]
    body_poses: np.ndarray                    # (n, n_bodies, 4, 4) world <- body
    posture_angles: NamedArray                # knee, trunk_thigh, legs, skis, arms_trunk, ankle, attack (rad):
                                              # the smoothed IK's, not low-passed as ``coordinates`` are for the
                                              # dynamics (the aerodynamic loads use the low-passed posture)
    speed: np.ndarray                         # (n,) m/s air speed
    com_position: np.ndarray                  # (n, 3) m
    com_velocity: np.ndarray                  # (n, 3) m/s
    grf: dict[str, FootLoad]                  # "right", "left"
    aero: dict[str, BodyPartLoad]             # body part -> load
    joint_moments: NamedArray                 # each coordinate's moment at its own joint (OpenSim ID's convention),
                                              # N·m (rotations) / N (translations)
    residuals: NamedArray                     # pelvis residual force (N) and moment (N·m), table frame
    activations: NamedArray | None = None     # muscles, 0..1
    muscle_forces: NamedArray | None = None   # N
    reserves: NamedArray | None = None        # reserve actuator torques, N·m
    actuators: NamedArray | None = None       # ideal torque actuators of the torque-driven coordinates (arms,
                                              # neck: no adequate muscles), N·m
    generalized_forces: NamedArray | None = None  # what the muscles balance: differs from joint_moments for
                                              # coordinates driving coupled joints (lumbar spine, patella)
    torque_contributions: dict[str, NamedArray] = field(default_factory=dict)  # coordinate -> per-muscle N·m
    quality: dict[str, Any] = field(default_factory=dict)    # summary figures (reprojection, RMSE, residuals…)
    settings: dict[str, Any] = field(default_factory=dict)   # what the run used (for the log's metadata)
    recorded_at: str | None = None            # ISO 8601 UTC wall-clock time of time 0 (None: not known)
    recorded_at_source: str = ""              # where recorded_at came from (session.toml, a video's container)
    angular_momentum: np.ndarray | None = None  # (n, 3) kg·m²/s about the whole-body CoM (takeoff.dynamics.
                                              # angular_momentum; -z is the forward rotation)
    rotation_rate: np.ndarray | None = None   # (n, 3) rad/s, the whole body's average angular velocity

    @property
    def n_frames(self) -> int:
        return int(self.time.shape[0])

    @property
    def body_weight(self) -> float:
        return self.athlete.mass_kg * 9.80665
