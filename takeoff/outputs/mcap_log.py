"""One MCAP log per jump, for Foxglove Studio / Lichtblick, using the Foxglove well-known Protobuf schemas
from ``foxglove-schemas-protobuf`` (no hand-written copies) and JSON channels for plot-ready time series.

Topics (log time = the synchronised video time of each frame, ``time_s``, in ns after the recording's start:
the result's ``recorded_at``, from session.toml or the video's creation time, else the 1970 epoch; messages in
log-time order):

- ``/camera/<cam>/image``        foxglove.CompressedImage (JPEG, downscaled; optional, needs the video)
- ``/camera/<cam>/keypoints``    foxglove.ImageAnnotations (2D keypoints in the image's pixels)
- ``/camera/<cam>/calibration``  foxglove.CameraCalibration (intrinsics + P, scaled to the image channel)
- ``/scene``                     foxglove.SceneUpdate: joint spheres, bone lines, GRF arrows at the feet,
                                 aerodynamic arrows per body part, the table surface
- ``/tf``                        foxglove.FrameTransforms: ``table`` -> every model body, ``table`` -> cameras
- ``/plot/<group>``              JSON time series (joint angles, GRF, joint moments, aerodynamics,
                                 activations, residuals, angular momentum) with fields named ``<name>_<unit>``
Metadata record ``takeoff``: athlete, jump, session, software version, settings, the recording time and its
source (``recorded_at``, ``time_origin``).
Frame: the table frame ``table`` (X along the table, Y up from its surface, Z right).
"""
from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from takeoff.fileio import atomic_path
from takeoff.outputs.figures import drag_lift_side, force_area, knee_extension_velocity
from takeoff.results import JumpResult

ARROW_SCALE = 1.0 / 1000.0   # m per N for force arrows (1 kN -> 1 m)
AERO_SCALE = 1.0 / 100.0     # m per N for aerodynamic arrows (100 N -> 1 m)

BONES = (
    ("left_shoulder", "right_shoulder"), ("left_hip", "right_hip"),
    ("left_shoulder", "left_hip"), ("right_shoulder", "right_hip"),
    ("left_shoulder", "left_elbow"), ("left_elbow", "left_wrist"),
    ("right_shoulder", "right_elbow"), ("right_elbow", "right_wrist"),
    ("left_hip", "left_knee"), ("left_knee", "left_ankle"), ("right_hip", "right_knee"),
    ("right_knee", "right_ankle"), ("left_ankle", "left_heel"), ("right_ankle", "right_heel"),
    ("left_heel", "left_big_toe"), ("right_heel", "right_big_toe"),
    ("left_heel", "left_foot_index"), ("right_heel", "right_foot_index"),
    ("left_ankle", "left_big_toe"), ("right_ankle", "right_big_toe"),
    ("neck", "head"), ("nose", "neck"),
)


def bones_for(names: tuple[str, ...]) -> list[tuple[int, int]]:
    """Index pairs of the bones whose two keypoints are both in ``names``."""
    idx = {n: i for i, n in enumerate(names)}
    return [(idx[a], idx[b]) for a, b in BONES if a in idx and b in idx]


def _ns(t: float) -> int:
    return int(round(t * 1e9))


def start_ns(recorded_at: str | None) -> int:
    """The log time (ns since the Unix epoch) of time 0: ``recorded_at`` (ISO 8601), or 0 when unknown."""
    if not recorded_at:
        return 0
    from datetime import datetime, timezone

    from takeoff.recording_time import parse_iso

    delta = parse_iso(recorded_at) - datetime(1970, 1, 1, tzinfo=timezone.utc)
    return (delta.days * 86_400 + delta.seconds) * 1_000_000_000 + delta.microseconds * 1_000


def _stamp(msg_ts, ns: int) -> None:
    msg_ts.FromNanoseconds(ns)


def _quat_from_matrix(R: np.ndarray) -> tuple[float, float, float, float]:
    from scipy.spatial.transform import Rotation
    x, y, z, w = Rotation.from_matrix(R).as_quat()
    return x, y, z, w


def _series_groups(r: JumpResult) -> dict[str, dict[str, np.ndarray]]:
    """Plot groups: topic suffix -> {field name with unit: (n,) values}."""
    g: dict[str, dict[str, np.ndarray]] = {}
    deg = np.degrees
    g["joint_angles"] = {f"{n}_{'deg' if u == 'rad' else u}": (deg(r.coordinates.values[:, i]) if u == "rad"
                                                                 else r.coordinates.values[:, i])
                         for i, (n, u) in enumerate(zip(r.coordinates.names, r.coordinates.units))}
    g["posture_angles"] = {f"{n}_deg": deg(r.posture_angles.values[:, i]) for i, n in enumerate(r.posture_angles.names)}
    g["posture_angles"]["knee_extension_velocity_deg_s"] = knee_extension_velocity(r)
    bw = r.body_weight
    grf = {}
    for side, load in r.grf.items():
        for k, axis in enumerate(("along", "normal", "lateral")):
            grf[f"{side}_{axis}_N"] = load.force[:, k]
            grf[f"{side}_{axis}_BW"] = load.force[:, k] / bw
    total_grf = sum(np.nan_to_num(load.force) for load in r.grf.values()) if r.grf else np.zeros((r.n_frames, 3))
    for k, axis in enumerate(("along", "normal", "lateral")):
        grf[f"total_{axis}_N"] = total_grf[:, k]
    grf["total_normal_BW"] = total_grf[:, 1] / bw
    g["grf"] = grf
    g["joint_moments"] = {f"{n}_{'Nm' if u.startswith('N') and 'm' in u else u}": r.joint_moments.values[:, i]
                          for i, (n, u) in enumerate(zip(r.joint_moments.names, r.joint_moments.units))}
    # drag, lift and side force in the air flow's axes (takeoff.outputs.figures); along / normal: the table's
    aero = {}
    total = np.zeros((r.n_frames, 3))
    for part, load in r.aero.items():
        total += np.nan_to_num(load.force)
        wind = drag_lift_side(r, np.nan_to_num(load.force))
        aero[f"{part}_drag_N"], aero[f"{part}_lift_N"] = wind[:, 0], wind[:, 1]
    wind = drag_lift_side(r, total)
    aero["total_drag_N"], aero["total_lift_N"], aero["total_side_N"] = wind.T
    aero["total_along_N"], aero["total_normal_N"] = total[:, 0], total[:, 1]
    aero["drag_area_m2"] = force_area(r, wind[:, 0])
    aero["speed_m_s"] = r.speed
    g["aerodynamics"] = aero
    g["residuals"] = {f"{n}_{u.replace('·', '')}": r.residuals.values[:, i]
                      for i, (n, u) in enumerate(zip(r.residuals.names, r.residuals.units))}
    if r.angular_momentum is not None:
        # about the CoM, table frame; forward = -z (head towards the skis)
        spin = {f"{ax}_kgm2_s": r.angular_momentum[:, k] for k, ax in enumerate("xyz")}
        spin["forward_kgm2_s"] = -r.angular_momentum[:, 2]
        spin["forward_rotation_rate_deg_s"] = -np.degrees(r.rotation_rate[:, 2])
        g["angular_momentum"] = spin
    err = np.where(np.isfinite(r.reprojection_error), r.reprojection_error, 0.0)
    count = np.isfinite(r.reprojection_error).sum(axis=1)
    g["quality"] = {"marker_rmse_m": r.marker_error,
                    "reprojection_mean_px": np.where(count > 0, err.sum(axis=1) / np.maximum(count, 1), np.nan)}
    if r.activations is not None:
        g["activations"] = {n: r.activations.values[:, i] for i, n in enumerate(r.activations.names)}
    if r.reserves is not None:
        g["reserves"] = {f"{n}_{u.replace('·', '')}": r.reserves.values[:, i]
                         for i, (n, u) in enumerate(zip(r.reserves.names, r.reserves.units))}
    if r.actuators is not None:
        g["actuators"] = {f"{n}_{u.replace('·', '')}": r.actuators.values[:, i]
                          for i, (n, u) in enumerate(zip(r.actuators.names, r.actuators.units))}
    return g


def _json_schema(fields: list[str]) -> bytes:
    """A /plot group's JSON Schema: every field a plain number. Foxglove's and Lichtblick's JSON Schema parser
    (``parseJsonSchema`` in their mcap-support) takes a single "type" per field and throws on a list such as
    ["number", "null"], which loses the whole topic; so a value that is not finite is left out of its frame's
    message instead of written as null (no field is required)."""
    props = {"time_s": {"type": "number", "description": "synchronised video time, s"},
             "time_to_release_s": {"type": "number",
                                   "description": "time from the release from the table, s (the report's time axis)"}}
    props.update({f: {"type": "number"} for f in fields})
    return json.dumps({"type": "object", "properties": props, "required": ["time_s"]}).encode()


def video_frame_indices(time: np.ndarray, fps: float, offset: float) -> np.ndarray:
    """(n,) int: the frame of a camera's video each analysed frame was computed from. Row i of the result is
    the synchronised frame ``time[i] * fps`` (the clip may start after frame 0), which is that camera's video
    frame ``time[i] * fps + offset`` (``offset``: its synchronisation shift, frames)."""
    return np.round(np.asarray(time, float) * fps + offset).astype(int)


def _image_frames(video: str, targets: np.ndarray, scale: float):
    """Yield (index, JPEG bytes, width, height) for each analysed frame ``index``: video frame ``targets[index]``
    (non-decreasing; frames before the video's start are skipped)."""
    import cv2
    cap = cv2.VideoCapture(video)
    if not cap.isOpened():
        return
    try:
        pos = -1
        frame = None
        for i, target in enumerate(int(v) for v in targets):
            if target < 0:
                continue
            while pos < target:
                ok, frame = cap.read()
                if not ok:
                    return
                pos += 1
            small = cv2.resize(frame, None, fx=scale, fy=scale, interpolation=cv2.INTER_AREA) if scale != 1 else frame
            ok, buf = cv2.imencode(".jpg", small, [cv2.IMWRITE_JPEG_QUALITY, 70])
            if ok:
                yield i, buf.tobytes(), small.shape[1], small.shape[0]
    finally:
        cap.release()


def image_note(camera: str, shown: int, n_frames: int, offset: float) -> str | None:
    """What to tell of a camera's video frames in the log when fewer than the analysed frames have one (None
    when all have): the analysed frames its synchronisation shift moves outside its video, or an unreadable end."""
    if shown >= n_frames:
        return None
    why = (f"its synchronisation shift of {offset:+.2f} frames puts the others outside its video"
           if abs(offset) >= 0.5 else "the others could not be read from its video")
    return f"camera {camera}: {shown} of the {n_frames} analysed frames have a video image in the log ({why})"


def write_mcap(result: JumpResult, path: str | Path, images: bool = True, image_scale: float = 0.5,
               table_length_m: float | None = None, table_width_m: float = 3.0,
               notes: list[str] | None = None) -> Path:
    """Write the jump's MCAP log to ``path`` atomically; ``images`` adds downscaled video frames. The table is
    drawn ``table_length_m`` long (default: the session's, from the result's settings, else 6.45 m). ``notes``:
    a list to which a line is appended for each camera whose video shows fewer than the analysed frames (also
    in the log's ``takeoff_images`` metadata)."""
    from foxglove_schemas_protobuf.ArrowPrimitive_pb2 import ArrowPrimitive
    from foxglove_schemas_protobuf.CameraCalibration_pb2 import CameraCalibration
    from foxglove_schemas_protobuf.Color_pb2 import Color
    from foxglove_schemas_protobuf.CompressedImage_pb2 import CompressedImage
    from foxglove_schemas_protobuf.CubePrimitive_pb2 import CubePrimitive
    from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms
    from foxglove_schemas_protobuf.ImageAnnotations_pb2 import ImageAnnotations
    from foxglove_schemas_protobuf.LinePrimitive_pb2 import LinePrimitive
    from foxglove_schemas_protobuf.Point2_pb2 import Point2
    from foxglove_schemas_protobuf.Point3_pb2 import Point3
    from foxglove_schemas_protobuf.PointsAnnotation_pb2 import PointsAnnotation
    from foxglove_schemas_protobuf.SceneUpdate_pb2 import SceneUpdate
    from foxglove_schemas_protobuf.SpherePrimitive_pb2 import SpherePrimitive
    from mcap.well_known import MessageEncoding, SchemaEncoding
    from mcap_protobuf.writer import Writer

    from takeoff import __version__

    from mcap_protobuf.schema import register_schema

    r = result
    path = Path(path)
    if table_length_m is None:
        table_length_m = float(r.settings.get("table_length_m") or 6.45)

    def color(rr, gg, bb, a=1.0):
        return Color(r=rr, g=gg, b=bb, a=a)

    def arrow(origin, vec, scale, col, diameter=0.03):
        """An ArrowPrimitive from ``origin`` along ``vec * scale`` (m); arrows point along +X of their pose."""
        vx, vy, vz = (float(v) for v in vec)
        norm = math.sqrt(vx * vx + vy * vy + vz * vz)
        length = norm * scale
        a = ArrowPrimitive(shaft_length=max(length - 0.08, 0.0), shaft_diameter=diameter, head_length=min(0.08, length),
                           head_diameter=2.5 * diameter, color=col)
        a.pose.position.x, a.pose.position.y, a.pose.position.z = (float(v) for v in origin)
        dx, dy, dz = vx / (norm + 1e-12), vy / (norm + 1e-12), vz / (norm + 1e-12)
        # rotation taking +X onto d: axis = X x d = (0, -dz, dy), angle = acos(dx)
        s_ = math.hypot(dy, dz)
        if s_ < 1e-9:
            qx, qy, qz, qw = (0.0, 0.0, 0.0, 1.0) if dx > 0 else (0.0, 0.0, 1.0, 0.0)
        else:
            half = math.atan2(s_, dx) / 2
            k = math.sin(half) / s_
            qx, qy, qz, qw = 0.0, -dz * k, dy * k, math.cos(half)
        a.pose.orientation.x, a.pose.orientation.y, a.pose.orientation.z, a.pose.orientation.w = qx, qy, qz, qw
        return a

    groups = _series_groups(r)
    bones = bones_for(r.keypoint_names)
    from scipy.spatial.transform import Rotation
    poses = np.nan_to_num(r.body_poses.reshape(-1, 4, 4))
    poses[:, :3, :3] += np.eye(3) * (np.abs(poses[:, :3, :3]).sum(axis=(1, 2)) == 0)[:, None, None]
    body_quats = Rotation.from_matrix(poses[:, :3, :3]).as_quat().reshape(r.n_frames, len(r.body_names), 4)
    cam_quats = {cam.name: _quat_from_matrix(cam.R.T) for cam in r.cameras}
    with atomic_path(path) as tmp, open(tmp, "wb") as fh:
        w = Writer(fh)
        raw = w._writer  # the underlying mcap.writer.Writer: JSON channels, and one schema record per Protobuf type
        proto_schemas: dict[str, int] = {}
        proto_channels: dict[str, int] = {}

        def put(topic: str, message, ns: int, sequence: int) -> None:
            if topic not in proto_channels:
                kind = type(message).DESCRIPTOR.full_name
                if kind not in proto_schemas:
                    proto_schemas[kind] = register_schema(raw, type(message))
                proto_channels[topic] = raw.register_channel(topic=topic, message_encoding=MessageEncoding.Protobuf,
                                                             schema_id=proto_schemas[kind])
            raw.add_message(channel_id=proto_channels[topic], log_time=ns, publish_time=ns, sequence=sequence,
                            data=message.SerializeToString())

        meta = {"athlete_id": r.athlete.id, "athlete_name": r.athlete.name, "height_m": f"{r.athlete.height_m}",
                "mass_kg": f"{r.athlete.mass_kg}", "equipment_kg": f"{r.athlete.equipment_kg}", "jump": r.jump,
                "session": r.session,
                "software": f"takeoff {__version__}", "fps": f"{r.fps}",
                "release_time_s": "" if r.release_index is None else f"{r.time[r.release_index]:.4f}",
                "frame": "table: X along the table (travel), Y normal up, Z right",
                "settings": json.dumps(r.settings, default=str),
                # what the report's cover warns about (one per line), and the camera time offsets (frames)
                "warnings": "\n".join(r.quality.get("warnings") or []),
                "sync_offsets_frames": json.dumps(r.quality.get("sync_offsets_frames") or {}),
                "recorded_at": r.recorded_at or "",
                "arrow_scales": (f"GRF arrows {ARROW_SCALE * 1000:g} m per kN; aerodynamic arrows "
                                 f"{AERO_SCALE * 100:g} m per 100 N"),
                "time_origin": (f"log time = recorded_at + time_s (recorded_at from {r.recorded_at_source}"
                                + ("" if r.recorded_at_source.startswith("session.toml") else
                                   "; a container's time may be the camera's local time or the file's, not the "
                                   "clip's: give recorded_at in session.toml to be sure") + ")"
                                if r.recorded_at else "log time = time_s after 1970-01-01 (no recording time "
                                "known: give recorded_at in session.toml)")}
        w.add_metadata("takeoff", meta)
        json_channels = {}
        for name, fields in groups.items():
            sid = raw.register_schema(name=f"takeoff.{name}", encoding=SchemaEncoding.JSONSchema,
                                      data=_json_schema(list(fields)))
            json_channels[name] = raw.register_channel(topic=f"/plot/{name}", message_encoding=MessageEncoding.JSON,
                                                       schema_id=sid)
        videos = {}   # camera -> iterator of (frame, JPEG, width, height), read along with the other messages
        if images:
            for cam in r.cameras:
                if cam.video and Path(cam.video).exists():
                    videos[cam.name] = _image_frames(cam.video, video_frame_indices(r.time, r.fps, cam.frame_offset),
                                                     image_scale)
        pending = {name: next(it, None) for name, it in videos.items()}
        shown = {name: 0 for name in videos}
        base_ns = start_ns(r.recorded_at)
        to_release = ([None] * r.n_frames if r.release_index is None
                      else [float(t - r.time[r.release_index]) for t in r.time])
        for i in range(r.n_frames):
            ns = base_ns + _ns(float(r.time[i]))
            # --- time series
            for name, fields in groups.items():
                row = {"time_s": float(r.time[i])}
                if to_release[i] is not None:
                    row["time_to_release_s"] = to_release[i]
                row.update({k: float(v[i]) for k, v in fields.items() if np.isfinite(v[i])})
                raw.add_message(channel_id=json_channels[name], log_time=ns, publish_time=ns, sequence=i,
                                data=json.dumps(row).encode())
            # --- transforms
            tfs = FrameTransforms()
            for b, body in enumerate(r.body_names):
                T = r.body_poses[i, b]
                if not np.isfinite(T).all():
                    continue
                tf = tfs.transforms.add(parent_frame_id="table", child_frame_id=body)
                _stamp(tf.timestamp, ns)
                tf.translation.x, tf.translation.y, tf.translation.z = (float(v) for v in T[:3, 3])
                (tf.rotation.x, tf.rotation.y, tf.rotation.z, tf.rotation.w) = (float(v) for v in body_quats[i, b])
            for cam in r.cameras:
                tf = tfs.transforms.add(parent_frame_id="table", child_frame_id=f"camera_{cam.name}")
                _stamp(tf.timestamp, ns)
                Rwc = cam.R.T
                c = -Rwc @ cam.t
                tf.translation.x, tf.translation.y, tf.translation.z = (float(v) for v in c)
                (tf.rotation.x, tf.rotation.y, tf.rotation.z, tf.rotation.w) = cam_quats[cam.name]
            put("/tf", tfs, ns, i)
            # --- 3D scene
            scene = SceneUpdate()
            ent = scene.entities.add(frame_id="table", id="athlete", frame_locked=False)
            _stamp(ent.timestamp, ns)
            pts = r.points_3d[i]
            for k, p in enumerate(pts):
                if np.isfinite(p).all():
                    s = SpherePrimitive(color=color(0.1, 0.6, 1.0))
                    s.pose.position.x, s.pose.position.y, s.pose.position.z = (float(v) for v in p)
                    s.pose.orientation.w = 1.0
                    s.size.x = s.size.y = s.size.z = 0.05
                    ent.spheres.append(s)
            line = LinePrimitive(type=LinePrimitive.LINE_LIST, thickness=0.02, scale_invariant=False,
                                 color=color(0.9, 0.9, 0.9))
            line.pose.orientation.w = 1.0
            for a, b in bones:
                if np.isfinite(pts[a]).all() and np.isfinite(pts[b]).all():
                    line.points.append(Point3(x=float(pts[a][0]), y=float(pts[a][1]), z=float(pts[a][2])))
                    line.points.append(Point3(x=float(pts[b][0]), y=float(pts[b][1]), z=float(pts[b][2])))
            ent.lines.append(line)
            forces = scene.entities.add(frame_id="table", id="forces", frame_locked=False)
            _stamp(forces.timestamp, ns)
            for side, load in r.grf.items():
                f = load.force[i]
                if np.isfinite(f).all() and np.linalg.norm(f) > 1.0:
                    forces.arrows.append(arrow(load.point[i], f, ARROW_SCALE, color(1.0, 0.3, 0.1)))
            for part, load in r.aero.items():
                f = load.force[i]
                if np.isfinite(f).all() and np.isfinite(load.point[i]).all() and np.linalg.norm(f) > 0.1:
                    forces.arrows.append(arrow(load.point[i], f, AERO_SCALE, color(0.2, 1.0, 0.4), 0.015))
            table = scene.entities.add(frame_id="table", id="table", frame_locked=False)
            _stamp(table.timestamp, ns)
            cube = CubePrimitive(color=color(0.8, 0.85, 0.95, 0.6))
            cube.pose.position.x, cube.pose.position.y = -table_length_m / 2, -0.01
            cube.pose.orientation.w = 1.0
            cube.size.x, cube.size.y, cube.size.z = table_length_m, 0.02, table_width_m
            table.cubes.append(cube)
            put("/scene", scene, ns, i)
            # --- per camera: calibration + keypoints
            for cam in r.cameras:
                kp = r.keypoints_2d.get(cam.name)
                s = image_scale if cam.name in videos else 1.0
                cal = CameraCalibration(frame_id=f"camera_{cam.name}", width=int(cam.image_size[0] * s),
                                        height=int(cam.image_size[1] * s), distortion_model="plumb_bob")
                _stamp(cal.timestamp, ns)
                K = np.diag([s, s, 1.0]) @ cam.K
                cal.D.extend(float(v) for v in cam.dist)
                cal.K.extend(float(v) for v in K.ravel())
                cal.R.extend([1.0, 0, 0, 0, 1.0, 0, 0, 0, 1.0])
                cal.P.extend(float(v) for v in np.hstack([K, np.zeros((3, 1))]).ravel())
                put(f"/camera/{cam.name}/calibration", cal, ns, i)
                if kp is not None:
                    ann = ImageAnnotations()
                    pa = ann.points.add(type=PointsAnnotation.POINTS, thickness=6.0,
                                        outline_color=color(1.0, 0.9, 0.1), fill_color=color(1.0, 0.9, 0.1))
                    _stamp(pa.timestamp, ns)
                    for x, y, conf in kp[i]:
                        if np.isfinite(x) and np.isfinite(y):
                            pa.points.append(Point2(x=float(x) * s, y=float(y) * s))
                    # the stick figure over the video: the bones whose two keypoints this camera placed
                    sticks = ann.points.add(type=PointsAnnotation.LINE_LIST, thickness=2.0,
                                            outline_color=color(0.1, 0.6, 1.0))
                    _stamp(sticks.timestamp, ns)
                    for a, b in bones:
                        if np.isfinite(kp[i][a, :2]).all() and np.isfinite(kp[i][b, :2]).all():
                            sticks.points.extend([Point2(x=float(kp[i][a, 0]) * s, y=float(kp[i][a, 1]) * s),
                                                  Point2(x=float(kp[i][b, 0]) * s, y=float(kp[i][b, 1]) * s)])
                    put(f"/camera/{cam.name}/keypoints", ann, ns, i)
                got = pending.get(cam.name)
                if got is not None and got[0] == i:
                    jpeg = got[1]
                    img = CompressedImage(frame_id=f"camera_{cam.name}", format="jpeg", data=jpeg)
                    _stamp(img.timestamp, ns)
                    put(f"/camera/{cam.name}/image", img, ns, i)
                    shown[cam.name] += 1
                    pending[cam.name] = next(videos[cam.name], None)
        if videos:
            offsets = {cam.name: cam.frame_offset for cam in r.cameras}
            found = {c: image_note(c, k, r.n_frames, offsets[c]) for c, k in shown.items()}
            w.add_metadata("takeoff_images", {c: (found[c] or f"{k} of the {r.n_frames} analysed frames")
                                              for c, k in shown.items()})
            if notes is not None:
                notes += [v for v in found.values() if v]
        w.finish()
    return path
