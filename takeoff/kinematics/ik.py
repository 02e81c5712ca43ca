"""Inverse kinematics stage: 3D points (keypoints or lab markers) over time -> coordinates q(t).

Entry function: ``inverse_kinematics(model, points, names, weights)``. Each measured point is matched by name
to one of the model's lab ``markers`` or keypoint ``sites`` (BlazePose-33, Halpe-26, COCO-17 names); every
frame is a weighted least-squares fit with the coordinate ranges as bounds (``solver.IKSolver``), warm-started
from the previous frames. The result carries q (n, nq) and the marker error per frame and per marker.
"""
from __future__ import annotations

import time as _time
from dataclasses import dataclass, field

import numpy as np

from takeoff.errors import InputError, ModelError
from takeoff.kinematics.solver import IKSolver, ModelPoints
from takeoff.progress import progress


@dataclass
class IKResult:
    """q: (n, nq) rad/m in ``coordinate_names`` order (NaN rows: frames not solved). marker_error: (n, k) m,
    distance between model point and measured point (NaN where the point was missing). rmse, max_error: (n,)
    m over the points present. iterations (n,), solved (n,) bool, seconds: solver wall time."""

    coordinate_names: tuple[str, ...]
    marker_names: tuple[str, ...]
    q: np.ndarray
    marker_error: np.ndarray
    rmse: np.ndarray
    max_error: np.ndarray
    iterations: np.ndarray
    solved: np.ndarray
    at_bounds: np.ndarray
    seconds: float
    unused_names: tuple[str, ...] = ()
    notes: list[str] = field(default_factory=list)
    converged: np.ndarray | None = None     # (n,) bool: the solver met its tolerance (False: hit max_iter)
    unobserved: tuple[str, ...] = ()        # free coordinates that move no measured point: left at their start
    unobservable: tuple[str, ...] = ()      # ... of which no point of the model moves either (a model limit)
    name_hints: dict[str, str] = field(default_factory=dict)   # unmatched name -> model name equal but for case

    def marker_rmse(self) -> dict[str, float]:
        """RMS error (m) of each marker over the solved frames where it was present."""
        err = self.marker_error[self.solved]
        return {n: float(np.sqrt(np.nanmean(err[:, i] ** 2))) if np.any(~np.isnan(err[:, i])) else float("nan")
                for i, n in enumerate(self.marker_names)}

    def summary(self) -> dict:
        ok = self.solved
        r = self.rmse[ok]
        bounds = {self.coordinate_names[j]: int(c) for j, c in enumerate(self.at_bounds.sum(axis=0)) if c}
        return {
            "frames": int(len(self.rmse)), "frames_solved": int(ok.sum()),
            "frames_not_solved": np.flatnonzero(~ok).tolist(),
            "mean_rmse_m": float(np.mean(r)) if r.size else None,
            "max_rmse_m": float(np.max(r)) if r.size else None,
            "max_marker_error_m": float(np.nanmax(self.max_error[ok])) if r.size else None,
            "mean_iterations": float(np.mean(self.iterations[ok])) if r.size else None,
            "frames_not_converged": ([] if self.converged is None else
                                     np.flatnonzero(ok & ~self.converged).tolist()),
            "seconds": self.seconds, "ms_per_frame": 1e3 * self.seconds / max(len(self.rmse), 1),
            "marker_rmse_m": self.marker_rmse(), "frames_at_bound": bounds,
            "unused_names": list(self.unused_names), "notes": list(self.notes),
            "unobserved_coordinates": list(self.unobserved), "name_hints": dict(self.name_hints),
            "coordinates_no_model_point_moves": list(self.unobservable),
        }


@dataclass(frozen=True)
class IKProblem:
    """What the solver needs of a model for one set of measured names (built by ``ik_problem``)."""

    pin_model: object
    coordinate_names: tuple[str, ...]
    points: ModelPoints
    columns: np.ndarray          # (k_used,) column of each model point in the caller's names
    lower: np.ndarray
    upper: np.ndarray
    free: np.ndarray
    q_default: np.ndarray
    unused_names: tuple[str, ...]
    skeleton: str | None = None
    name_hints: dict[str, str] = field(default_factory=dict)   # unused name -> model point equal but for case


def _model_point_table(model, names, skeleton: str | None) -> tuple[dict[str, tuple[str, np.ndarray]], str | None]:
    """name -> (body, offset (3,) m in the body frame) for the model's markers, plus the keypoint sites of
    ``skeleton`` (None: the skeleton whose sites match most of ``names``). Markers win over sites."""
    sites = getattr(model, "sites", None) or {}
    markers = dict(getattr(model, "markers", None) or {})
    if skeleton is not None and skeleton not in sites:
        raise ModelError(f"the model has no keypoint sites for skeleton {skeleton!r} (it has "
                         f"{', '.join(sorted(sites)) or 'none'})", getattr(model, "path", None))
    if skeleton is None and sites:
        rest = [n for n in names if n not in markers]
        best = max(sites, key=lambda sk: sum(n in sites[sk] for n in rest))
        skeleton = best if rest and any(n in sites[best] for n in rest) else None
    table = dict(sites[skeleton]) if skeleton is not None else {}
    table.update(markers)
    return table, skeleton


def _joint_frame_points(model, names, specs) -> ModelPoints:
    pm = model.pin_model
    jids, offs = [], []
    for name, (body, offset) in zip(names, specs):
        if hasattr(model, "body_frame_id"):
            fid = model.body_frame_id(body)
        elif pm.existFrame(body):
            fid = pm.getFrameId(body)
        else:
            raise ModelError(f"point {name!r} is on body {body!r}, which the model lacks")
        fr = pm.frames[fid]
        jids.append(fr.parentJoint)
        offs.append(fr.placement.act(np.asarray(offset, dtype=float).reshape(3)))
    return ModelPoints(tuple(names), np.asarray(jids, dtype=int), np.asarray(offs, dtype=float).reshape(-1, 3))


def point_weights(reprojection_error: np.ndarray | None = None, confidence: np.ndarray | None = None,
                  error_scale_px: float = 10.0) -> np.ndarray:
    """IK weights (n, k) from triangulation quality: ``confidence`` (n, k) in [0, 1] (e.g. the mean 2D
    detection confidence over the cameras used) times 1 / (1 + (e / error_scale_px)^2) for the mean
    reprojection error e (n, k) px. Missing (NaN) entries give weight 0."""
    if reprojection_error is None and confidence is None:
        raise ValueError("point_weights needs a reprojection error or a confidence")
    w = 1.0
    if confidence is not None:
        w = np.clip(np.nan_to_num(np.asarray(confidence, dtype=float), nan=0.0), 0.0, None)
    if reprojection_error is not None:
        e = np.asarray(reprojection_error, dtype=float)
        w = w * np.where(np.isfinite(e), 1.0 / (1.0 + (np.nan_to_num(e) / error_scale_px) ** 2), 0.0)
    return np.asarray(w, dtype=float)


def noise_metric(noise_cov) -> np.ndarray | None:
    """The IK metric (inverse covariance) for a (3, 3) point noise covariance (None -> None). Raises
    InputError unless the covariance is finite, symmetric and positive definite."""
    if noise_cov is None:
        return None
    C = np.asarray(noise_cov, dtype=float)
    if C.shape != (3, 3) or not np.all(np.isfinite(C)) or not np.allclose(C, C.T, rtol=1e-6, atol=1e-15):
        raise InputError(f"noise_cov must be a finite symmetric (3, 3) matrix, got {C.shape}")
    ev = np.linalg.eigvalsh(C)
    if ev.min() <= 1e-12 * max(ev.max(), 1e-300):
        raise InputError(f"noise_cov must be positive definite (eigenvalues {ev})")
    M = np.linalg.inv(C)
    return 0.5 * (M + M.T)


def root_coordinates(pin_model) -> np.ndarray:
    """(nv,) bool: coordinates of the floating base: the joints every other joint hangs from, from the
    ground up to the first one carrying mass (the pelvis' 3 rotations and 3 translations)."""
    common = None
    leaves = [j for j in range(1, pin_model.njoints) if len(pin_model.subtrees[j]) == 1]
    for j in leaves:
        sup = set(int(a) for a in pin_model.supports[j])
        common = sup if common is None else common & sup
    mask = np.zeros(pin_model.nv, dtype=bool)
    for a in sorted(common or ()):
        if a > 0:
            jm = pin_model.joints[a]
            mask[jm.idx_v:jm.idx_v + jm.nv] = True
            if pin_model.inertias[a].mass > 0:
                break
    return mask


def clamped_coordinates(model) -> np.ndarray:
    """(nq,) bool: coordinates whose range IK enforces. The model's own flags (``coordinate_clamped`` or the
    model file's per-coordinate "clamped", as OpenSim's <clamped>) when it has them; otherwise every
    coordinate but the floating base (a pelvis' global rotation and position are not joint limits)."""
    flags = getattr(model, "coordinate_clamped", None)
    if flags is not None:
        return np.asarray(flags, dtype=bool)
    doc = getattr(model, "document", None) or {}
    coords = {c.get("name"): c for c in doc.get("coordinates", []) if isinstance(c, dict)}
    names = list(model.coordinate_names)
    if coords and all("clamped" in coords.get(n, {}) for n in names):
        return np.array([bool(coords[n]["clamped"]) for n in names])
    return ~root_coordinates(model.pin_model)


def full_turn_coordinates(model) -> np.ndarray:
    """(nq,) bool: rotational coordinates whose range spans a full turn (e.g. OpenSim's shoulders, -180..180 deg).
    Such a range is no joint limit but the span of an angle: IK leaves them unbounded. Clamped at +-180 deg, a
    shoulder whose Euler angles cross it while the arm swings back sticks at the bound in a wrong pose (measured
    on a drop jump with an arm swing: all three shoulder angles at +-180 deg for 0.2 s, the arm's CoM 41 mm off)."""
    from takeoff.kinematics.motion import rotational_mask

    rng = getattr(model, "coordinate_ranges", None)
    if rng is None:
        return np.zeros(len(model.coordinate_names), dtype=bool)
    rng = np.asarray(rng, dtype=float).reshape(-1, 2)
    return rotational_mask(model) & (rng[:, 1] - rng[:, 0] >= 2 * np.pi - 1e-6)


def ik_problem(model, names, bounds: bool = True, skeleton: str | None = None) -> IKProblem:
    """Match measured point ``names`` to the model's markers / keypoint sites (see ``_model_point_table``).
    Raises ModelError when none match and InputError for duplicate names; names the model lacks are listed in
    ``unused_names``."""
    names = list(names)
    dup = {n for n in names if names.count(n) > 1}
    if dup:
        raise InputError(f"duplicate point names: {', '.join(sorted(dup))}")
    table, skeleton = _model_point_table(model, names, skeleton)
    cols = [i for i, n in enumerate(names) if n in table]
    unused = tuple(n for n in names if n not in table)
    if not cols:
        have = sorted(table)
        raise ModelError(f"none of the {len(names)} point names ({', '.join(names[:5])}...) is a marker or site "
                         f"of the model (model has {len(have)}: {', '.join(have[:8])}...)")
    pm = model.pin_model
    points = _joint_frame_points(model, [names[i] for i in cols], [table[names[i]] for i in cols])
    coords = tuple(model.coordinate_names)
    nq = len(coords)
    if nq != pm.nq:
        raise ModelError(f"model lists {nq} coordinates but its Pinocchio model has nq={pm.nq}")
    lower, upper = np.full(nq, -np.inf), np.full(nq, np.inf)
    if bounds and getattr(model, "coordinate_ranges", None) is not None:
        rng = np.asarray(model.coordinate_ranges, dtype=float).reshape(nq, 2)
        clamp = clamped_coordinates(model) & ~full_turn_coordinates(model)
        lower[clamp], upper[clamp] = rng[clamp, 0], rng[clamp, 1]
    free = np.ones(nq, dtype=bool)
    from takeoff.kinematics.motion import _locked_names

    locked = _locked_names(model)
    free &= np.array([c not in locked for c in coords])
    q_default = np.asarray(getattr(model, "default_q", None) if getattr(model, "default_q", None) is not None
                           else np.zeros(nq), dtype=float)
    q_default = np.clip(q_default, lower, upper)
    return IKProblem(pm, coords, points, np.asarray(cols), lower, upper, free, q_default, unused, skeleton,
                     _case_hints(unused, table, names))


def _observable(model, table) -> np.ndarray | None:
    """(nv,) bool: coordinates that move at least one of the model's points in ``table`` (None: unknown)."""
    from takeoff.kinematics.solver import PointKinematics

    try:
        return PointKinematics(model.pin_model, _joint_frame_points(model, list(table), list(table.values()))
                               ).mask.any(axis=0)
    except ModelError:
        return None


def _case_hints(unused, table, names) -> dict[str, str]:
    """Unmatched measured name -> the model point whose name differs only in case (and no measured name has)."""
    by_lower = {}
    for n in table:
        by_lower.setdefault(n.lower(), n)
    taken = set(names)
    return {n: by_lower[n.lower()] for n in unused if n.lower() in by_lower and by_lower[n.lower()] not in taken}


def unobserved_coordinates(solver: IKSolver, prob: IKProblem, present: np.ndarray, model
                           ) -> tuple[tuple[str, ...], tuple[str, ...]]:
    """Free coordinates that move none of the points present in some frame (``present`` (n, k) bool): no
    measurement constrains them (their column of the stacked point Jacobian is zero), so IK leaves them at
    their start value. Returns them and those of them that no point of the model moves at all."""
    mask = solver.kin.mask                       # (k, nv): coordinates moving each model point
    if mask.shape[1] != len(prob.coordinate_names):
        return (), ()
    seen = mask[present.any(axis=0)].any(axis=0)
    names = prob.coordinate_names
    unseen = tuple(c for c, f, s in zip(names, prob.free, seen) if f and not s)
    if not unseen:      # the model's own points are walked only when needed (the smoothing's problems never)
        return (), ()
    model_sees = _observable(model, _model_point_table(model, (), prob.skeleton)[0])
    model_sees = np.ones_like(seen) if model_sees is None else model_sees
    return unseen, tuple(c for c, f, s, m in zip(names, prob.free, seen, model_sees) if f and not s and not m)


def inverse_kinematics(model, points: np.ndarray, names, weights: np.ndarray | None = None,
                       q0: np.ndarray | None = None, *, skeleton: str | None = None, bounds: bool = True,
                       min_points: int = 4,
                       extrapolate: bool = True, max_iter: int = 100, show_progress: bool = False,
                       up=(0.0, 1.0, 0.0), noise_cov: np.ndarray | None = None) -> IKResult:
    """Per-frame IK of measured ``points`` (n, k, 3) m named ``names`` (k,) on ``model``.

    skeleton: keypoint set whose model sites to use ('blazepose', 'halpe26', 'coco17'; None: the best match),
    lab marker names are looked up in ``model.markers`` first.
    weights: (n, k) >= 0 (keypoint confidence, triangulation quality) or None for all 1; NaN points get 0.
    q0: (nq,) start of the first frame (default: the model's default pose, root fitted first with several
    headings). bounds: respect the model's coordinate ranges. Frames with fewer than ``min_points`` points
    present are not solved (NaN row, listed in the summary). Raises InputError when no frame can be solved.
    """
    pts = np.asarray(points, dtype=float)
    names = list(names)
    if pts.ndim != 3 or pts.shape[2] != 3 or pts.shape[1] != len(names):
        raise InputError(f"points must be (n_frames, {len(names)}, 3); got {pts.shape}")
    n = pts.shape[0]
    prob = ik_problem(model, names, bounds=bounds, skeleton=skeleton)
    P = pts[:, prob.columns]
    if weights is None:
        W = np.ones(P.shape[:2])
    else:
        weights = np.asarray(weights, dtype=float)
        if weights.shape != pts.shape[:2]:
            raise InputError(f"weights must be (n_frames, n_points) = {pts.shape[:2]}; got {weights.shape}")
        if np.any(weights < 0):
            raise InputError("weights must be >= 0")
        W = np.nan_to_num(weights[:, prob.columns], nan=0.0)
    present = ~np.isnan(P).any(axis=2) & (W > 0)
    n_present = present.sum(axis=1)
    if not np.any(n_present >= min_points):
        raise InputError(f"no frame has at least {min_points} valid points matching the model "
                         f"(max present in a frame: {int(n_present.max()) if n else 0}; "
                         "keypoints all NaN or zero confidence?)")
    solver = IKSolver(prob.pin_model, prob.points, prob.lower, prob.upper, prob.free, max_iter=max_iter,
                      metric=noise_metric(noise_cov))
    nq = len(prob.coordinate_names)
    Q = np.full((n, nq), np.nan)
    iters = np.zeros(n, dtype=int)
    solved = np.zeros(n, dtype=bool)
    conv = np.zeros(n, dtype=bool)
    t0 = _time.perf_counter()
    q_start = prob.q_default.copy() if q0 is None else np.asarray(q0, dtype=float)
    if q_start.shape != (nq,):
        raise InputError(f"q0 must have shape ({nq},), got {q_start.shape}")
    history: list[np.ndarray] = []
    for i in progress(range(n), n, "ik", enabled=show_progress):
        if n_present[i] < min_points:
            continue
        Wi = np.where(present[i], W[i], 0.0)
        if not history:
            guess = (_initial_pose(solver, P[i], Wi, q_start, up, prob.coordinate_names) if q0 is None
                     else q_start)
        elif extrapolate and len(history) >= 2 and history[-1][0] == i - 1 and history[-2][0] == i - 2:
            # constant-velocity prediction, unless it fits this frame worse than the last solution
            guess = solver.clip(2 * history[-1][1] - history[-2][1])
            if solver.cost(history[-1][1], P[i], Wi) < solver.cost(guess, P[i], Wi):
                guess = history[-1][1]
        else:
            guess = history[-1][1]
        sol = solver.solve(P[i], Wi, guess)
        Q[i], iters[i], solved[i], conv[i] = sol.q, sol.iterations, True, sol.converged
        history = (history + [(i, sol.q)])[-2:]
    seconds = _time.perf_counter() - t0
    err, rmse, mx, at_b = solution_figures(solver, prob, Q, P, present, solved)
    notes = []
    if (~solved).any():
        notes.append(f"{int((~solved).sum())} frames have fewer than {min_points} points present and were "
                     "not solved (NaN)")
    return IKResult(prob.coordinate_names, prob.points.names, Q, err, rmse, mx, iters, solved, at_b, seconds,
                    prob.unused_names, notes, conv, *unobserved_coordinates(solver, prob, present, model),
                    name_hints=prob.name_hints)


def solution_figures(solver: IKSolver, prob: IKProblem, Q, P, present, solved):
    """Figures of an IK solution Q (n, nq) for the measured points P (n, k, 3) m (``present`` (n, k) bool) over
    the ``solved`` (n,) frames: marker error (n, k) m (NaN where absent), its RMS and max per frame (n,) and the
    free coordinates at a bound (n, nq) bool."""
    n = Q.shape[0]
    err = np.full(P.shape[:2], np.nan)
    for i in np.flatnonzero(solved):
        d = np.linalg.norm(solver.kin.positions(Q[i]) - P[i], axis=1)
        err[i] = np.where(present[i], d, np.nan)
    rmse = np.full(n, np.nan)
    mx = np.full(n, np.nan)
    rmse[solved] = np.sqrt(np.nanmean(err[solved] ** 2, axis=1))
    mx[solved] = np.nanmax(err[solved], axis=1)
    tol = 1e-6
    at_b = np.zeros(Q.shape, dtype=bool)
    at_b[solved] = prob.free & (np.isfinite(prob.lower) & (Q[solved] <= prob.lower + tol) |
                                np.isfinite(prob.upper) & (Q[solved] >= prob.upper - tol))
    return err, rmse, mx, at_b


def _initial_pose(solver: IKSolver, target, w, q_default, up, coordinate_names=()) -> np.ndarray:
    """First-frame start. The root coordinates (those that move every point) are fitted alone from four
    headings about ``up``; then the full problem is solved from each of those starts, and from the same
    starts with the hips and knees flexed (a crouch: ski jumpers start the clip in the in-run posture, far
    from the standing default), and the lowest-cost solution is kept. A single start can converge to a
    mirrored or bent-backwards local minimum. Then each coordinate of ``AXIAL_STARTS`` (the humerus rotation:
    with the arms held nearly straight along the body, as in the in-run, a wrong basin costs only millimetres
    at the wrist but its misfit tilts the trunk and pelvis by degrees) is restarted from each listed value,
    keeping what lowers the cost."""
    kin = solver.kin
    used = w > 0
    root = solver.free & kin.mask[used].all(axis=0)
    if not root.any():
        return q_default
    q = solver.clip(q_default.copy())
    import pinocchio as pin

    ang = pin.computeJointJacobians(kin.model, kin.data, q)[3:] @ kin.gear   # (3, nv) world angular axes
    up = np.asarray(up, dtype=float) / np.linalg.norm(up)
    rot = root & (np.linalg.norm(ang, axis=0) > 0.5)
    postures = [q]
    crouch = _crouched(solver, q, coordinate_names)
    if crouch is not None:
        postures.append(crouch)
    starts = []
    for base in postures:
        starts.append(base)
        if rot.any():
            align = np.where(rot, np.abs(up @ ang), -1.0)
            h = int(np.argmax(align))
            if align[h] > 0.7:
                for dh in (0.5 * np.pi, np.pi, -0.5 * np.pi):
                    qs = base.copy()
                    qs[h] += dh
                    starts.append(solver.clip(qs))
    root_fits = [solver.solve(target, w, qs, free=root) for qs in starts]
    per_posture = len(starts) // len(postures)
    # full solves from the two best root fits of each posture
    chosen = []
    for k in range(len(postures)):
        group = sorted(root_fits[k * per_posture:(k + 1) * per_posture], key=lambda f: f.cost)
        chosen.extend(group[:2])
    best = None
    for fit in chosen:
        sol = solver.solve(target, w, fit.q)
        if best is None or sol.cost < best.cost:
            best = sol
    # axial rotations of nearly straight limbs barely move the keypoints: try the other basins too
    for i, n in enumerate(coordinate_names):
        values = next((v for base, v in AXIAL_STARTS.items() if n in (f"{base}_r", f"{base}_l")), ())
        for v in values:
            qs = best.q.copy()
            qs[i] = v
            sol = solver.solve(target, w, solver.clip(qs))
            if sol.cost < best.cost:
                best = sol
    return best.q


CROUCH = {"hip_flexion": 1.6, "knee_angle": 1.6, "ankle_angle": 0.4}   # rad: a deep squat / in-run crouch
AXIAL_STARTS = {"arm_rot": (-1.4, 0.0, 1.4)}   # rad: humerus axial rotation, which a straight arm hardly shows


def _crouched(solver: IKSolver, q: np.ndarray, names) -> np.ndarray | None:
    """``q`` with hips, knees and ankles flexed as in a crouch (coordinates found by name; None if none)."""
    out = q.copy()
    hit = False
    for i, n in enumerate(names):
        for base, v in CROUCH.items():
            if n in (f"{base}_r", f"{base}_l"):
                out[i] = v
                hit = True
    return solver.clip(out) if hit else None
