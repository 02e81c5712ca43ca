"""Export a takeoff model as an OpenSim 4 model file (``.osim``, plain XML; ``opensim`` is not needed).

Exported, exactly (same body poses, masses and inertias as the Pinocchio skeleton for the same coordinates):
- every body (mass kg, mass_center m, inertia about the CoM in the body frame, kg m^2);
- every joint: one ``CustomJoint`` when its axes have no intermediate placements and are translations (along
  independent axes) followed by at most three independent rotations; otherwise (e.g. the fitted walker knee
  and patellofemoral joints) a chain of 1-axis CustomJoints through link bodies named ``<joint>_link<k>``
  of ``LINK_MASS_KG`` each (a point-like mass at the child body's mass centre, as placed at the default
  pose): the bodies' own masses and inertias stay exact. Massless links would leave OpenSim's forward
  dynamics singular there (six mobilities in series through massless bodies: a 10 N·m knee torque gave
  2.7e5 rad/s^2 and broke the couplers), and with them StaticOptimization, CMC and forward simulations;
  inverse kinematics and dynamics do not need them. Joints without axes become WeldJoints;
- the coordinates (names, ranges, defaults, locked flags; ``clamped`` true since takeoff's ranges are IK bounds);
  an axis driven by a coordinate its OpenSim joint does not own gets an extra coordinate held by a
  ``CoordinateCouplerConstraint`` (LinearFunction slope, intercept), named after the model's
  ``dependent_coordinates`` where one matches (``knee_angle_r_beta``, ``L4_L5_Flex_Ext``, ...), so that the
  pipeline's ``_ik.mot`` loads column by column; other extras are named ``<opensim joint>_<coordinate>``;
- markers: the model's markers, every keypoint site as ``<skeleton>:<keypoint>`` (e.g. ``halpe26:left_knee``; with
  ``keypoint_skeleton`` that skeleton's sites are named by the bare keypoint name, as the session's ``.trc``
  columns), the foot contact points as ``contact:<side>_<heel|met2|toe>``;
- gravity (the ``gravity`` argument, else the model's).

- the muscles (``osim_export_muscles``): DeGrooteFregly2016 muscles on ``FunctionBasedPath`` length polynomials
  of the coordinates (takeoff keeps muscle paths as fitted polynomials, not path points), so OpenSim 4.5 or
  later reads the file; ``muscles=False`` leaves them out.

Not exported: path points and wrapping surfaces (takeoff has none), mesh geometry, contact forces / external
loads, the joint fits' provenance (``import_report``).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from xml.sax.saxutils import escape, quoteattr

import numpy as np

from takeoff.errors import InputError, ModelError
from takeoff.fileio import atomic_write_text
from takeoff.model.model import _ordered_joints

LINK_MASS_KG = 1e-6           # each link body of a joint chain (total mass + 2e-5 kg for the default model)
LINK_GYRATION_RADIUS_M = 0.01  # its isotropic inertia about its mass centre: LINK_MASS_KG * radius^2


@dataclass
class _Axis:
    kind: str          # 'rotation' | 'translation'
    axis: np.ndarray   # (3,) unit
    coord: str         # takeoff (independent) coordinate
    scale: float
    offset: float


@dataclass
class _Joint:
    name: str
    src: str                 # takeoff joint name
    parent: str              # parent body name or 'ground'
    child: str
    X_parent: np.ndarray     # (4, 4) parent offset frame in the parent body
    X_child: np.ndarray      # (4, 4) child offset frame in the child body
    axes: list = field(default_factory=list)
    owned: list = field(default_factory=list)   # takeoff coordinates owned by this joint (in order)


@dataclass
class _Extra:
    name: str
    independent: str
    slope: float
    intercept: float
    constraint: str
    rotational: bool = True   # the coordinate turns its joint's axes (False: it slides them, m)


def _f(x) -> str:
    return repr(float(x))


def _vec(v) -> str:
    return " ".join(_f(x) for x in np.asarray(v, dtype=float).ravel())


def _xyz_body_fixed(R: np.ndarray) -> np.ndarray:
    """Body-fixed X-Y-Z Euler angles (rad, OpenSim's ``orientation``) of rotation R = Rx(a) Ry(b) Rz(c)."""
    b = math.atan2(R[0, 2], math.hypot(R[0, 0], R[0, 1]))
    a = math.atan2(-R[1, 2], R[2, 2])
    c = math.atan2(-R[0, 1], R[0, 0])
    return np.array([a, b, c])


def _mat(m) -> np.ndarray:
    m = np.asarray(m, dtype=float)
    if m.shape != (4, 4):
        raise ValueError(f"expected a 4x4 transform, found shape {m.shape}")
    return m


def _inv(X: np.ndarray) -> np.ndarray:
    out = np.eye(4)
    out[:3, :3] = X[:3, :3].T
    out[:3, 3] = -X[:3, :3].T @ X[:3, 3]
    return out


def _independent(vectors: list) -> bool:
    if len(vectors) <= 1:
        return True
    if len(vectors) > 3:
        return False
    return np.linalg.matrix_rank(np.array(vectors), tol=1e-6) == len(vectors)


def _completed(used: list) -> list:
    """``used`` unit axes (<= 3, independent) completed to 3 independent axes (orthogonal additions)."""
    out = [np.asarray(a, float) for a in used]
    for e in np.eye(3):
        if len(out) == 3:
            break
        cand = e - sum((e @ u) * u for u in _orthonormal(out))
        if np.linalg.norm(cand) > 1e-6:
            out.append(cand / np.linalg.norm(cand))
    return out


def _orthonormal(vs: list) -> list:
    basis = []
    for v in vs:
        w = v - sum((v @ u) * u for u in basis)
        if np.linalg.norm(w) > 1e-9:
            basis.append(w / np.linalg.norm(w))
    return basis


def _fits_custom_joint(axes: list[dict]) -> bool:
    """True when the takeoff joint is exactly one CustomJoint: no axis placements, translations first."""
    if any("placement" in a and not np.array_equal(_mat(a["placement"]), np.eye(4)) for a in axes):
        return False
    kinds = [a["type"] for a in axes]
    n_t = kinds.count("translation")
    if kinds != ["translation"] * n_t + ["rotation"] * (len(kinds) - n_t):
        return False
    unit = [np.asarray(a["axis"], float) / np.linalg.norm(a["axis"]) for a in axes]
    return _independent(unit[:n_t]) and _independent(unit[n_t:])


def _plan(doc: dict, path) -> list[_Joint]:
    """takeoff joints -> OpenSim joints (a CustomJoint, a WeldJoint or a chain of 1-axis CustomJoints)."""
    primary: set[str] = set()
    joints: list[_Joint] = []
    body_names = {b["name"] for b in doc["bodies"]}
    for j in _ordered_joints(doc["joints"], path):
        end = _mat(j["end_placement"]) if "end_placement" in j else np.eye(4)
        X_child = _inv(end @ _mat(j["child_frame"]))
        X_place = _mat(j["placement"])
        axes = j["axes"]

        def axis_of(a, owner: _Joint) -> _Axis:
            v = np.asarray(a["axis"], float)
            scale, offset = float(a.get("scale", 1.0)), float(a.get("offset", 0.0))
            c = a["coordinate"]
            if c not in primary and scale == 1.0 and offset == 0.0:
                primary.add(c)
                owner.owned.append(c)
            return _Axis(a["type"], v / np.linalg.norm(v), c, scale, offset)

        if not axes:
            joints.append(_Joint(j["name"], j["name"], j["parent_body"], j["child_body"], X_place, X_child))
        elif _fits_custom_joint(axes):
            oj = _Joint(j["name"], j["name"], j["parent_body"], j["child_body"], X_place, X_child)
            oj.axes = [axis_of(a, oj) for a in axes]
            joints.append(oj)
        else:
            parent, X = j["parent_body"], X_place
            for k, a in enumerate(axes):
                if "placement" in a:
                    X = X @ _mat(a["placement"])
                last = k == len(axes) - 1
                child = j["child_body"] if last else f"{j['name']}_link{k}"
                if child in body_names and not last:
                    raise ModelError(f"cannot name the link body of joint {j['name']!r} axis {k}: {child!r} is "
                                     "a body of the model", path)
                oj = _Joint(j["name"] if last else f"{j['name']}_axis{k}", j["name"], parent, child, X,
                            X_child if last else np.eye(4))
                oj.axes = [axis_of(a, oj)]
                joints.append(oj)
                parent, X = child, np.eye(4)
    return joints


def _axis_motion(a: _Axis, q: float) -> np.ndarray:
    """(4, 4) motion of one exported axis at its coordinate value q: a rotation about, or a slide along, it."""
    value = a.scale * q + a.offset
    M = np.eye(4)
    if a.kind == "rotation":
        u = a.axis
        k = np.array([[0.0, -u[2], u[1]], [u[2], 0.0, -u[0]], [-u[1], u[0], 0.0]])
        M[:3, :3] = np.eye(3) + math.sin(value) * k + (1 - math.cos(value)) * k @ k
    else:
        M[:3, 3] = a.axis * value
    return M


def _link_mass_centres(joints: list[_Joint], doc: dict, coords: dict) -> dict[str, np.ndarray]:
    """Link body name -> (3,) m: where its joint chain's child body's mass centre lies in the link's frame at the
    default coordinates (a link frame may sit far away, e.g. the patellofemoral near-translations' revolutes
    2.4e6 m off: its mass centre stays by the joint)."""
    com = {b["name"]: np.asarray(b["com"], dtype=float) for b in doc["bodies"]}
    out: dict[str, np.ndarray] = {}
    chain: list[_Joint] = []
    for oj in joints:
        chain.append(oj)
        if oj.child not in com:       # a link: the chain goes on
            continue
        T = _inv(oj.X_child)          # the last joint's child offset frame -> the child body
        c = np.append(com[oj.child], 1.0)
        for k in range(len(chain) - 1, 0, -1):
            M = np.eye(4)
            for a in chain[k].axes:
                M = M @ _axis_motion(a, float(coords[a.coord].get("default", 0.0)))
            T = chain[k].X_parent @ M @ T   # link k-1 -> child body
            out[chain[k - 1].child] = (T @ c)[:3]
        chain = []
    return out


def _common_prefix(a: str, b: str) -> int:
    n = 0
    for x, y in zip(a, b):
        if x != y:
            break
        n += 1
    return n


def _extras(joints: list[_Joint], doc: dict) -> dict[tuple[str, str], _Extra]:
    """(OpenSim joint, independent coordinate) -> the extra coupled coordinate of every foreign axis slot;
    named after the best-matching ``dependent_coordinates`` entry (same linear map, then joint-name prefix)."""
    slots = []
    for oj in joints:
        for a in oj.axes:
            if a.coord not in oj.owned and (oj.name, a.coord) not in [s[0] for s in slots]:
                slots.append(((oj.name, a.coord), oj, [(b.scale, b.offset) for b in oj.axes if b.coord == a.coord],
                              a.kind == "rotation"))
    deps = doc.get("dependent_coordinates") or {}
    taken_names = {c["name"] for c in doc["coordinates"]}
    out: dict = {}
    pairs = []
    for dname, d in deps.items():
        if d.get("function") != "linear" or d.get("slope") in (None, 0):
            continue
        s, b = float(d["slope"]), float(d.get("intercept", 0.0))
        for i, (key, oj, maps, _) in enumerate(slots):
            if key[1] != d.get("independent"):
                continue
            exact = any(abs(sc - s) <= 1e-12 * max(1.0, abs(s)) and abs(of - b) <= 1e-12 for sc, of in maps)
            prefix = max(_common_prefix(dname, oj.src), _common_prefix(str(d.get("constraint", "")), oj.src))
            pairs.append(((exact, prefix, -i), dname, s, b, str(d.get("constraint") or f"{dname}_con"), key))
    pairs.sort(key=lambda p: p[0], reverse=True)
    used = set()
    for _, dname, s, b, con, key in pairs:
        if key in out or dname in used or dname in taken_names:
            continue
        out[key] = _Extra(dname, key[1], s, b, con)
        used.add(dname)
    names = taken_names | used
    kinds = {key: rot for key, _, _, rot in slots}
    for key, e in out.items():
        e.rotational = kinds[key]
    for key, oj, maps, rot in slots:
        if key in out:
            continue
        name = f"{key[0]}_{key[1]}"
        while name in names:
            name += "_"
        names.add(name)
        out[key] = _Extra(name, key[1], maps[0][0], maps[0][1], f"{name}_con", rot)
    cons = set()
    for e in out.values():   # constraint names must be unique
        while e.constraint in cons or e.constraint in names:
            e.constraint += "_"
        cons.add(e.constraint)
    return out


class _Xml:
    def __init__(self):
        self.lines: list[str] = []
        self.depth = 0

    def open(self, tag: str, name: str | None = None):
        attr = "" if name is None else f" name={quoteattr(name)}"
        self.lines.append("\t" * self.depth + f"<{tag}{attr}>")
        self.depth += 1

    def close(self, tag: str):
        self.depth -= 1
        self.lines.append("\t" * self.depth + f"</{tag}>")

    def leaf(self, tag: str, text, name: str | None = None):
        attr = "" if name is None else f" name={quoteattr(name)}"
        self.lines.append("\t" * self.depth + f"<{tag}{attr}>{escape(str(text))}</{tag}>")


def _frame_path(body: str) -> str:
    return "/ground" if body == "ground" else f"/bodyset/{body}"


def _offset_frame(x: _Xml, name: str, body: str, X: np.ndarray):
    x.open("PhysicalOffsetFrame", name)
    x.leaf("socket_parent", _frame_path(body))
    x.leaf("translation", _vec(X[:3, 3]))
    x.leaf("orientation", _vec(_xyz_body_fixed(X[:3, :3])))
    x.close("PhysicalOffsetFrame")


def _coordinate(x: _Xml, name: str, rng, default: float, locked: bool, clamped: bool, free: bool = False):
    x.open("Coordinate", name)
    x.leaf("default_value", _f(default))
    x.leaf("default_speed_value", "0")
    x.leaf("range", _vec(rng))
    x.leaf("clamped", "true" if clamped else "false")
    x.leaf("locked", "true" if locked else "false")
    if free:   # a coupled coordinate: assembly moves it to satisfy its coupler, not the independent one
        x.leaf("is_free_to_satisfy_constraints", "true")
    x.close("Coordinate")


def _linear(x: _Xml, slope: float, intercept: float, name: str | None = "function"):
    x.open("LinearFunction", name)
    x.leaf("coefficients", f"{_f(slope)} {_f(intercept)}")
    x.close("LinearFunction")


def _safe_name(name: str) -> str:
    """``name`` with the characters OpenSim refuses in component names (spaces, \\ / * +) replaced by '_'."""
    return "".join("_" if ch in "\\/*+" or ch.isspace() else ch for ch in name) or "model"


def _check_name(name: str, what: str, path) -> None:
    if not name or any(ch in name for ch in "\\/*+") or any(ch.isspace() for ch in name):
        raise ModelError(f"{what} name {name!r} is not valid in OpenSim (no spaces, \\ / * +)", path)


def osim_text(model, gravity=None, keypoint_skeleton: str | None = None, muscles: bool = True) -> str:
    """The OpenSim 4 XML (``<OpenSimDocument Version="40000">``) of ``model``; gravity (3,) m/s^2 or the model's;
    ``muscles``: with the model's muscles, if it has any (``osim_export_muscles``; they need OpenSim 4.5 or later)."""
    doc = model.document
    src = model.path or model.name
    g = np.asarray(model.gravity if gravity is None else gravity, dtype=float)
    if g.shape != (3,) or not np.isfinite(g).all():
        raise InputError(f"gravity must be 3 finite numbers (m/s^2), found {np.asarray(gravity).tolist()}")
    if keypoint_skeleton is not None and keypoint_skeleton not in model.sites:
        raise ModelError(f"no keypoint sites for skeleton {keypoint_skeleton!r}; the model has "
                         f"{sorted(model.sites)}", src)
    try:
        joints = _plan(doc, src)
    except (KeyError, TypeError, ValueError, IndexError) as exc:
        raise ModelError(f"malformed model file ({type(exc).__name__}: {exc})", src) from None
    extras = _extras(joints, doc)
    coords = {c["name"]: c for c in doc["coordinates"]}
    x = _Xml()
    x.lines.append('<?xml version="1.0" encoding="UTF-8" ?>')
    x.open('OpenSimDocument Version="40000"')
    x.open("Model", _safe_name(model.name))
    with_muscles = muscles and model.muscles is not None
    x.leaf("credits", "exported by takeoff.model.osim_export from "
           + (str(model.path.name) if model.path is not None else model.name)
           + ("; muscles on FunctionBasedPath polynomials (OpenSim 4.5+)" if with_muscles else "; no muscles"))
    x.leaf("gravity", _vec(g))
    x.leaf("length_units", "meters")
    x.leaf("force_units", "N")
    # bodies
    x.open("BodySet", "bodyset")
    x.open("objects")
    for b in doc["bodies"]:
        _check_name(b["name"], "body", src)
        inertia = np.asarray(b["inertia"], dtype=float).reshape(3, 3)
        x.open("Body", b["name"])
        x.leaf("mass", _f(b["mass"]))
        x.leaf("mass_center", _vec(b["com"]))
        x.leaf("inertia", _vec([inertia[0, 0], inertia[1, 1], inertia[2, 2], inertia[0, 1], inertia[0, 2],
                                inertia[1, 2]]))
        x.close("Body")
    link_com = _link_mass_centres(joints, doc, coords)
    inertia = LINK_MASS_KG * LINK_GYRATION_RADIUS_M ** 2
    for oj in joints:
        if oj.child in link_com:   # a link body of a joint chain
            x.open("Body", oj.child)
            x.leaf("mass", _f(LINK_MASS_KG))
            x.leaf("mass_center", _vec(link_com[oj.child]))
            x.leaf("inertia", _vec([inertia, inertia, inertia, 0.0, 0.0, 0.0]))
            x.close("Body")
    x.close("objects")
    x.close("BodySet")
    # joints
    x.open("JointSet", "jointset")
    x.open("objects")
    for oj in joints:
        _check_name(oj.name, "joint", src)
        kind = "CustomJoint" if oj.axes else "WeldJoint"
        x.open(kind, oj.name)
        x.leaf("socket_parent_frame", f"{oj.parent}_offset")
        x.leaf("socket_child_frame", f"{oj.child}_offset")
        names = list(oj.owned) + [extras[(oj.name, c)].name for c in
                                  dict.fromkeys(a.coord for a in oj.axes if a.coord not in oj.owned)]
        if oj.axes:
            x.open("coordinates")
            for c in oj.owned:
                cd = coords[c]
                _check_name(c, "coordinate", src)
                _coordinate(x, c, cd["range"], float(cd.get("default", 0.0)), bool(cd.get("locked", False)), True)
            for c in dict.fromkeys(a.coord for a in oj.axes if a.coord not in oj.owned):
                e = extras[(oj.name, c)]
                cd = coords[c]
                rng = sorted(e.slope * float(r) + e.intercept for r in cd["range"])
                _coordinate(x, e.name, rng, e.slope * float(cd.get("default", 0.0)) + e.intercept, False, False,
                            free=True)
            x.close("coordinates")
        x.open("frames")
        _offset_frame(x, f"{oj.parent}_offset", oj.parent, oj.X_parent)
        _offset_frame(x, f"{oj.child}_offset", oj.child, oj.X_child)
        x.close("frames")
        if oj.axes:
            _spatial_transform(x, oj, extras)
        x.close(kind)
        assert len(set(names)) == len(names)
    x.close("objects")
    x.close("JointSet")
    # constraints
    x.open("ConstraintSet", "constraintset")
    x.open("objects")
    for e in extras.values():
        x.open("CoordinateCouplerConstraint", e.constraint)
        x.leaf("isEnforced", "true")
        x.open("coupled_coordinates_function")
        _linear(x, e.slope, e.intercept, name=None)
        x.close("coupled_coordinates_function")
        x.leaf("independent_coordinate_names", e.independent)
        x.leaf("dependent_coordinate_name", e.name)
        x.leaf("scale_factor", "1")
        x.close("CoordinateCouplerConstraint")
    x.close("objects")
    x.close("ConstraintSet")
    if muscles and model.muscles is not None:
        from takeoff.model.osim_export_muscles import write_force_set

        paths = {c: f"/jointset/{oj.name}/{c}" for oj in joints for c in oj.owned}
        write_force_set(x, model.muscles, paths)
    # markers
    x.open("MarkerSet", "markerset")
    x.open("objects")
    for name, (body, offset) in marker_points(model, keypoint_skeleton).items():   # names unique by construction
        _check_name(name, "marker", src)
        x.open("Marker", name)
        x.leaf("socket_parent_frame", _frame_path(body))
        x.leaf("location", _vec(offset))
        x.leaf("fixed", "false")
        x.close("Marker")
    x.close("objects")
    x.close("MarkerSet")
    x.close("Model")
    x.close("OpenSimDocument")
    return "\n".join(x.lines) + "\n"


def marker_points(model, keypoint_skeleton: str | None = None) -> dict:
    """OpenSim marker name -> (body, offset (3,) m): markers, sites ``skeleton:keypoint`` (bare keypoint names for
    ``keypoint_skeleton``), contacts ``contact:<side>_<point>``."""
    out = {}
    for name, (body, offset) in model.markers.items():
        out[name] = (body, offset)
    for sk, pts in model.sites.items():
        for kp, (body, offset) in pts.items():
            name = kp if sk == keypoint_skeleton else f"{sk}:{kp}"
            if name in out:
                raise ModelError(f"keypoint site {sk}:{kp} would be named {name!r}, which is a marker of the model",
                                 model.path or model.name)
            out[name] = (body, offset)
    for side, pts in model.contacts.items():
        for kp, (body, offset) in pts.items():
            name = f"contact:{side}_{kp}"
            if name in out:
                raise ModelError(f"foot contact {side} {kp} would be named {name!r}, which is already a marker or "
                                 "site of the model", model.path or model.name)
            out[name] = (body, offset)
    return out


def _spatial_transform(x: _Xml, oj: _Joint, extras: dict) -> None:
    rot = [a for a in oj.axes if a.kind == "rotation"]
    tra = [a for a in oj.axes if a.kind == "translation"]
    x.open("SpatialTransform")
    for prefix, used in (("rotation", rot), ("translation", tra)):
        axes = _completed([a.axis for a in used])
        for k in range(3):
            x.open("TransformAxis", f"{prefix}{k + 1}")
            if k < len(used):
                a = used[k]
                if a.coord in oj.owned:
                    coord, slope, intercept = a.coord, a.scale, a.offset
                else:  # value = scale * c + offset with c = (d - b) / s
                    e = extras[(oj.name, a.coord)]
                    coord, slope = e.name, a.scale / e.slope
                    intercept = a.offset - a.scale * e.intercept / e.slope
                x.leaf("coordinates", coord)
                x.leaf("axis", _vec(a.axis))
                _linear(x, slope, intercept)
            else:
                x.leaf("coordinates", "")
                x.leaf("axis", _vec(axes[k]))
                x.open("Constant", "function")
                x.leaf("value", "0")
                x.close("Constant")
            x.close("TransformAxis")
    x.close("SpatialTransform")


def export_osim(model, path: str | Path, gravity=None, keypoint_skeleton: str | None = None,
                muscles: bool = True) -> Path:
    """Write ``model`` as an OpenSim 4 ``.osim`` file (atomically) and return its path.

    gravity: (3,) m/s^2 in ground axes (None: ``model.gravity``). keypoint_skeleton: name that skeleton's
    keypoint sites by their bare keypoint names (the columns of the session's ``.trc``); the others are
    ``skeleton:keypoint``. muscles: with the model's muscles (module doc; False: the skeleton only).
    """
    p = Path(path)
    if p.suffix.lower() != ".osim":
        raise InputError(f"an OpenSim model file must end in .osim, found {p.suffix or 'no suffix'!r}", p)
    return atomic_write_text(p, osim_text(model, gravity=gravity, keypoint_skeleton=keypoint_skeleton,
                                          muscles=muscles))


__all__ = ["export_osim", "osim_text", "marker_points", "coupled_coordinates", "link_bodies",
           "check_against_opensim"]


def link_bodies(model) -> list[str]:
    """Names of the link bodies the export adds (joint chains; LINK_MASS_KG each)."""
    return [oj.child for oj in _plan(model.document, model.path or model.name) if oj.child not in model.body_names]


def coupled_coordinates(model) -> dict[str, tuple[str, float, float]]:
    """The exported model's extra (coupled) coordinates: name -> (independent coordinate, slope, intercept);
    value = slope * q[independent] + intercept."""
    doc = model.document
    return {e.name: (e.independent, e.slope, e.intercept)
            for e in _extras(_plan(doc, model.path or model.name), doc).values()}


def osim_only_coordinates(model, q: np.ndarray) -> tuple[list[str], np.ndarray, np.ndarray]:
    """The exported model's coupled coordinates that the takeoff model does not list as dependent (the axis
    chains of fitted joints, e.g. ``walker_knee_r_axis1_knee_angle_r``), with their values along q (n, nq): names,
    values (n, m) rad or m, rotational (m,) bool. A ``.mot`` with these columns too sets every coordinate of the
    ``.osim`` (``takeoff.kinematics.motion.write_model_motion(..., extra_columns=...)``), so OpenSim needs no
    assembly to place the knees."""
    doc = model.document
    extras = [e for e in _extras(_plan(doc, model.path or model.name), doc).values()
              if e.name not in (model.dependent_coordinates or {})]
    q = np.asarray(q, dtype=float)
    cols = [e.slope * q[:, model.coordinate_index(e.independent)] + e.intercept for e in extras]
    return ([e.name for e in extras], np.stack(cols, axis=1) if cols else np.zeros((q.shape[0], 0)),
            np.array([e.rotational for e in extras], dtype=bool))


def fold_coupled_forces(model, forces: dict) -> np.ndarray:
    """Takeoff's generalized forces (..., nq) from OpenSim's per coordinate (name -> value or (n,) array, every
    coordinate of ``model`` present): a coupled coordinate's force adds slope x its own to its independent
    coordinate (virtual work; OpenSim's ID ignores the coupler constraints)."""
    tau = np.stack([np.asarray(forces[c], dtype=float) for c in model.coordinate_names], axis=-1)
    for dep, (ind, slope, _) in coupled_coordinates(model).items():
        if dep in forces:
            tau[..., model.coordinate_index(ind)] += slope * np.asarray(forces[dep], dtype=float)
    return tau


def check_against_opensim(model, osim_path: str | Path, n_poses: int = 20, seed: int = 0, gravity=None) -> dict:
    """Compare the exported ``osim_path`` with ``model`` (needs ``opensim``): at the default pose and ``n_poses``
    random poses within the ranges, every body origin (m) and rotation (rad) in ground, total mass (kg, less the
    link bodies' ``LINK_MASS_KG``), whole-body CoM of the model's bodies (m), OpenSim's InverseDynamicsSolver (no
    external loads, random q, qd, qdd) against takeoff's inverse dynamics (per takeoff coordinate), and OpenSim's
    forward dynamics under gravity and the velocity terms (couplers and all) fed to takeoff's inverse dynamics.
    Returns the max errors: body_position_m, body_rotation_rad, com_m, mass_kg, id_moment_nm (rotational
    coordinates), id_force_n (translational), id_abs (either), id_rel (id_abs / max(1, max |tau|) per pose), fd_abs
    (the largest generalized force takeoff's ID then needs, N·m or N) and fd_rel (that / max(1, max |gravity +
    velocity forces|) per pose), n_poses, body_position_by_body_m (body -> max); with muscles in the file, their
    lengths and moment arms against takeoff's (muscle_length_m, muscle_moment_arm_m, the muscles' forces left out
    of the ID)."""
    import opensim as osim
    import pinocchio as pin

    from takeoff.dynamics.inverse_dynamics import inverse_dynamics

    g = np.asarray(model.gravity if gravity is None else gravity, dtype=float)
    om = osim.Model(str(osim_path))
    om_muscles = om.getMuscles()
    for i in range(om_muscles.getSize()):      # the ID below compares the skeleton's dynamics alone
        om_muscles.get(i).set_appliesForce(False)
    state = om.initSystem()
    cs = om.getCoordinateSet()
    coords = {cs.get(i).getName(): cs.get(i) for i in range(cs.getSize())}
    coupled = coupled_coordinates(model)
    names = list(model.coordinate_names)
    # u index of every OpenSim coordinate (speed 1 on one coordinate at a time)
    u_index = {}
    probe = osim.State(state)
    for n, c in coords.items():
        for m in coords.values():
            m.setSpeedValue(probe, 0.0)
        c.setSpeedValue(probe, 1.0)
        u = np.array([probe.getU().get(i) for i in range(probe.getNU())])
        u_index[n] = int(np.argmax(np.abs(u)))

    def values(v, with_offset: bool) -> dict:
        out = {n: float(v[i]) for i, n in enumerate(names)}
        for d, (c, s, b) in coupled.items():
            out[d] = s * out[c] + (b if with_offset else 0.0)
        return out

    def set_state(q, qd) -> None:
        for n, val in values(q, True).items():
            if coords[n].getLocked(state):
                coords[n].setLocked(state, False)
            coords[n].setValue(state, val, False)
        for n, val in values(qd, False).items():
            coords[n].setSpeedValue(state, val)

    rng = np.random.default_rng(seed)
    lo, hi = model.coordinate_ranges[:, 0], model.coordinate_ranges[:, 1]
    poses = [model.default_q] + [rng.uniform(lo, hi) for _ in range(n_poses)]
    pm, data = model.pin_model, model.create_data()
    err = {"body_position_m": 0.0, "body_rotation_rad": 0.0, "com_m": 0.0, "id_abs": 0.0, "id_rel": 0.0,
           "id_moment_nm": 0.0, "id_force_n": 0.0}
    ms = model.muscles if om_muscles.getSize() else None
    if ms is not None:
        err.update(muscle_length_m=0.0, muscle_moment_arm_m=0.0, muscles=om_muscles.getSize())
        ms_cols = [names.index(c) for c in ms.coordinate_names]
    rot = np.array([t == "rotation" for t in model.coordinate_types])
    by_body: dict[str, float] = {}
    bodies = om.getBodySet()
    mass = sum(bodies.get(i).getMass() for i in range(bodies.getSize()))
    err["mass_kg"] = abs(mass - model.mass - LINK_MASS_KG * len(link_bodies(model)))
    own_mass = sum(bodies.get(b).getMass() for b in model.body_names)   # the CoM below: the model's bodies
    err["fd_abs"] = err["fd_rel"] = 0.0
    for q in poses:
        q = np.asarray(q, dtype=float)
        qd, qdd = rng.uniform(-2, 2, len(q)), rng.uniform(-10, 10, len(q))
        set_state(q, qd)
        om.realizeAcceleration(state)
        pin.framesForwardKinematics(pm, data, q)
        for b in model.body_names:
            X = bodies.get(b).getTransformInGround(state)
            p = np.array([X.p().get(i) for i in range(3)])
            R = np.array([[X.R().asMat33().get(i, j) for j in range(3)] for i in range(3)])
            ref = data.oMf[model.body_frame_id(b)]
            e = float(np.abs(p - ref.translation).max())
            err["body_position_m"] = max(err["body_position_m"], e)
            by_body[b] = max(by_body.get(b, 0.0), e)
            err["body_rotation_rad"] = max(err["body_rotation_rad"],
                                           float(np.linalg.norm(pin.log3(ref.rotation.T @ R))))
        if ms is not None:
            _muscle_errors(err, ms, om_muscles, coords, state, q[ms_cols])
        com = np.zeros(3)    # the model's own bodies (the link bodies' LINK_MASS_KG each left out)
        for b in model.body_names:
            ob = bodies.get(b)
            c = ob.findStationLocationInGround(state, ob.getMassCenter())
            com += ob.getMass() * np.array([c.get(i) for i in range(3)])
        com /= own_mass
        err["com_m"] = max(err["com_m"], float(np.abs(com - pin.centerOfMass(pm, data, q)).max()))
        udot = osim.Vector(state.getNU(), 0.0)
        for n, val in values(qdd, False).items():
            udot.set(u_index[n], val)
        tau_os = osim.InverseDynamicsSolver(om).solve(state, udot)
        tau = fold_coupled_forces(model, {n: tau_os.get(u_index[n]) for n in coords})
        ref = inverse_dynamics(model, q[None], qd[None], qdd[None], gravity=g).generalized_forces.values[0]
        diff = np.abs(tau - ref)
        err["id_abs"] = max(err["id_abs"], float(diff.max()))
        err["id_moment_nm"] = max(err["id_moment_nm"], float(diff[rot].max()))
        err["id_force_n"] = max(err["id_force_n"], float(diff[~rot].max(initial=0.0)))
        err["id_rel"] = max(err["id_rel"], float(diff.max() / max(1.0, np.abs(ref).max())))
        # forward dynamics under gravity and the velocity terms alone: OpenSim's udot (couplers and all) fed to
        # takeoff's inverse dynamics must need no generalized force (random poses can be near-singular, where
        # accelerations themselves say little: the check is in force)
        om.realizeAcceleration(state)
        qdd_os = np.array([state.getUDot().get(u_index[n]) for n in names])
        rows = inverse_dynamics(model, np.stack([q, q]), np.stack([qd, qd]), np.stack([qdd_os, np.zeros_like(q)]),
                                gravity=g).generalized_forces.values
        fd = float(np.abs(rows[0]).max())
        err["fd_abs"] = max(err["fd_abs"], fd)
        err["fd_rel"] = max(err["fd_rel"], fd / max(1.0, float(np.abs(rows[1]).max())))
    err["n_poses"] = len(poses)
    err["body_position_by_body_m"] = by_body
    return err


def _muscle_errors(err: dict, ms, om_muscles, coords: dict, state, q_muscles: np.ndarray) -> None:
    """Update err's muscle_length_m and muscle_moment_arm_m (max |OpenSim - takeoff|) at the state's pose
    (``q_muscles``: the muscle set's coordinates); the state realised to position at least."""
    lengths, arms = ms.evaluate(q_muscles)
    for i in range(om_muscles.getSize()):
        mu = om_muscles.get(i)
        k = ms.index(mu.getName())
        err["muscle_length_m"] = max(err["muscle_length_m"], abs(mu.getLength(state) - lengths[k]))
        for j in ms.polynomials[k].spanned:
            arm = mu.computeMomentArm(state, coords[ms.coordinate_names[j]])
            err["muscle_moment_arm_m"] = max(err["muscle_moment_arm_m"], abs(arm - arms[k, j]))
