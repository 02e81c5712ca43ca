"""Coordinate motions (q over time) in OpenSim's .mot/.sto format, checked against a model.

``read_motion(path, model)`` returns q in the model's coordinate order, radians and metres: columns are
matched by coordinate name (plain ``knee_angle_r`` or OpenSim-4 state paths ``/jointset/knee_r/knee_angle_r/value``),
``inDegrees=yes`` files have their rotational coordinates converted. A file lacking an unlocked coordinate
of the model is an InputError naming the missing ones (locked coordinates may be absent: they take their
default value).
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from takeoff.errors import InputError
from takeoff.opensim_files import read_storage, write_storage


def rotational_mask(model) -> np.ndarray:
    """(nq,) bool: True for rotational coordinates (converted from degrees), False for translations."""
    for attr in ("coordinate_rotational", "rotational"):
        val = getattr(model, attr, None)
        if val is not None and not callable(val):
            return np.asarray(val, dtype=bool)
    types = getattr(model, "coordinate_types", None)
    if types is not None and not callable(types):
        return np.asarray([str(t).lower().startswith("rot") for t in types], dtype=bool)
    pm = model.pin_model
    mask = np.zeros(pm.nv, dtype=bool)
    for j in pm.joints[1:]:
        short = j.shortname()
        rot = ("RevoluteUnaligned" in short or "JointModelR" in short) and "Prismatic" not in short
        mask[j.idx_v:j.idx_v + j.nv] = rot
    return mask


def _locked_names(model) -> set[str]:
    locked = getattr(model, "locked", None)
    if locked is None:
        return set()
    arr = np.asarray(locked)
    if arr.dtype == bool:
        return {c for c, lk in zip(model.coordinate_names, arr) if lk}
    return {str(c) for c in arr.ravel()}


def _column_coordinate(name: str) -> str:
    parts = [p for p in name.split("/") if p]
    if len(parts) >= 2 and parts[-1] in ("value", "speed"):
        return parts[-2] if parts[-1] == "value" else ""
    return parts[-1] if parts else name


def unknown_columns_message(names, model) -> str | None:
    """A warning naming the columns of a motion table (``names``, time excluded) that are no coordinate of
    ``model`` (plain or an OpenSim-4 ``.../value`` state path), nor one of its coupled coordinates that a ``.mot``
    lists too (its dependent coordinates, the axis chains of an exported ``.osim``: ``write_model_motion``);
    None when there is none. Other state paths (speeds, muscle states) are not coordinate columns."""
    known = set(model.coordinate_names) | set(getattr(model, "dependent_coordinates", None) or {})
    try:
        from takeoff.model.osim_export import osim_only_coordinates

        known |= set(osim_only_coordinates(model, np.zeros((1, len(model.coordinate_names))))[0])
    except Exception:       # a model without an .osim export plan (a bare test model): its own names only
        pass
    extra = [n for n in names if not ("/" in n and not n.rstrip("/").endswith("/value"))
             and _column_coordinate(n) not in known]
    if not extra:
        return None
    return (f"column(s) {', '.join(extra[:10])}{'...' if len(extra) > 10 else ''} are not coordinates of the "
            f"model {getattr(model, 'name', '') or '?'}: ignored (a motion of another model?)")


def read_motion(path: str | Path, model, *, warn=None) -> tuple[np.ndarray, np.ndarray]:
    """Read a .mot/.sto coordinate file for ``model``: returns time (n,) s and q (n, nq) rad/m in
    ``model.coordinate_names`` order. Raises InputError on missing coordinates or a non-motion table.
    ``warn`` (a callable taking one message) is told of columns that are no coordinate of the model
    (``unknown_columns_message``): ignored, they may mean a motion of another model."""
    path = Path(path)
    table = read_storage(path)
    if warn is not None and (msg := unknown_columns_message(table.names, model)):
        warn(msg)
    coords = list(model.coordinate_names)
    index = {}
    for j, col in enumerate(table.names):
        c = _column_coordinate(col)
        if c and c not in index:
            index[c] = j
    locked = _locked_names(model)
    missing = [c for c in coords if c not in index and c not in locked]
    if missing:
        found = ", ".join(table.names[:6]) + ("..." if len(table.names) > 6 else "")
        if len(missing) == len([c for c in coords if c not in locked]):
            raise InputError(f"none of the model's coordinates is a column of this motion file "
                             f"(expected e.g. {', '.join(coords[:4])}; found {found})", path)
        raise InputError(f"motion lacks {len(missing)} coordinate(s) of the model: {', '.join(missing[:10])}"
                         f"{'...' if len(missing) > 10 else ''} (found {found})", path)
    default = getattr(model, "default_q", None)
    default = np.zeros(len(coords)) if default is None else np.asarray(default, dtype=float)
    q = np.empty((len(table.time), len(coords)))
    for k, c in enumerate(coords):
        q[:, k] = table.values[:, index[c]] if c in index else default[k]
    rot = rotational_mask(model)
    if table.in_degrees:
        q[:, rot] = np.deg2rad(q[:, rot])
    else:
        _refuse_degrees_read_as_radians(q, rot, coords, path)
    if not np.all(np.isfinite(table.time)) or np.any(np.diff(table.time) <= 0):
        raise InputError("time column must be finite and strictly increasing", path)
    bad = [c for k, c in enumerate(coords) if not np.isfinite(q[:, k]).all()]
    if bad:
        first = int(np.flatnonzero(~np.isfinite(q).all(axis=1))[0])
        raise InputError(f"motion has missing (NaN) or infinite values in {len(bad)} coordinate(s) "
                         f"({', '.join(bad[:6])}{'...' if len(bad) > 6 else ''}), first at "
                         f"t = {table.time[first]:.4f} s: "
                         "fill the gaps (e.g. takeoff ik fills marker gaps) before inverse dynamics", path)
    return table.time.copy(), q


DEGREES_SUSPECT_RAD = 2 * np.pi + 0.5   # a rotation read as radians beyond a turn and a bit: written in degrees


def _refuse_degrees_read_as_radians(q: np.ndarray, rot: np.ndarray, coords: list[str], path: Path) -> None:
    """InputError when many rotational coordinates of a file read as radians exceed a full turn (at least 3, and
    a fifth of the rotational coordinates): the file holds degrees but its header says inDegrees=no (or has no
    inDegrees line, which OpenSim reads as no). One or two wound-up coordinates (a free arm turned several times
    by an IK without arm markers) are radians."""
    with np.errstate(invalid="ignore"):
        peak = np.nanmax(np.abs(np.where(rot[None, :], q, 0.0)), axis=0) if q.size else np.zeros(len(coords))
    over = [k for k in np.argsort(-peak) if peak[k] > DEGREES_SUSPECT_RAD]
    if len(over) >= max(3, 0.2 * int(np.sum(rot))):
        listed = ", ".join(f"{coords[k]} up to {peak[k]:.1f}" for k in over[:3])
        raise InputError(f"{len(over)} rotational coordinates exceed a full turn if read as radians ({listed}): the "
                         "values look like degrees, but the header says inDegrees=no (or has no inDegrees line); "
                         "set inDegrees=yes in the header", path)


def write_motion(path: str | Path, time: np.ndarray, q: np.ndarray, coordinate_names, in_degrees: bool = False,
                 rotational: np.ndarray | None = None, title: str = "Coordinates",
                 extra_header: dict[str, str] | None = None) -> Path:
    """Write q (n, nq) rad/m as an OpenSim .mot. With ``in_degrees`` the ``rotational`` (nq,) columns are
    written in degrees (header inDegrees=yes)."""
    q = np.asarray(q, dtype=float)
    if in_degrees:
        if rotational is None:
            raise ValueError("in_degrees needs the rotational mask")
        q = q.copy()
        q[:, rotational] = np.rad2deg(q[:, rotational])
    return write_storage(path, time, list(coordinate_names), q, title=title, in_degrees=in_degrees,
                         extra_header=extra_header)


def with_dependent_coordinates(model, q: np.ndarray) -> tuple[list[str], np.ndarray]:
    """q (n, nq) plus the model's linearly coupled (dependent) coordinates, as OpenSim lists them in a .mot
    (e.g. knee_angle_r_beta). Returns (names, values (n, nq + n_dependent)); non-linear couplings are left out."""
    names = list(model.coordinate_names)
    cols = [np.asarray(q, dtype=float)]
    for dep, spec in (getattr(model, "dependent_coordinates", None) or {}).items():
        if not isinstance(spec, dict) or spec.get("function") != "linear" or spec.get("independent") not in names:
            continue
        j = names.index(spec["independent"])
        cols.append((float(spec.get("slope", 1.0)) * cols[0][:, j] + float(spec.get("intercept", 0.0)))[:, None])
        names.append(dep)
    return names, np.hstack(cols)


def write_model_motion(path: str | Path, time: np.ndarray, q: np.ndarray, model, in_degrees: bool = False,
                       extra_header: dict[str, str] | None = None, extra_columns=None) -> Path:
    """Write q (n, nq) of ``model`` as an OpenSim .mot with its dependent coordinates appended; in degrees
    (rotational coordinates and couplings of rotational ones) when ``in_degrees``. extra_columns: (names,
    values (n, m) rad or m, rotational (m,) bool) appended after them (``osim_export.osim_only_coordinates``).
    In degrees OpenSim converts only the coordinates it types as rotational: a coupled one (``knee_angle_r_beta``
    of an .osim export drives rotations and translations) would be misread, so write radians for OpenSim."""
    names, values = with_dependent_coordinates(model, q)
    rot = list(rotational_mask(model))
    deps = getattr(model, "dependent_coordinates", None) or {}
    for n in names[len(rot):]:
        rot.append(bool(rot[list(model.coordinate_names).index(deps[n]["independent"])]))
    if extra_columns is not None:
        more, vals, more_rot = extra_columns
        names, values = names + list(more), np.hstack([values, np.asarray(vals, dtype=float)])
        rot += [bool(r) for r in more_rot]
    return write_motion(path, time, values, names, in_degrees=in_degrees, rotational=np.asarray(rot, bool),
                        extra_header=extra_header)
