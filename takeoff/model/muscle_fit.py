"""Polynomial fits of musculotendon length over the coordinates a muscle spans (NumPy only).

The approach of OpenCap / De Groote et al. (2016): each muscle's musculotendon length ``l(q)`` is a polynomial
of total degree ``d`` in the (normalised) coordinates it spans, fitted by least squares to path lengths that
OpenSim computes, together with their derivatives (``dl/dq = -moment arm``) at the same poses. The moment arm
is then the analytic derivative ``r = -dl/dq`` of the fitted polynomial, so lengths and moment arms are
consistent and smooth for gradient-based optimisation.

Coordinates are normalised per coordinate, ``x = (q - centre) / scale`` (centre and half-width of the
sampled range), so the monomials stay of order one and the fit is well conditioned up to degree ~8.

This module knows nothing of OpenSim: it takes sampled arrays and returns exponents and coefficients.
"""
from __future__ import annotations

from dataclasses import dataclass
from itertools import combinations_with_replacement

import numpy as np


def monomial_exponents(n_vars: int, degree: int) -> np.ndarray:
    """All exponent vectors of total degree <= ``degree`` in ``n_vars`` variables, shape (n_terms, n_vars) int.

    Ordered by total degree, then lexicographically; the first row is the constant term. The set is closed
    under lowering any exponent, so the derivative of every monomial is a multiple of another in the set.
    """
    rows = [np.zeros(n_vars, dtype=np.int64)]
    for d in range(1, degree + 1):
        for combo in combinations_with_replacement(range(n_vars), d):
            e = np.zeros(n_vars, dtype=np.int64)
            for v in combo:
                e[v] += 1
            rows.append(e)
    return np.array(rows, dtype=np.int64).reshape(-1, n_vars)


def n_monomials(n_vars: int, degree: int) -> int:
    """Number of monomials of total degree <= ``degree`` in ``n_vars`` variables: C(n + d, d)."""
    from math import comb

    return comb(n_vars + degree, degree)


def design_matrices(x: np.ndarray, exponents: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Monomial values and their derivatives at the points ``x``.

    x: (n, n_vars) normalised coordinates; exponents: (n_terms, n_vars).
    Returns ``values`` (n, n_terms) and ``derivatives`` (n_vars, n, n_terms) with
    ``derivatives[j] = d values / d x_j``.
    """
    x = np.atleast_2d(np.asarray(x, dtype=float))
    n, n_vars = x.shape
    max_p = int(exponents.max(initial=0))
    powers = np.ones((n_vars, max_p + 2, n))  # powers[j, p] = x_j ** p, p = 0..max_p (+1 spare, unused)
    for p in range(1, max_p + 1):
        powers[:, p] = powers[:, p - 1] * x.T
    cols = np.arange(n_vars)
    factors = powers[cols[None, :], exponents, :]  # (n_terms, n_vars, n)
    values = np.prod(factors, axis=1).T  # (n, n_terms)
    derivatives = np.empty((n_vars, n, exponents.shape[0]))
    for j in range(n_vars):
        e = exponents[:, j]
        lowered = exponents.copy()
        lowered[:, j] = np.maximum(e - 1, 0)
        f = powers[cols[None, :], lowered, :]
        derivatives[j] = (np.prod(f, axis=1) * e[:, None]).T
    return values, derivatives


@dataclass(frozen=True)
class PolynomialFit:
    """Result for one muscle: exponents (n_terms, n_vars), coefficients (n_terms,) in metres, and errors.

    Errors (metres) are on held-out poses where OpenSim's path is smooth (``length_rms``, ``length_max``,
    ``moment_arm_rms``, ``moment_arm_max``; moment-arm figures over all spanned coordinates), and on all held-out
    poses (``length_rms_all``, ``moment_arm_rms_all``). ``nonsmooth_fraction``: share of held-out poses whose
    OpenSim length or central-difference moment arm departs from the fit by more than the outlier threshold
    (path-wrapping jumps: OpenSim's length itself jumps there); such poses are left out of the fit.
    """

    degree: int
    exponents: np.ndarray
    coefficients: np.ndarray
    length_rms: float
    length_max: float
    moment_arm_rms: float
    moment_arm_max: float
    length_rms_all: float
    moment_arm_rms_all: float
    nonsmooth_fraction: float
    moment_arm_weight: float
    n_train: int
    n_test: int
    blend: tuple[int, float, float] | None = None  # (j, at, width) in x: coefficients = [below (T,), above (T,)]


OUTLIER_FLOOR = 3e-3  # m: a pose is an outlier only if it departs from the fit by more than this ...
OUTLIER_SIGMAS = 8.0  # ... and by more than this many robust standard deviations of the residuals


def _pose_residuals(vals, ders, coef, lengths, moment_arms, scale):
    """(n, m) per-pose residual: max of |length error| and |moment-arm errors| (m); plus the parts."""
    len_err = vals @ coef - lengths
    ma_err = np.stack([-(ders[j] @ coef) / scale[j] - moment_arms[:, :, j] for j in range(len(scale))], axis=-1) \
        if len(scale) else np.zeros(lengths.shape + (0,))
    r = np.abs(len_err)
    if ma_err.shape[-1]:
        r = np.maximum(r, np.abs(ma_err).max(axis=-1))
    return r, len_err, ma_err


def _threshold(r: np.ndarray) -> np.ndarray:
    """Outlier threshold per column of pose residuals r (n, m)."""
    sigma = 1.4826 * np.nanmedian(r, axis=0)  # r >= 0: median |N(0, s)| = 0.674 s; NaN: rows not used
    return np.maximum(OUTLIER_SIGMAS * sigma, OUTLIER_FLOOR)


def _solve(a_blocks: list[np.ndarray], b_blocks: list[np.ndarray], rows: np.ndarray | None = None) -> np.ndarray:
    """Least squares over the stacked blocks. rows: (n,) bool, the samples used; or (n_blocks, n) float, a weight
    per block and sample (residuals scaled by its square root, 0 leaves the row out)."""
    if rows is not None and rows.dtype != bool:
        keep = [r > 0 for r in rows]
        a = np.vstack([blk[k] * np.sqrt(r[k])[:, None] for blk, r, k in zip(a_blocks, rows, keep)])
        b = np.vstack([blk[k] * np.sqrt(r[k])[:, None] for blk, r, k in zip(b_blocks, rows, keep)])
    else:
        a = np.vstack([blk if rows is None else blk[rows] for blk in a_blocks])
        b = np.vstack([blk if rows is None else blk[rows] for blk in b_blocks])
    col_norm = np.linalg.norm(a, axis=0)
    col_norm[col_norm == 0] = 1.0
    coef, *_ = np.linalg.lstsq(a / col_norm, b, rcond=None)
    return coef / col_norm[:, None]


LENGTH_TARGET = 1e-3  # m: degree (and weight) selection minimises max(length_rms / 1 mm, moment_arm_rms / 2 mm)
MOMENT_ARM_TARGET = 2e-3
OFF_BRANCH_WEIGHT = 0.05  # weight of lengths outside ``valid``: keeps the fit bounded where OpenSim's path jumped
SUFFICIENT = 0.2  # score at which the lowest such degree is kept (0.2 mm length, 0.4 mm moment-arm RMS held out)


def fit_group(x: np.ndarray, lengths: np.ndarray, moment_arms: np.ndarray, scale: np.ndarray,
              degrees=(2, 3, 4, 5, 6, 7), moment_arm_weight: float | tuple = 1.0, test_fraction: float = 0.2,
              seed: int = 0, min_rows_per_term: float = 3.0, max_terms: int = 500,
              inconsistent: np.ndarray | None = None, sufficient: float | None = SUFFICIENT,
              valid: np.ndarray | None = None,
              off_branch_weight: float | np.ndarray = OFF_BRANCH_WEIGHT,
              off_branch_moment_arm_weight: float | np.ndarray = 0.0,
              screened: np.ndarray | None = None, blend_degrees=()) -> list[PolynomialFit]:
    """Fit polynomials for muscles that span the same coordinates (so share one design matrix).

    x: (n, v) normalised coordinates; lengths: (n, m) musculotendon lengths (m); moment_arms: (n, m, v) moment
    arms ``-dl/dq`` (m) at the same poses; scale: (v,) with ``q = centre + scale * x``.
    Least squares on lengths and moment arms (weight ``moment_arm_weight``, both in metres; a tuple of weights
    is tried too, useful where OpenSim's moment arms are not the derivative of its lengths). Poses where
    OpenSim's path is not smooth (residual above ``max(8 robust sigmas, 3 mm)``) are trimmed iteratively.
    For each muscle the degree (and weight) with the lowest held-out ``max(length_rms / 1 mm, moment_arm_rms /
    2 mm)`` over smooth poses is kept; a higher degree must improve it by more than 3 %, and none is tried once
    a degree scores ``sufficient`` or better (None: always the best; the default 0.2 means 0.2 mm length and
    0.4 mm moment-arm RMS: higher degrees would only cost evaluation time). Degrees with more
    terms than the training rows / ``min_rows_per_term``, or more than ``max_terms`` terms, are skipped.
    Returns one PolynomialFit per muscle.
    inconsistent: (m,) bool, muscles whose moment-arm samples are not the derivative of their lengths (OpenSim's
    computeMomentArm over two wrap objects): their residuals are a compromise, not a discontinuity, so for them
    the untrimmed fit is a candidate too and every candidate is scored on all held-out poses except gross
    failures (length error > 20 mm).
    valid: (n, m) bool, the samples each muscle may be fitted and scored on (e.g. ``path_branches.default_branch``:
    one branch of a path that OpenSim switches between); the others count as not smooth in the report and enter
    the fit with their lengths only, weighted ``off_branch_weight`` (residuals x its square root), which keeps the
    polynomial near OpenSim's lengths there instead of extrapolating freely (0: left out; an (n, m) array: a
    weight per sample and muscle); ``off_branch_moment_arm_weight`` the same for their moment arms (default 0).
    screened: (m,) bool, muscles whose ``valid`` samples are already known to lie on OpenSim's smooth path (the
    import's walk from the default pose): they are scored on every valid held-out pose (none is taken for a path
    failure), and the fit before trimming competes with the trimmed one. Trimming drops exactly the poses where
    a smooth path turns fastest (the psoas flexion moment arm turning from +50 to -50 mm within 0.3 rad of hip
    flexion), but also failures the walk cannot see (the obliques' coupled lumbar paths): the held-out error
    over every valid pose decides.
    blend_degrees: degrees at which blended fits are searched after the plain ones (``_search_blends``), for
    the muscles that still miss the targets: two polynomials joined by a logistic
    weight across one coordinate (``blended_design``, ``muscle_blend``); one is kept like a degree, where its
    held-out score beats the best fit so far by more than 3 %.
    """
    x = np.asarray(x, float)
    lengths = np.asarray(lengths, float)
    moment_arms = np.asarray(moment_arms, float)
    n, v = x.shape
    m = lengths.shape[1]
    rng = np.random.default_rng(seed)
    order = rng.permutation(n)
    n_test = max(1, int(round(test_fraction * n)))
    test, train = order[:n_test], order[n_test:]
    scale = np.asarray(scale, float)
    best: list[PolynomialFit | None] = [None] * m
    best_score = np.full(m, np.inf)
    n_rows = len(train) * (1 + v)
    weights = tuple(np.atleast_1d(moment_arm_weight).tolist())
    valid = np.ones((n, m), bool) if valid is None else np.asarray(valid, bool)
    off_branch_weight = np.stack([np.broadcast_to(np.asarray(w, float), (n, m))
                                  for w in (off_branch_weight, off_branch_moment_arm_weight)])  # (2, n, m)
    screened = np.zeros(m, bool) if screened is None else np.asarray(screened, bool)
    inconsistent = np.zeros(m, bool) if inconsistent is None else np.asarray(inconsistent, bool)
    sufficient = -np.inf if sufficient is None else sufficient
    for degree in degrees:
        exps = monomial_exponents(v, degree)
        if exps.shape[0] * min_rows_per_term > n_rows or exps.shape[0] > max_terms:
            break
        vals, ders = design_matrices(x, exps)
        for w in weights:
            _fit_degree(x, lengths, moment_arms, scale, train, test, exps, vals, ders, w, best, best_score,
                        inconsistent, sufficient, valid, off_branch_weight, screened)
        if np.all(best_score <= sufficient):
            break  # every muscle settled: higher degrees would not be kept
    if blend_degrees:
        _search_blends(x, lengths, moment_arms, scale, train, test, weights, best, best_score, n_rows,
                       min_rows_per_term, max_terms, inconsistent, sufficient, valid, off_branch_weight, screened,
                       blend_degrees)
    if any(b is None for b in best):
        raise ValueError(f"too few samples ({n}) to fit even degree {degrees[0]} in {v} coordinates")
    return best  # type: ignore[return-value]


GROSS = 0.02  # m: length errors above this are path failures, left out when scoring inconsistent muscles
BLEND_AT = (-0.6, -0.3, 0.0, 0.3, 0.6)  # x: blend centres of the coarse search (each coordinate, width 0.1) ...
BLEND_REFINE = ((-0.15, 0.0, 0.15), (0.05, 0.1, 0.2))  # ... then around the best: centre shifts, widths (in x)


def _search_blends(x, lengths, moment_arms, scale, train, test, weights, best, best_score, n_rows, min_rows_per_term,
                   max_terms, inconsistent, sufficient, valid, off_branch_weight, screened, blend_degrees):
    """Blended fits for the muscles that still score over 1 (miss 1 mm / 2 mm held out): at the first
    blend degree a coarse search (every coordinate, centres ``BLEND_AT``, width 0.1), then around each muscle's
    best blend (``BLEND_REFINE``, for the muscles holding it); at the further degrees each muscle's best blend.
    Updates best / best_score."""
    m, v = lengths.shape[1], x.shape[1]
    for step, degree in enumerate(blend_degrees):
        exps = monomial_exponents(v, degree)
        if 2 * exps.shape[0] * min_rows_per_term > n_rows or 2 * exps.shape[0] > max_terms:
            break
        vals, ders = design_matrices(x, exps)
        tried: set = set()

        def run(candidates, muscles):
            for blend in candidates:
                blend = (int(blend[0]), round(float(blend[1]), 6), round(float(blend[2]), 6))
                only = muscles & (best_score > 1.0)
                if (blend, tuple(np.flatnonzero(only))) in tried or not only.any():
                    continue
                tried.add((blend, tuple(np.flatnonzero(only))))
                bvals, bders = blended_design(x, vals, ders, blend)
                for w in weights:
                    _fit_degree(x, lengths, moment_arms, scale, train, test, exps, bvals, bders, w, best,
                                best_score, inconsistent, sufficient, valid, off_branch_weight, screened,
                                blend=blend, only=only)

        def by_best_blend():  # each muscle's best blend so far -> the muscles holding it
            out: dict = {}
            for k in range(m):
                if best[k] is not None and best[k].blend:
                    out.setdefault(best[k].blend, np.zeros(m, bool))[k] = True
            return out

        if step == 0:
            run([(j, at, 0.1) for j in range(v) for at in BLEND_AT], np.ones(m, bool))
            for (j, at, _), muscles in by_best_blend().items():  # around each muscle's own best
                run([(j, at + d, w) for d in BLEND_REFINE[0] for w in BLEND_REFINE[1]], muscles)
        else:
            for blend, muscles in by_best_blend().items():
                run([blend], muscles)


def blended_design(x: np.ndarray, vals: np.ndarray, ders: np.ndarray, blend) -> tuple[np.ndarray, np.ndarray]:
    """Design matrices of a blended path: values (n, 2T) = [(1 - s) V, s V] and derivatives (v, n, 2T) with
    s = (1 + tanh((x_j - at) / width)) / 2, from the plain ones V (n, T), D (v, n, T); blend = (j, at, width)."""
    j, at, width = int(blend[0]), float(blend[1]), float(blend[2])
    t = np.tanh((x[:, j] - at) / width)
    s, ds = 0.5 * (1.0 + t), 0.5 * (1.0 - t * t) / width
    bvals = np.hstack([(1.0 - s)[:, None] * vals, s[:, None] * vals])
    bders = np.concatenate([(1.0 - s)[None, :, None] * ders, s[None, :, None] * ders], axis=2)
    bders[j] += np.hstack([-ds[:, None] * vals, ds[:, None] * vals])
    return bvals, bders


def _fit_degree(x, lengths, moment_arms, scale, train, test, exps, vals, ders, moment_arm_weight, best, best_score,
                inconsistent, sufficient, valid, off_branch_weight, screened, blend=None, only=None):
    """Fit one degree and weight for all muscles of a group; keep it per muscle where it scores best (only:
    (m,) bool, the muscles it may be kept for; blend: the fit is a blended one, vals / ders its design)."""
    if only is not None and not np.any(only):
        return
    v = x.shape[1]
    degree = int(exps.sum(axis=1).max(initial=0))
    # rows: lengths, then per coordinate dl/dx_j weighted by w / scale_j (residuals in metres)
    a_blocks = [vals[train]] + [(moment_arm_weight / scale[j]) * ders[j][train] for j in range(v)]
    b_blocks = [lengths[train]] + [-moment_arm_weight * moment_arms[train, :, j] for j in range(v)]
    coef = _solve(a_blocks, b_blocks)  # (n_terms, m)
    vt = valid[train]
    partial = ~vt.all(axis=0)
    off = np.where(vt, 0.0, off_branch_weight[:, train])  # (2, n_train, m): lengths, moment arms

    def rows(keep, k):  # weights: 1 where kept, 0 for trimmed outliers; off the branch, off_branch_weight for
        # lengths and off_branch_moment_arm_weight for moment arms (central differences may straddle the jump)
        if not off[:, :, k].any():
            return keep
        w = np.tile(keep.astype(float), (len(a_blocks), 1))
        w[0] += off[0, :, k]
        w[1:] += off[1, :, k]
        return w

    active = np.ones(lengths.shape[1], bool) if only is None else only
    for k in np.flatnonzero(partial & active):  # muscles fitted on part of the samples only
        coef[:, k] = _solve(a_blocks, [blk[:, k:k + 1] for blk in b_blocks], rows(vt[:, k], k))[:, 0]
    untrimmed = inconsistent | screened  # the fit before trimming is a candidate too, scored on all valid poses
    if only is not None:
        untrimmed = untrimmed & only
    if untrimmed.any():
        _keep_best(degree, exps, coef.copy(), vals, ders, lengths, moment_arms, scale, test, None,
                   moment_arm_weight, len(train), best, best_score, inconsistent, sufficient, valid,
                   only=untrimmed, blend=blend)
    r, _, _ = _pose_residuals(vals[train], ders[:, train], coef, lengths[train], moment_arms[train], scale)
    r = np.where(vt, r, np.nan)  # NaN: never kept, never counted in the threshold
    thr = _threshold(r)
    for k in np.nonzero((np.any(r > thr, axis=0) | partial) & active)[0]:  # robust refit, muscle by muscle
        ck = coef[:, k:k + 1]
        for _ in range(5):
            keep = r[:, k] <= thr[k]
            ck = _solve(a_blocks, [blk[:, k:k + 1] for blk in b_blocks], rows(keep, k))
            rk, _, _ = _pose_residuals(vals[train], ders[:, train], ck, lengths[train][:, k:k + 1],
                                       moment_arms[train][:, k:k + 1], scale)
            rk[~vt[:, k], 0] = np.nan
            thr_k = _threshold(rk[keep])[0]
            if np.array_equal(rk[:, 0] <= thr_k, keep):
                break
            r[:, k], thr[k] = rk[:, 0], thr_k
        coef[:, k] = ck[:, 0]
    _keep_best(degree, exps, coef, vals, ders, lengths, moment_arms, scale, test, np.where(screened, np.inf, thr),
               moment_arm_weight, len(train), best, best_score, inconsistent, sufficient, valid, only=only,
               blend=blend)


def _keep_best(degree, exps, coef, vals, ders, lengths, moment_arms, scale, test, thr, moment_arm_weight, n_train,
               best, best_score, inconsistent, sufficient, valid, only=None, blend=None):
    """Score ``coef`` on the held-out poses; store it for the muscles where it beats their best so far, unless a
    lower degree already scored ``sufficient``."""
    v, m = len(scale), lengths.shape[1]
    rt, len_err, ma_err = _pose_residuals(vals[test], ders[:, test], coef, lengths[test], moment_arms[test],
                                          scale)
    smooth = (rt <= (thr if thr is not None else np.inf)) & valid[test]  # (n_test, m)
    for k in range(m):
        if only is not None and not only[k]:
            continue
        if inconsistent[k]:
            ok = (np.abs(len_err[:, k]) <= GROSS) & valid[test, k]
            ok = ok if ok.any() else np.ones(len(test), bool)
            gross = 1.0 - float(np.mean(ok))
            score = max(np.sqrt(np.mean(len_err[ok, k] ** 2)) / LENGTH_TARGET,
                        (np.sqrt(np.mean(ma_err[ok, k] ** 2)) if v else 0.0) / MOMENT_ARM_TARGET) + gross
        s = smooth[:, k] if smooth[:, k].any() else np.ones(len(test), bool)
        le, me = len_err[s, k], ma_err[s, k]
        len_rms = float(np.sqrt(np.mean(le ** 2)))
        ma_rms = float(np.sqrt(np.mean(me ** 2))) if v else 0.0
        frac = 1.0 - float(np.mean(smooth[:, k]))
        if not inconsistent[k]:
            score = max(len_rms / LENGTH_TARGET, ma_rms / MOMENT_ARM_TARGET) + frac
        settled = best[k] is not None and best[k].degree < degree and best_score[k] <= sufficient
        if score < 0.97 * best_score[k] and not settled:
            best_score[k] = score
            best[k] = PolynomialFit(
                degree=degree, exponents=exps, coefficients=coef[:, k].copy(),
                length_rms=len_rms, length_max=float(np.max(np.abs(le))),
                moment_arm_rms=ma_rms, moment_arm_max=float(np.max(np.abs(me))) if v else 0.0,
                length_rms_all=float(np.sqrt(np.mean(len_err[:, k] ** 2))),
                moment_arm_rms_all=float(np.sqrt(np.mean(ma_err[:, k] ** 2))) if v else 0.0,
                nonsmooth_fraction=frac, moment_arm_weight=float(moment_arm_weight), n_train=n_train,
                n_test=len(test), blend=blend)
