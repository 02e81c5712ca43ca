"""The muscles of a takeoff model as OpenSim 4.5+ muscles on a ``FunctionBasedPath`` (for ``osim_export``).

takeoff keeps each muscle's musculotendon length as a polynomial of the coordinates it spans, in normalised
coordinates x = (q - centre) / scale (``takeoff.model.muscles.MusclePolynomial``). OpenSim's
``FunctionBasedPath`` takes the length as any function of coordinates and its moment arms as -dl/dq of it, so a
``MultivariatePolynomialFunction`` of q carries the same path: the polynomial re-expanded in q (binomial
expansion of every (q - c)^e / s^e), with its coefficients in OpenSim's term order. Lengths and moment arms are
then OpenSim's to round-off (``tests/opensim_inprocess/test_osim_export_opensim.py``). A path blended between
two polynomials (``muscle_blend``: paths that turn fast, a tanh switch) is no polynomial: it is written as an
``ExpressionBasedFunction`` of the same polynomials and switch, exact too, its derivatives Lepton's.

Parameters: max isometric force (as the model carries it: scaled and doubled for the athlete), optimal fibre
length, tendon slack length, pennation at optimal, max contraction velocity, and for DeGrooteFregly2016 muscles the
model's active force width scale and passive fibre strain; tendons rigid (``ignore_tendon_compliance``), as
takeoff's static optimisation. Other muscle classes are written as DeGrooteFregly2016Muscle with the same
parameters (the curves of OpenSim's defaults).
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from math import comb

import numpy as np

def opensim_term_exponents(dimension: int, order: int) -> np.ndarray:
    """(n_terms, dimension) int: the exponents of OpenSim's MultivariatePolynomialFunction terms in its coefficient
    order (nested ascending powers, the first coordinate outermost: 1, z, z^2, y, y z, y^2, x, ... for 3-D order 2);
    n_terms = C(dimension + order, dimension)."""
    out: list[tuple[int, ...]] = []

    def rec(prefix: tuple[int, ...], left: int) -> None:
        if len(prefix) == dimension:
            out.append(prefix)
            return
        for e in range(left + 1):
            rec(prefix + (e,), left - e)

    rec((), order)
    assert len(out) == comb(dimension + order, dimension)
    return np.array(out, dtype=np.int64).reshape(-1, dimension)


@lru_cache(maxsize=4096)
def _expansion(exponents: bytes, n_spanned: int, centre: bytes, scale: bytes, order: int) -> np.ndarray:
    """(n_opensim_terms, n_terms): the linear map from a polynomial's coefficients in x = (q - centre) / scale
    (``exponents`` (n_terms, n_spanned) int64 bytes) to OpenSim's coefficients in q. Cached: a scaled model
    scales the coefficients only, so every jump's model shares its muscles' maps."""
    e = np.frombuffer(exponents, dtype=np.int64).reshape(-1, n_spanned)
    a, s = np.frombuffer(centre), np.frombuffer(scale)
    rows = {tuple(int(v) for v in t): r for r, t in enumerate(opensim_term_exponents(n_spanned, order))}
    M = np.zeros((len(rows), len(e)))
    for k, ek in enumerate(e):
        terms = {(): 1.0}
        for j, ej in enumerate(int(v) for v in ek):
            # ((q - a) / s)^ej = sum_i C(ej, i) q^i (-a)^(ej - i) / s^ej
            factors = [comb(ej, i) * (-a[j]) ** (ej - i) / s[j] ** ej for i in range(ej + 1)]
            terms = {t + (i,): v * f for t, v in terms.items() for i, f in enumerate(factors)}
        for t, v in terms.items():
            M[rows[t], k] += v
    return M


@dataclass
class PathFunction:
    """One muscle's length as OpenSim writes it, a function of ``coordinates`` (names, in argument order; q in
    rad / m). A plain path: ``order`` and ``coefficients`` (C(d + order, d),) of a MultivariatePolynomialFunction in
    OpenSim's term order. A blended path (1 - s) P + s P_above, s = (1 + tanh((q_j - at) / width)) / 2: the same
    for P and ``coefficients_above`` for P_above, with ``blend`` = (argument index j, at, width); OpenSim gets it as
    an ExpressionBasedFunction (``expression``), exact, with Lepton's symbolic derivatives for the moment arms."""

    coordinates: tuple[str, ...]
    order: int
    coefficients: np.ndarray
    blend: tuple[int, float, float] | None = None
    coefficients_above: np.ndarray | None = None

    def evaluate(self, q_spanned: np.ndarray) -> np.ndarray:
        """(n,) m: the length at (n, d) values of ``coordinates``."""
        from takeoff.model.muscle_fit import design_matrices

        q_spanned = np.asarray(q_spanned, dtype=float)
        A = design_matrices(q_spanned, opensim_term_exponents(len(self.coordinates), self.order))[0]
        if self.blend is None:
            return A @ self.coefficients
        j, at, width = self.blend
        s = 0.5 * (1.0 + np.tanh((q_spanned[:, j] - at) / width))
        return (1.0 - s) * (A @ self.coefficients) + s * (A @ self.coefficients_above)

    def expression(self) -> tuple[str, list[str]]:
        """(Lepton expression, its variable names x0, x1, ...) of the length, for ExpressionBasedFunction."""
        names = [f"x{k}" for k in range(len(self.coordinates))]
        terms = opensim_term_exponents(len(names), self.order)

        def poly(coef) -> str:
            parts = []
            for e, c in zip(terms, coef):
                if c == 0:
                    continue
                factors = [repr(float(c))] + [names[k] if v == 1 else f"{names[k]}^{int(v)}"
                                              for k, v in enumerate(e) if v]
                parts.append("*".join(factors))
            return "(" + (" + ".join(parts) if parts else "0") + ")"

        if self.blend is None:
            return poly(self.coefficients), names
        j, at, width = self.blend
        s = f"(0.5*(1 + tanh(({names[j]} - {float(at)!r})/{float(width)!r})))"
        return f"(1 - {s})*{poly(self.coefficients)} + {s}*{poly(self.coefficients_above)}", names


def path_function(muscles, i: int) -> PathFunction:
    """The OpenSim length function of muscle ``i`` of a ``MuscleSet`` (exact: module doc)."""
    p = muscles.polynomials[i]
    idx = list(p.spanned)
    names = tuple(muscles.coordinate_names[j] for j in idx)
    centre = np.asarray(muscles.coordinate_centre, dtype=float)[idx]
    scale = np.asarray(muscles.coordinate_scale, dtype=float)[idx]
    degree = int(p.exponents.sum(axis=1).max()) if len(p.exponents) else 0
    exps = np.ascontiguousarray(p.exponents, dtype=np.int64)
    M = _expansion(exps.tobytes(), len(idx), centre.tobytes(), scale.tobytes(), degree)
    coef = M @ np.asarray(p.coefficients, dtype=float)
    if p.blend is None:
        return PathFunction(names, degree, coef)
    j = idx.index(p.blend[0])
    return PathFunction(names, degree, coef, (j, float(p.blend[1]), float(p.blend[2])),
                        M @ np.asarray(p.coefficients_above, dtype=float))


def write_force_set(x, muscles, coordinate_paths: dict[str, str]) -> list[PathFunction]:
    """Write the ``ForceSet`` of ``muscles`` into the XML writer ``x`` (osim_export's); ``coordinate_paths``:
    coordinate name -> its OpenSim path (``/jointset/<joint>/<coordinate>``). Returns the path functions."""
    from takeoff.model.osim_export import _f

    funcs = []
    x.open("ForceSet", "forceset")
    x.open("objects")
    for i, name in enumerate(muscles.names):
        fn = path_function(muscles, i)
        funcs.append(fn)
        curves = (muscles.curve_properties[i] if muscles.curve_properties else {}) or {}
        degroote = curves.get("DeGrooteFregly2016Muscle", {})
        x.open("DeGrooteFregly2016Muscle", name)
        x.open("FunctionBasedPath", "path")
        x.leaf("coordinate_paths", " ".join(coordinate_paths[c] for c in fn.coordinates))
        x.open("length_function")
        if fn.blend is None:
            x.open("MultivariatePolynomialFunction")
            x.leaf("coefficients", " ".join("0" if c == 0 else repr(float(c)) for c in fn.coefficients))
            x.leaf("dimension", str(len(fn.coordinates)))
            x.leaf("order", str(fn.order))
            x.close("MultivariatePolynomialFunction")
        else:
            expression, variables = fn.expression()
            x.open("ExpressionBasedFunction")
            x.leaf("expression", expression)
            x.leaf("variables", " ".join(variables))
            x.close("ExpressionBasedFunction")
        x.close("length_function")
        x.close("FunctionBasedPath")
        x.leaf("max_isometric_force", _f(muscles.max_isometric_force[i]))
        x.leaf("optimal_fiber_length", _f(muscles.optimal_fiber_length[i]))
        x.leaf("tendon_slack_length", _f(muscles.tendon_slack_length[i]))
        x.leaf("pennation_angle_at_optimal", _f(muscles.pennation_at_optimal[i]))
        x.leaf("max_contraction_velocity", _f(muscles.max_contraction_velocity[i]))
        x.leaf("ignore_tendon_compliance", "true")
        for prop in ("active_force_width_scale", "passive_fiber_strain_at_one_norm_force"):
            if prop in degroote:
                x.leaf(prop, _f(degroote[prop]))
        x.close("DeGrooteFregly2016Muscle")
    x.close("objects")
    x.close("ForceSet")
    return funcs
