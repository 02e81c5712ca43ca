"""Blended muscle paths (takeoff.model.muscle_blend): evaluation, derivatives, file round trip, subsets."""
from __future__ import annotations

import json

import numpy as np
import pytest

from takeoff.errors import ModelError
from takeoff.model.muscle_fit import monomial_exponents
from takeoff.model.muscles import MuscleSet, MusclePolynomial


def _set(blend_width=0.15) -> MuscleSet:
    """Three muscles over four coordinates: a plain one, one blended across coordinate 1 (spanning 0-2) and one
    blended across coordinate 3 (its only coordinate)."""
    rng = np.random.default_rng(4)
    e3, e1 = monomial_exponents(3, 5), monomial_exponents(1, 6)
    polys = (MusclePolynomial((0, 1), monomial_exponents(2, 4), rng.normal(0, 0.02, 15)),
             MusclePolynomial((0, 1, 2), e3, rng.normal(0, 0.02, len(e3)), (1, 0.4, blend_width),
                              rng.normal(0, 0.02, len(e3))),
             MusclePolynomial((3,), e1, rng.normal(0, 0.02, len(e1)), (3, -0.2, 0.1), rng.normal(0, 0.02, len(e1))))
    m = 3
    return MuscleSet(names=("plain", "blend_a", "blend_b"), coordinate_names=("q0", "q1", "q2", "q3"),
                     max_isometric_force=np.full(m, 800.0), optimal_fiber_length=np.full(m, 0.1),
                     tendon_slack_length=np.full(m, 0.25), pennation_at_optimal=np.zeros(m),
                     max_contraction_velocity=np.full(m, 10.0), polynomials=polys,
                     coordinate_centre=np.array([0.3, 0.5, -0.1, 0.0]), coordinate_scale=np.array([1.2, 1.0, 0.6, 0.8]))


def _direct_lengths(ms: MuscleSet, q: np.ndarray) -> np.ndarray:
    """The blend formula written out, (n, m)."""
    x = (q - ms.coordinate_centre) / ms.coordinate_scale
    out = np.empty((len(q), len(ms.names)))
    for i, p in enumerate(ms.polynomials):
        mono = np.prod(x[:, list(p.spanned)][:, None, :] ** p.exponents[None], axis=2)
        out[:, i] = mono @ p.coefficients
        if p.blend is not None:
            s = 0.5 * (1 + np.tanh((q[:, p.blend[0]] - p.blend[1]) / p.blend[2]))
            out[:, i] = (1 - s) * out[:, i] + s * (mono @ p.coefficients_above)
    return out


@pytest.mark.parametrize("kernel", [True, False])  # the compiled kernel blends itself; NumPy after the plans
@pytest.mark.parametrize("n", [1, 5, 200])  # one pose, the kernel's few poses, the batch plan
def test_blended_lengths_and_moment_arms_are_the_formula_and_its_derivative(n, kernel, monkeypatch):
    from takeoff.model import muscle_evaluation

    if kernel and muscle_evaluation._muscle_kernel is None:
        pytest.skip("the C extension was not built")
    if not kernel:
        monkeypatch.setattr(muscle_evaluation, "_muscle_kernel", None)
    ms = _set()
    assert ms._single().combines_blends == kernel
    rng = np.random.default_rng(n)
    q = ms.coordinate_centre + rng.uniform(-1, 1, (n, 4)) * ms.coordinate_scale
    q[0, 1], q[-1, 3] = 0.4, -0.2  # at the blend centres, where ds/dq is largest
    lengths, arms = ms.evaluate(q)
    np.testing.assert_allclose(lengths, _direct_lengths(ms, q), rtol=0, atol=1e-12)
    h = 1e-6
    for j in range(4):
        dq = np.zeros(4)
        dq[j] = h
        fd = -(_direct_lengths(ms, q + dq) - _direct_lengths(ms, q - dq)) / (2 * h)
        np.testing.assert_allclose(arms[:, :, j], fd, rtol=0, atol=1e-7)
    assert np.all(arms[:, 2, :3] == 0) and np.all(arms[:, 0, 2:] == 0)  # only spanned coordinates
    compact_lengths, pairs = ms.evaluate_compact(q)
    muscle, coord = ms.moment_arm_pairs
    assert sorted(zip(muscle.tolist(), coord.tolist())) == [(0, 0), (0, 1), (1, 0), (1, 1), (1, 2), (2, 3)]
    np.testing.assert_allclose(compact_lengths, lengths, rtol=0, atol=1e-13)
    np.testing.assert_allclose(pairs, arms[:, muscle, coord], rtol=0, atol=1e-13)
    one_l, one_a = ms.evaluate(q[0])
    np.testing.assert_allclose(one_l, lengths[0], rtol=0, atol=1e-13)
    np.testing.assert_allclose(one_a, arms[0], rtol=0, atol=1e-12)
    np.testing.assert_allclose(ms.evaluate_compact(q[0])[1], pairs[0], rtol=0, atol=1e-12)


def test_blend_round_trips_through_the_file_subset_and_scaling():
    ms = _set()
    q = ms.coordinate_centre + 0.3
    back = MuscleSet.from_dict(json.loads(json.dumps(ms.to_dict())))
    entry = ms.to_dict()["muscles"][1]["blend"]
    assert entry["coordinate"] == "q1" and entry["at"] == 0.4 and entry["width"] == 0.15
    assert "blend" not in ms.to_dict()["muscles"][0]
    for a, b in zip(ms.evaluate(q), back.evaluate(q)):
        np.testing.assert_array_equal(a, b)
    sub = ms.subset(["blend_b", "blend_a"])  # reordered muscles
    assert sub.coordinate_names == ms.coordinate_names
    np.testing.assert_allclose(sub.evaluate(q)[0], ms.evaluate(q)[0][[2, 1]], rtol=0, atol=1e-13)
    small = ms.subset(["blend_b"])  # coordinates renumbered: q3 becomes index 0
    assert small.coordinate_names == ("q3",) and small.polynomials[0].blend[0] == 0
    np.testing.assert_allclose(small.evaluate(q[3:])[0], ms.evaluate(q)[0][2:], rtol=0, atol=1e-13)
    f = np.array([1.1, 0.9, 1.05])
    np.testing.assert_allclose(ms.scaled(f).evaluate(q)[1], ms.evaluate(q)[1] * f[:, None], rtol=1e-12, atol=0)


def test_a_blend_must_span_its_coordinate_and_match_its_coefficients():
    good = _set()
    p = good.polynomials[1]
    for bad in (MusclePolynomial(p.spanned, p.exponents, p.coefficients, (3, 0.4, 0.1), p.coefficients_above),
                MusclePolynomial(p.spanned, p.exponents, p.coefficients, (1, 0.4, 0.0), p.coefficients_above),
                MusclePolynomial(p.spanned, p.exponents, p.coefficients, (1, 0.4, 0.1), p.coefficients_above[:-1])):
        with pytest.raises(ModelError, match="blend_a: a blend needs"):
            MuscleSet(**{**{k: getattr(good, k) for k in ("names", "coordinate_names", "max_isometric_force",
                                                          "optimal_fiber_length", "tendon_slack_length",
                                                          "pennation_at_optimal", "max_contraction_velocity",
                                                          "coordinate_centre", "coordinate_scale")},
                         "polynomials": (good.polynomials[0], bad, good.polynomials[2])})


def _turning_path(q):
    """A path over two coordinates whose moment arm about q0 turns from +50 to -50 mm within about 0.25 rad at
    q0 = 1.0 (a wrap surface engaging), with a milder dependence on q1: lengths (n, 1), moment arms (n, 1, 2)."""
    w = 0.06
    t = (q[:, 0] - 1.0) / w
    length = 0.3 + 0.05 * w * np.logaddexp(t, -t) + 0.02 * q[:, 1] + 0.01 * np.sin(q[:, 0]) * q[:, 1]
    arm0 = -(0.05 * np.tanh(t) + 0.01 * np.cos(q[:, 0]) * q[:, 1])
    arm1 = -(0.02 + 0.01 * np.sin(q[:, 0]))
    return length[:, None], np.stack([arm0, arm1], axis=1)[:, None, :]


def test_fit_searches_a_blend_where_a_path_turns_fast_and_the_file_keeps_it():
    """fit_group's blend search (blend_degrees) on a path no plain polynomial of degree <= 10 follows: it keeps a
    blend across q0 near the turn, whose moment arms are several times closer to the path's than the best plain
    fit's; the MusclePolynomial the import makes of it (x back to q) evaluates as the fit does."""
    from takeoff.model.muscle_fit import blended_design, design_matrices, fit_group
    from takeoff.model.osim_muscles import _polynomial

    lo, hi = np.array([-0.5, -0.8]), np.array([2.0, 0.8])
    centre, scale = (lo + hi) / 2, (hi - lo) / 2
    rng = np.random.default_rng(2)
    q = rng.uniform(lo, hi, size=(2500, 2))
    lengths, arms = _turning_path(q)
    x = (q - centre) / scale
    kw = dict(degrees=tuple(range(2, 11)), screened=np.ones(1, bool))
    plain = fit_group(x, lengths, arms, scale, **kw)[0]
    blended = fit_group(x, lengths, arms, scale, blend_degrees=(8, 10), **kw)[0]
    assert plain.blend is None and plain.moment_arm_rms > 2e-3  # the plain fits miss the 2 mm target
    assert blended.blend is not None and blended.blend[0] == 0
    assert abs(centre[0] + scale[0] * blended.blend[1] - 1.0) < 0.4  # the blend sits near the turn (q0 = 1 rad)
    assert blended.moment_arm_rms < 0.5 * plain.moment_arm_rms, (blended.moment_arm_rms, plain.moment_arm_rms)
    qe = np.stack(np.meshgrid(np.linspace(lo[0], hi[0], 200), np.linspace(lo[1], hi[1], 7)), -1).reshape(-1, 2)
    le, ae = _turning_path(qe)
    poly = _polynomial((0, 1), blended, centre, scale)
    ms = MuscleSet(names=("m",), coordinate_names=("q0", "q1"), max_isometric_force=[1.0],
                   optimal_fiber_length=[0.1], tendon_slack_length=[0.2], pennation_at_optimal=[0.0],
                   max_contraction_velocity=[10.0], polynomials=(poly,), coordinate_centre=centre,
                   coordinate_scale=scale)
    got_l, got_a = ms.evaluate(qe)
    vals, ders = blended_design((qe - centre) / scale, *design_matrices((qe - centre) / scale, blended.exponents),
                                blended.blend)
    np.testing.assert_allclose(got_l[:, 0], vals @ blended.coefficients, rtol=0, atol=1e-12)
    np.testing.assert_allclose(got_a[:, 0, 0], -(ders[0] @ blended.coefficients) / scale[0], rtol=0, atol=1e-10)
    plain_vals, plain_ders = design_matrices((qe - centre) / scale, plain.exponents)
    plain_arm = -(plain_ders[0] @ plain.coefficients) / scale[0]
    grid = np.sqrt(np.mean((got_a[:, 0, 0] - ae[:, 0, 0]) ** 2))  # over the whole grid, turn included
    assert grid < 0.5 * np.sqrt(np.mean((plain_arm - ae[:, 0, 0]) ** 2)), grid
    assert np.sqrt(np.mean((got_l - le) ** 2)) < 0.5e-3
