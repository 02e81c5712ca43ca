"""Musculotendon length parameters made consistent with a model's own geometry.

A model whose skeleton was scaled while its muscles' optimal fibre and tendon slack lengths were not puts its
muscles at fibre lengths they never reach in vivo. Pose2Sim's full-body model, the default model's source, kept
the Rajagopal model's parameters on a longer shank: with a rigid tendon its soleus lies at 1.74 optimal lengths
with the ankle at 0 deg and at 2.2 in the in-run's dorsiflexion, where it can make no active force (OpenCap's
LaiUhlrich2022 model, scaled by OpenSim to a subject: 1.01 and 1.38). OpenSim's ScaleTool scales both lengths of
a muscle by its musculotendon length change. Without the unscaled original, that factor is estimated here
against a reference model with the same muscles, over poses sampled in the coordinates' common range:

    L(q) ~ s (l_ts + l_o sqrt(lf_ref(q)^2 - sin^2 alpha_o))

L the musculotendon length of the model being calibrated, l_o, l_ts, alpha_o its optimal fibre length, tendon
slack length and pennation at optimal fibre length, lf_ref(q) the reference's normalised fibre length (rigid
tendon) at the same pose. One least-squares factor s per muscle: each muscle keeps its architecture (the ratio
l_o / l_ts) and only its length scale changes, as ScaleTool would have changed it. (Modenese et al. 2016, J
Biomech 49:141, fit l_o and l_ts apart by the same least squares; one factor is their fit in ScaleTool's form.)
"""
from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np

from takeoff.errors import ModelError

N_POSES = 300


def normalised_fibre_length(length, l_opt, l_slack, pennation) -> np.ndarray:
    """Fibre length over optimal fibre length with a rigid tendon (constant-thickness pennation): length (n, m)
    m musculotendon lengths, l_opt, l_slack, pennation (m,) m, m, rad."""
    length = np.asarray(length, dtype=float)
    along = (length - np.asarray(l_slack, float)) / np.asarray(l_opt, float)
    return np.sqrt(along ** 2 + np.sin(np.asarray(pennation, float)) ** 2)


def length_scale_factors(lengths, reference_normalised, l_opt, l_slack, pennation) -> tuple[np.ndarray, np.ndarray]:
    """Per muscle the factor s (m,) that best fits ``lengths`` (n, m) m by s (l_slack + l_opt sqrt(lf^2 -
    sin^2 pennation)), lf = ``reference_normalised`` (n, m) at the same poses, and the fit's RMS residual (m,) m."""
    lengths = np.asarray(lengths, dtype=float)
    y = np.sqrt(np.maximum(np.asarray(reference_normalised, float) ** 2 - np.sin(np.asarray(pennation, float)) ** 2,
                           0.0))
    base = np.asarray(l_slack, float) + np.asarray(l_opt, float) * y
    s = np.sum(base * lengths, axis=0) / np.sum(base * base, axis=0)
    return s, np.sqrt(np.mean((s * base - lengths) ** 2, axis=0))


def _lengths(geo, names: list[str], coords: list[str], q: np.ndarray) -> np.ndarray:
    """(n, m) OpenSim's musculotendon lengths of muscles ``names`` at poses q (n, len(coords)) of an open
    ``OsimGeometry``."""
    idx = [geo.muscle_names.index(n) for n in names]
    out = np.empty((len(q), len(idx)))
    for k in range(len(q)):
        geo.set_pose(coords, q[k])
        out[k] = geo.lengths(idx)
    return out


def calibrate_muscle_lengths(muscle_set, source_osim: str | Path, reference_osim: str | Path,
                             n_poses: int = N_POSES, seed: int = 0):
    """``muscle_set`` (imported from ``source_osim``) with the optimal fibre and tendon slack lengths of every
    muscle that ``reference_osim`` also has, on coordinates it also has, scaled by ``length_scale_factors`` (the
    module doc). Both models' lengths come from OpenSim (``opensim`` must be importable in this process), at
    ``n_poses`` poses drawn uniformly within both models' ranges of those coordinates, the others at their
    defaults. Returns
    (MuscleSet, report: {muscle: {"factor", "rms_m", "deviation_before", "deviation_after"}}, the last two
    the mean |normalised fibre length - the reference's| over the poses)."""
    from takeoff.model.osim_muscles import OsimGeometry

    ref, src = OsimGeometry(reference_osim), OsimGeometry(source_osim)
    ref_coords = set(ref.coord_by_name)
    chosen = []
    for i, name in enumerate(muscle_set.names):
        spanned = [muscle_set.coordinate_names[j] for j in muscle_set.polynomials[i].spanned]
        if name in ref.muscle_names and spanned and set(spanned) <= ref_coords:
            chosen.append((i, name, spanned))
    if not chosen:
        raise ModelError("no muscle of the model is in the reference model on coordinates it has",
                         Path(reference_osim))
    coords = sorted({c for _, _, sp in chosen for c in sp})
    lo_hi = np.array([[max(a[0], b[0]), min(a[1], b[1])] for a, b in
                      ((ref.coordinate_range(c), src.coordinate_range(c)) for c in coords)])
    q = lo_hi[:, 0] + (lo_hi[:, 1] - lo_hi[:, 0]) * np.random.default_rng(seed).random((n_poses, len(coords)))
    names = [n for _, n, _ in chosen]
    idx = np.array([i for i, _, _ in chosen])
    lengths, ref_lengths = _lengths(src, names, coords, q), _lengths(ref, names, coords, q)
    rp = np.array([[m.getOptimalFiberLength(), m.getTendonSlackLength(), m.getPennationAngleAtOptimalFiberLength()]
                   for m in (ref.muscles[ref.muscle_names.index(n)] for n in names)])
    lf_ref = normalised_fibre_length(ref_lengths, rp[:, 0], rp[:, 1], rp[:, 2])
    lo, ls = muscle_set.optimal_fiber_length[idx], muscle_set.tendon_slack_length[idx]
    pen = muscle_set.pennation_at_optimal[idx]
    s, rms = length_scale_factors(lengths, lf_ref, lo, ls, pen)
    before = np.mean(np.abs(normalised_fibre_length(lengths, lo, ls, pen) - lf_ref), axis=0)
    after = np.mean(np.abs(normalised_fibre_length(lengths, s * lo, s * ls, pen) - lf_ref), axis=0)
    new_lo, new_ls = muscle_set.optimal_fiber_length.copy(), muscle_set.tendon_slack_length.copy()
    new_lo[idx], new_ls[idx] = s * lo, s * ls
    report = {n: {"factor": float(s[k]), "rms_m": float(rms[k]), "deviation_before": float(before[k]),
                  "deviation_after": float(after[k])} for k, n in enumerate(names)}
    return replace(muscle_set, optimal_fiber_length=new_lo, tendon_slack_length=new_ls), report


def calibrated_document(doc: dict, source_osim: str | Path, reference_osim: str | Path) -> tuple[dict, str]:
    """A model document (``Model.document``) whose muscles' length parameters are scaled by
    ``calibrate_muscle_lengths``; the factors go into its ``import_report.muscle_length_calibration`` and a line
    into its provenance. Returns (document, a one-line summary)."""
    from takeoff.model.muscles import MuscleSet

    muscles, report = calibrate_muscle_lengths(MuscleSet.from_dict(doc["muscles"]), source_osim, reference_osim)
    f = np.array([r["factor"] for r in report.values()])
    before, after = (float(np.mean([r[k] for r in report.values()])) for k in ("deviation_before", "deviation_after"))
    doc = {**doc, "muscles": muscles.to_dict(),
           "import_report": {**doc.get("import_report", {}), "muscle_length_calibration": {
               "reference": Path(reference_osim).name, "muscles": report}},
           "provenance": {**doc.get("provenance", {}), "muscle_lengths": (
               f"optimal fibre and tendon slack lengths of {len(f)} muscles scaled per muscle ({f.min():.3f}-"
               f"{f.max():.3f}) to follow the normalised fibre lengths of {Path(reference_osim).name}: "
               "takeoff.model.muscle_calibration")}}
    return doc, (f"{len(f)} muscles' length parameters scaled by {f.min():.3f}-{f.max():.3f}; mean deviation from "
                 f"the reference's normalised fibre lengths {before:.3f} -> {after:.3f}")


STRETCHED = 1.6   # a fibre beyond this many optimal lengths at the default pose (rigid tendon) is suspect


def stretched_at_default_pose(model, limit: float = STRETCHED) -> list[tuple[str, float]]:
    """(muscle, normalised fibre length) of the model's muscles whose fibres, with a rigid tendon, lie beyond
    ``limit`` optimal lengths at the model's default pose, longest first: in a standing pose no muscle should,
    so these point to tendon slack lengths that do not fit the skeleton (one scaled without its muscles)."""
    ms = model.muscles
    if ms is None:
        return []
    q = np.asarray(model.default_q, dtype=float)
    sel = [model.coordinate_names.index(c) for c in ms.coordinate_names]
    lengths, _ = ms.evaluate(q[None, sel])
    lf = normalised_fibre_length(lengths[0], ms.optimal_fiber_length, ms.tendon_slack_length, ms.pennation_at_optimal)
    return sorted(((n, float(v)) for n, v in zip(ms.names, lf) if v > limit), key=lambda x: -x[1])
