"""Save a ``JumpResult`` to one ``.npz`` (arrays) with a JSON entry (everything else), and load it back.

The file is self-contained and numpy-only (no pickle): arrays are stored under dotted keys such as
``grf.right.force``; the dataclass structure and plain values go into the ``__meta__`` JSON string.
"""
from __future__ import annotations

import json
import zipfile
import zlib
from dataclasses import fields
from pathlib import Path

import numpy as np

from takeoff.errors import InputError
from takeoff.fileio import atomic_path
from takeoff.results import Athlete, BodyPartLoad, CameraView, FootLoad, JumpResult, NamedArray

FORMAT = "takeoff-jump-result"
VERSION = 1


def _named(arrays: dict, meta: dict, key: str, na: NamedArray | None) -> None:
    if na is None:
        return
    arrays[key] = na.values
    meta[key] = {"names": list(na.names), "units": list(na.units)}


def save_result(result: JumpResult, path: str | Path) -> Path:
    """Write ``result`` to ``path`` (.npz), atomically."""
    arrays: dict[str, np.ndarray] = {}
    meta: dict = {"format": FORMAT, "version": VERSION, "named": {}}
    for f in fields(JumpResult):
        value = getattr(result, f.name)
        if isinstance(value, NamedArray) or (value is None and f.name in
                                             ("activations", "muscle_forces", "reserves", "generalized_forces",
                                              "actuators")):
            _named(arrays, meta["named"], f.name, value)
        elif isinstance(value, np.ndarray):
            arrays[f.name] = value
        elif f.name == "athlete":
            meta["athlete"] = vars(value)
        elif f.name == "cameras":
            meta["cameras"] = []
            for cam in value:
                d = {k: v for k, v in vars(cam).items() if not isinstance(v, np.ndarray)}
                d["image_size"] = list(cam.image_size)
                meta["cameras"].append(d)
                for k in ("K", "dist", "R", "t"):
                    arrays[f"cameras.{cam.name}.{k}"] = getattr(cam, k)
        elif f.name == "keypoints_2d":
            meta["keypoint_cameras"] = list(value)
            for cam, arr in value.items():
                arrays[f"keypoints_2d.{cam}"] = arr
        elif f.name == "grf":
            meta["grf_sides"] = list(value)
            for side, load in value.items():
                for k in ("force", "point", "moment"):
                    arrays[f"grf.{side}.{k}"] = getattr(load, k)
        elif f.name == "aero":
            meta["aero_parts"] = {part: load.body for part, load in value.items()}
            for part, load in value.items():
                for k in ("force", "point", "moment"):
                    arrays[f"aero.{part}.{k}"] = getattr(load, k)
        elif f.name == "torque_contributions":
            meta["torque_coordinates"] = list(value)
            for coord, na in value.items():
                _named(arrays, meta["named"], f"torque_contributions.{coord}", na)
        else:
            meta[f.name] = value if not isinstance(value, tuple) else list(value)
    from takeoff.pipeline.cache import to_jsonable
    arrays["__meta__"] = np.array(json.dumps(to_jsonable(meta)))
    path = Path(path)
    with atomic_path(path) as tmp:
        with open(tmp, "wb") as fh:
            np.savez_compressed(fh, **arrays)
    return path


def load_result(path: str | Path) -> JumpResult:
    """Read a result written by ``save_result``; InputError naming the file if it is not one."""
    path = Path(path)
    if not path.is_file():
        raise InputError("result file not found (expected the <jump>.result.npz written by `takeoff process`)", path)
    not_result = "not a takeoff result file (expected the .result.npz a run writes)"
    try:
        with np.load(path, allow_pickle=False) as z:
            arrays = {k: z[k] for k in z.files}
        meta = json.loads(str(arrays.pop("__meta__")))
    except (OSError, ValueError, EOFError, KeyError, TypeError, AttributeError, zipfile.BadZipFile, zlib.error):
        raise InputError(not_result, path) from None
    if not isinstance(meta, dict) or meta.get("format") != FORMAT:
        found = meta.get("format") if isinstance(meta, dict) else None
        raise InputError(f"{not_result}: expected format {FORMAT!r}, found {found!r}", path)

    def named(key: str) -> NamedArray | None:
        m = meta["named"].get(key)
        return None if m is None else NamedArray(tuple(m["names"]), arrays[key], tuple(m["units"]))

    cameras = [CameraView(name=c["name"], K=arrays[f"cameras.{c['name']}.K"], dist=arrays[f"cameras.{c['name']}.dist"],
                          R=arrays[f"cameras.{c['name']}.R"], t=arrays[f"cameras.{c['name']}.t"],
                          image_size=tuple(c["image_size"]), video=c.get("video"),
                          frame_offset=float(c.get("frame_offset", 0.0))) for c in meta["cameras"]]
    return JumpResult(
        session=meta["session"], athlete=Athlete(**meta["athlete"]), jump=meta["jump"], time=arrays["time"],
        fps=float(meta["fps"]), release_index=meta["release_index"], cameras=cameras,
        keypoint_names=tuple(meta["keypoint_names"]),
        keypoints_2d={cam: arrays[f"keypoints_2d.{cam}"] for cam in meta["keypoint_cameras"]},
        points_3d=arrays["points_3d"], reprojection_error=arrays["reprojection_error"],
        coordinates=named("coordinates"), marker_error=arrays["marker_error"],
        body_names=tuple(meta["body_names"]), body_poses=arrays["body_poses"],
        posture_angles=named("posture_angles"), speed=arrays["speed"], com_position=arrays["com_position"],
        com_velocity=arrays["com_velocity"],
        grf={s: FootLoad(*(arrays[f"grf.{s}.{k}"] for k in ("force", "point", "moment"))) for s in meta["grf_sides"]},
        aero={p: BodyPartLoad(body, *(arrays[f"aero.{p}.{k}"] for k in ("force", "point", "moment")))
              for p, body in meta["aero_parts"].items()},
        joint_moments=named("joint_moments"), residuals=named("residuals"), activations=named("activations"),
        muscle_forces=named("muscle_forces"), reserves=named("reserves"), actuators=named("actuators"),
        generalized_forces=named("generalized_forces"),
        torque_contributions={c: named(f"torque_contributions.{c}") for c in meta["torque_coordinates"]},
        quality=meta.get("quality", {}), settings=meta.get("settings", {}),
        recorded_at=meta.get("recorded_at"), recorded_at_source=meta.get("recorded_at_source", ""),
        angular_momentum=arrays.get("angular_momentum"), rotation_rate=arrays.get("rotation_rate"))
