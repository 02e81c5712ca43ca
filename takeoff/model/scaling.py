"""Scaling the model to an athlete: by height and mass, and per segment from measured 3D keypoints.

- Geometry: each body gets a scale vector (3,). Joint placements (in the parent body), joint-internal axis
  offsets (parent), the child-frame offset, centres of mass, markers, keypoint sites and contact points
  (each in its own body) are scaled by their body's vector. Rotations are unchanged (as OpenSim's ScaleTool).
- Mass: every body's mass times ``mass_kg / model.mass`` (the mass distribution is kept); inertia follows mass
  and size: second-moment matrix ``C = tr(I)/2 - I`` -> ``f_m S C S`` (S = diag(scale)), i.e. f_m s^2 I when uniform.
- Muscles: optimal fibre and tendon slack lengths and the length polynomial follow the mean size factor of
  the bodies on either side of the joints each muscle spans; strength (max isometric force) is doubled for
  professional athletes and then scaled by the Handsfield et al. (2014) volume regression
  ``V = 47.0 h m + 1285 cm^3`` per leg: factor ``V(athlete) / V(unscaled model)``.

Per-segment factors come from the median over frames of keypoint distances (robust to outlier frames)
divided by the same distances on the unscaled model in its default pose.
"""
from __future__ import annotations

import copy

import numpy as np

from takeoff.errors import InputError

# body -> keypoint pairs (generic names, resolved per skeleton) whose distance measures that segment
SEGMENT_PAIRS = {
    "pelvis": (("left_hip", "right_hip"),),
    "femur_r": (("right_hip", "right_knee"),), "femur_l": (("left_hip", "left_knee"),),
    "tibia_r": (("right_knee", "right_ankle"),), "tibia_l": (("left_knee", "left_ankle"),),
    "calcn_r": (("right_heel", "right_toe"),), "calcn_l": (("left_heel", "left_toe"),),
    "torso": (("mid_hip", "mid_shoulder"),),
    "humerus_r": (("right_shoulder", "right_elbow"),), "humerus_l": (("left_shoulder", "left_elbow"),),
    "radius_r": (("right_elbow", "right_wrist"),), "radius_l": (("left_elbow", "left_wrist"),),
    "head": (("left_ear", "right_ear"),),
}
# bodies that follow another body's scale
FOLLOWS = {"sacrum": "pelvis", "patella_r": "femur_r", "patella_l": "femur_l", "talus_r": "calcn_r",
           "talus_l": "calcn_l", "toes_r": "calcn_r", "toes_l": "calcn_l", "ulna_r": "radius_r",
           "ulna_l": "radius_l", "hand_r": "radius_r", "hand_l": "radius_l", "lumbar1": "torso", "lumbar2": "torso",
           "lumbar3": "torso", "lumbar4": "torso", "lumbar5": "torso", "Abdomen": "torso"}
TOE_NAMES = {"halpe26": "big_toe", "blazepose": "foot_index"}
SCALE_LIMITS = (0.7, 1.4)     # a measured factor outside this range is treated as a measurement error


def model_height(model) -> float:
    """Standing height (m) of the model in its default pose: top of the head (Halpe 'head' site, else the
    highest site) above the lowest foot contact point."""
    from takeoff.model.evaluate import site_positions

    d = model.create_data()
    q = model.default_q
    names = [f"contact:{s}:{p}" for s in model.contacts for p in model.contacts[s]]
    feet = site_positions(model, d, q, names)[:, 1].min() if names else 0.0
    if "halpe26" in model.sites and "head" in model.sites["halpe26"]:
        top = site_positions(model, d, q, ["halpe26:head"])[0, 1]
    else:
        pts = [f"{sk}:{k}" for sk in model.sites for k in model.sites[sk]]
        top = site_positions(model, d, q, pts)[:, 1].max() if pts else np.nan
    h = float(top - feet)
    if not 1.0 < h < 2.5:
        raise InputError(f"cannot tell the model's height (found {h:.2f} m); give segment scales instead")
    return h


def _resolve(name: str, skeleton: str) -> tuple[str, ...]:
    """Keypoint name(s) of ``skeleton`` for a generic point; mid-points return two names."""
    if name == "mid_hip":
        return ("left_hip", "right_hip")
    if name == "mid_shoulder":
        return ("left_shoulder", "right_shoulder")
    if name.endswith("_toe"):
        side = name.split("_")[0]
        return (f"{side}_{TOE_NAMES.get(skeleton, 'big_toe')}",)
    return (name,)


def _point(table: dict, name: str, skeleton: str):
    parts = _resolve(name, skeleton)
    if not all(p in table for p in parts):
        return None
    return np.mean([table[p] for p in parts], axis=0)


def segment_scales_from_keypoints(model, points_3d: np.ndarray, keypoint_names, skeleton: str, q=None,
                                  symmetric: bool = False, noise_cov=None) -> dict[str, np.ndarray]:
    """Body -> scale vector (3,) from measured keypoints (n, k, 3) m: median over frames of each segment's
    measured keypoint distance / the same distance between the model's sites. Segments whose pair is missing,
    or whose factor falls outside 0.7..1.4, are left out (they take the height-based factor in ``scale_model``).

    q: None (the model's sites in its default pose) or (n, nq) the athlete's pose per frame in ``model``'s
    coordinates (e.g. IK on a first scaled model): the model distance is then taken in each frame's pose, so
    pairs whose distance depends on the pose (knee-ankle across the knee's moving centre, mid-hip to
    mid-shoulder across the lumbar joints, heel-toe across the MTP) are compared like with like.
    symmetric: pool the right and left ratios of paired segments (femur, tibia, foot, humerus, radius) into
    one factor for both sides (an athlete's sides differ far less than the keypoint noise).
    noise_cov: (3, 3) m² covariance of each point's noise (``takeoff.kinematics.point_noise_covariance``) or
    None. Noise lengthens measured distances (E|d + e|² = |d|² + tr(2 noise_cov) for two points with
    independent noise), by 0.5-2 % for thigh to foot lengths with two cameras; with noise_cov the factor is
    sqrt(mean(measured² - tr(2 noise_cov)) / model²) over the frames (outlier frames, beyond 4 robust SD of
    the median, left out) instead of the median ratio."""
    from takeoff.model.evaluate import site_positions

    pts = np.asarray(points_3d, dtype=float)
    names = list(keypoint_names)
    if pts.ndim != 3 or pts.shape[1] != len(names) or pts.shape[2] != 3:
        raise InputError(f"points must be (n_frames, {len(names)}, 3), got {pts.shape}")
    measured = {n: pts[:, i] for i, n in enumerate(names)}
    sites = model.sites.get(skeleton, {})
    d = model.create_data()
    site_names = [k for k in sites]
    full = [f"{skeleton}:{k}" for k in site_names]
    if q is None:
        model_pos = dict(zip(site_names, site_positions(model, d, model.default_q, full)))
    else:
        q = np.asarray(q, dtype=float)
        if q.shape != (pts.shape[0], len(model.coordinate_names)):
            raise InputError(f"q must be (n_frames, {len(model.coordinate_names)}) = the pose per frame, "
                             f"got {q.shape}")
        frames = np.array([site_positions(model, d, qt, full) if np.all(np.isfinite(qt))
                           else np.full((len(full), 3), np.nan) for qt in q])
        model_pos = {k: frames[:, i] for i, k in enumerate(site_names)}
    ratios_of = {}
    for body, pairs in SEGMENT_PAIRS.items():
        if body not in model.body_names:
            continue
        ratios = []
        for a, b in pairs:
            pa, pb = _point(measured, a, skeleton), _point(measured, b, skeleton)
            ma, mb = _point(model_pos, a, skeleton), _point(model_pos, b, skeleton)
            if pa is None or pb is None or ma is None or mb is None:
                continue
            dist = np.linalg.norm(pa - pb, axis=-1)
            ref = np.broadcast_to(np.linalg.norm(ma - mb, axis=-1), dist.shape)
            ok = np.isfinite(dist) & np.isfinite(ref) & (ref > 1e-3)
            if ok.any() and noise_cov is None:
                ratios.append(float(np.median(dist[ok] / ref[ok])))
            elif ok.any():
                ratios.append(_debiased_ratio(dist[ok], ref[ok], 2.0 * float(np.trace(noise_cov))))
        if ratios:
            ratios_of[body] = float(np.median(ratios))
    if symmetric:
        for body in list(ratios_of):
            if body.endswith("_r") and body[:-2] + "_l" in ratios_of:
                r = 0.5 * (ratios_of[body] + ratios_of[body[:-2] + "_l"])
                ratios_of[body] = ratios_of[body[:-2] + "_l"] = r
    return {body: np.full(3, r) for body, r in ratios_of.items() if SCALE_LIMITS[0] <= r <= SCALE_LIMITS[1]}


def _debiased_ratio(dist: np.ndarray, ref: np.ndarray, noise_var: float) -> float:
    """Length ratio from measured distances (n,) m and model distances (n,) m with the noise's lengthening
    ``noise_var`` (m², the variance of the difference of the two points) removed: the robust mean over frames
    of (dist² - noise_var) / ref², square-rooted."""
    r2 = (dist ** 2 - noise_var) / ref ** 2
    med = np.median(r2)
    spread = 1.4826 * np.median(np.abs(r2 - med))
    keep = np.abs(r2 - med) <= 4.0 * spread if spread > 0 else np.ones(r2.shape, bool)
    with np.errstate(invalid="ignore"):   # noise longer than the segment (keypoints stuck at a pixel): NaN
        return float(np.sqrt(max(np.mean(r2[keep]), 0.25 * med)))


def _scaled_inertia(inertia: np.ndarray, mass_factor: float, s: np.ndarray) -> np.ndarray:
    """Inertia about the CoM after scaling mass by ``mass_factor`` and size by ``s`` (3,) along the body axes:
    the second-moment matrix C = tr(I)/2 - I becomes mass_factor * S C S (exact for matter stretched by S)."""
    C = 0.5 * np.trace(inertia) * np.eye(3) - inertia
    C2 = mass_factor * (s[:, None] * C * s[None, :])
    return np.trace(C2) * np.eye(3) - C2


def _scale_translation(matrix, s: np.ndarray) -> list:
    m = np.array(matrix, dtype=float)
    m[:3, 3] *= s
    return m.tolist()


def scale_model(model, height_m: float | None = None, mass_kg: float | None = None,
                segment_scales: dict | None = None, athlete_strength: bool = True):
    """A new Model scaled to the athlete (see module doc). ``segment_scales``: body -> (3,) (or float);
    bodies not given follow their parent segment (``FOLLOWS``) or the height factor ``height_m / model height``
    (1 when no height is given). ``athlete_strength``: double the max isometric forces (professional athletes)
    before the Handsfield height x mass factor."""
    from takeoff.model.model import model_from_dict

    for label, v in (("height_m", height_m), ("mass_kg", mass_kg)):
        if v is not None and (not np.isfinite(v) or v <= 0):
            raise InputError(f"scale_model: {label} must be a positive number, found {v}")
    if height_m is not None and not 1.0 < height_m < 2.5:
        raise InputError(f"scale_model: height_m = {height_m} is not a height in metres")
    base = height_m / model_height(model) if height_m is not None else 1.0
    given = {k: np.broadcast_to(np.asarray(v, dtype=float), (3,)).copy() for k, v in (segment_scales or {}).items()}
    unknown = [b for b in given if b not in model.body_names]
    if unknown:
        raise InputError(f"scale_model: unknown bodies {unknown}")
    scales = {}
    for body in model.body_names:
        src = body if body in given else FOLLOWS.get(body)
        scales[body] = given[src] if src in given else np.full(3, base)
    mass_factor = 1.0 if mass_kg is None else mass_kg / model.mass
    doc = copy.deepcopy(model.document)
    for b in doc["bodies"]:
        s = scales[b["name"]]
        b["com"] = (np.asarray(b["com"], float) * s).tolist()
        b["mass"] = float(b["mass"]) * mass_factor
        b["inertia"] = _scaled_inertia(np.asarray(b["inertia"], float), mass_factor, s).tolist()
    for j in doc["joints"]:
        sp = scales.get(j["parent_body"], np.ones(3))
        sc = scales[j["child_body"]]
        j["placement"] = _scale_translation(j["placement"], sp)
        # offsets inside a joint scale with the parent (OpenSim scales CustomJoint translation functions with
        # the parent). A fitted chain (approximated spline joint, e.g. the walker knee) gets the parent's mean
        # factor on all its internal offsets: its net translation is linear in them, so it scales exactly.
        fitted = "approximation" in j
        inner = np.full(3, float(np.mean(sp))) if fitted else sp
        for ax in j["axes"]:
            if "placement" in ax:
                ax["placement"] = _scale_translation(ax["placement"], inner)
        if "end_placement" in j:
            j["end_placement"] = _scale_translation(j["end_placement"], inner)
        if "child_frame" in j:  # child_frame = inverse of the child offset frame, whose offset is in the child body
            X_BM = np.linalg.inv(np.asarray(j["child_frame"], dtype=float))
            X_BM[:3, 3] *= sc
            j["child_frame"] = np.linalg.inv(X_BM).tolist()
    for table in [doc.get("markers") or {}] + list((doc.get("sites") or {}).values()) + \
            list((doc.get("contacts") or {}).values()):
        for v in table.values():
            v["offset"] = (np.asarray(v["offset"], float) * scales[v["body"]]).tolist()
    if model.muscles is not None:
        doc["muscles"] = _scaled_muscles(model, scales, height_m, mass_kg, athlete_strength).to_dict()
    h_note = f"{height_m:.3f} m" if height_m is not None else "unchanged height"
    m_note = f"{mass_kg:.1f} kg" if mass_kg is not None else "unchanged mass"
    doc["name"] = f"{model.name} scaled to {h_note}, {m_note}"
    doc.setdefault("provenance", {})
    doc["provenance"] = dict(doc["provenance"], scaling={
        "height_m": height_m, "mass_kg": mass_kg, "segment_scales": {k: v.tolist() for k, v in scales.items()},
        "athlete_strength": athlete_strength})
    return model_from_dict(doc, model.path)


def _scaled_muscles(model, scales, height_m, mass_kg, athlete_strength: bool):
    from takeoff.model.muscles import handsfield_strength_factor

    ms = model.muscles
    child_of, parent_of = {}, {}
    for j in model.document["joints"]:
        for ax in j["axes"]:
            child_of.setdefault(ax["coordinate"], j["child_body"])
            parent_of.setdefault(ax["coordinate"], j["parent_body"])
    factors = np.ones(len(ms.names))
    spanned = np.asarray(ms.spanned, dtype=bool)
    for i in range(len(ms.names)):
        bodies = set()
        for c, on in zip(ms.coordinate_names, spanned[i]):
            if on:
                bodies.update(b for b in (child_of.get(c), parent_of.get(c)) if b in scales)
        if bodies:
            factors[i] = float(np.mean([np.mean(scales[b]) for b in bodies]))
    force = 2.0 if athlete_strength else 1.0
    if height_m is not None and mass_kg is not None:
        force *= handsfield_strength_factor(height_m, mass_kg, model_height(model), model.mass)
    return ms.scaled(factors, force)


def with_equipment(model, equipment_kg: float):
    """A new Model carrying the skis, bindings and boots (``equipment_kg``, kg in all): half on each foot, as a
    point mass at the foot's 2nd-metatarsal contact point (where the GRF acts; the boot's mass lies around it
    and a jumping ski's centre of mass a little ahead of the boot's toe). The feet's mass, CoM and inertia about
    the new CoM follow (parallel axes). The skis' own inertia about their centre (a 2.5 kg, 2.5 m ski: 1.3 kg·m²
    in pitch and yaw) is left out: the table holds the ski's orientation, and in the air the keypoints' foot
    rotation is too noisy to carry it (measured: the user guide, ``equipment_kg``). 0 returns ``model`` itself."""
    from takeoff.model.model import model_from_dict

    if not np.isfinite(equipment_kg) or equipment_kg < 0:
        raise InputError(f"equipment mass must be >= 0 kg, found {equipment_kg}")
    if equipment_kg == 0:
        return model
    doc = copy.deepcopy(model.document)
    contacts = doc.get("contacts") or {}
    bodies = {b["name"]: b for b in doc["bodies"]}
    for side in ("right", "left"):
        point = (contacts.get(side) or {}).get("met2")
        if point is None or point["body"] not in bodies:
            raise InputError(f"with_equipment: the model has no {side} 2nd-metatarsal contact point to carry the "
                             "equipment")
        b = bodies[point["body"]]
        m_b, m_e = float(b["mass"]), equipment_kg / 2
        c_b, p = np.asarray(b["com"], float), np.asarray(point["offset"], float)
        c = (m_b * c_b + m_e * p) / (m_b + m_e)

        def shift(m, d):   # the inertia of mass m at offset d from the new CoM (parallel axes)
            return m * (np.dot(d, d) * np.eye(3) - np.outer(d, d))

        b["inertia"] = (np.asarray(b["inertia"], float) + shift(m_b, c_b - c) + shift(m_e, p - c)).tolist()
        b["mass"], b["com"] = m_b + m_e, c.tolist()
    doc["name"] = f"{model.name} + {equipment_kg:g} kg skis and boots"
    doc["provenance"] = dict(doc.get("provenance") or {}, equipment_kg=float(equipment_kg))
    return model_from_dict(doc, model.path)
