"""Evaluation plans behind ``MuscleSet.evaluate``: all musculotendon lengths and moment arms of a muscle set.

Both plans give the same numbers (to round-off) in different orders of work:

- ``BatchPlan`` (more than 32 poses per call): the coefficients of every length and moment-arm polynomial in
  one matrix per group of muscles, multiplied with the monomials of a chunk of poses (one large GEMM per group).
- ``SinglePosePlan`` (up to 32 poses per call, where NumPy's per-call overhead and reading the coefficients
  dominate): only the length coefficients are stored; the moment arms come from the same matrix product applied
  to the monomials' derivatives (one small 2-D product per group). Its arithmetic runs, pose by pose, in a small
  C extension, ``takeoff.model._muscle_kernel`` (``_muscle_kernel.c``, built by ``pip install`` through
  setup.py), where that was built; otherwise in NumPy (one pose per call), with the same numbers to round-off
  (``SinglePosePlan.uses_kernel`` says which).
"""
from __future__ import annotations

import threading

import numpy as np

from takeoff.model.muscle_fit import monomial_exponents, n_monomials

try:  # the compiled one-pose kernel; an optional extension (setup.py), so NumPy stands in where it is missing
    from takeoff.model import _muscle_kernel
except ImportError:  # pragma: no cover - depends on the build
    _muscle_kernel = None


CALL_COST = 3000  # multiply-adds that one more NumPy call costs (a few microseconds), for span_groups' banding


def span_groups(ms, call_cost: float = CALL_COST) -> list[tuple[tuple[int, ...], list[int]]]:
    """Muscles grouped by the coordinates they span: [(span (coordinate indices), muscle indices), ...].

    A group shares one set of monomials, up to its highest degree, so a muscle of a lower degree is padded with
    zero coefficients. Where the members of one span have very different degrees (trunk muscles: 2 to 8), the
    span is cut into degree bands: the cut that minimises multiply-adds (members x terms x (1 + coordinates))
    plus ``call_cost`` per extra group (an exact search over the sorted degrees)."""
    by_span: dict[tuple[int, ...], list[int]] = {}
    for i, p in enumerate(ms.polynomials):
        by_span.setdefault(tuple(p.spanned), []).append(i)
    degree = [_degree(ms, [i]) for i in range(len(ms.polynomials))]
    out = []
    for span, members in by_span.items():
        degs = sorted({degree[i] for i in members})
        count = {d: sum(1 for i in members if degree[i] == d) for d in degs}
        # best[k]: (cost, cuts) for the bands covering degs[:k]; a band degs[a:k] costs its padded work
        best = [(0.0, [])] + [(np.inf, [])] * len(degs)
        for k in range(1, len(degs) + 1):
            for a in range(k):
                n = sum(count[d] for d in degs[a:k])
                c = best[a][0] + call_cost + n * n_monomials(len(span), degs[k - 1]) * (1 + len(span))
                if c < best[k][0]:
                    best[k] = (c, best[a][1] + [degs[k - 1]])
        lo = -1
        for hi in best[-1][1]:
            band = [i for i in members if lo < degree[i] <= hi]
            out.append((span, band))
            lo = hi
    return out


def _degree(ms, members) -> int:
    return max(int(ms.polynomials[i].exponents.sum(axis=1).max(initial=0)) for i in members)


class BatchPlan:
    """Index and coefficient matrices for many poses per call (``MuscleSet.evaluate`` with n > 1).

    Muscles spanning the same coordinates form a group sharing the monomials of its highest degree (span_groups).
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
        for span, members in groups:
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
        """(n_out, n) stacked group outputs: lengths and spanned-pair moment arms (see length_pos / ma_src).

        Up to ``max_reuse`` poses the monomials and the result live in this thread's work buffers (a large fresh
        array costs a page fault per 4 KiB on first touch): the returned array is valid until this thread's next
        call; copy what must outlive it."""
        n = q.shape[0]
        xt = ((q - self.centre) * self.inv_scale).T  # (c, n)
        flat_mono, flat_out = self._buffers(n)
        mono = flat_mono[:self.n_monomials * n].reshape(self.n_monomials, n)
        mono[self.constant_rows] = 1.0
        for rows, parents, coords in self.levels:
            mono[rows] = mono[parents] * xt[coords]
        out = flat_out[:self.n_out * n].reshape(self.n_out, n)
        for k0, k1, o0, o1, W in self.blocks:
            np.matmul(W, mono[k0:k1], out=out[o0:o1])
        return out

    max_reuse = 128  # poses per call up to which outputs() works in per-thread buffers (MuscleSet's chunk)

    def _buffers(self, n: int) -> tuple[np.ndarray, np.ndarray]:
        """Flat work arrays for n poses: this thread's (made once) up to max_reuse poses, else fresh ones."""
        if n > self.max_reuse:
            return np.empty(self.n_monomials * n), np.empty(self.n_out * n)
        local = self.__dict__.setdefault("_local", threading.local())
        b = getattr(local, "buffers", None)
        if b is None:
            b = (np.empty(self.n_monomials * self.max_reuse), np.empty(self.n_out * self.max_reuse))
            local.buffers = b
        return b

    def __getstate__(self):  # picklable (process pools, Dask): the per-thread buffers are not carried
        state = dict(self.__dict__)
        state.pop("_local", None)
        return state


class SinglePosePlan:
    """One pose per call: ``outputs(q)`` (n_out,) holds lengths at ``length_pos`` and the spanned-pair moment
    arms at ``ma_src`` (in ``BatchPlan.ma_dst`` order, so both plans index the same pairs).

    Per group g with monomials m_g (n_terms,) of x = (q - centre) / scale and length coefficients W_g
    (n_members, n_terms): ``[l, -dl/dq_1 .. -dl/dq_v] = W_g @ Z_g`` with ``Z_g = [m_g, -dm_g/dq_1, ..]``
    (n_terms, 1 + v); each derivative column is a monomial of one degree lower times a constant, so Z is one
    gather from the monomials. Z is built once per span, at the highest degree of its groups: the monomials of a
    lower degree are a prefix of it (``monomial_exponents`` orders by degree), so a lower-degree band of the same
    span multiplies the first rows. Each group is one 2-D ``np.dot`` (a third of the call overhead of a batched
    matmul). Monomials are products of at most ``max_factors`` powers x_j^e (a table (n_coordinates,
    degree + 1)), stored most-factors-first so that the t-th factor multiplies a prefix of the array. Work
    arrays and the views into them are made once per thread; the returned array is that thread's buffer, valid
    until its next call.

    kernel: run ``outputs`` in the compiled extension (None: where it is built; False: NumPy; True: the extension,
    or an ImportError naming the missing build).
    """

    def __init__(self, ms, batch_ma_dst: np.ndarray, kernel: bool | None = None, blends=None):
        c, m = len(ms.coordinate_names), len(ms.names)
        self.centre = ms.coordinate_centre.copy()
        self.inv_scale = 1.0 / ms.coordinate_scale
        groups = span_groups(ms)
        span_degree: dict[tuple[int, ...], int] = {}
        for span, members in groups:
            span_degree[span] = max(span_degree.get(span, 0), _degree(ms, members))
        factors: list[list[tuple[int, int]]] = []  # per monomial: [(coordinate, exponent), ...]
        zsrc, zfac, span_z0, span_rows = [], [], {}, {}
        for span, deg in span_degree.items():
            v = len(span)
            exps = monomial_exponents(v, deg)
            row = {tuple(e): r for r, e in enumerate(exps.tolist())}
            span_z0[span], span_rows[span], base = len(zsrc), row, len(factors)
            for r, e in enumerate(exps.tolist()):
                factors.append([(span[j], e[j]) for j in range(v) if e[j] > 0])
                zsrc.append(base + r)
                zfac.append(1.0)
                for j in range(v):
                    low = list(e)
                    low[j] -= 1
                    zsrc.append(base + row[tuple(low)] if e[j] > 0 else base)
                    zfac.append(-e[j] * self.inv_scale[span[j]] if e[j] > 0 else 0.0)
        self.n_z = len(zsrc)
        self.groups = []  # (z0, n_terms, k, o0, W (n_members, n_terms)): out[o0:...] = W @ Z[z0:...]
        length_pos = np.zeros(m, dtype=np.int64)
        pair_pos: dict[int, int] = {}
        o0 = 0
        for span, members in groups:
            v, k = len(span), 1 + len(span)
            W = np.zeros((len(members), n_monomials(v, _degree(ms, members))))
            for a, i in enumerate(members):
                p = ms.polynomials[i]
                for e, coef in zip(p.exponents.tolist(), p.coefficients):
                    W[a, span_rows[span][tuple(e)]] += coef
                length_pos[i] = o0 + a * k
                for j in range(v):
                    pair_pos[i * c + span[j]] = length_pos[i] + 1 + j
            self.groups.append((span_z0[span], W.shape[1], k, o0, W))
            o0 += len(members) * k
        self.n_out = o0
        self.length_pos = length_pos
        self.ma_src = np.array([pair_pos[int(d)] for d in batch_ma_dst], dtype=np.int64)
        self._pair_pos = pair_pos
        # monomials most-factors-first: the t-th factor multiplies the prefix of monomials with > t factors
        order = sorted(range(len(factors)), key=lambda r: -len(factors[r]))
        where = np.empty(len(factors), dtype=np.int64)
        where[order] = np.arange(len(factors))
        self.n_monomials = len(factors)
        self.zsrc = where[np.array(zsrc, dtype=np.int64)]
        self.zfac = np.array(zfac)
        self.degree = max(span_degree.values(), default=0)
        self.powers = np.arange(self.degree + 1, dtype=float)
        self.max_factors = max((len(f) for f in factors), default=0)
        d1 = self.degree + 1
        self.factor_index = []  # per t: flat indices into the power table for the monomials with > t factors
        for t in range(max(self.max_factors, 1)):
            idx = [factors[r][t][0] * d1 + factors[r][t][1] for r in order if len(factors[r]) > t]
            if t == 0:  # constant monomials take the table's x^0 = 1
                idx += [0] * sum(1 for f in factors if not f)
            self.factor_index.append(np.array(idx, dtype=np.int64))
        if kernel and _muscle_kernel is None:
            raise ImportError("SinglePosePlan(kernel=True): the C extension takeoff.model._muscle_kernel is not "
                              "built (reinstall with a C compiler: pip install -e .)")
        self._local = threading.local()
        self._program, self._constants, self._n_work = (None, np.empty(0), 0) \
            if _muscle_kernel is None or kernel is False else self._kernel_arrays(groups, span_degree, blends)
        self.uses_kernel = self._program is not None
        # the kernel writes blended muscles (muscle_blend.BlendPlan) into their lower halves' slots itself
        self.combines_blends = self.uses_kernel and bool(blends)
        if self.uses_kernel:  # every entry of the program once; each call then checks the tables only
            _muscle_kernel.check(self._program, self._constants, self.centre.copy(), np.empty(self._n_work),
                                 np.empty(self.n_out))

    def _kernel_arrays(self, groups, span_degree, blends=None) -> tuple[np.ndarray | None, np.ndarray, int]:
        """(program int32, constants float64, work size): this plan flattened for ``_muscle_kernel.poses``
        (the layout is documented at the top of _muscle_kernel.c), or (None, ..) where it does not fit the
        kernel's packing (a span of more than 31 coordinates) or there is nothing to evaluate (no muscles)."""
        spans = list(dict.fromkeys(span for span, _ in groups))  # groups of one span are consecutive bands
        if not spans or len(self.centre) == 0:
            return None, np.empty(0), 0
        head = [len(self.centre), self.n_out, len(spans), len(groups), 0]  # 0: the blend table's offset, below
        span_table, group_table, tail, w_parts = [], [], [], []
        off = len(head) + 6 * len(spans) + 4 * len(groups)
        w0 = g = need_z = 0
        for span in spans:
            v = len(span)
            if v > 31:
                return None, np.empty(0), 0
            exps = monomial_exponents(v, span_degree[span])
            row = {tuple(e): r for r, e in enumerate(exps.tolist())}
            rec = [0]  # monomial r = monomial parent * x_j, packed parent << 5 | j (the constant first)
            for e in exps.tolist()[1:]:
                j = max(jj for jj in range(v) if e[jj] > 0)
                parent = list(e)
                parent[j] -= 1
                rec.append(row[tuple(parent)] << 5 | j)
            g0 = g
            while g < len(groups) and groups[g][0] == span:
                _, n_terms, _, o0, W = self.groups[g]
                group_table += [n_terms, o0, len(W), w0]
                w_parts.append(W.ravel())
                w0 += W.size
                g += 1
            span_table += [len(exps), v, off + len(tail), off + len(tail) + v, g0, g]
            tail += list(span) + rec
            need_z = max(need_z, len(exps) * ((v + 4) // 4 * 4))  # Z rows of 1 + v padded to a multiple of 4
        blend_table, blend_constants = [], []
        if blends:
            c = len(self.centre)
            k0 = 2 * c + w0
            head[4] = off + len(tail)
            blend_table.append(len(blends.below))
            for b, (i, e, j) in enumerate(zip(blends.below, blends.above, blends.coordinate)):
                pairs = [(self._pair_pos[i * c + d], self._pair_pos[e * c + d]) for d in range(c)
                         if i * c + d in self._pair_pos]
                blend_table += [int(j), k0 + 2 * b, int(self.length_pos[i]), int(self.length_pos[e]),
                                self._pair_pos[int(i) * c + int(j)], len(pairs)] + [k for p in pairs for k in p]
                blend_constants += [float(blends.at[b]), float(blends.width[b])]
        program = np.array(head + span_table + group_table + tail + blend_table, dtype=np.int32)
        constants = np.concatenate([self.centre, self.inv_scale, *w_parts, np.array(blend_constants, float)])
        program.flags.writeable = constants.flags.writeable = False
        return program, constants, len(self.centre) + need_z

    def __getstate__(self):  # picklable (process pools, Dask): the per-thread buffers are not carried
        state = dict(self.__dict__)
        state.pop("_local", None)
        return state

    def __setstate__(self, state):
        self.__dict__.update(state)
        self._local = threading.local()
        self.uses_kernel = bool(self.uses_kernel and _muscle_kernel is not None)  # where it was unpickled
        self.combines_blends = bool(self.combines_blends and self.uses_kernel)

    def _buffers(self):
        """This thread's work arrays (monomials, Z, outputs, the kernel's work array) and the 2-D matmul operands
        in them."""
        b = getattr(self._local, "buffers", None)
        if b is None:
            mono, z, out, work = np.empty(self.n_monomials), np.empty(self.n_z), np.empty(self.n_out), None
            if self.uses_kernel:
                work = np.empty(self._n_work)
            views = [(W, z[z0:z0 + n_terms * k].reshape(n_terms, k), out[o0:o0 + len(W) * k].reshape(len(W), k))
                     for z0, n_terms, k, o0, W in self.groups]  # (W, Z view, out view): one np.dot each
            b = (mono, z, out, views, work)
            self._local.buffers = b
        return b

    def outputs(self, q: np.ndarray) -> np.ndarray:
        """(n_out,) lengths and spanned-pair moment arms at one pose q (n_coordinates,)."""
        mono, z, out, views, work = self._buffers()
        if self.uses_kernel:
            _muscle_kernel.poses(self._program, self._constants, np.ascontiguousarray(q, dtype=float), work, out)
            return out
        x = (q - self.centre) * self.inv_scale
        flat = np.power.outer(x, self.powers).ravel()  # x_j ** e at j * (degree + 1) + e
        np.take(flat, self.factor_index[0], out=mono)
        for idx in self.factor_index[1:]:
            mono[:len(idx)] *= flat.take(idx)
        np.take(mono, self.zsrc, out=z)
        z *= self.zfac
        for W, zv, ov in views:
            np.dot(W, zv, out=ov)
        return out

    def outputs_many(self, q: np.ndarray) -> np.ndarray:
        """(n, n_out) outputs at the poses q (n, n_coordinates), pose after pose in the compiled kernel (only
        where ``uses_kernel``): a new array, in this plan's output order as ``outputs``."""
        if not self.uses_kernel:
            raise RuntimeError("SinglePosePlan.outputs_many needs the compiled kernel (uses_kernel is False)")
        work = self._buffers()[4]
        out = np.empty((len(q), self.n_out))
        _muscle_kernel.poses(self._program, self._constants, np.ascontiguousarray(q, dtype=float), work, out)
        return out
