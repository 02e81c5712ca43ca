"""The musculoskeletal model: an immutable ``Model`` built from the project's model file (JSON, see
docs/model_format.md), with its Pinocchio skeleton.

Pinocchio style: ``Model`` is static; per-evaluation workspaces come from ``model.create_data()``.
Every OpenSim joint becomes a chain of 1-DoF Pinocchio joints (revolute / prismatic about arbitrary axes);
an axis driven by a coupled (dependent) coordinate, or by a second axis of the same coordinate, is a
Pinocchio *mimic* joint ``value = scale * q[coordinate] + offset``, so ``pin_model.nq == nv ==
len(coordinate_names)`` and ``q`` holds only independent coordinates (radians, metres).
"""
from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin

from takeoff.errors import ModelError
from takeoff.fileio import atomic_write_text, read_text

FORMAT = "takeoff-model"
VERSION = 1
DEFAULT_MODEL_PATH = Path(__file__).resolve().parent / "data" / "default_model.json"
SIDES = ("right", "left")
CONTACT_POINTS = ("heel", "met2", "toe")


def _se3(matrix) -> pin.SE3:
    m = np.asarray(matrix, dtype=float)
    if m.shape != (4, 4):
        raise ValueError(f"expected a 4x4 homogeneous transform, found shape {m.shape}")
    return pin.SE3(m[:3, :3].copy(), m[:3, 3].copy())


def _joint_model(kind: str, axis: np.ndarray):
    axis = np.asarray(axis, dtype=float)
    n = np.linalg.norm(axis)
    if not n > 0:
        raise ValueError("axis of zero length")
    axis = axis / n
    if kind == "rotation":
        return pin.JointModelRevoluteUnaligned(axis)
    if kind == "translation":
        return pin.JointModelPrismaticUnaligned(axis)
    raise ValueError(f"axis type {kind!r}, expected 'rotation' or 'translation'")


def _motion_subspace(kind: str, axis) -> np.ndarray:
    """(6,) Pinocchio motion subspace (linear, angular) of a 1-DoF joint about/along the unit ``axis``."""
    a = np.asarray(axis, dtype=float)
    a = a / np.linalg.norm(a)
    return np.concatenate([np.zeros(3), a]) if kind == "rotation" else np.concatenate([a, np.zeros(3)])


@dataclass(frozen=True, eq=False)
class Model:
    """Immutable musculoskeletal model (skeleton in Pinocchio, markers, keypoint sites, foot contacts, muscles).

    ``coordinate_names``: the q vector order (len n = pin_model.nq = pin_model.nv).
    ``coordinate_ranges``: (n, 2) lower/upper bound (rad or m). ``locked``: (n,) bool, held at ``default_q``.
    ``markers``: name -> (body, offset (3,) m in the body frame). ``sites``: skeleton -> keypoint -> (body, offset).
    ``contacts``: 'right'|'left' -> 'heel'|'met2'|'toe' -> (body, offset). ``mass``: kg.
    ``gravity``: (3,) m/s^2 in the model's ground frame. ``document``: the model file content (dict).
    ``own_joint_axes``: (jid (m,), coordinate index (m,), scale (m,), S (m, 6)): the Pinocchio joints that make up
    each coordinate's own joint (the model-file joint holding its primary axis, with its other axes driven by
    the same coordinate, e.g. a walker knee; not the axes other joints follow through couplers), scale = d axis
    value / d coordinate, S the axis as a motion subspace in the joint frame. Inverse dynamics projects the
    joint forces on them for the joint moments as OpenSim reports them.
    """

    name: str
    pin_model: Any
    coordinate_names: tuple[str, ...]
    coordinate_types: tuple[str, ...]
    coordinate_ranges: np.ndarray
    locked: np.ndarray
    default_q: np.ndarray
    body_names: tuple[str, ...]
    markers: dict
    sites: dict
    contacts: dict
    mass: float
    gravity: np.ndarray
    muscles: Any
    dependent_coordinates: dict
    document: dict = field(repr=False)
    path: Path | None = None
    _body_frames: dict = field(default_factory=dict, repr=False)
    own_joint_axes: tuple = field(default=(), repr=False)

    # -- per-evaluation data -------------------------------------------------------------------------------
    def create_data(self):
        """A fresh Pinocchio ``Data`` workspace for this model (one per thread / evaluation loop)."""
        return self.pin_model.createData()

    # -- names -----------------------------------------------------------------------------------------------
    @property
    def n_coordinates(self) -> int:
        return len(self.coordinate_names)

    def coordinate_index(self, name: str) -> int:
        """Index of coordinate ``name`` in q; ModelError naming the model if it is not an independent one."""
        try:
            return self.coordinate_names.index(name)
        except ValueError:
            if name in self.dependent_coordinates:
                dep = self.dependent_coordinates[name]
                raise ModelError(f"coordinate {name!r} is dependent (follows {dep['independent']!r}); it is not "
                                 "in q", self.path) from None
            raise ModelError(f"no coordinate {name!r}; the model has {', '.join(self.coordinate_names)}",
                             self.path) from None

    def body_frame_id(self, body: str) -> int:
        """Pinocchio frame id of the OpenSim body frame ``body``."""
        try:
            return self._body_frames[body]
        except KeyError:
            raise ModelError(f"no body {body!r}; the model has {', '.join(self.body_names)}", self.path) from None

    def require_muscles(self):
        """The model's MuscleSet; ModelError (naming the model file) when the model has no muscles."""
        if self.muscles is None:
            raise ModelError("this model has no muscles (skeleton only: kinematics and dynamics work, muscle "
                             "stages need a model imported with muscles)", self.path or self.name)
        return self.muscles

    def site_names(self, skeleton: str) -> tuple[str, ...]:
        """Keypoint names of ``skeleton`` that have a site on this model."""
        if skeleton not in self.sites:
            raise ModelError(f"no keypoint sites for skeleton {skeleton!r}; the model has {sorted(self.sites)}",
                             self.path)
        return tuple(self.sites[skeleton])

    def with_muscles(self, muscles) -> "Model":
        """A copy of this model whose muscles are ``muscles`` (a MuscleSet or None)."""
        doc = dict(self.document)
        doc["muscles"] = None if muscles is None else muscles.to_dict()
        return model_from_dict(doc, self.path)

    @property
    def import_report(self) -> dict:
        return self.document.get("import_report") or {}


# -- building ------------------------------------------------------------------------------------------------
def _check_document(doc: dict, path) -> None:
    if not isinstance(doc, dict) or doc.get("format") != FORMAT:
        found = doc.get("format") if isinstance(doc, dict) else type(doc).__name__
        raise ModelError(f"not a takeoff model file: expected \"format\": \"{FORMAT}\", found {found!r}", path)
    if doc.get("version") != VERSION:
        raise ModelError(f"model file version {doc.get('version')!r}; this program reads version {VERSION}", path)
    for key in ("bodies", "joints", "coordinates"):
        if not isinstance(doc.get(key), list):
            raise ModelError(f"model file lacks the list {key!r}", path)


def _ordered_joints(joints: list[dict], path) -> list[dict]:
    """Joints sorted so that each parent body is placed before its children (ground first)."""
    placed = {"ground"}
    remaining = list(joints)
    out = []
    while remaining:
        progress = False
        for j in list(remaining):
            if j["parent_body"] in placed:
                out.append(j)
                placed.add(j["child_body"])
                remaining.remove(j)
                progress = True
        if not progress:
            names = ", ".join(f"{j['name']} (parent {j['parent_body']})" for j in remaining)
            raise ModelError(f"joints not connected to ground: {names}", path)
    return out


def model_from_dict(doc: dict, path: str | Path | None = None) -> Model:
    """Build a ``Model`` (Pinocchio skeleton included) from a model document (the parsed JSON file)."""
    _check_document(doc, path)
    try:
        return _build(doc, None if path is None else Path(path))
    except (KeyError, TypeError, ValueError, IndexError) as exc:
        raise ModelError(f"malformed model file ({type(exc).__name__}: {exc})", path) from None


def _build(doc: dict, path: Path | None) -> Model:
    bodies = {b["name"]: b for b in doc["bodies"]}
    coords = doc["coordinates"]
    coord_names = [c["name"] for c in coords]
    if len(set(coord_names)) != len(coord_names):
        raise ModelError("duplicate coordinate names", path)
    m = pin.Model()
    m.name = str(doc.get("name", "model"))
    gravity = np.asarray(doc.get("gravity", [0.0, -9.80665, 0.0]), dtype=float)
    m.gravity = pin.Motion(gravity, np.zeros(3))
    # body -> (pinocchio joint id, placement of the body frame in that joint's frame)
    where = {"ground": (0, pin.SE3.Identity())}
    body_frames = {}
    primary: dict[str, int] = {}  # coordinate -> pinocchio joint id
    mimics: list[tuple[str, int, float, float]] = []
    own_joint: dict[str, str] = {}   # coordinate -> name of the model-file joint holding its primary axis
    # every axis: (Pinocchio joint name, model-file joint name, coordinate, scale, the axis entry)
    axes_log: list[tuple[str, str, str, float, dict]] = []
    for j in _ordered_joints(doc["joints"], path):
        parent_jid, X = where[j["parent_body"]]
        X = X * _se3(j["placement"])
        for k, ax in enumerate(j["axes"]):
            if "placement" in ax:
                X = X * _se3(ax["placement"])
            c = ax["coordinate"]
            if c not in coord_names:
                raise ModelError(f"joint {j['name']!r} axis {k} uses unknown coordinate {c!r}", path)
            scale, offset = float(ax.get("scale", 1.0)), float(ax.get("offset", 0.0))
            is_primary = c not in primary and scale == 1.0 and offset == 0.0
            jname = c if is_primary else f"{j['name']}:{k}"
            jid = m.addJoint(parent_jid, _joint_model(ax["type"], ax["axis"]), X, jname)
            m.appendBodyToJoint(jid, pin.Inertia.Zero(), pin.SE3.Identity())
            axes_log.append((jname, j["name"], c, scale, ax))
            if is_primary:
                primary[c] = jid
                own_joint[c] = j["name"]
            else:
                mimics.append((c, jid, scale, offset))
            parent_jid, X = jid, pin.SE3.Identity()
        if "end_placement" in j:
            X = X * _se3(j["end_placement"])
        X = X * _se3(j["child_frame"])
        b = bodies[j["child_body"]]
        inertia = pin.Inertia(float(b["mass"]), np.asarray(b["com"], float), np.asarray(b["inertia"], float))
        m.appendBodyToJoint(parent_jid, inertia, X)
        body_frames[b["name"]] = None
        where[b["name"]] = (parent_jid, X)
    missing = [c for c in coord_names if c not in primary]
    if missing:
        raise ModelError(f"coordinates without a primary axis (scale 1, offset 0): {missing}", path)
    for c, jid, scale, offset in mimics:
        if primary[c] > jid:
            raise ModelError(f"mimic axis {m.names[jid]!r} comes before the joint of {c!r}", path)
        m = pin.transformJointIntoMimic(m, primary[c], jid, scale, offset)
    # frames: bodies, then markers / sites / contacts as operational frames
    for name in bodies:
        if name not in where:
            raise ModelError(f"body {name!r} has no joint connecting it to the skeleton", path)
        jid, X = where[name]
        body_frames[name] = m.addFrame(pin.Frame(name, jid, X, pin.FrameType.BODY))
    pin_q_order = [m.names[jid] for jid in range(1, m.njoints) if m.joints[jid].nq == 1]
    if sorted(pin_q_order) != sorted(coord_names):
        raise ModelError("internal: Pinocchio q order does not match the coordinates", path)
    # q order = Pinocchio's (tree) order of the primary joints
    coords = sorted(coords, key=lambda c: m.idx_qs[primary[c["name"]]])
    coord_names = [c["name"] for c in coords]
    own = [(m.getJointId(pj), coord_names.index(c), scale, _motion_subspace(ax["type"], ax["axis"]))
           for pj, mj, c, scale, ax in axes_log if own_joint[c] == mj]
    jids, cidx, scales, subspaces = zip(*own)
    own_axes = (np.array(jids, dtype=np.int64), np.array(cidx, dtype=np.int64), np.array(scales), np.array(subspaces))

    def _points(d):
        return {k: (v["body"], np.asarray(v["offset"], dtype=float)) for k, v in (d or {}).items()}

    markers = _points(doc.get("markers"))
    sites = {sk: _points(pts) for sk, pts in (doc.get("sites") or {}).items()}
    contacts = {side: _points(pts) for side, pts in (doc.get("contacts") or {}).items()}
    for label, table in [("marker", markers)] + [(f"site {s}", t) for s, t in sites.items()] + \
            [(f"contact {s}", t) for s, t in contacts.items()]:
        for k, (body, _) in table.items():
            if body not in body_frames:
                raise ModelError(f"{label} {k!r} is on unknown body {body!r}", path)
    muscles = None
    if doc.get("muscles") is not None:
        from takeoff.model.muscles import MuscleSet

        muscles = MuscleSet.from_dict(doc["muscles"])
    ranges = np.array([c["range"] for c in coords], dtype=float).reshape(-1, 2)
    return Model(
        name=m.name, pin_model=m, coordinate_names=tuple(coord_names),
        coordinate_types=tuple(c["type"] for c in coords), coordinate_ranges=ranges,
        locked=np.array([bool(c.get("locked", False)) for c in coords]),
        default_q=np.array([float(c.get("default", 0.0)) for c in coords]),
        body_names=tuple(bodies), markers=markers, sites=sites, contacts=contacts,
        mass=float(sum(float(b["mass"]) for b in doc["bodies"])), gravity=gravity, muscles=muscles,
        dependent_coordinates=dict(doc.get("dependent_coordinates") or {}), document=doc, path=path,
        _body_frames=body_frames,
        own_joint_axes=own_axes,
    )


def lumbar_flexion_gain(model) -> float | None:
    """Total lumbar flexion per radian of L5_S1_Flex_Ext where linear coupler constraints spread it over the
    lumbar joints (1 + the slopes of the dependent *_Flex_Ext coordinates; 7.14 in the default model), else None."""
    dep = getattr(model, "dependent_coordinates", {}) or {}
    slopes = [d["slope"] for name, d in dep.items() if d.get("independent") == "L5_S1_Flex_Ext"
              and name.endswith("Flex_Ext") and d.get("function") == "linear"]
    return 1.0 + float(sum(slopes)) if slopes else None


# -- files ---------------------------------------------------------------------------------------------------
def load_model(path: str | Path | None = None) -> Model:
    """Read a takeoff model file (JSON); ``None`` -> the default model shipped in ``takeoff/model/data``."""
    p = DEFAULT_MODEL_PATH if path is None else Path(path)
    if p.suffix.lower() == ".osim":
        raise ModelError("this is an OpenSim model; convert it first: takeoff model import MODEL.osim --out "
                         "MODEL.json (or takeoff.model.import_osim)", p)
    text = read_text(p, "model file", ModelError)
    try:
        doc = json.loads(text)
    except json.JSONDecodeError as exc:
        raise ModelError(f"not valid JSON ({exc})", p) from None
    return model_from_dict(doc, p)


def _jsonable(x):
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return _jsonable(x.tolist())
    if isinstance(x, (np.floating, float)):
        return float(round(float(x), 10))
    if isinstance(x, (np.integer,)):
        return int(x)
    if isinstance(x, np.bool_):
        return bool(x)
    return x


def save_model(model: Model | dict, path: str | Path) -> Path:
    """Write ``model`` (a Model or a model document) as a takeoff model file (JSON, atomically)."""
    doc = model.document if isinstance(model, Model) else model
    if isinstance(model, Model) and model.muscles is not None:
        doc = dict(doc)
        doc["muscles"] = model.muscles.to_dict()
    return atomic_write_text(path, json.dumps(_jsonable(doc), separators=(",", ":")) + "\n")
