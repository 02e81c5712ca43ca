"""CSV files of a calibration session and of 3D results.

- control points of the calibration object: ``name,x,y,z`` (metres, world = table frame);
- digitised image points per camera: ``name,u,v`` (pixels; a point may be absent or have empty u, v);
- 3D keypoints: ``frame,time,<kp>_x,<kp>_y,<kp>_z,...`` (metres, seconds).
"""
from __future__ import annotations

import io
from pathlib import Path

import numpy as np

from calibration.dlt import MIN_POINTS
from takeoff.errors import InputError
from takeoff.fileio import atomic_write_text, read_csv_rows


def _read_named_rows(path: str | Path, columns: tuple[str, ...], allow_empty: bool) -> dict[str, np.ndarray]:
    path = Path(path)
    out: dict[str, np.ndarray] = {}
    for line_no, row in read_csv_rows(path, columns):
        name = row[0].strip()
        if name in out:
            raise InputError(f"line {line_no}: point {name!r} appears twice", path)
        try:
            values = np.array([float(c) if (c.strip() or not allow_empty) else np.nan for c in row[1:]])
        except ValueError:
            raise InputError(f"line {line_no}: expected numbers, found {','.join(row[1:])}", path) from None
        if np.isnan(values).any() and not np.isnan(values).all():
            raise InputError(f"line {line_no}: point {name!r} has only some coordinates", path)
        if not np.isnan(values).all():
            out[name] = values
    if not out:
        raise InputError("no points after the header", path)
    return out


MAX_FRAME_COORDINATE_M = 1000.0   # control points further from the origin are taken for millimetres
MAX_FRAME_EXTENT_M = 500.0        # ... as is a calibration object larger than this


def read_frame_csv(path: str | Path) -> dict[str, np.ndarray]:
    """Control points ``name,x,y,z`` (m) -> name -> (3,).

    InputError naming the file for fewer than 6 points (the DLT's minimum) or coordinates implausible for
    metres (any beyond 1000 m of the origin, or an object larger than 500 m: millimetres, most likely)."""
    points = _read_named_rows(path, ("name", "x", "y", "z"), allow_empty=False)
    if len(points) < MIN_POINTS:
        raise InputError(f"has {len(points)} control points, DLT needs at least {MIN_POINTS} (name,x,y,z in "
                         f"metres, not coplanar)", path)
    X = np.array(list(points.values()))
    far, extent = float(np.abs(X).max()), float((X.max(0) - X.min(0)).max())
    if far > MAX_FRAME_COORDINATE_M or extent > MAX_FRAME_EXTENT_M:
        raise InputError(f"control points reach {far:g} from the origin and span {extent:g}, implausible for "
                         f"metres (expected at most {MAX_FRAME_COORDINATE_M:g} m and {MAX_FRAME_EXTENT_M:g} m); "
                         f"are they in millimetres? frame.csv must be in metres", path)
    return points


def read_image_points_csv(path: str | Path) -> dict[str, np.ndarray]:
    """Digitised points ``name,u,v`` (px) -> name -> (2,); rows with empty u, v are missing points."""
    return _read_named_rows(path, ("name", "u", "v"), allow_empty=True)


def write_points_csv(path: str | Path, time: np.ndarray, names, points: np.ndarray) -> Path:
    """Write 3D points (n_frames, n_kp, 3) m as ``frame,time,<kp>_x,<kp>_y,<kp>_z``; NaN -> empty field."""
    names = list(names)
    pts = np.asarray(points, dtype=float)
    out = io.StringIO()
    out.write(",".join(["frame", "time"] + [f"{n}_{a}" for n in names for a in "xyz"]) + "\n")
    for i in range(pts.shape[0]):
        vals = ["" if np.isnan(v) else f"{v:.6f}" for v in pts[i].ravel()]
        out.write(f"{i},{float(time[i]):.6f}," + ",".join(vals) + "\n")
    return atomic_write_text(path, out.getvalue())
