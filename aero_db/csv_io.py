"""CSV import/export of aerodynamic tables (your own CFD or wind-tunnel results).

One row per posture and body part. Columns (header names exact, any order; lines starting with '#' ignored)::

    knee_deg,trunk_thigh_deg,legs_deg,skis_deg,arms_trunk_deg,ankle_deg,attack_deg,part,
    fx_N,fy_N,fz_N,mx_Nm,my_Nm,mz_Nm,speed_m_s,height_m,density_kg_m3

forces (N) and moments (N·m, about the part's reference point) in the wind axes (x = direction of motion
through the air, so drag = -fx; y = up in the sagittal plane, lift = +fy; z = to the athlete's right), measured
at the row's air speed, jumper height and air density. Instead of the force columns a table may give the
coefficients directly: ``cfx_m2,cfy_m2,cfz_m2,cmx_m3,cmy_m3,cmz_m3`` (then speed/height/density are not
needed). Import normalises to c*A at the reference height 1.70 m: cA = F / (1/2 rho w^2) x (1.70 / h),
cM = M / (1/2 rho w^2) x (1.70 / h)^2.

Every posture must list the same parts, once each. Errors name the file line.
"""
from __future__ import annotations

import csv
import hashlib
import io
from pathlib import Path

import numpy as np

from aero_db.database import AeroDatabase
from aero_db.names import ANGLE_NAMES, PART_NAMES
from takeoff.errors import InputError
from takeoff.fileio import read_text

ANGLE_COLUMNS = tuple(f"{a}_deg" for a in ANGLE_NAMES)
FORCE_COLUMNS = ("fx_N", "fy_N", "fz_N", "mx_Nm", "my_Nm", "mz_Nm")
COEF_COLUMNS = ("cfx_m2", "cfy_m2", "cfz_m2", "cmx_m3", "cmy_m3", "cmz_m3")
CONDITION_COLUMNS = ("speed_m_s", "height_m", "density_kg_m3")
HEADER_COMMENT = ("# takeoff aerodynamic table: one row per posture and body part; forces N, moments N·m about the "
                  "part's reference point, wind axes (x = direction of motion through the air, drag = -fx; "
                  "y = up in the sagittal plane; z = athlete's right)")


def export_csv(db: AeroDatabase, path: str | Path, speed_m_s: float | None = None,
               height_m: float | None = None, density_kg_m3: float | None = None) -> Path:
    """Write ``db`` as forces at the given conditions (default: the database's reference ones). Atomic."""
    from takeoff.fileio import atomic_write_text

    w = db.reference_speed_m_s if speed_m_s is None else float(speed_m_s)
    h = db.reference_height_m if height_m is None else float(height_m)
    rho = db.reference_density_kg_m3 if density_kg_m3 is None else float(density_kg_m3)
    loads, _ = db.loads_wind_axes(db.postures, w, h, rho)
    buf = io.StringIO()
    buf.write(HEADER_COMMENT + "\n")
    buf.write(f"# exported from a database of {db.n_postures} postures; source: "
              f"{str(db.provenance.get('source', 'unknown'))}\n")
    buf.write(f"# conditions: speed {w} m/s, height {h} m, density {rho} kg/m^3\n")
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(ANGLE_COLUMNS + ("part",) + FORCE_COLUMNS + CONDITION_COLUMNS)
    deg = np.rad2deg(db.postures)
    for i in range(db.n_postures):
        angles = [repr(float(v)) for v in deg[i]]
        for j, part in enumerate(db.part_names):
            writer.writerow(angles + [part] + [repr(float(v)) for v in loads[i, j]] + [repr(w), repr(h), repr(rho)])
    return atomic_write_text(path, buf.getvalue())


def _number(text: str, column: str, line: int, path: Path) -> float:
    try:
        value = float(text)
    except (TypeError, ValueError):
        raise InputError(f"line {line}: non-numeric value {text!r} in column {column}", path) from None
    if not np.isfinite(value):
        raise InputError(f"line {line}: value {text!r} in column {column} is not finite", path)
    return value


def import_csv(path: str | Path, reference_height_m: float = 1.70) -> AeroDatabase:
    """Read a table (module docstring) into a database; InputError naming the line on malformed content."""
    path = Path(path)
    text = read_text(path, "table", encoding="utf-8-sig")
    lines = [(i + 1, ln) for i, ln in enumerate(text.splitlines()) if ln.strip() and not ln.lstrip().startswith("#")]
    if not lines:
        raise InputError("table is empty (expected a header line and rows)", path)
    header_line, header_text = lines[0]
    header = [h.strip() for h in next(csv.reader([header_text]))]
    missing = [c for c in ANGLE_COLUMNS + ("part",) if c not in header]
    has_coef = all(c in header for c in COEF_COLUMNS)
    has_force = all(c in header for c in FORCE_COLUMNS + CONDITION_COLUMNS)
    if missing or not (has_coef or has_force):
        need = [c for c in FORCE_COLUMNS + CONDITION_COLUMNS if c not in header]
        raise InputError(f"line {header_line}: header lacks columns {', '.join(missing + need)} "
                         f"(expected {', '.join(ANGLE_COLUMNS + ('part',) + FORCE_COLUMNS + CONDITION_COLUMNS)}, "
                         f"or {', '.join(COEF_COLUMNS)} instead of the forces)", path)
    col = {c: header.index(c) for c in header}
    rows: dict[tuple, dict[str, tuple[int, np.ndarray]]] = {}
    first_line: dict[tuple, int] = {}
    conditions = []
    for line, ln in lines[1:]:
        cells = next(csv.reader([ln]))
        if len(cells) != len(header):
            raise InputError(f"line {line}: {len(cells)} fields, expected {len(header)} as in the header", path)
        posture = tuple(_number(cells[col[c]], c, line, path) for c in ANGLE_COLUMNS)
        part = cells[col["part"]].strip()
        if part not in PART_NAMES:
            raise InputError(f"line {line}: unknown part {part!r} (expected one of {', '.join(PART_NAMES)})", path)
        if has_coef:
            values = np.array([_number(cells[col[c]], c, line, path) for c in COEF_COLUMNS])
        else:
            f = np.array([_number(cells[col[c]], c, line, path) for c in FORCE_COLUMNS])
            w, h, rho = (_number(cells[col[c]], c, line, path) for c in CONDITION_COLUMNS)
            if w <= 0 or h <= 0 or rho <= 0:
                raise InputError(f"line {line}: speed, height and density must be positive, got {w}, {h}, {rho}",
                                 path)
            conditions.append((w, h, rho))
            qd = 0.5 * rho * w * w
            s = reference_height_m / h
            values = np.concatenate([f[:3] / qd * s, f[3:] / qd * s * s])
        by_part = rows.setdefault(posture, {})
        first_line.setdefault(posture, line)
        if part in by_part:
            raise InputError(f"line {line}: duplicate posture {_fmt(posture)} for part {part} "
                             f"(already given at line {by_part[part][0]})", path)
        by_part[part] = (line, values)
    if not rows:
        raise InputError("table has a header but no rows", path)
    parts = [p for p in PART_NAMES if any(p in v for v in rows.values())]
    for posture, by_part in rows.items():
        lacking = [p for p in parts if p not in by_part]
        if lacking:
            raise InputError(f"line {first_line[posture]}: posture {_fmt(posture)} lacks part(s) "
                             f"{', '.join(lacking)} (other postures have them)", path)
    postures = np.deg2rad(np.array(list(rows)))
    coef = np.array([[rows[p][part][1] for part in parts] for p in rows])
    digest = hashlib.sha256(text.encode("utf-8")).hexdigest()[:16]
    ref_w, _, ref_rho = conditions[0] if conditions else (23.0, reference_height_m, 1.2)
    provenance = {"source": f"imported from {path.name}", "sha256_16": digest,
                  "rows": len(lines) - 1, "form": "coefficients" if has_coef else "forces at the rows' conditions"}
    return AeroDatabase(postures, tuple(parts), coef, reference_height_m, ref_w, ref_rho, provenance)


def _fmt(posture: tuple) -> str:
    return ",".join(f"{a}={v:g}" for a, v in zip(ANGLE_NAMES, posture))
