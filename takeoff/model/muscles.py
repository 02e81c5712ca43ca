"""Muscle parameters and fast, smooth musculotendon geometry (lengths and moment arms) for any pose.

A ``MuscleSet`` is immutable (Pinocchio style): parameters per muscle plus, per muscle, a polynomial of its
musculotendon length in the coordinates it spans (fitted to OpenSim's path geometry by
``takeoff.model.osim_muscles.import_muscles``). Moment arms are the analytic derivative ``r = -dl/dq``.

Coordinates are the *independent* coordinates of the source model: coordinates driven by a coupler
constraint (the patella ``knee_angle_r_beta``, the coupled lumbar joints of the Pose2Sim spine) are folded into
the coordinate that drives them, so the moment arm about ``knee_angle_r`` is the total derivative, as OpenSim's
``Muscle.computeMomentArm`` reports it.

NumPy only (no OpenSim, no CasADi here).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Mapping

import numpy as np

from takeoff.errors import InputError, ModelError
from takeoff.model.muscle_blend import BlendPlan
from takeoff.model.muscle_evaluation import BatchPlan, SinglePosePlan

_CHUNK = BatchPlan.max_reuse  # poses per pass in MuscleSet.evaluate (the batch plan reuses its buffers up to it)
_KERNEL_POSES = 32  # up to this many poses per call, the compiled kernel pose by pose beats the batch plan
PARAMETERS = ("max_isometric_force", "optimal_fiber_length", "tendon_slack_length", "pennation_at_optimal",
              "max_contraction_velocity")


def _curve_properties(value, n_muscles: int) -> tuple:
    """``MuscleSet.curve_properties`` checked (() or one mapping per muscle) and copied into dicts of curve class
    -> dict of property -> float (None values, meaning OpenSim's default, are left out)."""
    value = tuple(value or ())
    if value and len(value) != n_muscles:
        raise ModelError(f"MuscleSet.curve_properties: {len(value)} entries for {n_muscles} muscles")
    out = []
    for i, per_muscle in enumerate(value):
        try:
            curves = {str(curve): {str(k): float(v) for k, v in (props or {}).items() if v is not None}
                      for curve, props in (per_muscle or {}).items()}
        except (AttributeError, TypeError, ValueError) as exc:
            raise ModelError(f"MuscleSet.curve_properties[{i}]: expected {{curve class: {{property: number}}}} "
                             f"({exc})") from None
        out.append(curves)
    return tuple(out)


@dataclass(frozen=True)
class MusclePolynomial:
    """Length polynomial of one muscle: ``l = sum_k c_k prod_j x_j ** e_kj`` with ``x = (q - centre) / scale``.

    spanned: indices into ``MuscleSet.coordinate_names`` (v,); exponents (n_terms, v) int; coefficients (n_terms,) m.
    blend: optional (coordinate index, at, width) (rad or m): the length is then ``(1 - s) P + s P_above`` with
    ``s = (1 + tanh((q_j - at) / width)) / 2``, P the polynomial of ``coefficients`` and P_above that of
    ``coefficients_above`` (n_terms,), on the same exponents (``muscle_blend``: paths that turn fast).
    """

    spanned: tuple[int, ...]
    exponents: np.ndarray
    coefficients: np.ndarray
    blend: tuple[int, float, float] | None = None
    coefficients_above: np.ndarray | None = None


@dataclass(frozen=True)
class MuscleSet:
    """Muscles of a model: parameters (arrays of shape (n_muscles,), SI units) and geometry polynomials.

    ``max_contraction_velocity`` is in optimal fibre lengths per second; ``pennation_at_optimal`` in rad.
    ``coordinate_centre`` / ``coordinate_scale`` (n_coordinates,) normalise coordinates for the polynomials.
    ``fit_report`` maps a muscle name to its fit figures on held-out poses (metres): ``length_rms``,
    ``length_max``, ``moment_arm_rms``, ``moment_arm_max``, plus ``degree``, ``n_train``, ``n_test``.
    ``path_bodies`` (optional, per muscle): body name -> share of the path length on that body at the default
    pose, for ``length_factors_from_segment_scales``.
    ``curve_properties`` (optional, per muscle): the muscle curve properties the source model stores, curve
    class (``ActiveForceLengthCurve``, ``ForceVelocityCurve``, ``FiberForceLengthCurve``) -> {property: value}
    as ``takeoff.muscles.millard.read_osim_curve_properties`` gives per muscle (properties left out take
    OpenSim's defaults; an empty dict: none stored for that muscle, e.g. not a Millard 2012 muscle). Used by
    static optimisation with the Millard curves; ``()`` means unknown (a set imported before they were kept).
    Copied on construction; kept by ``subset``, ``scaled`` (the curves are dimensionless) and the JSON form (a
    per-muscle ``"curves"`` entry).
    """

    names: tuple[str, ...]
    coordinate_names: tuple[str, ...]
    max_isometric_force: np.ndarray
    optimal_fiber_length: np.ndarray
    tendon_slack_length: np.ndarray
    pennation_at_optimal: np.ndarray
    max_contraction_velocity: np.ndarray
    polynomials: tuple[MusclePolynomial, ...]
    coordinate_centre: np.ndarray
    coordinate_scale: np.ndarray
    fit_report: dict[str, dict[str, float]] = field(default_factory=dict)
    muscle_classes: tuple[str, ...] = ()
    source: str = ""
    path_bodies: tuple[dict[str, float], ...] = ()
    curve_properties: tuple[Mapping[str, Mapping[str, float]], ...] = ()

    def __post_init__(self):
        m, c = len(self.names), len(self.coordinate_names)
        for name in PARAMETERS + ("coordinate_centre", "coordinate_scale"):
            arr = np.array(getattr(self, name), dtype=float)
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)
            want = c if name.startswith("coordinate") else m
            if arr.shape != (want,):
                raise ModelError(f"MuscleSet.{name}: expected shape ({want},), found {arr.shape}")
        if len(self.polynomials) != m:
            raise ModelError(f"MuscleSet: {m} muscles but {len(self.polynomials)} polynomials")
        if len(set(self.names)) != m:
            raise ModelError("MuscleSet: duplicate muscle names")
        object.__setattr__(self, "names", tuple(self.names))
        object.__setattr__(self, "coordinate_names", tuple(self.coordinate_names))
        object.__setattr__(self, "curve_properties", _curve_properties(self.curve_properties, m))
        object.__setattr__(self, "_index", {n: i for i, n in enumerate(self.names)})
        for i, p in enumerate(self.polynomials):
            if p.blend is not None and (p.blend[0] not in p.spanned or not p.blend[2] > 0
                                        or np.shape(p.coefficients_above) != np.shape(p.coefficients)):
                raise ModelError(f"MuscleSet: muscle {self.names[i]}: a blend needs a spanned coordinate, a width "
                                 f"> 0 and coefficients_above like coefficients (found {p.blend}, "
                                 f"{np.shape(p.coefficients_above)} vs {np.shape(p.coefficients)})")
        blends = BlendPlan(self, MusclePolynomial)  # blended muscles: two halves for the plans, then combined
        object.__setattr__(self, "_blends", blends)
        object.__setattr__(self, "_plan", BatchPlan(blends.view))
        blends.pair_columns(self._plan.ma_dst, c)  # type: ignore[attr-defined]
        object.__setattr__(self, "_single_plan", None)  # built on the first one-pose call

    # ---------------------------------------------------------------- geometry
    @property
    def n_muscles(self) -> int:
        return len(self.names)

    @property
    def spanned(self) -> np.ndarray:
        """(n_muscles, n_coordinates) bool: which coordinates each muscle spans."""
        s = np.zeros((len(self.names), len(self.coordinate_names)), dtype=bool)
        for i, p in enumerate(self.polynomials):
            s[i, list(p.spanned)] = True
        return s

    def evaluate(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Musculotendon lengths and moment arms at poses ``q``.

        q: (n_poses, n_coordinates) or (n_coordinates,), columns in ``coordinate_names`` order (rad / m).
        Returns ``lengths`` (n_poses, n_muscles) in m and ``moment_arms`` (n_poses, n_muscles, n_coordinates)
        in m (m/m for translational coordinates), ``moment_arms = -d lengths / d q``; zero where a muscle does not
        span a coordinate. A 1-D ``q`` gives (n_muscles,) and (n_muscles, n_coordinates).
        """
        q = np.asarray(q, dtype=float)
        single = q.ndim == 1
        q2 = q[None, :] if single else q
        if q2.ndim != 2 or q2.shape[1] != len(self.coordinate_names):
            raise InputError(f"MuscleSet.evaluate: expected q of shape (n, {len(self.coordinate_names)}) "
                             f"({', '.join(self.coordinate_names)}), found {q.shape}")
        n, c = len(q2), len(self.coordinate_names)
        if self._blends:  # type: ignore[attr-defined]  # blended on the compact pairs, then scattered
            lengths, pairs = self.evaluate_compact(q2)
            arms = np.zeros((n, len(self.names) * c))
            arms[:, self._blends.base_dst] = pairs  # type: ignore[attr-defined]
            arms = arms.reshape(n, len(self.names), c)
        else:
            lengths, arms = self._evaluate_dense(q2, n, len(self.names), c)
        return (lengths[0], arms[0]) if single else (lengths, arms)

    def _evaluate_dense(self, q2, n, m, c):
        """Lengths (n, m) and dense moment arms (n, m, c) at q2 (n, c) of a set without blends, fresh arrays."""
        if n == 1:  # one pose: the single-pose plan (compiled kernel, or NumPy where it was not built)
            plan1 = self._single()
            out = plan1.outputs(q2[0])
            arms1 = np.zeros(m * c)
            arms1[self._plan.ma_dst] = out[plan1.ma_src]  # type: ignore[attr-defined]
            return out[plan1.length_pos][None], arms1.reshape(1, m, c)
        if n <= _KERNEL_POSES and self._single().uses_kernel:  # a few poses: the compiled kernel, pose by pose
            plan1 = self._single()
            out = plan1.outputs_many(q2)
            arms = np.zeros((n, m * c))
            arms[:, self._plan.ma_dst] = out[:, plan1.ma_src]  # type: ignore[attr-defined]
            return out[:, plan1.length_pos], arms.reshape(n, m, c)
        plan = self._plan  # type: ignore[attr-defined]
        lengths_t = np.empty((m, n))  # pose axis last: results are copied as whole rows
        arms_t = np.zeros((m * c, n))
        for a in range(0, n, _CHUNK):  # chunks keep the monomial and output work arrays in cache
            out = plan.outputs(q2[a:a + _CHUNK])
            lengths_t[:, a:a + _CHUNK] = out[plan.length_pos]
            arms_t[plan.ma_dst, a:a + _CHUNK] = out[plan.ma_src]
        lengths, arms = lengths_t.T, arms_t.reshape(m, c, n).transpose(2, 0, 1)
        return lengths, arms

    @property
    def moment_arm_pairs(self) -> tuple[np.ndarray, np.ndarray]:
        """(muscle index, coordinate index) arrays, shape (n_pairs,): the spanned pairs, in the column order of
        ``evaluate_compact``'s moment arms."""
        dst = self._plan.ma_dst  # type: ignore[attr-defined]
        if self._blends:  # type: ignore[attr-defined]  # not the upper halves' own columns
            dst = dst[self._blends.base_pairs]  # type: ignore[attr-defined]
        return dst // max(len(self.coordinate_names), 1), dst % max(len(self.coordinate_names), 1)

    def evaluate_compact(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Like ``evaluate`` but moment arms only for spanned pairs: lengths (n, m) m, moment arms (n, n_pairs) m
        in ``moment_arm_pairs`` order (far less memory than the dense (n, m, c) array for large sets)."""
        q = np.asarray(q, dtype=float)
        q2 = q[None, :] if q.ndim == 1 else q
        if q2.ndim != 2 or q2.shape[1] != len(self.coordinate_names):
            raise InputError(f"MuscleSet.evaluate_compact: expected q of shape (n, {len(self.coordinate_names)}), "
                             f"found {q.shape}")
        if self._blends and len(q2) <= _KERNEL_POSES and self._single().combines_blends:  # type: ignore
            plan1 = self._single()  # the kernel has blended them: the set's own columns
            lpos, ppos = self._blend_columns  # type: ignore[attr-defined]
            if len(q2) == 1:
                out = plan1.outputs(q2[0])
                return (out[lpos], out[ppos]) if q.ndim == 1 else (out[lpos][None], out[ppos][None])
            out = plan1.outputs_many(q2)
            return out[:, lpos], out[:, ppos]
        lengths, pairs = self._evaluate_compact(q2)
        if self._blends:  # type: ignore[attr-defined]  # both halves of each blended muscle, then combined
            lengths, pairs = self._blends.compact(q2, lengths, pairs)  # type: ignore[attr-defined]
        return (lengths[0], pairs[0]) if q.ndim == 1 else (lengths, pairs)

    def _evaluate_compact(self, q2):
        """Lengths (n, m) and spanned-pair moment arms (n, n_pairs) of the plans' muscles at q2, fresh arrays."""
        if len(q2) == 1:
            plan1 = self._single()
            out = plan1.outputs(q2[0])
            return out[plan1.length_pos][None], out[plan1.ma_src][None]
        if len(q2) <= _KERNEL_POSES and self._single().uses_kernel:
            plan1 = self._single()
            out = plan1.outputs_many(q2)
            return out[:, plan1.length_pos], out[:, plan1.ma_src]
        plan = self._plan  # type: ignore[attr-defined]
        lengths = np.empty((len(q2), len(plan.length_pos)))
        pairs = np.empty((len(q2), len(plan.ma_src)))
        for a in range(0, len(q2), _CHUNK):
            out = plan.outputs(q2[a:a + _CHUNK])
            lengths[a:a + _CHUNK] = out[plan.length_pos].T
            pairs[a:a + _CHUNK] = out[plan.ma_src].T
        return lengths, pairs

    def _single(self) -> SinglePosePlan:
        """The one-pose evaluation plan, built on first use (it costs more to build than the batch plan)."""
        if self._single_plan is None:  # type: ignore[attr-defined]
            plan1 = SinglePosePlan(self._blends.view, self._plan.ma_dst, blends=self._blends)  # type: ignore
            object.__setattr__(self, "_blend_columns", (plan1.length_pos[:len(self.names)],  # the set's own
                                                        plan1.ma_src[self._blends.base_pairs]))  # type: ignore
            object.__setattr__(self, "_single_plan", plan1)
        return self._single_plan  # type: ignore[attr-defined]

    def lengths_and_rates(self, q: np.ndarray, qdot: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Lengths (n, m) in m and lengthening rates (n, m) in m/s: ``dl/dt = -sum_j r_j qdot_j``.

        q, qdot: (n, n_coordinates) or (n_coordinates,), ``coordinate_names`` order.
        """
        qdot = np.asarray(qdot, dtype=float)
        lengths, arms = self.evaluate(q)
        if qdot.shape != np.shape(q):
            raise InputError(f"lengths_and_rates: qdot shape {qdot.shape} differs from q shape {np.shape(q)}")
        rates = -np.einsum("...mc,...c->...m", arms, qdot)
        return lengths, rates

    # ---------------------------------------------------------------- naming, subsets, scaling
    def index(self, name: str) -> int:
        """Position of muscle ``name``; ModelError naming the muscle when it is not in the set."""
        try:
            return self._index[name]  # type: ignore[attr-defined]
        except KeyError:
            raise ModelError(f"no muscle named {name!r} (the set has {len(self.names)} muscles)") from None

    def subset(self, names: list[str] | tuple[str, ...]) -> "MuscleSet":
        """A MuscleSet with only ``names`` (in that order); coordinates reduced to those they span."""
        idx = [self.index(n) for n in names]
        used = sorted({j for i in idx for j in self.polynomials[i].spanned})
        remap = {old: new for new, old in enumerate(used)}
        polys = tuple(_remapped(self.polynomials[i], remap) for i in idx)
        return MuscleSet(
            names=tuple(self.names[i] for i in idx),
            coordinate_names=tuple(self.coordinate_names[j] for j in used),
            **{p: getattr(self, p)[idx] for p in PARAMETERS},
            polynomials=polys, coordinate_centre=self.coordinate_centre[used],
            coordinate_scale=self.coordinate_scale[used],
            fit_report={self.names[i]: dict(self.fit_report[self.names[i]]) for i in idx
                        if self.names[i] in self.fit_report},
            muscle_classes=tuple(self.muscle_classes[i] for i in idx) if self.muscle_classes else (),
            source=self.source, path_bodies=tuple(self.path_bodies[i] for i in idx) if self.path_bodies else (),
            curve_properties=tuple(self.curve_properties[i] for i in idx) if self.curve_properties else ())

    def scaled(self, length_factor: np.ndarray | float = 1.0, force_factor: float = 1.0) -> "MuscleSet":
        """Scaled copy: fibre and tendon lengths, and the length polynomial (hence moment arms), times
        ``length_factor`` (float or (n_muscles,)); max isometric forces times ``force_factor``.

        Fit errors in ``fit_report`` are scaled with the lengths.
        """
        f = np.broadcast_to(np.asarray(length_factor, dtype=float), (len(self.names),))
        if np.any(~np.isfinite(f)) or np.any(f <= 0) or not np.isfinite(force_factor) or force_factor <= 0:
            raise InputError(f"MuscleSet.scaled: factors must be finite and > 0, found length "
                             f"{np.min(f) if len(f) else 1.0}..{np.max(f) if len(f) else 1.0}, force {force_factor}")
        polys = tuple(MusclePolynomial(p.spanned, p.exponents, p.coefficients * f[i], p.blend,
                                       None if p.blend is None else p.coefficients_above * f[i])
                      for i, p in enumerate(self.polynomials))
        report = {}
        for i, n in enumerate(self.names):
            if n in self.fit_report:
                r = dict(self.fit_report[n])
                for k in ("length_rms", "length_max", "moment_arm_rms", "moment_arm_max"):
                    if k in r:
                        r[k] = r[k] * float(f[i])
                report[n] = r
        return MuscleSet(
            names=self.names, coordinate_names=self.coordinate_names,
            max_isometric_force=self.max_isometric_force * force_factor,
            optimal_fiber_length=self.optimal_fiber_length * f,
            tendon_slack_length=self.tendon_slack_length * f,
            pennation_at_optimal=self.pennation_at_optimal,
            max_contraction_velocity=self.max_contraction_velocity,
            polynomials=polys, coordinate_centre=self.coordinate_centre, coordinate_scale=self.coordinate_scale,
            fit_report=report, muscle_classes=self.muscle_classes, source=self.source, path_bodies=self.path_bodies,
            curve_properties=self.curve_properties)

    def length_factors_from_segment_scales(self, segment_scales: dict[str, float]) -> np.ndarray:
        """(n_muscles,) musculotendon length factors for ``scaled``: per muscle the path-length-weighted mean of
        the scale factors of the bodies its path lies on (``path_bodies``); bodies missing from
        ``segment_scales`` count as 1. ModelError if the set has no ``path_bodies``."""
        if len(self.names) and not self.path_bodies:
            raise ModelError("this muscle set has no path_bodies (re-import it) to scale by segment")
        out = np.ones(len(self.names))
        for i, bodies in enumerate(self.path_bodies):
            total = sum(bodies.values())
            if total > 0:
                out[i] = sum(w * float(segment_scales.get(b, 1.0)) for b, w in bodies.items()) / total
        return out

    def volume_weights(self) -> np.ndarray:
        """(n_muscles,) weights proportional to muscle volume, ``F0 * l_opt``, normalised to mean 1."""
        v = self.max_isometric_force * self.optimal_fiber_length
        return v / np.mean(v) if len(v) else v.copy()

    # ---------------------------------------------------------------- serialisation
    def to_dict(self) -> dict[str, Any]:
        """JSON-safe dict (lists, floats, strings); ``MuscleSet.from_dict`` restores it exactly."""
        muscles = []
        for i, n in enumerate(self.names):
            p = self.polynomials[i]
            entry = {
                "name": n,
                "class": self.muscle_classes[i] if self.muscle_classes else "",
                **{k: float(getattr(self, k)[i]) for k in PARAMETERS},
                "spanned": [self.coordinate_names[j] for j in p.spanned],
                "path_bodies": {b: float(w) for b, w in self.path_bodies[i].items()} if self.path_bodies else {},
                "exponents": p.exponents.astype(int).tolist(),
                "coefficients": [float(c) for c in p.coefficients],
                "fit": {k: (float(v) if isinstance(v, (float, np.floating)) else v)
                        for k, v in self.fit_report.get(n, {}).items()},
            }
            if p.blend is not None:
                entry["blend"] = {"coordinate": self.coordinate_names[p.blend[0]], "at": float(p.blend[1]),
                                  "width": float(p.blend[2]),
                                  "coefficients_above": [float(c) for c in p.coefficients_above]}
            if self.curve_properties:  # left out when unknown, so from_dict tells unknown from "none stored"
                entry["curves"] = {c: {k: float(v) for k, v in props.items()}
                                   for c, props in self.curve_properties[i].items()}
            muscles.append(entry)
        return {
            "format": "takeoff.muscles/1",
            "units": "SI (N, m, rad); max_contraction_velocity in optimal fibre lengths per second",
            "polynomial": "l = sum_k c_k prod_j ((q_j - centre_j) / scale_j) ** e_kj over the spanned coordinates",
            "source": self.source,
            "coordinates": [{"name": c, "centre": float(self.coordinate_centre[j]),
                             "scale": float(self.coordinate_scale[j])}
                            for j, c in enumerate(self.coordinate_names)],
            "muscles": muscles,
        }

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> "MuscleSet":
        """Inverse of ``to_dict``; ModelError naming the missing key on a malformed dict."""
        try:
            coords = [c["name"] for c in d["coordinates"]]
            cidx = {c: j for j, c in enumerate(coords)}
            ms = d["muscles"]
            polys = []
            for mu in ms:
                n_s = len(mu["spanned"])
                exps = np.array(mu["exponents"], dtype=np.int64).reshape(-1, n_s)
                b = mu.get("blend")
                polys.append(MusclePolynomial(tuple(cidx[c] for c in mu["spanned"]), exps,
                                              np.array(mu["coefficients"], dtype=float),
                                              None if b is None else (cidx[b["coordinate"]], float(b["at"]),
                                                                      float(b["width"])),
                                              None if b is None else np.array(b["coefficients_above"], float)))
            return cls(
                names=tuple(mu["name"] for mu in ms), coordinate_names=tuple(coords),
                **{k: np.array([mu[k] for mu in ms], dtype=float) for k in PARAMETERS},
                polynomials=tuple(polys),
                coordinate_centre=np.array([c["centre"] for c in d["coordinates"]], dtype=float),
                coordinate_scale=np.array([c["scale"] for c in d["coordinates"]], dtype=float),
                fit_report={mu["name"]: dict(mu.get("fit", {})) for mu in ms},
                muscle_classes=tuple(mu.get("class", "") for mu in ms), source=d.get("source", ""),
                path_bodies=tuple(dict(mu.get("path_bodies", {})) for mu in ms)
                if any(mu.get("path_bodies") for mu in ms) else (),
                curve_properties=tuple(mu.get("curves") or {} for mu in ms)
                if any("curves" in mu for mu in ms) else ())
        except (KeyError, TypeError, ValueError) as e:
            raise ModelError(f"malformed muscle data ({type(e).__name__}: {e}); expected the layout of "
                             f"MuscleSet.to_dict()") from None

    def __repr__(self) -> str:
        return f"MuscleSet({len(self.names)} muscles over {len(self.coordinate_names)} coordinates)"


def _remapped(p: MusclePolynomial, remap: dict[int, int]) -> MusclePolynomial:
    """p with its coordinate indices renumbered (``MuscleSet.subset``)."""
    blend = None if p.blend is None else (remap[p.blend[0]], p.blend[1], p.blend[2])
    return MusclePolynomial(tuple(remap[j] for j in p.spanned), p.exponents, p.coefficients, blend,
                            p.coefficients_above)


def handsfield_strength_factor(height_m: float, mass_kg: float, reference_height_m: float,
                               reference_mass_kg: float) -> float:
    """Max-isometric-force factor from Handsfield et al. (2014): total lower-limb muscle volume per leg
    ``V = 47.0 * h * m + 1285`` cm^3 (h in m, m in kg); returns ``V(athlete) / V(reference model)``.

    The doubling for professional athletes is applied by the caller.
    """
    for name, val in (("height_m", height_m), ("mass_kg", mass_kg), ("reference_height_m", reference_height_m),
                      ("reference_mass_kg", reference_mass_kg)):
        if not np.isfinite(val) or val <= 0:
            raise InputError(f"handsfield_strength_factor: {name} must be finite and > 0, found {val}")
    if not (0.5 < height_m < 2.6 and 0.5 < reference_height_m < 2.6):
        raise InputError(f"handsfield_strength_factor: heights are in metres, found {height_m} and "
                         f"{reference_height_m}")
    return (47.0 * height_m * mass_kg + 1285.0) / (47.0 * reference_height_m * reference_mass_kg + 1285.0)


def moment_arm_report(muscle_set: MuscleSet, poses: dict[str, np.ndarray]) -> list[dict]:
    """Per pose, each muscle's musculotendon length (m) and moment arm (m) about every coordinate it spans.

    poses: coordinate name -> (n,) values (rad / m); every coordinate in ``muscle_set.coordinate_names`` must be
    present (extra columns are ignored). Returns ``[{"muscles": {name: {"length": l, "moment_arms":
    {coordinate: r}}}}]``, one dict per pose.
    """
    missing = [c for c in muscle_set.coordinate_names if c not in poses]
    if missing:
        raise InputError(f"poses lack coordinates the muscles span: {', '.join(missing)}")
    cols = [np.atleast_1d(np.asarray(poses[c], dtype=float)) for c in muscle_set.coordinate_names]
    n = len(cols[0]) if cols else len(np.atleast_1d(next(iter(poses.values()), [])))
    if any(len(col) != n for col in cols):
        raise InputError("poses: coordinate columns have different lengths")
    q = np.stack(cols, axis=1) if cols else np.zeros((n, 0))
    if not np.all(np.isfinite(q)):
        raise InputError("poses: coordinate values must be finite (found NaN or inf)")
    lengths, arms = muscle_set.evaluate(q)
    span = [[(muscle_set.coordinate_names[j], j) for j in p.spanned] for p in muscle_set.polynomials]
    out = []
    for k in range(n):
        out.append({"muscles": {
            name: {"length": float(lengths[k, i]),
                   "moment_arms": {cn: float(arms[k, i, j]) for cn, j in span[i]}}
            for i, name in enumerate(muscle_set.names)}})
    return out
