"""OpenCV-style calibration TOML as written and read by Pose2Sim, Anipose and Caliscope.

One table per camera::

    [cam01]
    name = "cam01"
    size = [ 1920.0, 1080.0]                       # width, height px
    matrix = [ [ fx, skew, cx], [ 0.0, fy, cy], [ 0.0, 0.0, 1.0]]
    distortions = [ k1, k2, p1, p2]                 # OpenCV order; a 5th value is k3
    rotation = [ rx, ry, rz]                        # Rodrigues vector, world -> camera
    translation = [ tx, ty, tz]                     # metres: x_cam = R x_world + t
    fisheye = false

plus a ``[metadata]`` table. takeoff adds ``model = "dlt11"`` for cameras from the 11-parameter DLT (other
readers ignore it). Tables with none of a camera's keys (e.g. metadata) are skipped; a camera table that lacks
one of size, matrix, rotation, translation is an error.
"""
from __future__ import annotations

import tomllib
from pathlib import Path
from typing import Mapping

import numpy as np

from calibration.camera import Camera, rodrigues_to_matrix
from takeoff.errors import CalibrationError, InputError
from takeoff.fileio import atomic_write_text


CAMERA_KEYS = {"size", "matrix", "distortions", "rotation", "translation"}


def read_toml(path: str | Path) -> dict[str, Camera]:
    """Cameras of a Pose2Sim/Anipose/Caliscope calibration TOML, keyed by camera name."""
    path = Path(path)
    try:
        doc = tomllib.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as exc:
        raise InputError(f"unreadable calibration TOML ({exc})", path) from None
    cameras: dict[str, Camera] = {}
    for key, table in doc.items():
        if not isinstance(table, dict) or not CAMERA_KEYS & set(table):
            continue        # [metadata] and other tables that hold none of a camera's keys
        name = str(table.get("name", key))
        try:
            if table.get("fisheye", False):
                raise CalibrationError(f"camera {name}: fisheye cameras are not supported", path)
            K = np.asarray(table["matrix"], dtype=float).reshape(3, 3)
            dist = np.asarray(table.get("distortions", [0, 0, 0, 0]), dtype=float).ravel()
            R = rodrigues_to_matrix(np.asarray(table["rotation"], dtype=float).ravel()[:3])
            t = np.asarray(table["translation"], dtype=float).reshape(3)
            size = np.asarray(table["size"], dtype=float).ravel()[:2]
        except KeyError as exc:
            raise CalibrationError(f"camera {name}: missing key {exc} (a camera table needs size, matrix, "
                                   f"rotation and translation; distortions is optional)", path) from None
        except (ValueError, TypeError) as exc:
            raise CalibrationError(f"camera {name}: malformed values ({exc})", path) from None
        for what, value in (("size", size), ("matrix", K), ("distortions", dist), ("rotation", R),
                            ("translation", t)):
            if not np.isfinite(value).all():
                raise InputError(f"camera {name}: {what} holds non-finite values", path)
        if not (K[0, 0] > 0 and K[1, 1] > 0 and K[2, 2] > 0 and (size > 0).all()):
            raise InputError(f"camera {name}: expected focal lengths matrix[0][0], matrix[1][1] > 0, "
                             f"matrix[2][2] > 0 and a size > 0", path)
        if dist.size > 5:
            raise CalibrationError(f"camera {name}: {dist.size} distortion coefficients; takeoff supports "
                                   f"k1, k2, p1, p2, k3", path)
        cameras[name] = Camera(name, (round(size[0]), round(size[1])), K, dist, R, t,
                               model=str(table.get("model", "pinhole")))
    if not cameras:
        raise CalibrationError(f"no camera tables found (with {', '.join(sorted(CAMERA_KEYS))})", path)
    return cameras


def _fmt(values) -> str:
    return "[ " + ", ".join(repr(float(v)) for v in np.ravel(values)) + "]"


def cameras_to_toml(cameras: Mapping[str, Camera], error_px: float = 0.0) -> str:
    """The TOML text of ``cameras`` (Pose2Sim layout, metres)."""
    out = []
    for key, c in cameras.items():
        K = c.K
        dist = c.dist if c.dist[4] != 0 else c.dist[:4]
        out.append(f"[{key}]\n"
                   f'name = "{c.name}"\n'
                   f"size = {_fmt(c.image_size)}\n"
                   f"matrix = [ {_fmt(K[0])}, {_fmt(K[1])}, {_fmt(K[2])}]\n"
                   f"distortions = {_fmt(dist)}\n"
                   f"rotation = {_fmt(c.rvec)}\n"
                   f"translation = {_fmt(c.t)}\n"
                   f"fisheye = false\n"
                   + (f'model = "{c.model}"\n' if c.model != "pinhole" else "") + "\n")
    out.append(f"[metadata]\nadjusted = false\nerror = {float(error_px)!r}\n")
    return "".join(out)


def save_cameras_toml(cameras: Mapping[str, Camera], path: str | Path, error_px: float = 0.0) -> Path:
    """Write ``cameras`` as a Pose2Sim/Anipose calibration TOML (atomically); returns the path."""
    return atomic_write_text(path, cameras_to_toml(cameras, error_px))
