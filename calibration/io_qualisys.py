"""Read Qualisys Track Manager calibrations exported as ``.qca.txt`` (XML).

What the file holds, per ``<camera serial=...>``:

- ``<intrinsic>``: focal lengths and principal point in *sub-pixel* units, 64 per pixel (``sensorMaxU`` /
  64 + 1 = the sensor width in pixels), and the lens distortion ``radialDistortion1..3`` (k1, k2, k3) and
  ``tangentalDistortion1..2`` (p1, p2). The distortion coefficients are dimensionless (normalised image
  coordinates) and are used unscaled; the reprojection test on the Pose2Sim demo data confirms it.
- ``<fov_video left right top bottom>``: the video window on the sensor in pixels; the image size is
  ``right - left + 1`` by ``bottom - top + 1`` and the principal point is shifted by (left, top).
- ``<transform x y z r11..r33>``: the camera pose in the lab frame in millimetres. The columns of ``r`` are
  the lab axes in the Qualisys camera frame (lab -> camera), and the Qualisys camera looks along its -z axis
  with y up, so the OpenCV world -> camera rotation is ``diag(1, -1, -1) @ r`` with ``r[i-1, j-1] = rij``
  (the same result as Pose2Sim's converter; the transpose reprojects the demo keypoints ~300 px off).

The world frame is the Qualisys lab frame (Z up, metres).
"""
from __future__ import annotations

import functools
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np

from calibration.camera import Camera
from takeoff.errors import CalibrationError, InputError

SUBPIXELS_PER_PIXEL = 64.0


def _float(tag: ET.Element, key: str, path: Path, default: float | None = None, name: str = "?") -> float:
    """Attribute ``key`` of ``tag`` (of camera ``name``) as a finite number; ``default`` when absent."""
    value = tag.get(key)
    if value is None:
        if default is not None:
            return default
        raise CalibrationError(f"camera {name}: <{tag.tag}> lacks the attribute {key!r}", path)
    try:
        number = float(value)
    except ValueError:
        raise CalibrationError(f"camera {name}: <{tag.tag} {key}={value!r}>: expected a number", path) from None
    if not np.isfinite(number):
        raise InputError(f"camera {name}: <{tag.tag} {key}={value!r}>: expected a finite number", path)
    return number


def _positive(tag: ET.Element, key: str, path: Path, name: str) -> float:
    """Attribute ``key`` of ``tag``, which must be > 0 (a focal length)."""
    value = _float(tag, key, path, name=name)
    if not value > 0:
        raise InputError(f"camera {name}: {key} must be > 0, found {tag.get(key)}", path)
    return value


def read_qca(path: str | Path, binning_factor: float = 1.0) -> dict[str, Camera]:
    """Cameras of a Qualisys ``.qca.txt`` file, keyed by serial (camera name), lab frame in metres.

    ``binning_factor``: 2 when the video was recorded binned (e.g. 540p on a 1080p sensor).
    Only active cameras (``active != 0``) are returned.
    """
    path = Path(path)
    try:
        root = ET.parse(path).getroot()
    except (OSError, ET.ParseError) as exc:
        raise InputError(f"unreadable Qualisys calibration ({exc})", path) from None
    cams = root.findall("cameras/camera")
    if not cams:
        raise CalibrationError("no <cameras><camera> elements: not a Qualisys .qca.txt calibration", path)
    cameras: dict[str, Camera] = {}
    for i, cam in enumerate(cams):
        if cam.get("active", "1") == "0":
            continue
        name = cam.get("serial") or f"cam{i + 1:02d}"
        fov = cam.find("fov_video")
        intr = cam.find("intrinsic")
        tr = cam.find("transform")
        if fov is None or intr is None or tr is None:
            raise CalibrationError(f"camera {name}: expected <fov_video>, <intrinsic> and <transform>", path)
        num = functools.partial(_float, path=path, name=name)
        left, top = num(fov, "left"), num(fov, "top")
        w = (num(fov, "right") - left + 1) / binning_factor
        h = (num(fov, "bottom") - top + 1) / binning_factor
        scale = SUBPIXELS_PER_PIXEL * binning_factor
        fu, fv = (_positive(intr, key, path, name) / scale for key in ("focalLengthU", "focalLengthV"))
        if not (w > 0 and h > 0):
            raise InputError(f"camera {name}: <fov_video> gives an image of {w:g} x {h:g} px; expected right > "
                             f"left and bottom > top", path)
        cu = num(intr, "centerPointU") / scale - left / binning_factor
        cv = num(intr, "centerPointV") / scale - top / binning_factor
        skew = num(intr, "skew", default=0.0) / scale
        K = np.array([[fu, skew, cu], [0.0, fv, cv], [0.0, 0.0, 1.0]])
        dist = np.array([num(intr, k, default=0.0) for k in ("radialDistortion1", "radialDistortion2",
                                                               "tangentalDistortion1", "tangentalDistortion2",
                                                               "radialDistortion3")])
        r = np.array([[num(tr, f"r{i}{j}") for j in (1, 2, 3)] for i in (1, 2, 3)])
        center = np.array([num(tr, k) for k in "xyz"]) / 1000.0
        R = np.diag([1.0, -1.0, -1.0]) @ r
        if abs(np.linalg.det(R) - 1) > 1e-3:
            raise CalibrationError(f"camera {name}: transform r11..r33 is not a rotation matrix", path)
        cameras[name] = Camera(name, (round(w), round(h)), K, dist, R, -R @ center)
    if not cameras:
        raise CalibrationError("no active camera", path)
    return cameras
