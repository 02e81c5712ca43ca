"""OpenSim ground-reaction-force ``.mot`` files with a plate-to-body mapping.

Column convention (OpenSim ExternalLoads): per plate a prefix (``ground_force_1``, ``1_ground_force``,
``r_ground_force``...) followed by ``_vx _vy _vz`` (force, N), ``_px _py _pz`` (point, m) and ``_mx _my _mz`` or
``_tx _ty _tz`` (torque, N·m); OpenSim's own ``ground_torque_x`` spelling is accepted too. All in the ground
(= table / world) frame. A mapping names the body each plate's load is applied to: ``"1:calcn_r,2:calcn_l"``;
a plate is identified by its number (the digit token in its prefix, else its position) or by its full prefix.
"""
from __future__ import annotations

import re
from pathlib import Path

import numpy as np

from takeoff.errors import InputError
from takeoff.opensim_files import read_storage, write_storage
from takeoff.results import FootLoad

_SUFFIX = re.compile(r"^(?P<prefix>.+?)_(?P<kind>[vpmt])(?P<axis>[xyz])$")
_TORQUE = re.compile(r"^(?P<a>.*?)torque(?P<b>.*?)_(?P<axis>[xyz])$")


def parse_grf_map(text: str | dict) -> dict[str, str]:
    """'1:calcn_r,2:calcn_l' -> {'1': 'calcn_r', '2': 'calcn_l'} (a dict is returned as given)."""
    if isinstance(text, dict):
        return {str(k): str(v) for k, v in text.items()}
    out = {}
    for item in str(text).split(","):
        item = item.strip()
        if not item:
            continue
        plate, sep, body = item.partition(":")
        if not sep or not plate.strip() or not body.strip():
            raise InputError(f"--grf-map item {item!r} is not PLATE:BODY (e.g. 1:calcn_r,2:calcn_l)")
        if plate.strip() in out:
            raise InputError(f"--grf-map maps plate {plate.strip()!r} twice ({out[plate.strip()]} and "
                             f"{body.strip()}): a plate's load acts on one body")
        out[plate.strip()] = body.strip()
    if not out:
        raise InputError("empty --grf-map (expected e.g. 1:calcn_r,2:calcn_l)")
    return out


def plate_columns(names) -> dict[str, dict[str, dict[str, int]]]:
    """Group GRF columns: prefix -> {'v'|'p'|'m': {'x'|'y'|'z': column index}} in order of appearance."""
    plates: dict[str, dict[str, dict[str, int]]] = {}
    for j, col in enumerate(names):
        m = _SUFFIX.match(col)
        if m and m.group("kind") in "vp" and "torque" not in m.group("prefix"):
            prefix, kind, axis = m.group("prefix"), m.group("kind"), m.group("axis")
        elif m and m.group("kind") in "mt":
            prefix, kind, axis = m.group("prefix"), "m", m.group("axis")
        elif (t := _TORQUE.match(col)):
            prefix, kind, axis = f"{t.group('a')}force{t.group('b')}", "m", t.group("axis")
        else:
            continue
        plates.setdefault(prefix, {}).setdefault(kind, {})[axis] = j
    return plates


def _find_plate(key: str, plates: dict, path) -> str:
    if key in plates:
        return key
    hits = [p for p in plates if key in re.split(r"[_\W]+", p)]
    if len(hits) == 1:
        return hits[0]
    if not hits and key.isdigit() and 1 <= int(key) <= len(plates) and not any(
            re.search(r"\d", p) for p in plates):
        return list(plates)[int(key) - 1]
    raise InputError(f"GRF file has no plate {key!r} (found plates: {', '.join(plates) or 'none'}; expected "
                     f"columns like ground_force_{key}_vx/_px/_mx)", path)


def read_grf_mot(path: str | Path, mapping: str | dict, *, warn=None) -> tuple[np.ndarray, dict[str, FootLoad]]:
    """Read a GRF .mot: returns time (n,) s and body -> FootLoad (force N, point m, torque N·m; world frame).

    Every mapped plate must have complete force (_vx,_vy,_vz) and point (_px,_py,_pz) columns; a missing torque
    is zero. Two plates mapped to one body are summed (forces; moments taken about that body's first point).
    ``warn`` (a callable taking one message) is told of the columns left out (``grf_column_warnings``).
    """
    path = Path(path)
    mapping = parse_grf_map(mapping)
    table = read_storage(path)
    plates = plate_columns(table.names)
    out: dict[str, FootLoad] = {}
    used: dict[str, str] = {}
    for key, body in mapping.items():
        prefix = _find_plate(key, plates, path)
        if prefix in used:
            raise InputError(f"--grf-map plates {used[prefix]!r} and {key!r} are both the columns {prefix}_*: "
                             "a plate's load acts on one body", path)
        used[prefix] = key
        cols = plates[prefix]
        arrays = {}
        for kind, label in (("v", "force"), ("p", "point"), ("m", "torque")):
            got = cols.get(kind, {})
            if kind == "m" and not got:
                arrays[kind] = np.zeros((len(table.time), 3))
                continue
            if sorted(got) != ["x", "y", "z"]:
                missing = [f"{prefix}_{kind}{a}" for a in "xyz" if a not in got]
                raise InputError(f"plate {key!r}: {label} columns missing: {', '.join(missing)}", path)
            arrays[kind] = table.values[:, [got[a] for a in "xyz"]]
        load = finite_load(FootLoad(force=arrays["v"].copy(), point=arrays["p"].copy(), moment=arrays["m"].copy()),
                           f"plate {key!r} ({prefix}_*)", table.time, path)
        if body in out:   # sum: move the second plate's wrench to the first plate's point
            prev = out[body]
            arm = load.point - prev.point
            out[body] = FootLoad(force=prev.force + load.force, point=prev.point,
                                 moment=prev.moment + load.moment + np.cross(arm, load.force))
        else:
            out[body] = load
    if warn is not None:
        for msg in grf_column_warnings(table.names, table.values, set(used)):
            warn(msg)
    return table.time.copy(), out


ZERO_GRF_N = 1.0        # a total force below this (N) throughout: the GRF carries no load
EDGE_LOADED_N = 20.0    # a GRF that stops short of the motion with more load than this (N) at its edge: an error
LOADED_BW = 0.1         # a plate loaded with more than this share of body weight is under a foot...
FAR_FROM_FOOT_M = 0.5   # ...so its centre of pressure lies within this of the foot body's origin (heel to toes)


def grf_column_warnings(names, values: np.ndarray, used_prefixes) -> list[str]:
    """Messages on the columns of a GRF table (``names``, ``values`` (n, len(names))) that a plate mapping leaves
    out: plates not in ``used_prefixes`` that carry a load (above ZERO_GRF_N somewhere; a zero spare plate is
    no news), and columns matching no plate's force/point/torque pattern."""
    plates = plate_columns(names)
    matched = {j for cols in plates.values() for axes in cols.values() for j in axes.values()}
    dropped = []
    for prefix, cols in plates.items():
        if prefix in used_prefixes:
            continue
        force = [j for j in cols.get("v", {}).values()]
        if not force:
            dropped.append(f"{prefix} (no force columns)")
            continue
        peak = float(np.max(np.linalg.norm(np.nan_to_num(values[:, force]), axis=1), initial=0.0))
        if peak > ZERO_GRF_N:
            dropped.append(f"{prefix} (up to {peak:.0f} N)")
    out = []
    if dropped:
        out.append(f"plate(s) {', '.join(dropped)} not in --grf-map: their load is left out (map them if the "
                   "athlete stood on them)")
    unknown = [n for j, n in enumerate(names) if j not in matched]
    if unknown:
        out.append(f"column(s) {', '.join(unknown[:10])}{'...' if len(unknown) > 10 else ''} match no plate's "
                   "force/point/torque pattern (<plate>_vx/_px/_mx...): ignored")
    return out


def check_grf_for_motion(t_grf: np.ndarray, loads: dict[str, FootLoad], time: np.ndarray, grf_path, motion_path,
                         *, labels: dict[str, str] | None = None, model=None, q: np.ndarray | None = None,
                         bodies: dict[str, str] | None = None, hint: str = "") -> list[str]:
    """Check that a GRF file (times ``t_grf`` (m,) s, ``loads`` key -> FootLoad at them) goes with the motion
    analysed at ``time`` (n,) s; returns warning messages, raises InputError (naming both files) when the GRF
    does not overlap the motion, or stops short of its first or last frame (by more than one GRF sample or half a
    motion frame, whichever is larger) while loaded (above EDGE_LOADED_N) there; unloaded there (a flight), the
    zero beyond it is right, and a warning says so.

    Warnings: no load (total force below ZERO_GRF_N) during the whole motion; a key zero throughout the file;
    with ``model`` and ``q`` (n, nq) at ``time``, a key whose centre of pressure, in frames where it carries
    more than LOADED_BW of body weight, lies more than FAR_FROM_FOOT_M from its body's origin (``bodies``: key ->
    body, default the key) in at least 3 frames and a tenth of them: the GRF of another trial, or another frame.
    ``labels``: key -> how messages name it (default: the key)."""
    t_grf, time = np.asarray(t_grf, dtype=float), np.asarray(time, dtype=float)
    labels = labels or {}
    dt_grf = float(np.median(np.diff(t_grf))) if len(t_grf) > 1 else 0.0
    dt_mot = float(np.median(np.diff(time))) if len(time) > 1 else 0.0
    tol = max(dt_grf, 0.5 * dt_mot) + 1e-9
    spans = f"the GRF spans {t_grf[0]:g}-{t_grf[-1]:g} s, the motion {motion_path} {time[0]:g}-{time[-1]:g} s"
    if t_grf[-1] < time[0] - tol or t_grf[0] > time[-1] + tol:
        raise InputError(f"no overlap with the motion: {spans} (expected the GRF recorded with this motion)",
                         grf_path)
    total = sum((np.nan_to_num(ld.force) for ld in loads.values()), np.zeros((len(t_grf), 3)))
    out = []
    short = [(side, k) for side, k, missed in (("start", 0, t_grf[0] > time[0] + tol),
                                                ("end", -1, t_grf[-1] < time[-1] - tol)) if missed]
    for side, k in short:
        edge = float(np.linalg.norm(total[k]))
        if edge > EDGE_LOADED_N:      # loaded where it stops: zero beyond it would be a wrong load
            raise InputError(f"the GRF covers only part of the motion: {spans}, and its plates carry {edge:.0f} N "
                             f"at its {side} (expected the GRF recorded with this motion, covering all its loaded "
                             f"frames within {tol:.3g} s{hint})", grf_path)
    if short:
        out.append(f"{spans}: outside the GRF its edge value is held, next to no load (its plates carry under "
                   f"{EDGE_LOADED_N:g} N at its {' and '.join(side for side, _ in short)})")
    at = np.clip(time, t_grf[0], t_grf[-1])

    def on_motion(a):   # (m, 3) at t_grf -> (n, 3) at the motion's frames
        a = np.nan_to_num(np.asarray(a, dtype=float))
        return np.stack([np.interp(at, t_grf, a[:, k]) for k in range(3)], axis=1)

    inside = (t_grf >= time[0] - tol) & (t_grf <= time[-1] + tol)
    peak = max(float(np.max(np.linalg.norm(total[inside], axis=1), initial=0.0)),
               float(np.max(np.linalg.norm(on_motion(total), axis=1), initial=0.0)))
    if peak < ZERO_GRF_N:
        out.append(f"no load on the mapped plates during the motion (total force below {ZERO_GRF_N:g} N; {spans}): "
                   "inverse dynamics as without GRF; right only for a motion spent in the air (the GRF of another "
                   "trial, a quiet standing or an empty plate?)")
    else:
        for key, load in loads.items():
            if not np.any(np.linalg.norm(np.nan_to_num(load.force), axis=1) > ZERO_GRF_N):
                out.append(f"{labels.get(key, key)} is zero throughout")
    if model is None or q is None or peak < ZERO_GRF_N:
        return out
    from takeoff.model.evaluate import body_poses

    loaded_n = LOADED_BW * float(getattr(model, "mass", 0.0) or 0.0) * 9.81 or 50.0
    data = None
    for key, load in loads.items():
        body = (bodies or {}).get(key, key)
        if body not in model.body_names:
            continue
        on = np.flatnonzero(np.linalg.norm(on_motion(load.force), axis=1) > loaded_n)
        if len(on) < 3:
            continue
        on = on[np.linspace(0, len(on) - 1, min(len(on), 200)).astype(int)]    # at most 200 poses: cheap
        data = model.create_data() if data is None else data
        ib = list(model.body_names).index(body)
        origin = np.stack([body_poses(model, q[i], data)[ib, :3, 3] for i in on])
        dist = np.linalg.norm(on_motion(load.point)[on] - origin, axis=1)
        far = dist > FAR_FROM_FOOT_M
        if far.sum() >= 3 and far.sum() >= 0.1 * len(on):
            out.append(f"{labels.get(key, key)} carries over {100 * LOADED_BW:.0f} % of body weight at "
                       f"t = {time[on[0]]:.3f}-{time[on[-1]]:.3f} s, but in {int(far.sum())} of {len(on)} such "
                       f"frames checked (first at t = {time[on[np.argmax(far)]]:.3f} s) its centre of pressure is "
                       f"up to {dist.max():.2f} m from {body} in the motion {motion_path} (expected under that foot, "
                       f"within {FAR_FROM_FOOT_M:g} m): the GRF of another trial, plates mapped to the wrong "
                       "bodies, or another lab frame?")
    return out


UNLOADED_N = 1e-6   # a plate's force below this (N) carries no load: its point and torque are not needed


def finite_load(load: FootLoad, label: str, time: np.ndarray, path) -> FootLoad:
    """``load`` with NaN points and torques of unloaded frames set to 0 (plates write NaN for an undefined centre
    of pressure); InputError naming ``label`` and the first time for a NaN force, or a NaN point or torque under
    a load."""
    force, point, moment = (np.asarray(a, dtype=float).copy() for a in (load.force, load.point, load.moment))
    bad_force = ~np.isfinite(force).all(axis=1)
    loaded = ~bad_force & (np.linalg.norm(np.nan_to_num(force), axis=1) > UNLOADED_N)
    bad_rest = loaded & ~(np.isfinite(point).all(axis=1) & np.isfinite(moment).all(axis=1))
    for mask, what in ((bad_force, "force"), (bad_rest, "point or torque under a load")):
        if mask.any():
            raise InputError(f"{label}: missing (NaN) {what} in {int(mask.sum())} frame(s), first at t = "
                             f"{time[int(np.flatnonzero(mask)[0])]:.4f} s; fill or cut them (the inverse dynamics "
                             "needs a finite load in every frame)", path)
    point[~loaded] = np.nan_to_num(point[~loaded])
    moment[~loaded] = np.nan_to_num(moment[~loaded])
    return FootLoad(force=force, point=point, moment=moment)


def resample_loads(time_src: np.ndarray, loads: dict[str, FootLoad], time: np.ndarray) -> dict[str, FootLoad]:
    """Linear interpolation of loads onto ``time`` (s); zero (no load) outside the source time span."""
    def interp(a):
        return np.stack([np.interp(time, time_src, a[:, k], left=0.0, right=0.0) for k in range(3)], axis=1)
    return {k: FootLoad(force=interp(v.force), point=interp(v.point), moment=interp(v.moment))
            for k, v in loads.items()}


def write_grf_mot(path: str | Path, time: np.ndarray, loads: dict[str, FootLoad],
                  title: str = "takeoff GRF") -> tuple[Path, str]:
    """Write loads as an OpenSim GRF .mot (plates ground_force_1.. in the dict's order; world frame, N, m,
    N·m). Returns the path and the plate map to read it back (e.g. '1:right,2:left')."""
    names, cols, plate_map = [], [], []
    for i, (key, fl) in enumerate(loads.items(), start=1):
        for kind, arr in (("v", fl.force), ("p", fl.point), ("m", fl.moment)):
            for k, a in enumerate("xyz"):
                names.append(f"ground_force_{i}_{kind}{a}")
                cols.append(np.asarray(arr, dtype=float)[:, k])
        plate_map.append(f"{i}:{key}")
    values = np.column_stack(cols) if cols else np.empty((len(time), 0))
    header = {"DataType": "double", "frame": "table (X along the table, Y normal up, Z right)"}
    written = write_storage(path, time, names, values, title=title, extra_header=header)
    return written, ",".join(plate_map)
