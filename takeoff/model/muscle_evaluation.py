"""Evaluation plans behind ``MuscleSet.evaluate``: all musculotendon lengths and moment arms of a muscle set.

Both plans give the same numbers (to round-off) in different orders of work:

- ``BatchPlan`` (many poses per call): the coefficients of every length and moment-arm polynomial in one
  matrix per group of muscles, multiplied with the monomials of a chunk of poses (one large GEMM per group).
- ``SinglePosePlan`` (one pose per call, where NumPy's per-call overhead and reading the coefficients dominate):
  only the length coefficients are stored; the moment arms come from the same matrix product applied to the
  monomials' derivatives, and groups of equal shape (left and right) share one batched product.

NumPy only.
"""
from __future__ import annotations

import numpy as np

from takeoff.model.muscle_fit import monomial_exponents


def span_groups(ms) -> dict[tuple[int, ...], list[int]]:
    """Muscles grouped by the coordinates they span: span (coordinate indices) -> muscle indices, in order."""
    groups: dict[tuple[int, ...], list[int]] = {}
    for i, p in enumerate(ms.polynomials):
        groups.setdefault(tuple(p.spanned), []).append(i)
    return groups


def _degree(ms, members) -> int:
    return max(int(ms.polynomials[i].exponents.sum(axis=1).max(initial=0)) for i in members)


class BatchPlan:
    """Index and coefficient matrices for many poses per call (``MuscleSet.evaluate`` with n > 1).

    Muscles spanning the same coordinates form a group sharing the monomials of the group's highest degree.
    The monomials of all groups sit in one array (n_monomials, n_poses), group after group, and are built level
    by level (degree d = a degree d-1 monomial times one coordinate): one multiply per degree for all groups.
    Each group's lengths and moment arms are then one matrix product ``W_group @ monomials[group rows]`` (W holds
    the coefficients and, for the moment arms, those of ``-dl/dq`` re-expressed on the same monomials).
    """

    def __init__(self, ms):
        m, c = len(ms.names), len(ms.coordinate_names)
        self.m, self.c = m, c
        self.centre = ms.coordinate_centre.copy()
        self.inv_scale = 1.0 / ms.coordinate_scale
        groups = span_groups(ms)
        self.blocks = []  # (row0, row1, out0, out1, W (n_out_g, n_terms_g))
        levels: dict[int, tuple[list[int], list[int], list[int]]] = {}  # degree -> (rows, parents, coordinate)
        length_pos = np.zeros(m, dtype=np.int64)
        ma_src, ma_dst = [], []
        k0 = out0 = 0
        for span, members in groups.items():
            v = len(span)
            deg = _degree(ms, members)
            exps = monomial_exponents(v, deg)
            row = {tuple(e): r for r, e in enumerate(exps.tolist())}
            for r, e in enumerate(exps.tolist()):
                if r == 0:
                    levels.setdefault(0, ([], [], []))[0].append(k0)
                    continue
                j = max(jj for jj in range(v) if e[jj] > 0)
                parent = list(e)
                parent[j] -= 1
                lv = levels.setdefault(sum(e), ([], [], []))
                lv[0].append(k0 + r)
                lv[1].append(k0 + row[tuple(parent)])
                lv[2].append(span[j])
            n_out = len(members) * (1 + v)
            W = np.zeros((n_out, len(exps)))
            for a, i in enumerate(members):
                p = ms.polynomials[i]
                for e, coef in zip(p.exponents.tolist(), p.coefficients):
                    W[a, row[tuple(e)]] += coef
                    for j in range(v):
                        if e[j] > 0:
                            low = list(e)
                            low[j] -= 1
                            W[len(members) + a * v + j, row[tuple(low)]] -= coef * e[j] * self.inv_scale[span[j]]
                length_pos[i] = out0 + a
                for j in range(v):
                    ma_src.append(out0 + len(members) + a * v + j)
                    ma_dst.append(i * c + span[j])
            self.blocks.append((k0, k0 + len(exps), out0, out0 + n_out, np.ascontiguousarray(W)))
            k0 += len(exps)
            out0 += n_out
        self.n_monomials, self.n_out = k0, out0
        self.constant_rows = np.array(levels.pop(0, ([], [], []))[0], dtype=np.int64)
        self.levels = [tuple(np.array(a, dtype=np.int64) for a in levels[d]) for d in sorted(levels)]
        self.length_pos = length_pos
        self.ma_src = np.array(ma_src, dtype=np.int64)
        self.ma_dst = np.array(ma_dst, dtype=np.int64)

    def outputs(self, q: np.ndarray) -> np.ndarray:
        """(n_out, n) stacked group outputs: lengths and spanned-pair moment arms (see length_pos / ma_src)."""
        n = q.shape[0]
        xt = ((q - self.centre) * self.inv_scale).T  # (c, n)
        mono = np.empty((self.n_monomials, n))
        mono[self.constant_rows] = 1.0
        for rows, parents, coords in self.levels:
            mono[rows] = mono[parents] * xt[coords]
        out = np.empty((self.n_out, n))
        for k0, k1, o0, o1, W in self.blocks:
            np.matmul(W, mono[k0:k1], out=out[o0:o1])
        return out


class SinglePosePlan:
    """One pose per call: ``outputs(q)`` (n_out,) holds lengths at ``length_pos`` and the spanned-pair moment
    arms at ``ma_src`` (in ``BatchPlan.ma_dst`` order, so both plans index the same pairs).

    Per group g with monomials m_g (n_terms,) of x = (q - centre) / scale and length coefficients W_g
    (n_members, n_terms): ``[l, -dl/dq_1 .. -dl/dq_v] = W_g @ Z_g`` with ``Z_g = [m_g, -dm_g/dq_1, ..]``
    (n_terms, 1 + v); each derivative column is a monomial of one degree lower times a constant, so Z is one
    gather from the monomials. Groups with the same number of coordinates and members (the two sides) are
    padded to one degree and stacked, so the product is one batched matmul for both. Monomials are products
    of at most ``max_factors`` powers x_j^e (a table (n_coordinates, degree + 1)), stored most-factors-first so
    that the t-th factor multiplies a prefix of the array.
    """

    def __init__(self, ms, batch_ma_dst: np.ndarray):
        c, m = len(ms.coordinate_names), len(ms.names)
        self.centre = ms.coordinate_centre.copy()
        self.inv_scale = 1.0 / ms.coordinate_scale
        classes: dict[tuple[int, int], list[tuple[tuple[int, ...], list[int]]]] = {}
        for span, members in span_groups(ms).items():
            classes.setdefault((len(span), len(members)), []).append((span, members))
        factors: list[list[tuple[int, int]]] = []      # per monomial: [(coordinate, exponent), ...]
        zsrc, zfac, self.stacks = [], [], []            # stacks: (z0, z1, o0, o1, W (g, n_members, n_terms))
        length_pos = np.zeros(m, dtype=np.int64)
        pair_pos: dict[int, int] = {}
        z0 = o0 = 0
        self.degree = 0
        for (v, n_members), items in classes.items():
            deg = max(_degree(ms, members) for _, members in items)
            self.degree = max(self.degree, deg)
            exps = monomial_exponents(v, deg)
            row = {tuple(e): r for r, e in enumerate(exps.tolist())}
            k, zs, os_, stack = 1 + v, z0, o0, []
            for span, members in items:
                base = len(factors)
                for r, e in enumerate(exps.tolist()):
                    factors.append([(span[j], e[j]) for j in range(v) if e[j] > 0])
                    zsrc.append(base + r)
                    zfac.append(1.0)
                    for j in range(v):
                        low = list(e)
                        low[j] -= 1
                        zsrc.append(base + row[tuple(low)] if e[j] > 0 else base)
                        zfac.append(-e[j] * self.inv_scale[span[j]] if e[j] > 0 else 0.0)
                W = np.zeros((n_members, len(exps)))
                for a, i in enumerate(members):
                    p = ms.polynomials[i]
                    for e, coef in zip(p.exponents.tolist(), p.coefficients):
                        W[a, row[tuple(e)]] += coef
                    length_pos[i] = o0 + a * k
                    for j in range(v):
                        pair_pos[i * c + span[j]] = o0 + a * k + 1 + j
                stack.append(W)
                z0 += len(exps) * k
                o0 += n_members * k
            self.stacks.append((zs, z0, os_, o0, len(items), len(exps), k, n_members,
                                np.ascontiguousarray(np.stack(stack))))
        self.n_out = o0
        self.length_pos = length_pos
        self.ma_src = np.array([pair_pos[int(d)] for d in batch_ma_dst], dtype=np.int64)
        # monomials most-factors-first: the t-th factor multiplies the prefix of monomials with > t factors
        order = sorted(range(len(factors)), key=lambda r: -len(factors[r]))
        where = np.empty(len(factors), dtype=np.int64)
        where[order] = np.arange(len(factors))
        self.zsrc = where[np.array(zsrc, dtype=np.int64)]
        self.zfac = np.array(zfac)
        d1 = self.degree + 1
        self.max_factors = max((len(f) for f in factors), default=0)
        self.factor_index = []  # per t: flat indices into the power table for the monomials with > t factors
        for t in range(max(self.max_factors, 1)):
            idx = [factors[r][t][0] * d1 + factors[r][t][1] for r in order if len(factors[r]) > t]
            if t == 0:  # constant monomials take the table's x^0 = 1
                idx += [0] * sum(1 for f in factors if not f)
            self.factor_index.append(np.array(idx, dtype=np.int64))

    def outputs(self, q: np.ndarray) -> np.ndarray:
        """(n_out,) lengths and spanned-pair moment arms at one pose q (n_coordinates,)."""
        x = (q - self.centre) * self.inv_scale
        flat = np.vander(x, self.degree + 1, increasing=True).ravel()  # x_j ** e at j * (degree + 1) + e
        mono = flat.take(self.factor_index[0])
        for idx in self.factor_index[1:]:
            mono[:len(idx)] *= flat.take(idx)
        z = mono.take(self.zsrc)
        z *= self.zfac
        out = np.empty(self.n_out)
        for z0, z1, o0, o1, g, n_terms, k, n_members, W in self.stacks:
            np.matmul(W, z[z0:z1].reshape(g, n_terms, k), out=out[o0:o1].reshape(g, n_members, k))
        return out
