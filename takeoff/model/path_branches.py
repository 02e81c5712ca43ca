"""Which sampled muscle paths lie on the branch of OpenSim's path that holds the default pose.

OpenSim's wrapping can switch a path to another side of a wrap surface (a jump in length of millimetres to
centimetres) over part of the joint space. A smooth fit over all samples is then pulled between the two branches
(gastrocnemii of the Pose2Sim model: 1.7 mm length and 3.4 mm moment-arm error held out, 0.5 / 0.9 mm on one
branch). Two neighbouring samples lie on the same branch when their length difference matches the trapezoid rule
of their own moment arms, ``l_j - l_i = -(r_i + r_j) . (q_j - q_i) / 2``; the branch is the set of samples
connected to the default pose through such pairs.
"""
from __future__ import annotations

import numpy as np

JUMP_FLOOR = 2e-3     # m: a neighbour pair disagreeing by less than this is on one branch ...
JUMP_FACTOR = 10.0    # ... or by less than this many times the muscle's median disagreement (coarse samples)
MIN_SHARE = 0.5       # a branch holding fewer samples than this is not trusted: all samples are kept


def default_branch(x: np.ndarray, lengths: np.ndarray, moment_arms: np.ndarray, scale: np.ndarray,
                   start: np.ndarray, neighbours: int = 8, return_broken: bool = False):
    """(n, m) bool: the samples on the branch of each muscle's path that holds the sample nearest ``start``.

    x: (n, v) normalised coordinates of the samples (q = centre + scale * x); lengths (n, m) m; moment_arms
    (n, m, v) m (``-dl/dq``); scale (v,); start (v,) normalised default pose. Muscles whose branch would hold
    fewer than half of the samples keep all of them (the test cannot tell a branch from coarse sampling there).
    return_broken: also return (m,) int, how many neighbour pairs of each muscle break the trapezoid rule.
    """
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components
    from scipy.spatial import cKDTree

    x = np.asarray(x, float)
    n, m = lengths.shape
    out = np.ones((n, m), dtype=bool)
    broken = np.zeros(m, dtype=int)
    k = min(neighbours, n - 1)
    if k < 1 or x.shape[1] == 0:
        return (out, broken) if return_broken else out
    tree = cKDTree(x)
    _, nb = tree.query(x, k=k + 1)
    i, j = np.repeat(np.arange(n), k), nb[:, 1:].ravel()
    dq = (x[j] - x[i]) * scale                                   # (pairs, v) rad or m
    first = int(tree.query(np.asarray(start, float))[1])
    for a in range(m):
        predicted = -0.5 * np.einsum("pv,pv->p", moment_arms[i, a] + moment_arms[j, a], dq)
        miss = np.abs(lengths[j, a] - lengths[i, a] - predicted)
        tol = max(JUMP_FLOOR, JUMP_FACTOR * float(np.median(miss)))
        ok = miss < tol
        broken[a] = int((~ok).sum())
        graph = coo_matrix((np.ones(int(ok.sum())), (i[ok], j[ok])), shape=(n, n))
        _, label = connected_components(graph, directed=False)
        branch = label == label[first]
        if branch.mean() >= MIN_SHARE:
            out[:, a] = branch
    return (out, broken) if return_broken else out
