"""Second sampling round of the OpenSim muscle import, for the muscles whose first fit misses the targets.

A muscle over at most ``osim_muscles.REFINE_MAX_SPAN`` coordinates whose held-out fit misses 1 mm length or
2 mm moment-arm RMS gets ``REFINE_FACTOR`` x n_samples more Latin-hypercube poses over its own coordinates only
(the rest at their defaults), sampled and walked from the default pose like the first ones; it is then refitted
on all its samples, with blended fits searched too (``muscle_fit._search_blends``). Where OpenSim's path turns
fast over a short stretch of one coordinate (iliacus and psoas at high hip flexion), a polynomial needs both:
on the Pose2Sim model (``benchmarks/bench_muscles_osim.py``, 200 random poses) the iliacus moment-arm RMS against
OpenSim went from 3.1 / 4.6 mm (right / left; 1500 samples, one polynomial of degree 12 / 11) to 1.5 / 1.5 mm
(4500 samples, two of degree 8 joined across hip flexion). More samples alone (degree 15, 816 terms) gave
2.1 mm on the right, a blend alone on 1500 samples 2.1 / 2.3 mm.

``opensim`` is used through ``osim_muscles`` only (imported there inside functions).
"""
from __future__ import annotations

import numpy as np


def more_samples(geo, idx: list[int], spans: list[list[str]], coords: list[str], ranges: np.ndarray,
                 centre: np.ndarray, scale: np.ndarray, default: np.ndarray, base: tuple, check: np.ndarray,
                 use_solver: list[bool], n_extra: int, seed: int, progress: bool, cache_dir, key):
    """The first round's samples of k muscles over one span of v coordinates, with n_extra more.

    base: (x (n, v), lengths (n, k), arms (n, k, v), beyond (n, k)) of the first round (x normalised by centre /
    scale (v,)); coords (v,) the span's coordinate names, ranges (v, 2), default (v,) the default pose. Returns
    x, lengths, arms, beyond over n + n_extra samples, and n_extra. Cached like the first round (cache_dir, key).
    """
    from takeoff.model.osim_muscles import (FINE_JUMP, FINE_STEP, RAY_JUMP, RAY_STEP, _beyond_jumps, _cached,
                                            _sample)

    sample_key = (key, "refine", idx, coords, n_extra, seed)
    q, lengths, arms = _cached(cache_dir, geo.path, "muscle_refine", sample_key, ("q", "lengths", "arms"),
                               lambda: _sample(geo, idx, spans, coords, ranges, n_extra, seed, progress, use_solver))
    walk_key = (sample_key, RAY_STEP, RAY_JUMP, FINE_STEP, FINE_JUMP, np.asarray(check).tolist())
    beyond = _cached(cache_dir, geo.path, "muscle_refine_walks", walk_key, ("beyond",),
                     lambda: (_beyond_jumps(geo, idx, np.asarray(check), coords, q, default, progress),))[0]
    x0, l0, a0, b0 = base
    return (np.vstack([x0, (q - centre) / scale]), np.vstack([l0, lengths]), np.concatenate([a0, arms]),
            np.vstack([b0, beyond]), n_extra)
