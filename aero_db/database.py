"""The aerodynamic coefficient database: postures x body parts x six coefficients, self-describing on disk.

Coefficients are c*A (m^2, forces) and c*A*l (m^3, moments about the part's reference point) in the wind axes
(``aero_db.names.WIND_AXES``: x = direction of motion through the air, y = up in the sagittal plane, z = right),
for a jumper of ``reference_height_m``. A load is ``F = 1/2 rho w^2 cA (h / h_ref)`` and
``M = 1/2 rho w^2 cM (h / h_ref)^2`` (force linear in height as in the study; lever arms scale with height too).

File format (JSON, ``format = "takeoff-aero-db"``, version 1): see ``docs/aero_db.md``.
"""
from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from aero_db.design import DesignBlock
from aero_db.interpolate import RaggedTree
from aero_db.names import (ANGLE_MEANINGS, ANGLE_NAMES, ANGLE_SYMBOLS, COMPONENT_UNITS, COMPONENTS,
                           DEFAULT_PART_BODIES, PART_REFERENCE_POINTS, WIND_AXES)
from takeoff.errors import InputError
from takeoff.fileio import read_text

FORMAT = "takeoff-aero-db"
VERSION = 1
DEFAULT_PATH = Path(__file__).with_name("data") / "default_surrogate.json"


@dataclass(frozen=True)
class CoefficientQuery:
    """Interpolated coefficients. coefficients (n, n_parts, 6) m^2 / m^3, wind axes; clamp (n, 7) rad: how far
    each angle lay outside the sampled region (0 inside); outside (n,) bool: any clamp above the tolerance."""

    coefficients: np.ndarray
    clamp: np.ndarray
    outside: np.ndarray


@dataclass(frozen=True, eq=False)
class AeroDatabase:
    """Immutable database. postures (m, 7) rad in ``angle_names`` order; coefficients (m, n_parts, 6)."""

    postures: np.ndarray
    part_names: tuple[str, ...]
    coefficients: np.ndarray
    reference_height_m: float = 1.70
    reference_speed_m_s: float = 23.0
    reference_density_kg_m3: float = 1.2
    provenance: dict = field(default_factory=dict)
    blocks: tuple[DesignBlock, ...] = ()
    part_bodies: dict = field(default_factory=dict)
    angle_names: tuple[str, ...] = ANGLE_NAMES

    def __post_init__(self) -> None:
        p = np.array(self.postures, dtype=float)
        c = np.array(self.coefficients, dtype=float)
        if self.angle_names != ANGLE_NAMES:
            raise ValueError(f"angle axes must be {ANGLE_NAMES}, got {self.angle_names}")
        if p.ndim != 2 or p.shape[1] != len(ANGLE_NAMES):
            raise ValueError(f"postures must be (m, 7), got {p.shape}")
        if c.shape != (p.shape[0], len(self.part_names), len(COMPONENTS)):
            raise ValueError(f"coefficients must be {(p.shape[0], len(self.part_names), 6)}, got {c.shape}")
        if not (np.all(np.isfinite(p)) and np.all(np.isfinite(c))):
            raise ValueError("postures and coefficients must be finite")
        p.setflags(write=False)
        c.setflags(write=False)
        object.__setattr__(self, "postures", p)
        object.__setattr__(self, "coefficients", c)
        object.__setattr__(self, "part_names", tuple(self.part_names))
        bodies = {**{k: v for k, v in DEFAULT_PART_BODIES.items() if k in self.part_names}, **self.part_bodies}
        object.__setattr__(self, "part_bodies", bodies)
        object.__setattr__(self, "_tree", RaggedTree(p))   # raises ValueError on duplicate postures
        object.__setattr__(self, "_table", c.reshape(len(p), -1))

    @property
    def n_postures(self) -> int:
        return int(self.postures.shape[0])

    def interpolate(self, angles, tolerance_rad: float = 1e-6) -> CoefficientQuery:
        """Coefficients at ``angles``: (n, 7) rad in ``ANGLE_NAMES`` order, a (7,) posture, or a dict
        name -> (n,) rad (extra keys ignored). Clamps outside the sampled region and flags it."""
        q = angles_array(angles)
        values, clamp = self._tree.interpolate(q, self._table)
        coef = values.reshape(len(q), len(self.part_names), len(COMPONENTS))
        outside = np.nanmax(np.where(np.isnan(clamp), 0.0, clamp), axis=1) > tolerance_rad
        return CoefficientQuery(coef, clamp, outside)

    def loads_wind_axes(self, angles, speed_m_s, height_m: float, density_kg_m3: float,
                        tolerance_rad: float = 1e-6):
        """Per-part loads in the wind axes: ((n, n_parts, 6) N and N·m, CoefficientQuery).

        speed_m_s: scalar or (n,) air speed; force = 1/2 rho w^2 cA (h/h_ref); moment x (h/h_ref)^2."""
        cq = self.interpolate(angles, tolerance_rad)
        n = cq.coefficients.shape[0]
        w = np.broadcast_to(np.asarray(speed_m_s, dtype=float), (n,))
        q = 0.5 * float(density_kg_m3) * w ** 2
        s = float(height_m) / self.reference_height_m
        scale = np.array([s, s, s, s * s, s * s, s * s])
        return cq.coefficients * (q[:, None, None] * scale), cq

    def describe(self) -> dict:
        """What the database holds (for ``aero info --json``)."""
        lo, hi = np.rad2deg(self.postures.min(axis=0)), np.rad2deg(self.postures.max(axis=0))
        return {
            "format": FORMAT, "version": VERSION, "n_postures": self.n_postures,
            "angles": [{"name": a, "symbol": ANGLE_SYMBOLS[a], "min_deg": float(lo[i]), "max_deg": float(hi[i]),
                        "values_deg": sorted({float(v) for v in np.round(np.rad2deg(self.postures[:, i]), 9)})}
                       for i, a in enumerate(ANGLE_NAMES)],
            "parts": list(self.part_names), "part_bodies": dict(self.part_bodies),
            "components": list(COMPONENTS), "component_units": list(COMPONENT_UNITS), "axes": WIND_AXES,
            "reference": {"height_m": self.reference_height_m, "speed_m_s": self.reference_speed_m_s,
                          "density_kg_m3": self.reference_density_kg_m3},
            "blocks": [{"name": b.name, "n_postures": b.size} for b in self.blocks],
            "provenance": self.provenance,
        }


def angles_array(angles) -> np.ndarray:
    """(n, 7) rad from an array (n, 7) / (7,) or a dict name -> (n,) / scalar (all seven names required)."""
    if isinstance(angles, dict):
        missing = [a for a in ANGLE_NAMES if a not in angles]
        if missing:
            raise InputError(f"posture angles missing: {', '.join(missing)} (expected {', '.join(ANGLE_NAMES)})")
        cols = np.broadcast_arrays(*[np.atleast_1d(np.asarray(angles[a], dtype=float)) for a in ANGLE_NAMES])
        return np.stack(cols, axis=1)
    q = np.atleast_2d(np.asarray(angles, dtype=float))
    if q.shape[1] != len(ANGLE_NAMES):
        raise InputError(f"posture angles must have 7 columns ({', '.join(ANGLE_NAMES)}), got shape {q.shape}")
    return q


# ---------------------------------------------------------------------------------------------------- files
def to_json(db: AeroDatabase) -> dict:
    """The self-describing JSON object of ``db`` (postures in degrees, as the study tabulates them)."""
    return {
        "format": FORMAT,
        "version": VERSION,
        "description": "Aerodynamic force/moment coefficients per body part of a ski jumper, indexed by posture.",
        "angles": [{"name": a, "symbol": ANGLE_SYMBOLS[a], "unit": "deg", "definition": ANGLE_MEANINGS[a]}
                   for a in ANGLE_NAMES],
        "interpolation": "linear over the ragged design: nested by angle order above (multilinear within a "
                         "full-grid block, linear between blocks); clamped and flagged outside the sampled region",
        "parts": [{"name": p, "body": db.part_bodies.get(p), "reference_point": PART_REFERENCE_POINTS.get(p)}
                  for p in db.part_names],
        "components": [{"name": c, "unit": u} for c, u in zip(COMPONENTS, COMPONENT_UNITS)],
        "axes": WIND_AXES,
        "moments_about": "each part's reference point",
        "scaling": "F = 0.5 rho w^2 cA (height / reference height); M = 0.5 rho w^2 cM (height / reference height)^2",
        "reference": {"height_m": db.reference_height_m, "speed_m_s": db.reference_speed_m_s,
                      "density_kg_m3": db.reference_density_kg_m3},
        "provenance": db.provenance,
        "blocks": [b.to_json() for b in db.blocks],
        "postures_deg": np.rad2deg(db.postures).tolist(),
        "coefficients": {p: db.coefficients[:, i, :].tolist() for i, p in enumerate(db.part_names)},
    }


def save_database(db: AeroDatabase, path: str | Path) -> Path:
    """Write ``db`` atomically as JSON to ``path``."""
    from takeoff.fileio import atomic_write_text

    return atomic_write_text(path, json.dumps(to_json(db), indent=1) + "\n")


def from_json(obj: dict, path: str | Path | None = None) -> AeroDatabase:
    """Build a database from its JSON object; raises InputError naming ``path`` on malformed content."""
    if not isinstance(obj, dict) or obj.get("format") != FORMAT:
        raise InputError(f"not an aerodynamic database (expected \"format\": \"{FORMAT}\")", path)
    if obj.get("version") != VERSION:
        raise InputError(f"unsupported database version {obj.get('version')!r} (this program reads {VERSION})", path)
    try:
        names = [a["name"] for a in obj["angles"]]
        if tuple(names) != ANGLE_NAMES:
            raise InputError(f"angles must be {list(ANGLE_NAMES)} in that order, found {names}", path)
        units = {a.get("unit", "deg") for a in obj["angles"]}
        factor = {"deg": np.pi / 180.0, "rad": 1.0}
        if len(units) != 1 or next(iter(units)) not in factor:
            raise InputError(f"angle unit must be 'deg' or 'rad' for all angles, found {sorted(units)}", path)
        unit = next(iter(units))
        p = np.asarray(obj["postures_deg" if unit == "deg" else "postures_rad"], dtype=float)
        postures = np.deg2rad(p) if unit == "deg" else p
        parts = [d["name"] for d in obj["parts"]]
        comp = [c["name"] for c in obj["components"]]
        if tuple(comp) != COMPONENTS:
            raise InputError(f"components must be {list(COMPONENTS)}, found {comp}", path)
        missing = [q for q in parts if q not in obj["coefficients"]]
        if missing:
            raise InputError(f"coefficients missing for parts {missing}", path)
        coef = np.stack([np.asarray(obj["coefficients"][q], dtype=float) for q in parts], axis=1)
        ref = obj["reference"]
        bodies = {d["name"]: d["body"] for d in obj["parts"] if d.get("body")}
        return AeroDatabase(postures, tuple(parts), coef, float(ref["height_m"]), float(ref["speed_m_s"]),
                            float(ref["density_kg_m3"]), dict(obj.get("provenance", {})),
                            tuple(DesignBlock.from_json(b) for b in obj.get("blocks", [])), bodies)
    except InputError:
        raise
    except (KeyError, TypeError, ValueError) as exc:
        raise InputError(f"malformed aerodynamic database: {type(exc).__name__}: {exc}", path) from exc


def load_database(path: str | Path) -> AeroDatabase:
    """Read a database written by ``save_database`` (or by hand in the same format)."""
    path = Path(path)
    text = read_text(path, "database file")
    try:
        obj = json.loads(text)
    except json.JSONDecodeError as exc:
        raise InputError(f"cannot read database JSON: {exc}", path) from exc
    return from_json(obj, path)


def default_database() -> AeroDatabase:
    """The packaged default database (physical surrogate on the study's 278 postures)."""
    return load_database(DEFAULT_PATH)
