"""Blended muscle paths: a length polynomial below and one above a point of one coordinate, joined smoothly.

A path whose moment arm turns fast over a short stretch of one coordinate (OpenSim's iliacus flexion moment arm
goes from +50 to -55 mm within about 0.3 rad of hip flexion, where the path starts to wrap) is more than one
polynomial of moderate degree can follow. Such a muscle stores two polynomials over the same coordinates and
exponents, P_below and P_above, and a logistic weight across coordinate j:

    l(q) = (1 - s) P_below(x) + s P_above(x),   s = (1 + tanh((q_j - at) / width)) / 2

so l is smooth (C-infinity) and its moment arms stay the analytic ``-dl/dq``:

    -dl/dq_k = (1 - s) r_below,k + s r_above,k - ds/dq_j (P_above - P_below) [k = j]

The evaluation plans see the two halves as two ordinary muscles (the upper halves appended after the set's
muscles, ``BlendPlan.view``); ``BlendPlan.compact`` combines their outputs (the compiled kernel does the same
itself, ``muscle_evaluation.SinglePosePlan``). NumPy only.
"""
from __future__ import annotations

from types import SimpleNamespace

import numpy as np


class BlendPlan:
    """The blended muscles of a MuscleSet and how to combine the halves the plans evaluate.

    view: what BatchPlan / SinglePosePlan read (names, coordinate_names, polynomials, coordinate_centre,
    coordinate_scale), the set's muscles (their lower halves) followed by one upper half per blended muscle.
    """

    def __init__(self, ms, plain_polynomial):
        """ms: the MuscleSet; plain_polynomial(spanned, exponents, coefficients): a MusclePolynomial without
        a blend (passed in to keep this module free of the MuscleSet's own)."""
        self.m = len(ms.names)
        blended = [(i, p) for i, p in enumerate(ms.polynomials) if p.blend is not None]
        polys = [p if p.blend is None else plain_polynomial(p.spanned, p.exponents, p.coefficients)
                 for p in ms.polynomials]
        polys += [plain_polynomial(p.spanned, p.exponents, p.coefficients_above) for _, p in blended]
        self.view = SimpleNamespace(names=tuple(ms.names) + tuple(f"{ms.names[i]}:above" for i, _ in blended),
                                    coordinate_names=ms.coordinate_names, polynomials=tuple(polys),
                                    coordinate_centre=ms.coordinate_centre, coordinate_scale=ms.coordinate_scale)
        self.below = np.array([i for i, _ in blended], dtype=np.int64)
        self.above = self.m + np.arange(len(blended), dtype=np.int64)
        self.coordinate = np.array([p.blend[0] for _, p in blended], dtype=np.int64)
        self.at = np.array([p.blend[1] for _, p in blended], dtype=float)
        self.width = np.array([p.blend[2] for _, p in blended], dtype=float)

    def __bool__(self) -> bool:
        return len(self.below) > 0

    def weights(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """s and ds/dq_j, each (n, n_blended), at the poses q (n, n_coordinates)."""
        t = np.tanh((q[:, self.coordinate] - self.at) / self.width)
        return 0.5 * (1.0 + t), 0.5 * (1.0 - t * t) / self.width

    def pair_columns(self, ma_dst: np.ndarray, c: int) -> None:
        """Index the compact moment-arm columns of the plans (``ma_dst`` = muscle * c + coordinate, over the
        view's muscles): the set's own columns, and per blended pair the columns of both halves."""
        where = {int(d): k for k, d in enumerate(ma_dst)}
        self.base_pairs = np.flatnonzero(ma_dst // max(c, 1) < self.m)
        self.base_dst = ma_dst[self.base_pairs]  # where the set's compact columns go in a dense (m * c) array
        pb, pa, owner, jcol = [], [], [], []
        for k, (i, e, j) in enumerate(zip(self.below, self.above, self.coordinate)):
            for d in range(c):
                if int(i) * c + d in where:
                    pb.append(where[int(i) * c + d])
                    pa.append(where[int(e) * c + d])
                    owner.append(k)
            jcol.append(where[int(i) * c + int(j)])
        self.pairs_below, self.pairs_above = np.array(pb, dtype=np.int64), np.array(pa, dtype=np.int64)
        self.pair_owner, self.pair_of_coordinate = np.array(owner, dtype=np.int64), np.array(jcol, dtype=np.int64)

    def compact(self, q: np.ndarray, lengths: np.ndarray, pairs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The set's lengths (n, m) and spanned-pair moment arms (n, n_pairs) from the halves' (n, m +
        n_blended) and (n, n_pairs of the view); the arrays given are overwritten."""
        if not self:
            return lengths, pairs
        s, ds = self.weights(q)
        diff = lengths[:, self.above] - lengths[:, self.below]
        lengths[:, self.below] += s * diff
        pairs[:, self.pairs_below] += s[:, self.pair_owner] * (pairs[:, self.pairs_above]
                                                               - pairs[:, self.pairs_below])
        pairs[:, self.pair_of_coordinate] -= ds * diff
        return lengths[:, :self.m], pairs[:, self.base_pairs]
