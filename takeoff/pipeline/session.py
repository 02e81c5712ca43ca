"""The session folder: ``session.toml`` (hill, cameras, athletes, jumps, processing) and the files it names.

Layout (all paths in session.toml are relative to the session folder)::

    SESSION/
      session.toml                      this file; ``takeoff init SESSION`` writes a commented template
      videos/<athlete>_<jump>_<camera>.mp4   (naming rule configurable, or an explicit [[jumps.list]])
      calibration/                      cameras.toml | *.qca.txt | frame.csv + <camera>_points.csv
      keypoints/<athlete>_<jump>/<camera>_json|<camera>.csv   optional precomputed 2D keypoints

``load_session`` validates everything a jump needs before any processing starts, and every error names the
file and the fix. Nothing here runs a stage.
"""
from __future__ import annotations

import difflib
import math
import re
import tomllib
from dataclasses import dataclass, field
from datetime import date, datetime
from pathlib import Path
from typing import Any

from takeoff.errors import InputError

TEMPLATE = Path(__file__).with_name("session_template.toml")
VIDEO_SUFFIXES = (".mp4", ".avi", ".mov", ".mkv", ".m4v", ".mts")


@dataclass(frozen=True)
class Hill:
    name: str
    table_inclination_rad: float
    table_length_m: float
    friction: float
    air_density_kg_m3: float | None
    altitude_m: float | None
    temperature_c: float | None
    wind_m_s: tuple[float, float, float]


@dataclass(frozen=True)
class CameraSetup:
    names: tuple[str, ...]
    fps: float
    calibration: Path | None                 # .toml or .qca.txt
    calibration_frame: Path | None           # control points (name,x,y,z)
    calibration_points: dict[str, Path]      # camera -> digitised image points (name,u,v)
    lens_distortion: bool
    # the calibration's world axes (canonical names, calibration.camera.axis_name): the one that points up (normal
    # to the table) and the one along the direction of travel; stage_cameras turns them into Y and X
    up: str = "y"
    forward: str = "x"
    up_setting: str = "auto"                 # as written in session.toml ("auto" where absent)
    forward_setting: str = "auto"


@dataclass(frozen=True)
class AthleteSpec:
    id: str
    name: str
    height_m: float
    mass_kg: float              # body mass as weighed in the jumping suit (and helmet)
    equipment_kg: float = 0.0   # skis, bindings and boots, carried at the feet


@dataclass(frozen=True)
class JumpSpec:
    athlete: str
    jump: str
    videos: dict[str, Path]
    keypoints: dict[str, Path]
    release_frame: int | None = None
    recorded_at: datetime | None = None   # UTC wall-clock time of the clip's time 0 (else the videos' own)

    @property
    def key(self) -> str:
        return f"{self.athlete}_{self.jump}"


@dataclass(frozen=True)
class Processing:
    pose_backend: str = "rtmpose"
    skeleton: str = "halpe26"
    sync: str = "event"
    offsets: dict[str, float] = field(default_factory=dict)
    min_confidence: float = 0.3
    max_reprojection_px: float = 15.0
    filter_cutoff_hz: float | None = None
    extra: dict[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class Session:
    folder: Path
    name: str
    hill: Hill
    cameras: CameraSetup
    athletes: dict[str, AthleteSpec]
    jumps: tuple[JumpSpec, ...]
    processing: Processing
    raw: dict[str, Any]

    @property
    def file(self) -> Path:
        return self.folder / "session.toml"


def write_template(folder: str | Path) -> Path:
    """Write a commented ``session.toml`` template into ``folder`` (never over an existing one)."""
    from takeoff.fileio import atomic_write_text

    folder = Path(folder)
    target = folder / "session.toml"
    if target.exists():
        raise InputError("session.toml already exists; edit it, or init another folder", target)
    for sub in ("videos", "calibration", "keypoints"):
        (folder / sub).mkdir(parents=True, exist_ok=True)
    return atomic_write_text(target, TEMPLATE.read_text())


# --- session.toml checks: every table's keys, every value's type and range ----------------------------------
KEYS = {
    "top level": ("session", "hill", "cameras", "athletes", "jumps", "processing"),
    "session": ("name",),
    "hill": ("name", "table_inclination_deg", "table_length_m", "friction", "air_density_kg_m3", "altitude_m",
             "temperature_c", "wind_m_s"),
    "cameras": ("names", "fps", "calibration", "calibration_frame", "calibration_points", "lens_distortion", "up",
                "forward"),
    "athletes": ("id", "name", "height_m", "mass_kg", "equipment_kg"),
    "jumps": ("rule", "list"),
    "jumps.list": ("athlete", "jump", "videos", "keypoints", "release_frame", "recorded_at"),
    # refine_sync (bool) and pose (the pose backend's settings) are the free-form settings the stages read
    "processing": ("pose_backend", "skeleton", "sync", "offsets", "min_confidence", "max_reprojection_px",
                   "filter_cutoff_hz", "refine_sync", "pose"),
}
KINDS = {   # kind -> (test, what the message says is expected)
    "number": (lambda v: isinstance(v, (int, float)) and not isinstance(v, bool), "a number"),
    "integer": (lambda v: isinstance(v, int) and not isinstance(v, bool), "a whole number (no quotes, no decimals)"),
    "bool": (lambda v: isinstance(v, bool), "true or false (a TOML boolean, without quotes)"),
    "string": (lambda v: isinstance(v, str), 'a string in quotes ("...")'),
    "name": (lambda v: isinstance(v, (str, int)) and not isinstance(v, bool), 'a name in quotes ("...")'),
    "table": (lambda v: isinstance(v, dict), "a table ({ key = value, ... } or a [section])"),
    "list": (lambda v: isinstance(v, list), "a list [ ... ]"),
}


def _found(value) -> str:
    kind = {bool: "a boolean", str: "a string", dict: "a table", list: "a list"}.get(type(value))
    return f"{value!r} ({kind})" if kind else repr(value)


def _label(section: str) -> str:
    """``[hill]`` for a table name; a label already in brackets (``[[jumps.list]] entry 2:``) as it is."""
    return section if section.startswith("[") else f"[{section}]"


def _suggest(word: str, options) -> str:
    """``; did you mean 'x'?`` for the option closest to ``word``, or ''."""
    close = difflib.get_close_matches(word, list(options), n=1, cutoff=0.6)
    return f"; did you mean {close[0]!r}?" if close else ""


def _known(table: dict, keys: str, file: Path, where: str | None = None, allowed=None) -> None:
    """InputError naming session.toml, the table and the first key of ``table`` not in ``allowed`` (default
    ``KEYS[keys]``), with the closest known key."""
    allowed = KEYS[keys] if allowed is None else allowed
    for key in table:
        if key not in allowed:
            hint = _suggest(key, allowed) or f"; known keys: {', '.join(allowed)}"
            parent = keys.rpartition(".")[0]
            where = where or ("at the top level" if keys == "top level" else f"in [{keys}]")
            if key in KEYS.get(parent, ()):   # TOML puts every line after a [sub.table] header into it
                header = f"[[{keys}]]" if where.startswith("in [[") else f"[{keys}]"
                hint = f"; {key} belongs to [{parent}]: write it above the first {header}"
            raise InputError(f"unknown key {key!r} {where}{hint}", file)


def _value(table: dict, key: str, kind: str, file: Path, section: str, default=None):
    """``table[key]`` checked to be of ``kind`` (a key of KINDS), or ``default`` when absent."""
    if key not in table:
        return default
    value = table[key]
    test, expected = KINDS[kind]
    if not test(value):
        raise InputError(f"{_label(section)} {key} must be {expected}, found {_found(value)}", file)
    return value


def _table(raw: dict, key: str, file: Path) -> dict:
    """Top-level table ``[key]`` ({} when absent), its keys checked."""
    if key in raw and not isinstance(raw[key], dict):
        raise InputError(f"{key} must be a table [{key}] with key = value lines, found {_found(raw[key])}", file)
    value = raw.get(key, {})
    _known(value, key, file)
    return value


def _tables(table: dict, key: str, file: Path, name: str) -> list[dict]:
    """Array of tables ``[[name]]``, each entry's keys checked."""
    value = table.get(key, [])
    if isinstance(value, dict):
        raise InputError(f"write [[{name}]] (double brackets, one block per entry), not [{name}]", file)
    if not isinstance(value, list) or not all(isinstance(v, dict) for v in value):
        raise InputError(f"{name} must be blocks [[{name}]] with key = value lines, found {_found(value)}", file)
    for i, entry in enumerate(value):
        _known(entry, name, file, f"in [[{name}]] entry {i + 1}")
    return value


def _mapping(table: dict, key: str, kind: str, file: Path, section: str) -> dict:
    """A table whose every value is of ``kind`` (camera -> path, camera -> offset)."""
    value = _value(table, key, "table", file, section, {})
    test, expected = KINDS[kind]
    for k, v in value.items():
        if not test(v):
            raise InputError(f"{_label(section)} {key}.{k} must be {expected}, found {_found(v)}", file)
    return value


def _number(table: dict, key: str, file: Path, section: str, default=None, positive=False,
            check=None) -> float | None:
    """A number (or ``default``); > 0 with ``positive``; ``check`` = (test, expected) for other ranges."""
    value = _value(table, key, "number", file, section)
    if value is None:
        return default
    if not math.isfinite(value):
        raise InputError(f"{_label(section)} {key} must be a finite number, found {value}", file)
    if positive and value <= 0:
        raise InputError(f"{_label(section)} {key} must be > 0, found {value}", file)
    if check is not None and not check[0](value):
        raise InputError(f"{_label(section)} {key} must be {check[1]}, found {value}", file)
    return float(value)


def _path(folder: Path, value: str | None) -> Path | None:
    return None if value in (None, "") else (folder / value)


def _wind(h: dict, file: Path) -> tuple[float, float, float]:
    wind = h.get("wind_m_s", [0.0, 0.0, 0.0])
    if not isinstance(wind, list) or len(wind) != 3 or not all(KINDS["number"][0](w) and math.isfinite(w)
                                                                for w in wind):
        raise InputError(f"[hill] wind_m_s must be 3 numbers [x, y, z] in m/s (the wind velocity in the table "
                         f"frame; head wind is negative x), found {_found(wind)}", file)
    return tuple(float(w) for w in wind)   # type: ignore[return-value]


def _world_axes(c: dict, file: Path, source: Path | None) -> tuple[str, str, str, str]:
    """[cameras] up and forward: as written ("auto" where absent) and resolved to the calibration's axes by the
    rule `takeoff triangulate --up/--forward` follows (calibration.calibration_up / calibration_forward)."""
    from calibration.camera import FORWARD_CHOICES, UP_CHOICES, axis_name, calibration_forward, calibration_up

    given = {}
    for key, choices, what in (
            ("up", UP_CHOICES, "the calibration's axis that points up, normal to the table: auto = z for a Qualisys "
                               ".qca.txt (a Z-up lab), y otherwise"),
            ("forward", FORWARD_CHOICES, "the calibration's axis along the direction of travel, which becomes the "
                                         "table frame's X: auto = y with up z (as Pose2Sim), x with up y")):
        value = _value(c, key, "string", file, "cameras", "auto")
        try:
            given[key] = "auto" if value.strip().lower() == "auto" else axis_name(value)
        except ValueError:
            given[key] = None
        if given[key] not in choices:
            raise InputError(f"[cameras] {key} must be one of {', '.join(repr(v) for v in choices)} ({what}), found "
                             f"{value!r}", file)
    up = calibration_up(given["up"], source)
    try:
        forward = calibration_forward(up, given["forward"])
    except ValueError as exc:
        note = f" (up = 'auto' reads {source.name if source else 'this calibration'} as {up} up)" \
            if given["up"] == "auto" else ""
        raise InputError(f"[cameras] {exc}{note}", file) from None
    return given["up"], given["forward"], up, forward


def _processing(p: dict, file: Path, cameras: tuple[str, ...]) -> Processing:
    """[processing], every value checked; pose_backend and skeleton against the accepted names."""
    from takeoff.keypoints import skeleton_names
    from takeoff.pose.backends import BACKENDS

    s = "processing"
    backend = _value(p, "pose_backend", "string", file, s, "rtmpose")
    if backend not in BACKENDS:
        raise InputError(f"[processing] pose_backend must be one of {', '.join(BACKENDS)}, found {backend!r}"
                         f"{_suggest(backend, BACKENDS)}", file)
    skeleton = _value(p, "skeleton", "string", file, s, "halpe26")
    try:
        skeleton_names(skeleton)
    except InputError as exc:
        raise InputError(f"[processing] skeleton: {exc.message}", file) from None
    sync = _value(p, "sync", "string", file, s, "event")
    if sync not in ("event", "xcorr", "fixed"):
        raise InputError(f"[processing] sync must be event, xcorr or fixed, found {sync!r}", file)
    offsets = _mapping(p, "offsets", "number", file, s)
    for cam, off in offsets.items():
        if not math.isfinite(off):
            raise InputError(f"[processing] offsets.{cam} must be a finite number of frames, found {off}", file)
    odd = sorted(set(offsets) - set(cameras))
    if odd:
        raise InputError(f"[processing] offsets names cameras {odd} that [cameras] names lacks", file)
    extra = {}
    if "refine_sync" in p:
        extra["refine_sync"] = _value(p, "refine_sync", "bool", file, s)
    if "pose" in p:
        extra["pose"] = _pose_settings(_value(p, "pose", "table", file, s), file)
    return Processing(
        pose_backend=backend, skeleton=skeleton, sync=sync, offsets={str(k): float(v) for k, v in offsets.items()},
        min_confidence=_number(p, "min_confidence", file, s, 0.3, check=(lambda v: 0 <= v <= 1, "in [0, 1]")),
        max_reprojection_px=_number(p, "max_reprojection_px", file, s, 15.0, positive=True),
        filter_cutoff_hz=_number(p, "filter_cutoff_hz", file, s, positive=True), extra=extra)


def _pose_settings(pose: dict, file: Path) -> dict:
    """[processing.pose]: the pose backend's settings (RTMPoseBackend's fields), names and types checked."""
    import dataclasses

    from takeoff.pose.backends import RTMPoseBackend

    kinds = {"str": "string", "int": "integer", "float": "number", "bool": "bool"}
    fields = {f.name: kinds[str(f.type).split()[0]] for f in dataclasses.fields(RTMPoseBackend)
              if f.init and f.name != "name" and not f.name.startswith("_")}
    _known(pose, "processing.pose", file, allowed=tuple(fields))
    for key in pose:
        _value(pose, key, fields[key], file, "processing.pose")
    return dict(pose)


def load_session(folder: str | Path) -> Session:
    """Read and validate ``folder/session.toml``; resolve jumps; check the files they name exist."""
    folder = Path(folder)
    file = folder / "session.toml"
    if not folder.is_dir():
        raise InputError("session folder not found", folder)
    if not file.is_file():
        raise InputError("no session.toml here; create one with `takeoff init FOLDER`", file)
    try:
        raw = tomllib.loads(file.read_text(encoding="utf-8"))
    except tomllib.TOMLDecodeError as exc:
        raise InputError(f"not valid TOML: {exc}", file) from None
    _known(raw, "top level", file)

    h = _table(raw, "hill", file)
    density = _number(h, "air_density_kg_m3", file, "hill", positive=True)
    altitude = _number(h, "altitude_m", file, "hill")
    temperature = _number(h, "temperature_c", file, "hill")
    if density is None and altitude is None:
        raise InputError("[hill] needs air_density_kg_m3, or altitude_m (and temperature_c)", file)
    hill = Hill(
        name=str(_value(h, "name", "name", file, "hill", "")),
        table_inclination_rad=math.radians(_number(h, "table_inclination_deg", file, "hill", default=10.5,
                                                   check=(lambda v: 0 <= v < 45, ">= 0 and < 45 (degrees)"))),
        table_length_m=_number(h, "table_length_m", file, "hill", default=6.45, positive=True),
        friction=_number(h, "friction", file, "hill", default=0.018,
                         check=(lambda v: 0 <= v < 1, ">= 0 and < 1 (the ski-snow friction coefficient)")),
        air_density_kg_m3=density, altitude_m=altitude, temperature_c=temperature,
        wind_m_s=_wind(h, file))  # type: ignore[arg-type]

    c = _table(raw, "cameras", file)
    if not c or not c.get("names"):
        raise InputError("[cameras] names = [...] is missing (two or more camera names)", file)
    names_list = _value(c, "names", "list", file, "cameras")
    if not all(KINDS["name"][0](n) for n in names_list):
        raise InputError(f"[cameras] names must be a list of names in quotes, found {names_list!r}", file)
    names = tuple(str(n) for n in names_list)
    if len(names) < 2:
        raise InputError(f"[cameras] needs two or more cameras for triangulation, found {list(names)}", file)
    if len(set(names)) < len(names):
        raise InputError(f"[cameras] names lists a camera twice: {list(names)}", file)
    fps = _number(c, "fps", file, "cameras", positive=True)
    if fps is None:
        raise InputError("[cameras] fps is missing (frames per second of the videos, e.g. 120)", file)
    calib = _path(folder, _value(c, "calibration", "string", file, "cameras"))
    calib_frame = _path(folder, _value(c, "calibration_frame", "string", file, "cameras"))
    calib_points = {str(k): folder / v for k, v in _mapping(c, "calibration_points", "string", file,
                                                            "cameras").items()}
    if calib is None and calib_frame is None:
        raise InputError("[cameras] needs calibration = 'FILE.toml|FILE.qca.txt' or calibration_frame + "
                         "calibration_points", file)
    for p in [calib, calib_frame, *calib_points.values()]:
        if p is not None and not p.exists():
            raise InputError(f"calibration file named in {file.name} does not exist; fix the path in [cameras]", p)
    if calib_frame is not None:
        missing = [n for n in names if n not in calib_points]
        if missing:
            raise InputError(f"[cameras] calibration_points lacks cameras {missing}", file)
    up_setting, forward_setting, up, forward = _world_axes(c, file, calib if calib is not None else calib_frame)
    cameras = CameraSetup(names=names, fps=fps, calibration=calib, calibration_frame=calib_frame,
                          calibration_points=calib_points,
                          lens_distortion=_value(c, "lens_distortion", "bool", file, "cameras", False),
                          up=up, forward=forward, up_setting=up_setting, forward_setting=forward_setting)

    athletes: dict[str, AthleteSpec] = {}
    for i, a in enumerate(_tables(raw, "athletes", file, "athletes")):
        aid = str(_value(a, "id", "name", file, f"[[athletes]] entry {i + 1}:", "")).strip()
        if not aid:
            raise InputError(f"[[athletes]] entry {i + 1} has no id", file)
        height = _number(a, "height_m", file, f"athletes {aid}", positive=True)
        mass = _number(a, "mass_kg", file, f"athletes {aid}", positive=True)
        if height is None or mass is None:
            raise InputError(f"athlete {aid} needs height_m and mass_kg (scaling and strength depend on them)", file)
        if not 1.2 < height < 2.3:
            raise InputError(f"athlete {aid}: height_m = {height} is not a plausible height in metres", file)
        if not 20 <= mass <= 200:
            raise InputError(f"athlete {aid}: mass_kg = {mass} is not a plausible body mass in kilograms "
                             "(expected 20-200)", file)
        if aid in athletes:
            raise InputError(f"[[athletes]] entry {i + 1}: id {aid!r} is already the id of an earlier entry; each "
                             "athlete needs an id of their own (the videos' {athlete} part names it)", file)
        equipment = _number(a, "equipment_kg", file, f"athletes {aid}", 0.0,
                            check=(lambda v: 0 <= v <= 30, "0-30 kg (skis, bindings and boots together)"))
        athletes[aid] = AthleteSpec(aid, str(_value(a, "name", "name", file, f"athletes {aid}", aid)), height, mass,
                                    equipment)
    if not athletes:
        raise InputError("no [[athletes]] in the session", file)

    processing = _processing(_table(raw, "processing", file), file, names)
    if processing.filter_cutoff_hz is not None and processing.filter_cutoff_hz >= fps / 2:
        raise InputError(f"[processing] filter_cutoff_hz = {processing.filter_cutoff_hz:g} must be below half the "
                         f"frame rate ({fps / 2:g} Hz at fps = {fps:g}); leave it out for Winter's residual analysis",
                         file)
    jumps = _resolve_jumps(folder, file, _table(raw, "jumps", file), names, athletes)
    session = _table(raw, "session", file)
    return Session(folder=folder, name=str(_value(session, "name", "name", file, "session", folder.name)), hill=hill,
                   cameras=cameras, athletes=athletes, jumps=tuple(jumps), processing=processing, raw=raw)


def _resolve_jumps(folder: Path, file: Path, spec: dict, cameras: tuple[str, ...],
                   athletes: dict[str, AthleteSpec]) -> list[JumpSpec]:
    jumps: list[JumpSpec] = []
    for i, j in enumerate(_tables(spec, "list", file, "jumps.list")):
        where = f"[[jumps.list]] entry {i + 1}:"
        athlete = str(_value(j, "athlete", "name", file, where, ""))
        jump = str(_value(j, "jump", "name", file, where, ""))
        if athlete not in athletes:
            raise InputError(f"[[jumps.list]] entry {i + 1}: athlete {athlete!r} is not in [[athletes]]", file)
        videos = {str(k): folder / v for k, v in _mapping(j, "videos", "string", file, where).items()}
        keypoints = {str(k): folder / v for k, v in _mapping(j, "keypoints", "string", file, where).items()}
        # the cameras the entry gives no keypoints for: the session's keypoints/ layout, as the naming rule finds
        jump = jump or str(i + 1)
        keypoints = {**_found_keypoints(folder, athlete, jump, [c for c in cameras if c not in keypoints]),
                     **keypoints}
        rf = _value(j, "release_frame", "integer", file, where)
        if rf is not None and rf < 0:
            raise InputError(f"{where} release_frame must be >= 0 (a frame index of the clip), found {rf}", file)
        jumps.append(JumpSpec(athlete, jump, videos, keypoints, rf,
                              _recorded_at(j.get("recorded_at"), file, where)))
    if not jumps:
        rule = _value(spec, "rule", "string", file, "jumps", "{athlete}_{jump}_{camera}.mp4")
        jumps = _jumps_by_rule(folder, file, rule, cameras, athletes)
    if not jumps:
        raise InputError("no jumps found: put videos named like the [jumps] rule into videos/, "
                         "or list them under [[jumps.list]]", folder)
    return jumps


def _recorded_at(value, file: Path, where: str) -> datetime | None:
    """A ``recorded_at`` value: a TOML date-time (``2026-02-14T10:32:05+01:00``; without an offset it is UTC) or
    the same in quotes; None when absent."""
    from takeoff.recording_time import as_utc, parse_iso

    if value is None:
        return None
    if isinstance(value, datetime):
        return as_utc(value)
    expected = ("a date and time such as 2026-02-14T10:32:05+01:00 (the clip's first frame; without an offset, "
                "UTC)")
    if isinstance(value, date):
        raise InputError(f"{where} recorded_at must be {expected}, found a date without a time: {value}", file)
    if isinstance(value, str):
        try:
            return parse_iso(value)
        except ValueError:
            pass
    raise InputError(f"{where} recorded_at must be {expected}, found {_found(value)}", file)


def _jumps_by_rule(folder: Path, file: Path, rule: str, cameras, athletes) -> list[JumpSpec]:
    """Find ``videos/`` files matching ``rule`` (placeholders {athlete}, {jump}, {camera}); also precomputed
    keypoints under ``keypoints/<athlete>_<jump>/<camera>_json|<camera>|<camera>.csv``."""
    stem_rule = Path(rule).stem
    pattern = re.escape(stem_rule)
    for name in ("athlete", "jump", "camera"):
        pattern = pattern.replace(re.escape("{" + name + "}"), f"(?P<{name}>[^_/]+)")
    regex = re.compile(pattern + "$")
    found: dict[tuple[str, str], dict[str, Path]] = {}
    video_dir = folder / "videos"
    for v in sorted(video_dir.glob("*")) if video_dir.is_dir() else []:
        if v.suffix.lower() not in VIDEO_SUFFIXES:
            continue
        m = regex.match(v.stem)
        if m:
            found.setdefault((m["athlete"], m["jump"]), {})[m["camera"]] = v
    kp_dir = folder / "keypoints"
    for d in sorted(kp_dir.glob("*_*")) if kp_dir.is_dir() else []:
        athlete, _, jump = d.name.partition("_")
        found.setdefault((athlete, jump), {})
    jumps = []
    for (athlete, jump), videos in sorted(found.items()):
        if athlete not in athletes:
            raise InputError(f"videos or keypoints of athlete {athlete!r} found, but {athlete!r} is not in "
                             "[[athletes]]; add it with height_m and mass_kg", file)
        jumps.append(JumpSpec(athlete, jump, videos, _found_keypoints(folder, athlete, jump, cameras)))
    return jumps


def _found_keypoints(folder: Path, athlete: str, jump: str, cameras) -> dict[str, Path]:
    """Camera -> precomputed keypoints found at ``keypoints/<athlete>_<jump>/<camera>_json|<camera>|<camera>.csv``
    (the layout `takeoff init` and the README give), for the cameras that have them."""
    kp = {}
    for cam in cameras:
        for cand in (f"{cam}_json", cam, f"{cam}.csv"):
            p = folder / "keypoints" / f"{athlete}_{jump}" / cand
            if p.exists():
                kp[cam] = p
                break
    return kp


def check_jump_inputs(session: Session, jump: JumpSpec) -> list[str]:
    """Raise InputError (naming the file and the fix) if a jump lacks a camera's video or keypoints, or a video
    cannot be read, runs at another frame rate than the other cameras' or ends before the release_frame.
    Returns the warnings (a video frame rate other than [cameras] fps)."""
    from takeoff.pipeline.input_checks import check_release_frame, check_videos, expected_keypoints

    for cam in session.cameras.names:
        if cam in jump.keypoints:
            if not jump.keypoints[cam].exists():
                raise InputError(f"keypoints of camera {cam} for jump {jump.key} not found", jump.keypoints[cam])
            continue
        if session.processing.pose_backend == "import":
            raise InputError(f"jump {jump.key}: pose_backend = 'import' needs precomputed keypoints of camera "
                             f"{cam!r}; expected {expected_keypoints(session, jump, cam)} in the session folder"
                             f"{_keypoints_found_instead(session.folder, jump)}; or name each camera's file in the "
                             f"jump's [[jumps.list]] entry: {_keypoints_line(session, jump)}", session.folder)
        if cam not in jump.videos:
            raise InputError(f"jump {jump.key}: no video and no keypoints for camera {cam!r} "
                             f"(expected e.g. videos/{jump.athlete}_{jump.jump}_{cam}.mp4)", session.folder)
    extra = sorted(set(jump.videos) - set(session.cameras.names))
    if extra:
        raise InputError(f"jump {jump.key} has videos of cameras {extra} that [cameras] names lacks; add them "
                         "to [cameras] names and to the calibration", session.file)
    counts, warnings = check_videos(session, jump)
    check_release_frame(session, jump, counts)
    if jump.videos:   # a keypoints-only session has no videos at all; one camera without its video is a slip
        for cam in session.cameras.names:
            if cam not in jump.videos:
                kp = jump.keypoints[cam]
                kp = kp.relative_to(session.folder) if kp.is_relative_to(session.folder) else kp
                warnings.append(f"jump {jump.key}: no video of camera {cam} (expected e.g. videos/{jump.athlete}_"
                                f"{jump.jump}_{cam}.mp4; its keypoints come from {kp}): the MCAP log has no frames "
                                "of it and its keypoints' frame count is not checked")
    return warnings


def _keypoints_found_instead(folder: Path, jump: JumpSpec) -> str:
    """`` (keypoints/A01_J1/ holds: ...)`` or `` (keypoints/ holds: ...)``: what is there instead, or ''."""
    for d in (folder / "keypoints" / f"{jump.athlete}_{jump.jump}", folder / "keypoints"):
        if d.is_dir():
            items = sorted(p.name + ("/" if p.is_dir() else "") for p in d.iterdir() if not p.name.startswith("."))
            if items:
                more = f", ... ({len(items)} in all)" if len(items) > 6 else ""
                return f" ({d.relative_to(folder)}/ holds: {', '.join(items[:6])}{more})"
    return ""


def _keypoints_line(session: Session, jump: JumpSpec) -> str:
    """The ``keypoints = { cam1 = "...", ... }`` line for a [[jumps.list]] entry, with the layout's paths."""
    paths = {cam: (jump.keypoints[cam].relative_to(session.folder).as_posix()
                   if cam in jump.keypoints and jump.keypoints[cam].is_relative_to(session.folder)
                   else f"keypoints/{jump.key}/{cam}_json") for cam in session.cameras.names}
    return "keypoints = { " + ", ".join(f'{cam} = "{p}"' for cam, p in paths.items()) + " }"
