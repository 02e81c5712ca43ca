"""MuscleSet and the polynomial fit, without OpenSim (numpy only).

Geometry here is a known smooth function (a closed-form two-joint path), so the fit can be checked exactly;
the comparison with OpenSim's own path geometry is in test_model_muscles_osim_*.py.
"""
from __future__ import annotations

import json

import numpy as np
import pytest

from takeoff.errors import InputError, ModelError
from takeoff.model.muscle_fit import design_matrices, fit_group, monomial_exponents, n_monomials
from takeoff.model.muscles import MuscleSet, MusclePolynomial, handsfield_strength_factor, moment_arm_report

COORDS = ("hip_flexion_r", "knee_angle_r", "ankle_angle_r")
RANGES = np.array([[-0.5, 2.0], [0.0, 2.4], [-0.8, 0.8]])


def _path_lengths(q):
    """A biarticular path over two pulleys (hip, knee) and a one-joint ankle path: lengths (n, 2) and -dl/dq."""
    h, k, a = q[:, 0], q[:, 1], q[:, 2]
    l1 = 0.40 + 0.05 * np.sin(h) - 0.03 * k + 0.004 * k ** 2 + 0.01 * np.sin(h) * np.cos(k)
    d1 = np.stack([-(0.05 * np.cos(h) + 0.01 * np.cos(h) * np.cos(k)),
                   -(-0.03 + 0.008 * k - 0.01 * np.sin(h) * np.sin(k)), np.zeros_like(a)], axis=1)
    l2 = 0.30 + 0.045 * a + 0.006 * a ** 2
    d2 = np.stack([np.zeros_like(a), np.zeros_like(a), -(0.045 + 0.012 * a)], axis=1)
    return np.stack([l1, l2], axis=1), np.stack([d1, d2], axis=1)


def _fitted_set(n=600, seed=0) -> MuscleSet:
    rng = np.random.default_rng(seed)
    q = rng.uniform(RANGES[:, 0], RANGES[:, 1], size=(n, 3))
    lengths, arms = _path_lengths(q)
    centre, scale = RANGES.mean(axis=1), (RANGES[:, 1] - RANGES[:, 0]) / 2
    x = (q - centre) / scale
    polys, report = [], {}
    for i, span in enumerate([(0, 1), (2,)]):
        sp = list(span)
        f = fit_group(x[:, sp], lengths[:, [i]], arms[:, [i]][:, :, sp], scale[sp], degrees=(2, 3, 4, 5, 6, 7),
                      sufficient=None)[0]  # the best degree: these tests check evaluation to 1e-5
        polys.append(MusclePolynomial(span, f.exponents, f.coefficients))
        report[["bflh_r", "soleus_r"][i]] = {"degree": f.degree, "length_rms": f.length_rms,
                                             "moment_arm_rms": f.moment_arm_rms}
    return MuscleSet(names=("bflh_r", "soleus_r"), coordinate_names=COORDS,
                     max_isometric_force=[900.0, 6000.0], optimal_fiber_length=[0.10, 0.044],
                     tendon_slack_length=[0.32, 0.28], pennation_at_optimal=[0.2, 0.4],
                     max_contraction_velocity=[10.0, 10.0], polynomials=tuple(polys),
                     coordinate_centre=centre, coordinate_scale=scale, fit_report=report)


@pytest.fixture(scope="module")
def ms() -> MuscleSet:
    return _fitted_set()


def test_monomials_closed_and_counted():
    e = monomial_exponents(4, 5)
    assert e.shape == (n_monomials(4, 5), 4) == (126, 4)
    assert np.array_equal(e[0], np.zeros(4))
    rows = {tuple(r) for r in e.tolist()}
    for r in e.tolist():  # lowering any exponent stays in the set (derivatives are representable)
        for j in range(4):
            if r[j]:
                low = list(r)
                low[j] -= 1
                assert tuple(low) in rows


def test_design_matrix_derivatives_match_finite_differences():
    rng = np.random.default_rng(1)
    x = rng.uniform(-1, 1, size=(5, 3))
    e = monomial_exponents(3, 4)
    vals, ders = design_matrices(x, e)
    h = 1e-6
    for j in range(3):
        xp = x.copy()
        xp[:, j] += h
        np.testing.assert_allclose((design_matrices(xp, e)[0] - vals) / h, ders[j], atol=1e-4)


def test_fit_recovers_polynomial_exactly():
    rng = np.random.default_rng(2)
    x = rng.uniform(-1, 1, size=(300, 2))
    e = monomial_exponents(2, 3)
    coef = rng.normal(size=len(e)) * 0.01
    vals, ders = design_matrices(x, e)
    scale = np.array([1.5, 0.7])
    lengths = (vals @ coef)[:, None]
    arms = np.stack([-(ders[j] @ coef) / scale[j] for j in range(2)], axis=-1)[:, None, :]
    f = fit_group(x, lengths, arms, scale, degrees=(3,))[0]
    np.testing.assert_allclose(f.coefficients, coef, atol=1e-10)
    assert f.length_rms < 1e-12 and f.moment_arm_rms < 1e-12


def test_fit_stops_at_the_lowest_sufficient_degree():
    """Degrees above the first one scoring ``sufficient`` (0.2 mm length, 0.4 mm moment arm) only cost time."""
    rng = np.random.default_rng(4)
    q = rng.uniform(RANGES[:, 0], RANGES[:, 1], size=(600, 3))
    lengths, arms = _path_lengths(q)
    centre, scale = RANGES.mean(axis=1), (RANGES[:, 1] - RANGES[:, 0]) / 2
    x = ((q - centre) / scale)[:, :2]
    args = (x, lengths[:, :1], arms[:, :1, :2], scale[:2])
    best = fit_group(*args, degrees=(2, 3, 4, 5, 6, 7), sufficient=None)[0]
    enough = fit_group(*args, degrees=(2, 3, 4, 5, 6, 7))[0]
    assert enough.degree < best.degree
    assert enough.length_rms <= 0.2e-3 and enough.moment_arm_rms <= 0.4e-3
    lower = fit_group(*args, degrees=tuple(range(2, enough.degree)), sufficient=None)[0]  # it is the lowest such
    assert max(lower.length_rms / 1e-3, lower.moment_arm_rms / 2e-3) > 0.2


def test_fit_trims_discontinuous_poses():
    """A path that jumps by 5 cm in 3 % of the poses (a wrapping failure) must not spoil the fit elsewhere."""
    rng = np.random.default_rng(3)
    x = rng.uniform(-1, 1, size=(800, 1))
    lengths = 0.3 + 0.02 * x + 0.005 * x ** 2
    arms = (-(0.02 + 0.01 * x))[:, :, None]
    jump = x[:, 0] > 0.94
    lengths[jump] += 0.05
    f = fit_group(x, lengths, arms, np.ones(1), degrees=(2, 3))[0]
    assert f.nonsmooth_fraction > 0.01
    assert f.length_rms < 1e-6 and f.moment_arm_rms < 1e-6
    assert f.length_rms_all > 1e-3  # the jump is reported, not hidden


def test_screened_muscles_keep_their_fast_smooth_turns():
    """A smooth path whose moment arm turns from -50 to +50 mm within a tenth of the range (a wrap surface
    engaging, as OpenSim's iliacus at high hip flexion): the trimming rule takes poses near the turn for path
    failures and leaves them out; for a screened muscle (its samples known to be smooth) the untrimmed fit
    competes on every held-out pose, wins here, and is closer to the path over the whole range."""
    def path(x):
        w, c = 0.1, 0.7
        return 0.3 - 0.05 * w * np.log(np.cosh((x - c) / w)), (0.05 * np.tanh((x - c) / w))[:, :, None]

    rng = np.random.default_rng(5)
    x = rng.uniform(-1, 1, size=(1200, 1))
    lengths, arms = path(x)
    kw = dict(degrees=tuple(range(2, 7)))
    trimmed = fit_group(x, lengths, arms, np.ones(1), **kw)[0]
    screened = fit_group(x, lengths, arms, np.ones(1), screened=np.ones(1, bool), **kw)[0]
    assert trimmed.nonsmooth_fraction > 0.02 and screened.nonsmooth_fraction == 0.0
    assert screened.moment_arm_rms == screened.moment_arm_rms_all  # every held-out pose counted
    xe = np.linspace(-1, 1, 2001)[:, None]
    _, arms_e = path(xe)

    def rms(f):
        return np.sqrt(np.mean((-(design_matrices(xe, f.exponents)[1][0] @ f.coefficients) - arms_e[:, 0, 0]) ** 2))

    assert rms(screened) < 0.8 * rms(trimmed), (rms(screened), rms(trimmed))


def test_evaluate_matches_known_geometry(ms):
    rng = np.random.default_rng(10)
    q = rng.uniform(RANGES[:, 0], RANGES[:, 1], size=(200, 3))
    lengths, arms = ms.evaluate(q)
    ref_l, ref_r = _path_lengths(q)
    assert lengths.shape == (200, 2) and arms.shape == (200, 2, 3)
    assert np.sqrt(np.mean((lengths - ref_l) ** 2)) < 1e-5
    assert np.sqrt(np.mean((arms - ref_r) ** 2)) < 1e-4
    assert np.all(arms[:, 1, :2] == 0) and np.all(arms[:, 0, 2] == 0)  # zero where not spanned
    l1, r1 = ms.evaluate(q[3])
    np.testing.assert_allclose(l1, lengths[3])
    np.testing.assert_allclose(r1, arms[3])


def test_moment_arm_is_minus_analytic_derivative(ms):
    q = np.array([[0.3, 1.1, 0.2], [1.5, 0.4, -0.6]])
    _, arms = ms.evaluate(q)
    h = 1e-6
    for j in range(3):
        qp = q.copy()
        qp[:, j] += h
        np.testing.assert_allclose(-(ms.evaluate(qp)[0] - ms.evaluate(q)[0]) / h, arms[:, :, j], atol=1e-7)


def test_lengths_and_rates(ms):
    q = np.array([[0.3, 1.1, 0.2]])
    qdot = np.array([[2.0, -3.0, 1.0]])
    lengths, rates = ms.lengths_and_rates(q, qdot)
    dt = 1e-7
    np.testing.assert_allclose(rates, (ms.evaluate(q + dt * qdot)[0] - lengths) / dt, atol=1e-6)
    with pytest.raises(InputError):
        ms.lengths_and_rates(q, qdot[:, :2])


def test_roundtrip_json_subset_scaled_index(ms):
    d = json.loads(json.dumps(ms.to_dict()))
    ms2 = MuscleSet.from_dict(d)
    q = np.array([[0.1, 0.2, 0.3]])
    np.testing.assert_array_equal(ms2.evaluate(q)[0], ms.evaluate(q)[0])
    assert ms2.names == ms.names and ms2.fit_report["bflh_r"]["degree"] == ms.fit_report["bflh_r"]["degree"]
    sub = ms.subset(["soleus_r"])
    assert sub.coordinate_names == ("ankle_angle_r",)
    np.testing.assert_allclose(sub.evaluate(q[:, 2:])[0][0, 0], ms.evaluate(q)[0][0, 1])
    s = ms.scaled(np.array([1.1, 0.9]), 2.0)
    np.testing.assert_allclose(s.evaluate(q)[0], ms.evaluate(q)[0] * [1.1, 0.9])
    np.testing.assert_allclose(s.evaluate(q)[1], ms.evaluate(q)[1] * np.array([1.1, 0.9])[:, None])
    np.testing.assert_allclose(s.optimal_fiber_length, ms.optimal_fiber_length * [1.1, 0.9])
    np.testing.assert_allclose(s.tendon_slack_length, ms.tendon_slack_length * [1.1, 0.9])
    np.testing.assert_allclose(s.max_isometric_force, ms.max_isometric_force * 2.0)
    assert ms.index("soleus_r") == 1
    assert ms.spanned.tolist() == [[True, True, False], [False, False, True]]
    w = ms.volume_weights()
    assert w[1] / w[0] == pytest.approx(6000 * 0.044 / (900 * 0.10)) and w.mean() == pytest.approx(1.0)


def test_errors_name_what_is_wrong(ms):
    with pytest.raises(ModelError, match="no muscle named 'vaslat_r'"):
        ms.index("vaslat_r")
    with pytest.raises(InputError, match="expected q of shape"):
        ms.evaluate(np.zeros((4, 2)))
    with pytest.raises(InputError):
        ms.scaled(-1.0, 1.0)
    with pytest.raises(ModelError, match="malformed muscle data"):
        MuscleSet.from_dict({"muscles": []})
    with pytest.raises(ModelError, match="expected shape"):
        MuscleSet(names=("a",), coordinate_names=(), max_isometric_force=[1.0, 2.0], optimal_fiber_length=[1.0],
                  tendon_slack_length=[1.0], pennation_at_optimal=[0.0], max_contraction_velocity=[10.0],
                  polynomials=(MusclePolynomial((), np.zeros((1, 0), int), np.ones(1)),),
                  coordinate_centre=[], coordinate_scale=[])


def test_moment_arm_report(ms):
    poses = {"hip_flexion_r": np.array([0.2, 0.4]), "knee_angle_r": np.array([1.0, 0.5]),
             "ankle_angle_r": np.array([0.1, -0.2]), "pelvis_tx": np.array([0.0, 1.0])}
    rep = moment_arm_report(ms, poses)
    assert len(rep) == 2 and set(rep[0]["muscles"]) == {"bflh_r", "soleus_r"}
    assert set(rep[1]["muscles"]["bflh_r"]["moment_arms"]) == {"hip_flexion_r", "knee_angle_r"}
    lengths, arms = ms.evaluate(np.array([[0.4, 0.5, -0.2]]))
    assert rep[1]["muscles"]["soleus_r"]["length"] == pytest.approx(lengths[0, 1])
    assert rep[1]["muscles"]["soleus_r"]["moment_arms"]["ankle_angle_r"] == pytest.approx(arms[0, 1, 2])
    json.dumps(rep)
    with pytest.raises(InputError, match="ankle_angle_r"):
        moment_arm_report(ms, {"hip_flexion_r": [0.1], "knee_angle_r": [0.2]})


def test_handsfield_factor():
    assert handsfield_strength_factor(1.75, 70.0, 1.75, 70.0) == pytest.approx(1.0)
    expected = (47.0 * 1.80 * 75.0 + 1285.0) / (47.0 * 1.70 * 62.6 + 1285.0)
    assert handsfield_strength_factor(1.80, 75.0, 1.70, 62.6) == pytest.approx(expected)
    with pytest.raises(InputError, match="metres"):
        handsfield_strength_factor(180.0, 75.0, 1.7, 62.6)
    with pytest.raises(InputError):
        handsfield_strength_factor(1.8, -1.0, 1.7, 62.6)


def test_evaluate_compact_matches_dense(ms):
    rng = np.random.default_rng(11)
    q = rng.uniform(RANGES[:, 0], RANGES[:, 1], size=(300, 3))  # > one internal chunk
    lengths, arms = ms.evaluate(q)
    lc, pairs = ms.evaluate_compact(q)
    mi, ci = ms.moment_arm_pairs
    assert sorted(zip(mi.tolist(), ci.tolist())) == [(0, 0), (0, 1), (1, 2)]
    np.testing.assert_array_equal(lc, lengths)
    np.testing.assert_array_equal(pairs, arms[:, mi, ci])


def test_length_factors_from_segment_scales(ms):
    with pytest.raises(ModelError, match="path_bodies"):
        ms.length_factors_from_segment_scales({"femur_r": 1.1})
    d = ms.to_dict()
    d["muscles"][0]["path_bodies"] = {"pelvis": 0.25, "tibia_r": 0.75}
    d["muscles"][1]["path_bodies"] = {"tibia_r": 0.5, "calcn_r": 0.5}
    ms2 = MuscleSet.from_dict(json.loads(json.dumps(d)))
    f = ms2.length_factors_from_segment_scales({"pelvis": 1.2, "tibia_r": 1.0})
    np.testing.assert_allclose(f, [0.25 * 1.2 + 0.75, 1.0])
    assert ms2.subset(["soleus_r"]).path_bodies == ({"tibia_r": 0.5, "calcn_r": 0.5},)


def test_single_pose_plan_matches_batch_plan_on_default_model():
    """The one-pose path (length coefficients times monomial derivatives, sides stacked) gives the batch path's
    lengths and moment arms to round-off on the default model (302 muscles, span groups cut into degree bands,
    degrees 2-15), for evaluate and evaluate_compact, and on a subset whose groups have other shapes."""
    from takeoff.model import load_model

    full = load_model().require_muscles()
    rng = np.random.default_rng(5)
    for muscles in (full, full.subset(["gaslat_r", "soleus_r", "bflh_l", "rect_abd_r", "LD_L1_l"])):
        lo = muscles.coordinate_centre - muscles.coordinate_scale
        q = rng.uniform(lo, muscles.coordinate_centre + muscles.coordinate_scale,
                        size=(20, len(muscles.coordinate_names)))
        lengths, arms = muscles.evaluate(q)
        _, pairs = muscles.evaluate_compact(q)
        assert np.ptp(lengths, axis=0).min() > 0  # the poses do move every muscle
        for i in range(len(q)):
            l1, a1 = muscles.evaluate(q[i])
            lc1, p1 = muscles.evaluate_compact(q[i])
            np.testing.assert_allclose(l1, lengths[i], rtol=0, atol=1e-13)
            np.testing.assert_allclose(a1, arms[i], rtol=0, atol=1e-12)
            np.testing.assert_array_equal(lc1, l1)
            np.testing.assert_allclose(p1, pairs[i], rtol=0, atol=1e-12)
            l2, a2 = muscles.evaluate(q[i:i + 1])               # a (1, n_coordinates) batch takes the same path
            assert l2.shape == (1,) + l1.shape and a2.shape == (1,) + a1.shape
            np.testing.assert_array_equal(l2[0], l1)
            np.testing.assert_array_equal(muscles.evaluate_compact(q[i:i + 1])[1][0], p1)


VASLAT_CURVES = {"ActiveForceLengthCurve": {"min_norm_active_fiber_length": 0.25, "minimum_value": 0.0},
                 "ForceVelocityCurve": {},
                 "FiberForceLengthCurve": {"strain_at_zero_force": -0.1, "strain_at_one_norm_force": 0.6}}


def test_curve_properties_roundtrip_subset_scaled_and_old_files(ms):
    import copy

    d = ms.to_dict()
    assert ms.curve_properties == () and all("curves" not in mu for mu in d["muscles"])
    stored = MuscleSet.from_dict({**d, "muscles": [{**d["muscles"][0], "curves": VASLAT_CURVES},
                                                   {**d["muscles"][1], "curves": {}}]})
    assert stored.curve_properties == (VASLAT_CURVES, {})
    back = MuscleSet.from_dict(json.loads(json.dumps(stored.to_dict())))
    assert back.curve_properties == (VASLAT_CURVES, {})
    assert [mu["curves"] for mu in stored.to_dict()["muscles"]] == [VASLAT_CURVES, {}]
    assert stored.subset(["soleus_r", "bflh_r"]).curve_properties == ({}, VASLAT_CURVES)
    assert stored.subset(["soleus_r"]).curve_properties == ({},)
    assert stored.scaled(np.array([1.1, 0.9]), 2.0).curve_properties == stored.curve_properties
    # an old file (no "curves" anywhere) loads with the properties unknown, and stays so through to_dict
    old = MuscleSet.from_dict(json.loads(json.dumps(d)))
    assert old.curve_properties == () and old.subset(["bflh_r"]).curve_properties == ()
    assert all("curves" not in mu for mu in old.to_dict()["muscles"])
    # copied: not shared with the caller's dicts
    given = copy.deepcopy(VASLAT_CURVES)
    own = _with_curve_properties(ms, (given, None))
    given["ActiveForceLengthCurve"]["minimum_value"] = 0.5
    assert own.curve_properties == (VASLAT_CURVES, {})
    json.dumps(own.to_dict())
    with pytest.raises(ModelError, match="1 entries for 2 muscles"):
        _with_curve_properties(ms, ({},))
    with pytest.raises(ModelError, match=r"curve_properties\[0\]"):
        MuscleSet.from_dict({**d, "muscles": [{**d["muscles"][0], "curves": {"ActiveForceLengthCurve": "x"}},
                                              d["muscles"][1]]})


def _with_curve_properties(ms: MuscleSet, curve_properties) -> MuscleSet:
    import dataclasses

    return MuscleSet(**{f.name: getattr(ms, f.name) for f in dataclasses.fields(ms) if f.name != "curve_properties"},
                     curve_properties=curve_properties)


def test_single_pose_plan_is_thread_safe():
    """The one-pose and the batch plans keep their work arrays per thread: poses evaluated at once in several
    threads, one or several per call, give the batch results, and a returned array is not overwritten by the
    next call."""
    from concurrent.futures import ThreadPoolExecutor

    from takeoff.model import load_model

    ms = load_model().require_muscles()
    rng = np.random.default_rng(6)
    q = rng.uniform(ms.coordinate_centre - ms.coordinate_scale, ms.coordinate_centre + ms.coordinate_scale,
                    size=(64, len(ms.coordinate_names)))
    lengths, _ = ms.evaluate(q)

    def one(i):
        return [ms.evaluate_compact(q[i])[0] for _ in range(20)][-1]

    with ThreadPoolExecutor(4) as pool:
        got = list(pool.map(one, range(len(q))))
    np.testing.assert_allclose(np.array(got), lengths, rtol=0, atol=1e-10)  # blended: halves of 10-100 m terms

    def batch(i):  # 8 poses (the compiled kernel where built) and 40 (the batch plan's per-thread buffers)
        rows = [(i * 8 + np.arange(8)) % len(q), (i * 40 + np.arange(40)) % len(q)]
        return [(r, [ms.evaluate_compact(q[r]) for _ in range(5)][-1][0]) for r in rows]

    with ThreadPoolExecutor(4) as pool:
        for pairs in pool.map(batch, range(16)):
            for rows, got_rows in pairs:
                np.testing.assert_allclose(got_rows, lengths[rows], rtol=0, atol=1e-10)
    first = ms.evaluate(q[0])[0]
    ms.evaluate(q[1])
    np.testing.assert_allclose(first, lengths[0], rtol=0, atol=1e-10)


def test_muscle_set_pickles_after_a_single_pose_call():
    """Process pools and Dask pickle the model: the one-pose plan's per-thread buffers must not stop that."""
    import copy
    import pickle

    from takeoff.model import load_model

    model = load_model()
    ms = model.require_muscles()
    q = ms.coordinate_centre + 0.05
    want = ms.evaluate(q)[0]
    back = pickle.loads(pickle.dumps(model)).require_muscles()
    np.testing.assert_array_equal(back.evaluate(q)[0], want)
    np.testing.assert_array_equal(copy.deepcopy(ms).evaluate(q)[0], want)


def test_default_branch_separates_a_switched_path_and_the_fit_follows_it():
    """A path that OpenSim switches to another branch (2 cm longer) beyond x0 = 0.4 over a quarter of the
    samples: the branch holding the default pose is found from the samples' own moment arms, and the fit on it
    is exact where the fit over every sample is pulled between the two."""
    from takeoff.model.path_branches import default_branch

    rng = np.random.default_rng(7)
    x = rng.uniform(-1, 1, size=(900, 2))
    scale = np.array([1.2, 0.8])
    smooth = 0.3 + 0.03 * x[:, 0] - 0.01 * x[:, 1] + 0.004 * x[:, 0] * x[:, 1]
    arms = -np.stack([(0.03 + 0.004 * x[:, 1]) / scale[0], (-0.01 + 0.004 * x[:, 0]) / scale[1]], axis=1)
    switched = (x[:, 0] > 0.4) & (x[:, 1] > -0.5)  # a region whose edge ends inside the domain
    lengths = np.stack([smooth + 0.02 * switched, smooth], axis=1)
    ma = np.stack([arms, arms], axis=1)
    branch = default_branch(x, lengths, ma, scale, start=np.zeros(2))
    assert branch[:, 1].all()                                   # the smooth twin keeps every sample
    assert not branch[switched, 0].any()                        # the switched region is left out ...
    assert branch[~switched, 0].mean() > 0.9                    # ... and little else
    fit_all = fit_group(x, lengths[:, :1], ma[:, :1], scale, degrees=(2, 3))[0]
    fit_branch = fit_group(x, lengths[:, :1], ma[:, :1], scale, degrees=(2, 3), valid=branch[:, :1],
                           off_branch_weight=0.0)[0]
    assert fit_branch.length_rms < 1e-6 and fit_branch.moment_arm_rms < 1e-6
    assert fit_all.length_rms > 1e-4
    assert fit_branch.nonsmooth_fraction > 0.2                  # the other branch is reported, not hidden
    # the default: the other branch's lengths enter with a small weight, so the polynomial stays between the two
    # branches there (no free extrapolation) and close to exact on the default one
    held = fit_group(x, lengths[:, :1], ma[:, :1], scale, degrees=(2, 3), valid=branch[:, :1])[0]
    values, _ = design_matrices(x, held.exponents)
    fitted = values @ held.coefficients
    assert held.length_rms < 1e-3 and fit_all.length_rms > 3 * held.length_rms
    assert np.all((fitted[switched] > smooth[switched] - 1e-3) & (fitted[switched] < smooth[switched] + 0.021))
