"""Import muscles of any OpenSim muscle class into a ``MuscleSet``, fitting their path geometry.

OpenSim's own path geometry (via points, wrapping surfaces, moving points, the patella) is sampled at Latin
hypercube poses within the ranges of the coordinates the muscles span: musculotendon length from
``Muscle.getLength`` and ``dl/dq`` by central differences (all coordinates that share no muscle are perturbed
together, so a pose costs a few ``realizePosition`` calls). Coordinates driven by a CoordinateCouplerConstraint
(patella ``knee_angle_r_beta``, the coupled lumbar joints) are set from their coupler function at every pose,
so the derivative about the driving coordinate is the total one, as ``Muscle.computeMomentArm`` gives.
Where OpenSim's path jumps or kinks (wrapping switches), each muscle is fitted on the samples it reaches smoothly
from the default pose: those on the default's branch (``path_branches.default_branch``) that a straight walk from
the default pose also reaches without a jump (``_beyond_jumps``). Samples beyond such a jump enter with their
lengths at a small weight (``muscle_fit.OFF_BRANCH_WEIGHT``: no free extrapolation there; samples on a separate
branch, which the polynomial extrapolates well, are left out); the fit report gives the share left out.
Where a walk has screened a muscle's samples and no separate branch is left out (``fit_group(screened=)``), its
fit before outlier trimming competes with the trimmed one on every valid held-out sample, so the fit can follow
paths that turn fast but smoothly (psoas at high hip flexion, the left bfsh next to its knee kink). Muscles with a
separate branch (over ``SEPARATE_BRANCH`` of their samples: the gastrocnemii) keep the trimming alone; otherwise a
higher degree is chosen, which extrapolates the left-out branch wildly (gasmed_r -154 mm at full knee flexion,
OpenSim +18 mm).
A muscle over at most ``REFINE_MAX_SPAN`` coordinates whose fit still misses 1 mm / 2 mm held out gets a second
round (``osim_refine``): ``REFINE_FACTOR`` x n_samples more poses over its own coordinates, walked the same way,
and a refit with blended fits searched too (two polynomials joined across one coordinate, ``muscle_blend``).
Locked coordinates (and coordinates not in ``coordinate_names``) stay at their default values.

``opensim`` is imported inside the functions only (it must never share a process with casadi).
"""
from __future__ import annotations

import hashlib
import re
from pathlib import Path

import numpy as np

from takeoff.errors import InputError, ModelError
from takeoff.model.muscle_fit import LENGTH_TARGET, MOMENT_ARM_TARGET, OFF_BRANCH_WEIGHT, fit_group
from takeoff.model.path_branches import MIN_SHARE, default_branch
from takeoff.model.muscles import MuscleSet, MusclePolynomial

LEG_COORDINATE = re.compile(r"^(hip|knee|ankle|subtalar|mtp)_")
LUMBAR_COORDINATE = re.compile(r"(lumbar|^L\d_)", re.IGNORECASE)
_FD_STEP = 1e-4  # rad (or m) for central differences of path length
RAY_STEP = 0.02  # rad (or m): step of the walk from the default pose to each sample (``_beyond_jumps``) ...
RAY_JUMP = 3e-4  # m: ... where a second difference of the length above this is looked at again in steps of
FINE_STEP = 0.005  # rad (or m), and is a jump or kink if it exceeds FINE_JUMP there: the criterion of
FINE_JUMP = 1e-4  # m  ``path_discontinuities`` (steep but smooth paths pass; a coarse step alone would flag them)
SEPARATE_BRANCH = 0.05  # share of samples on another branch (path_branches) above which a muscle is not screened
RAY_DEGREE_BONUS = 4  # higher degrees tried for groups of 3+ coordinates holding a muscle with samples beyond a jump
OFF_BRANCH_MOMENT_ARM_WEIGHT_1D = 0.003  # over one coordinate the samples beyond a kink lie at a range end: their
# moment arms enter too, lightly, so the polynomial cannot swing there (lengths alone: 500 mm at knee 2.7 rad)
_UNBOUNDED = 1000.0
REFINE_MAX_SPAN = 3  # muscles over at most this many coordinates whose first fit misses 1 mm / 2 mm held out ...
REFINE_FACTOR = 2  # ... get this many times n_samples more poses over their own coordinates (osim_refine) and ...
BLEND_DEGREES = (8, 10)  # ... blended fits searched at these degrees (muscle_fit._search_blends)


class OsimGeometry:
    """An OpenSim model opened for path-length sampling (one state, couplers applied by hand)."""

    def __init__(self, osim_path: str | Path, coordinate_names: list[str] | None = None):
        try:
            import opensim
        except ImportError:
            raise ModelError("importing muscles from .osim needs the optional package opensim "
                             "(pip install opensim)") from None
        self.osim = opensim
        self.path = Path(osim_path)
        if not self.path.is_file():
            raise InputError("OpenSim model not found", self.path)
        opensim.Logger.setLevelString("error")
        try:
            self.model = opensim.Model(str(self.path))
            self.state = self.model.initSystem()
        except Exception as e:  # OpenSim raises RuntimeError with its own message
            raise ModelError(f"OpenSim could not load the model: {e}", self.path) from None
        cs = self.model.getCoordinateSet()
        self.coords = [cs.get(i) for i in range(cs.getSize())]
        self.coord_by_name = {c.getName(): c for c in self.coords}
        self.couplers = []  # (dependent coordinate, function, [independent coordinates])
        cons = self.model.getConstraintSet()
        for i in range(cons.getSize()):
            c = opensim.CoordinateCouplerConstraint.safeDownCast(cons.get(i))
            if c is None or not c.isEnforced(self.state):
                continue
            ind = c.getIndependentCoordinateNames()
            self.couplers.append((self.coord_by_name[c.getDependentCoordinateName()], c.getFunction(),
                                  [self.coord_by_name[ind.get(j)] for j in range(ind.getSize())]))
        dependent = {d.getName() for d, _, _ in self.couplers}
        wanted = None if coordinate_names is None else set(coordinate_names)
        self.free = [c.getName() for c in self.coords
                     if not c.getLocked(self.state) and c.getName() not in dependent
                     and (wanted is None or c.getName() in wanted)]
        self.default = {c.getName(): c.getDefaultValue() for c in self.coords}
        ms = self.model.getMuscles()
        self.muscles = [ms.get(i) for i in range(ms.getSize())]
        self.muscle_names = [m.getName() for m in self.muscles]
        self.reset()

    def coordinate_range(self, name: str) -> tuple[float, float]:
        """(min, max) of a coordinate; unbounded ranges are capped to +-pi rad or +-1 m."""
        c = self.coord_by_name[name]
        lo, hi = c.getRangeMin(), c.getRangeMax()
        cap = np.pi if c.getMotionType() == 1 else 1.0
        if hi - lo > _UNBOUNDED:
            lo, hi = max(lo, -cap), min(hi, cap)
        return float(lo), float(hi)

    def reset(self) -> None:
        for c in self.coords:
            c.setValue(self.state, self.default[c.getName()], False)
        self._apply_couplers()

    def _apply_couplers(self) -> None:
        vec = self.osim.Vector
        for _ in range(3 if self.couplers else 0):  # couplers may chain; three passes settle any short chain
            for dep, fn, ind in self.couplers:
                v = vec(len(ind), 0.0)
                for j, c in enumerate(ind):
                    v.set(j, c.getValue(self.state))
                dep.setValue(self.state, fn.calcValue(v), False)

    def set_pose(self, names: list[str], values) -> None:
        for n, v in zip(names, values):
            self.coord_by_name[n].setValue(self.state, float(v), False)
        self._apply_couplers()
        self.model.realizePosition(self.state)

    def lengths(self, muscle_idx) -> np.ndarray:
        return np.array([self.muscles[i].getLength(self.state) for i in muscle_idx])

    def path_bodies(self, i: int) -> dict[str, float]:
        """Share of muscle ``i``'s path length on each body at the default pose (each straight piece of the
        current path, wrap points included, counted half to the body of either end)."""
        self.reset()
        self.model.realizePosition(self.state)
        shares: dict[str, float] = {}
        try:
            pts = self.muscles[i].getGeometryPath().getCurrentPath(self.state)
            ends = [(pts.get(k).getParentFrame().findBaseFrame().getName(),
                     np.array(pts.get(k).getLocationInGround(self.state).to_numpy())) for k in range(pts.getSize())]
        except Exception:  # a path class without points (FunctionBasedPath): no segment information
            return shares
        for (b0, p0), (b1, p1) in zip(ends[:-1], ends[1:]):
            d = float(np.linalg.norm(p1 - p0))
            shares[b0] = shares.get(b0, 0.0) + d / 2
            shares[b1] = shares.get(b1, 0.0) + d / 2
        total = sum(shares.values())
        return {b: v / total for b, v in shares.items()} if total > 0 else shares

    def spanned(self, muscle_idx: list[int], n_poses: int = 4, seed: int = 12345) -> list[list[str]]:
        """Free coordinates each muscle spans: path length changes when the coordinate moves (any of a few
        random poses, step 2 % of the range, |dl/dq| > 1e-5 m)."""
        rng = np.random.default_rng(seed)
        ranges = np.array([self.coordinate_range(n) for n in self.free]).reshape(-1, 2)
        found = [set() for _ in muscle_idx]
        for _ in range(n_poses):
            q = rng.uniform(ranges[:, 0], ranges[:, 1])
            self.set_pose(self.free, q)
            base = self.lengths(muscle_idx)
            for j, name in enumerate(self.free):
                step = 0.02 * (ranges[j, 1] - ranges[j, 0])
                self.set_pose([name], [q[j] + step])
                moved = np.abs(self.lengths(muscle_idx) - base) / step > 1e-5
                self.set_pose([name], [q[j]])
                for a in np.nonzero(moved)[0]:
                    found[a].add(name)
        self.reset()
        return [[n for n in self.free if n in f] for f in found]


def _inconsistent_moment_arms(geo: OsimGeometry, idx: list[int], spans: list[list[str]], n_poses: int = 16,
                              tol: float = 1e-3, seed: int = 321) -> list[bool]:
    """Muscles whose OpenSim moment arm (``computeMomentArm``) departs from ``-dl/dq`` of OpenSim's own length
    by more than ``tol`` (m) at some of a few random poses (e.g. a path over two wrap objects, where OpenSim's
    wrapping is not the shortest path). Their moment arms are then sampled with ``computeMomentArm``."""
    rng = np.random.default_rng(seed)
    coords = [n for n in geo.free if any(n in s for s in spans)]
    ranges = np.array([geo.coordinate_range(n) for n in coords]).reshape(-1, 2)
    col = {n: j for j, n in enumerate(coords)}
    # a path of fixed points without wrapping is consistent by construction: check only the others; a path over
    # two or more wrap objects is taken as inconsistent (OpenSim wraps them one after the other, so the path
    # is not the shortest one and computeMomentArm differs from -dl/dq in places, e.g. gaslat: up to 15 mm)
    check = [_needs_check(geo.muscles[i]) for i in idx]
    bad = [_n_wraps(geo.muscles[i]) >= 2 for i in idx]
    skip = [not c for c in check]
    bad = [b or s for b, s in zip(bad, skip)]
    for _ in range(n_poses):
        q = rng.uniform(ranges[:, 0], ranges[:, 1])
        for a, i in enumerate(idx):
            if bad[a]:
                continue
            for name in spans[a]:
                j = col[name]
                geo.set_pose(coords, q)
                solver = geo.muscles[i].computeMomentArm(geo.state, geo.coord_by_name[name])
                geo.set_pose([name], [q[j] + _FD_STEP])
                up = geo.muscles[i].getLength(geo.state)
                geo.set_pose([name], [q[j] - _FD_STEP])
                down = geo.muscles[i].getLength(geo.state)
                if abs(solver + (up - down) / (2 * _FD_STEP)) > tol:
                    bad[a] = True
                    break
    geo.reset()
    return [b and not sk for b, sk in zip(bad, skip)]  # skipped ones: consistent by construction


def _n_wraps(muscle) -> int:
    try:
        return int(muscle.getGeometryPath().getWrapSet().getSize())
    except Exception:
        return 0


def _needs_check(muscle) -> bool:
    """True for a path with wrap objects or moving/conditional points (or a non-GeometryPath)."""
    try:
        path = muscle.getGeometryPath()
        if path.getWrapSet().getSize() > 0:
            return True
        points = path.getPathPointSet()
        return any(points.get(k).getConcreteClassName() != "PathPoint" for k in range(points.getSize()))
    except Exception:  # other path classes (FunctionBasedPath): check them
        return True


def _colour(coords: list[str], spans: list[list[str]]) -> list[list[str]]:
    """Greedy colouring: coordinates in one colour share no muscle, so they can be perturbed together."""
    conflict = {c: set() for c in coords}
    for s in spans:
        for a in s:
            conflict[a].update(b for b in s if b != a)
    colours: list[list[str]] = []
    for c in sorted(coords, key=lambda c: -len(conflict[c])):
        for col in colours:
            if not conflict[c].intersection(col):
                col.append(c)
                break
        else:
            colours.append([c])
    return colours


def _sample(geo: OsimGeometry, idx: list[int], spans: list[list[str]], coords: list[str],
            ranges: np.ndarray, n_samples: int, seed: int, show_progress: bool, use_solver: list[bool]):
    """Latin hypercube poses (n, c); lengths (n, m); moment arms (n, m, c): -dl/dq by central differences, or
    OpenSim's ``computeMomentArm`` for the muscles flagged in ``use_solver``."""
    from scipy.stats import qmc

    from takeoff.progress import progress

    c = len(coords)
    u = qmc.LatinHypercube(d=max(c, 1), seed=seed).random(n_samples)[:, :c]
    q = ranges[:, 0] + u * (ranges[:, 1] - ranges[:, 0])
    col = {n: j for j, n in enumerate(coords)}
    colours = _colour(coords, spans)
    # per colour: which muscles move, and which coordinate of the colour each of them spans
    plan = []
    for colour in colours:
        members, which = [], []
        for a, s in enumerate(spans):
            hit = [n for n in colour if n in s]
            if hit:
                members.append(a)
                which.append(col[hit[0]])
        plan.append(([col[n] for n in colour], np.array(members, dtype=int), np.array(which, dtype=int)))
    lengths = np.empty((n_samples, len(idx)))
    arms = np.zeros((n_samples, len(idx), c))
    muscle_idx = np.array(idx)
    solver = [(a, idx[a], [col[n] for n in spans[a]]) for a in range(len(idx)) if use_solver[a]]
    solver_coords = {a: [geo.coord_by_name[n] for n in spans[a]] for a, _, _ in solver}
    for k in progress(range(n_samples), n_samples, f"sampling {len(idx)} muscle paths", enabled=show_progress):
        geo.set_pose(coords, q[k])
        lengths[k] = geo.lengths(idx)
        for cj, members, which in plan:
            if not len(members):
                continue
            names = [coords[j] for j in cj]
            geo.set_pose(names, q[k, cj] + _FD_STEP)
            up = geo.lengths(muscle_idx[members])
            geo.set_pose(names, q[k, cj] - _FD_STEP)
            down = geo.lengths(muscle_idx[members])
            geo.set_pose(names, q[k, cj])
            arms[k, members, which] = -(up - down) / (2 * _FD_STEP)
        if solver:
            geo.set_pose(coords, q[k])
            for a, i, cj in solver:
                arms[k, a, cj] = [geo.muscles[i].computeMomentArm(geo.state, c) for c in solver_coords[a]]
    geo.reset()
    return q, lengths, arms


def import_muscles(osim_path: str | Path, coordinate_names: list[str] | None = None,
                   muscle_names: list[str] | None = None, n_samples: int = 1500, degree: int = 8, seed: int = 0,
                   progress: bool = True, cache_dir: str | Path | None = None) -> MuscleSet:
    """Muscles of an OpenSim model (any Muscle class) with their path geometry fitted by polynomials.

    osim_path: the .osim file. coordinate_names: the coordinates the skeleton moves (None: all unlocked,
    uncoupled coordinates); coordinates outside it stay at their default value while sampling.
    muscle_names: which muscles (None: all, in model order). n_samples: poses sampled (80 % fit, 20 % held out
    for the fit report). degree: highest total polynomial degree tried for paths over three or more coordinates
    (+7 over one, +3 over two; the best held-out one is kept per muscle).
    cache_dir: optional folder where sampled path data are stored and reused (keyed by file content and
    settings). A model without muscles gives an empty MuscleSet. ``curve_properties`` holds, per muscle, the
    Millard 2012 curve properties (ActiveForceLengthCurve, ForceVelocityCurve, FiberForceLengthCurve) the file
    declares ({} for muscles without them), so static optimisation need not find the .osim again.
    """
    geo = OsimGeometry(osim_path, coordinate_names)
    if muscle_names is None:
        idx = list(range(len(geo.muscles)))
    else:
        pos = {n: i for i, n in enumerate(geo.muscle_names)}
        unknown = [n for n in muscle_names if n not in pos]
        if unknown:
            raise ModelError(f"no muscle named {', '.join(unknown)} (the model has {len(pos)} muscles)", geo.path)
        idx = [pos[n] for n in muscle_names]
    if not idx:
        return MuscleSet(names=(), coordinate_names=(), max_isometric_force=[], optimal_fiber_length=[],
                         tendon_slack_length=[], pennation_at_optimal=[], max_contraction_velocity=[],
                         polynomials=(), coordinate_centre=[], coordinate_scale=[], source=str(geo.path))
    spans = geo.spanned(idx)
    coords = [n for n in geo.free if any(n in s for s in spans)]
    ranges = np.array([geo.coordinate_range(n) for n in coords]).reshape(-1, 2)
    use_solver = _inconsistent_moment_arms(geo, idx, spans)
    key = (idx, coords, n_samples, seed, _FD_STEP, use_solver)
    data = _cached(cache_dir, geo.path, "muscle_samples", key, ("q", "lengths", "arms"),
                   lambda: _sample(geo, idx, spans, coords, ranges, n_samples, seed, progress, use_solver))
    q, lengths, arms = data
    centre = ranges.mean(axis=1)
    scale = np.maximum((ranges[:, 1] - ranges[:, 0]) / 2, 1e-9)
    x = (q - centre) / scale
    col = {n: j for j, n in enumerate(coords)}
    polys: list[MusclePolynomial | None] = [None] * len(idx)
    report: dict[str, dict] = {}
    groups: dict[tuple[int, ...], list[int]] = {}
    for a, s in enumerate(spans):
        groups.setdefault(tuple(col[n] for n in s), []).append(a)
    default = np.clip([geo.default[n] for n in coords], ranges[:, 0], ranges[:, 1]) if coords else np.zeros(0)
    x_default = (default - centre) / scale
    branch = np.ones(lengths.shape, dtype=bool)
    check = np.array([_needs_check(geo.muscles[i]) for i in idx], dtype=bool)
    for span, members in groups.items():
        sp = list(span)
        branch[:, members], broken = default_branch(x[:, sp], lengths[:, members], arms[:, members][:, :, sp],
                                                    scale[sp], x_default[sp], return_broken=True)
        check[members] |= broken > 0
    walk_key = (key, RAY_STEP, RAY_JUMP, FINE_STEP, FINE_JUMP, check.tolist())
    beyond = _cached(cache_dir, geo.path, "muscle_walks", walk_key, ("beyond",),
                     lambda: (_beyond_jumps(geo, idx, check, coords, q, default, progress),))[0]
    for span, members in groups.items():
        sp = list(span)
        inconsistent = np.array([use_solver[a] for a in members])
        fits, valid = _fit_span(x[:, sp], lengths[:, members], arms[:, members][:, :, sp], scale[sp], x_default[sp],
                                branch[:, members], beyond[:, members], check[members], inconsistent, degree, seed)
        failing = [k for k, f in enumerate(fits)
                   if max(f.length_rms / LENGTH_TARGET, f.moment_arm_rms / MOMENT_ARM_TARGET) > 1.0]
        extra = 0
        off_share, beyond_share = 1.0 - valid.mean(axis=0), beyond[:, members].mean(axis=0)
        if failing and len(sp) <= REFINE_MAX_SPAN:  # a second round: more poses over their own coordinates
            from takeoff.model.osim_refine import more_samples

            sub = [members[k] for k in failing]
            xs, ls, as_, bs, extra = more_samples(
                geo, [idx[a] for a in sub], [spans[a] for a in sub], [coords[j] for j in sp], ranges[sp],
                centre[sp], scale[sp], default[sp], (x[:, sp], lengths[:, sub], arms[:, sub][:, :, sp],
                                                     beyond[:, sub]), check[sub], [use_solver[a] for a in sub],
                REFINE_FACTOR * n_samples, seed + 1, progress, cache_dir, (key, walk_key))
            br = default_branch(xs, ls, as_, scale[sp], x_default[sp])
            refits, revalid = _fit_span(xs, ls, as_, scale[sp], x_default[sp], br, bs, check[sub],
                                        inconsistent[failing], degree, seed, blend_degrees=BLEND_DEGREES)
            for k, f, vk, bk in zip(failing, refits, revalid.T, bs.T):
                fits[k], off_share[k], beyond_share[k] = f, 1.0 - vk.mean(), bk.mean()
        for col_k, (a, f) in enumerate(zip(members, fits)):
            polys[a] = _polynomial(span, f, centre, scale)
            report[geo.muscle_names[idx[a]]] = {
                "degree": f.degree, "length_rms": f.length_rms, "length_max": f.length_max,
                "moment_arm_rms": f.moment_arm_rms, "moment_arm_max": f.moment_arm_max,
                "length_rms_all": f.length_rms_all, "moment_arm_rms_all": f.moment_arm_rms_all,
                "nonsmooth_fraction": f.nonsmooth_fraction, "moment_arm_weight": f.moment_arm_weight,
                "moment_arm_source": "computeMomentArm" if use_solver[a] else "-dl/dq (central differences)",
                "n_train": f.n_train, "n_test": f.n_test,
                "off_branch_fraction": float(off_share[col_k]), "beyond_jump_fraction": float(beyond_share[col_k]),
                "extra_samples": extra if col_k in failing else 0,
                "blend": None if f.blend is None else {"coordinate": coords[span[f.blend[0]]],
                                                       "at": polys[a].blend[1], "width": polys[a].blend[2]}}
    mus = [geo.muscles[i] for i in idx]
    curve_props = _curve_properties(geo.path)
    return MuscleSet(
        names=tuple(m.getName() for m in mus), coordinate_names=tuple(coords),
        max_isometric_force=[m.getMaxIsometricForce() for m in mus],
        optimal_fiber_length=[m.getOptimalFiberLength() for m in mus],
        tendon_slack_length=[m.getTendonSlackLength() for m in mus],
        pennation_at_optimal=[m.getPennationAngleAtOptimalFiberLength() for m in mus],
        max_contraction_velocity=[m.getMaxContractionVelocity() for m in mus],
        polynomials=tuple(polys), coordinate_centre=centre, coordinate_scale=scale, fit_report=report,
        muscle_classes=tuple(m.getConcreteClassName() for m in mus), source=str(geo.path),
        path_bodies=tuple(geo.path_bodies(i) for i in idx),
        curve_properties=tuple(curve_props.get(m.getName(), {}) for m in mus))


def _fit_span(x, lengths, arms, scale, x_default, branch, beyond, check, inconsistent, degree, seed,
              blend_degrees=()):
    """fit_group for the muscles of one span (samples x (n, v), lengths (n, k), arms (n, k, v), their branch /
    beyond-jump flags (n, k) and walk flags check (k,)): the import's weighting of the samples. Returns the fits
    and the (n, k) samples each was fitted on."""
    v = x.shape[1]
    valid = branch & ~beyond
    thin = valid.mean(axis=0) < MIN_SHARE  # too few samples reached smoothly: the neighbour test alone
    valid[:, thin] = branch[:, thin]
    top = _max_degree(v, degree) + (RAY_DEGREE_BONUS if v >= 3 and beyond.any() else 0)
    fits = fit_group(x, lengths, arms, scale, degrees=tuple(range(2, top + 1)),
                     moment_arm_weight=(1.0, 0.3, 0.1) if inconsistent.any() else 1.0, seed=seed,
                     inconsistent=inconsistent, valid=valid,
                     off_branch_weight=np.where(beyond & branch, OFF_BRANCH_WEIGHT, 0.0),
                     off_branch_moment_arm_weight=np.where(beyond & branch & (v == 1),
                                                           OFF_BRANCH_MOMENT_ARM_WEIGHT_1D, 0.0),
                     screened=check & ~thin & (1.0 - branch.mean(axis=0) < SEPARATE_BRANCH),
                     blend_degrees=blend_degrees)
    return fits, valid


def _polynomial(span: tuple[int, ...], f, centre: np.ndarray, scale: np.ndarray) -> MusclePolynomial:
    """The MusclePolynomial of a fit over ``span`` (a blended fit's centre and width from x back to q)."""
    if f.blend is None:
        return MusclePolynomial(span, f.exponents, f.coefficients)
    j, at, width = f.blend
    c = span[j]
    t = len(f.exponents)
    return MusclePolynomial(span, f.exponents, f.coefficients[:t],
                            (c, float(centre[c] + scale[c] * at), float(scale[c] * width)), f.coefficients[t:])


def _cached(cache_dir, osim_path: Path, tag: str, key, fields: tuple[str, ...], compute) -> tuple:
    """``compute()`` (a tuple of arrays named ``fields``), stored in and reused from ``cache_dir`` (None: no
    cache) as ``{tag}_{model}_{hash}.npz``, the hash of the .osim file's content and ``key``."""
    if cache_dir is None:
        return compute()
    digest = hashlib.sha1(osim_path.read_bytes() + repr(key).encode()).hexdigest()[:16]
    cache = Path(cache_dir) / f"{tag}_{osim_path.stem}_{digest}.npz"
    if cache.is_file():
        with np.load(cache) as z:
            return tuple(z[f] for f in fields)
    data = compute()
    from takeoff.fileio import atomic_path

    with atomic_path(cache) as tmp:
        with open(tmp, "wb") as fh:
            np.savez(fh, **dict(zip(fields, data)))
    return data


def _curve_properties(osim_path: Path) -> dict[str, dict[str, dict[str, float]]]:
    """Muscle name -> the Millard curve properties the .osim declares (``read_osim_curve_properties``: plain
    XML, the file OpenSim has just loaded); ModelError naming the file when it cannot be read."""
    from takeoff.muscles.millard import read_osim_curve_properties

    try:
        return read_osim_curve_properties(osim_path)
    except Exception as exc:  # XML or number parse errors
        raise ModelError(f"cannot read the muscle curve properties ({type(exc).__name__}: {exc})", osim_path) \
            from None


def _max_degree(n_vars: int, degree: int) -> int:
    """Highest degree tried: higher for paths over one or two coordinates (cheap, and their curves can bend
    sharply where a wrap surface engages), ``degree`` otherwise."""
    return {1: degree + 7, 2: degree + 3}.get(n_vars, degree)


def default_muscle_selection(osim_path: str | Path) -> list[str]:
    """Muscles of the default model: those spanning a leg coordinate (hip, knee, ankle, subtalar, mtp: the 40
    Rajagopal/Lai muscles per leg) and the trunk muscles spanning a lumbar coordinate, in model order."""
    geo = OsimGeometry(osim_path)
    spans = geo.spanned(list(range(len(geo.muscles))))
    return [n for n, s in zip(geo.muscle_names, spans)
            if any(LEG_COORDINATE.match(c) or LUMBAR_COORDINATE.search(c) for c in s)]


def reference_geometry(osim_path: str | Path, muscle_names: list[str], coordinate_names: list[str],
                       q: np.ndarray, spanned: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """What OpenSim itself computes at poses ``q`` (n, len(coordinate_names)), for validation.

    Returns lengths (n, m) from ``Muscle.getLength`` and moment arms (n, m, c) from ``Muscle.computeMomentArm``
    (couplers applied, other coordinates at their defaults); only where ``spanned`` (m, c) bool is true when
    given (zero elsewhere).
    """
    geo = OsimGeometry(osim_path)
    pos = {n: i for i, n in enumerate(geo.muscle_names)}
    missing = [n for n in muscle_names if n not in pos]
    if missing:
        raise ModelError(f"no muscle named {', '.join(missing)}", geo.path)
    idx = [pos[n] for n in muscle_names]
    q = np.atleast_2d(np.asarray(q, dtype=float))
    lengths = np.empty((len(q), len(idx)))
    arms = np.zeros((len(q), len(idx), len(coordinate_names)))
    mask = np.ones(arms.shape[1:], dtype=bool) if spanned is None else np.asarray(spanned, dtype=bool)
    coords = [geo.coord_by_name[c] for c in coordinate_names]
    for k in range(len(q)):
        geo.set_pose(coordinate_names, q[k])
        lengths[k] = geo.lengths(idx)
        for a, i in enumerate(idx):
            for j, c in enumerate(coords):
                if mask[a, j]:
                    arms[k, a, j] = geo.muscles[i].computeMomentArm(geo.state, c)
    return lengths, arms


def opensim_length_derivatives(osim_path: str | Path, muscle_names: list[str], coordinate_names: list[str],
                               q: np.ndarray, step: float = _FD_STEP) -> np.ndarray:
    """(n, m, c) ``-dl/dq`` of OpenSim's own ``Muscle.getLength`` by central differences (step rad or m) at poses
    ``q`` (n, c): what ``computeMomentArm`` would return if it were the derivative of the length OpenSim reports.
    Where the two differ, no geometry with moment arm = -dl/dq can match both."""
    geo = OsimGeometry(osim_path)
    pos = {n: i for i, n in enumerate(geo.muscle_names)}
    idx = [pos[n] for n in muscle_names]
    q = np.atleast_2d(np.asarray(q, dtype=float))
    out = np.zeros((len(q), len(idx), len(coordinate_names)))
    for k in range(len(q)):
        for j in range(len(coordinate_names)):
            qq = q[k].copy()
            qq[j] += step
            geo.set_pose(coordinate_names, qq)
            up = geo.lengths(idx)
            qq[j] -= 2 * step
            geo.set_pose(coordinate_names, qq)
            out[k, :, j] = -(up - geo.lengths(idx)) / (2 * step)
    geo.reset()
    return out


def coordinate_ranges(osim_path: str | Path, coordinate_names: list[str]) -> np.ndarray:
    """(c, 2) [min, max] of the named coordinates in the .osim (unbounded ones capped)."""
    geo = OsimGeometry(osim_path)
    return np.array([geo.coordinate_range(n) for n in coordinate_names]).reshape(-1, 2)


def path_discontinuities(osim_path: str | Path, muscle_names: list[str], coordinate_names: list[str],
                         q: np.ndarray, step: float = 0.005, jump: float = 1e-4,
                         check: np.ndarray | None = None) -> np.ndarray:
    """(n, m) bool: True where OpenSim's own path is not smooth between the default pose and pose ``q[k]``.

    Walks the straight line from the default pose (clipped to the ranges) to each pose (and two steps on) in
    steps of at most ``step`` (rad or m) and flags a muscle whose length has a second difference above ``jump``
    (m): a jump in length (path-wrapping switch) or in moment arm (a kink: moment arm changing by
    > 2 jump / step = 40 mm within one step) that no smooth geometry model can follow. A smooth path's second
    difference there is ``l'' step**2``, a few micrometres. check: optional (n, m) bool, which pairs to examine
    (others False).
    """
    geo = OsimGeometry(osim_path)
    pos = {n: i for i, n in enumerate(geo.muscle_names)}
    idx = [pos[n] for n in muscle_names]
    q = np.atleast_2d(np.asarray(q, dtype=float))
    ranges = np.array([geo.coordinate_range(n) for n in coordinate_names]).reshape(-1, 2)
    start = np.clip([geo.default[n] for n in coordinate_names], ranges[:, 0], ranges[:, 1])
    flags = np.zeros((len(q), len(idx)), dtype=bool)
    check = np.ones(flags.shape, dtype=bool) if check is None else np.asarray(check, dtype=bool)
    for k in range(len(q)):
        which = np.nonzero(check[k])[0]
        if not len(which):
            continue
        d2 = _walk_second_differences(geo, [idx[a] for a in which], coordinate_names, start, q[k], step)
        flags[k, which] = np.any(np.abs(d2) > jump, axis=0)
    geo.reset()
    return flags


def _walk_second_differences(geo: OsimGeometry, sub: list[int], coordinate_names: list[str], start: np.ndarray,
                             target: np.ndarray, step: float, past: int = 2) -> np.ndarray:
    """Second differences (steps, len(sub)) m of OpenSim's lengths along the straight line from ``start`` to
    ``target`` (and ``past`` steps on: a kink at the target counts too), in steps of at most ``step``."""
    n_steps = max(2, int(np.ceil(np.max(np.abs(target - start), initial=0.0) / step)))
    ls = []
    for t in np.arange(n_steps + 1 + past) / n_steps:
        geo.set_pose(coordinate_names, start + t * (target - start))
        ls.append(geo.lengths(sub))
    return np.diff(np.array(ls), n=2, axis=0)


def _beyond_jumps(geo: OsimGeometry, idx: list[int], check: np.ndarray, coords: list[str], q: np.ndarray,
                  start: np.ndarray, show_progress: bool) -> np.ndarray:
    """(n, m) bool: True where the straight walk from the default pose ``start`` to sample ``q[k]`` crosses a
    jump or kink of muscle ``a``'s OpenSim path (a second difference of its length above ``RAY_JUMP`` at steps
    of ``RAY_STEP``, confirmed above ``FINE_JUMP`` at steps of ``FINE_STEP``); only muscles with ``check[a]``.
    The samples left are those OpenSim's path reaches smoothly from the default pose along a straight line: one
    smooth branch, even where a jump surface has edges that neighbouring samples can go round
    (``path_branches.default_branch`` cannot separate those)."""
    from takeoff.progress import progress

    cols = np.flatnonzero(check)
    flags = np.zeros((len(q), len(idx)), dtype=bool)
    if not len(cols):
        return flags
    sub = np.array([idx[a] for a in cols])
    for k in progress(range(len(q)), len(q), f"walking {len(cols)} muscle paths from the default pose",
                      enabled=show_progress):
        target = q[k]
        n_steps = max(2, int(np.ceil(np.max(np.abs(target - start), initial=0.0) / RAY_STEP)))
        d2 = _walk_second_differences(geo, list(sub), coords, start, target, RAY_STEP)
        for i in np.flatnonzero(np.any(np.abs(d2) > RAY_JUMP, axis=1)):  # look again, finely, at [t_i, t_i+2]
            hit = np.flatnonzero((np.abs(d2[i]) > RAY_JUMP) & ~flags[k, cols])
            if not len(hit):
                continue
            a, b = start + (i / n_steps) * (target - start), start + ((i + 2) / n_steps) * (target - start)
            fine = _walk_second_differences(geo, list(sub[hit]), coords, a, b, FINE_STEP, past=0)
            flags[k, cols[hit]] = np.any(np.abs(fine) > FINE_JUMP, axis=0)
    geo.reset()
    return flags


TARGET_MUSCLES = ("glmax1", "glmax2", "glmax3", "bflh", "bfsh", "semimem", "semiten", "recfem", "vaslat", "vasmed",
                  "vasint", "gasmed", "gaslat", "soleus", "tibant", "iliacus", "psoas")
"""Muscles of the issue's acceptance check (``_r`` and ``_l`` of each)."""


def compare_with_opensim(muscle_set: MuscleSet, osim_path: str | Path, muscle_names: list[str] | None = None,
                         n_poses: int = 200, seed: int = 1,
                         self_consistency: bool = False) -> dict[str, dict[str, float]]:
    """Fitted geometry vs OpenSim at ``n_poses`` uniform random poses within the joint ranges.

    Poses vary every coordinate the chosen muscles span (others at their defaults). Per muscle (metres):
    ``length_rms_all``, ``moment_arm_rms_all`` over all poses (moment arms over all spanned coordinates, OpenSim
    values from ``Muscle.computeMomentArm``); ``length_rms``, ``length_max``, ``moment_arm_rms``,
    ``moment_arm_max`` over poses reached from the default pose without a jump in OpenSim's own path length
    (``path_discontinuities``, checked where the error exceeds 1 mm / 2 mm); ``n_discontinuous`` poses left out.
    ``self_consistency``: also ``opensim_inconsistency_rms`` (``_median``, ``_max``), OpenSim's
    ``computeMomentArm`` against ``-dl/dq`` of its own length (``opensim_length_derivatives``) over the same
    smooth poses (the RMS is dominated by the few poses whose central difference straddles a path jump).
    """
    sub = muscle_set.subset(list(muscle_names) if muscle_names is not None else list(muscle_set.names))
    coords = list(sub.coordinate_names)
    ranges = coordinate_ranges(osim_path, coords)
    rng = np.random.default_rng(seed)
    q = rng.uniform(ranges[:, 0], ranges[:, 1], size=(n_poses, len(coords)))
    span = sub.spanned
    ref_l, ref_r = reference_geometry(osim_path, list(sub.names), coords, q, span)
    fit_l, fit_r = sub.evaluate(q)
    el = fit_l - ref_l  # (n, m)
    er = np.where(span[None], fit_r - ref_r, 0.0)  # (n, m, c)
    suspicious = (np.abs(el) > 1e-3) | (np.abs(er).max(axis=2) > 2e-3)
    jumps = np.zeros_like(suspicious)
    rows = np.nonzero(suspicious.any(axis=1))[0]
    if len(rows):
        jumps[rows] = path_discontinuities(osim_path, list(sub.names), coords, q[rows], check=suspicious[rows])
    out = {}
    incons = None
    if self_consistency:
        incons = np.where(span[None], ref_r - opensim_length_derivatives(osim_path, list(sub.names), coords, q), 0.0)
    for i, name in enumerate(sub.names):
        ok = ~jumps[:, i]
        n_span = max(int(span[i].sum()), 1)
        r_all, r_ok = er[:, i][:, span[i]], er[ok, i][:, span[i]]
        out[name] = {
            "length_rms_all": float(np.sqrt(np.mean(el[:, i] ** 2))),
            "moment_arm_rms_all": float(np.sqrt(np.sum(r_all ** 2) / (len(q) * n_span))),
            "length_rms": float(np.sqrt(np.mean(el[ok, i] ** 2))) if ok.any() else float("nan"),
            "length_max": float(np.max(np.abs(el[ok, i]))) if ok.any() else float("nan"),
            "moment_arm_rms": float(np.sqrt(np.sum(r_ok ** 2) / (ok.sum() * n_span))) if ok.any() else float("nan"),
            "moment_arm_max": float(np.max(np.abs(r_ok))) if r_ok.size else 0.0,
            "n_discontinuous": int(jumps[:, i].sum()), "n_poses": len(q)}
        if incons is not None and ok.any():
            d = incons[ok, i][:, span[i]]
            out[name]["opensim_inconsistency_rms"] = float(np.sqrt(np.sum(d ** 2) / (ok.sum() * n_span)))
            out[name]["opensim_inconsistency_median"] = float(np.median(np.abs(d)))
            out[name]["opensim_inconsistency_max"] = float(np.max(np.abs(d)))
    return out
