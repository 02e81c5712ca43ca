"""The compiled one-pose kernel (takeoff.model._muscle_kernel) against the NumPy single-pose plan.

Both code paths of the kernel (AVX2+FMA where the processor has them, plain C) are checked; the extension is built
by `pip install` (setup.py) and the tests skip, saying so, where it was not built.
"""
from __future__ import annotations

import numpy as np
import pytest

from takeoff.model.muscle_evaluation import SinglePosePlan
from takeoff.model.muscle_fit import monomial_exponents
from takeoff.model.muscles import MuscleSet, MusclePolynomial

kernel = pytest.importorskip("takeoff.model._muscle_kernel",
                             reason="the C extension was not built (pip install -e . with a C compiler)")


def _instruction_sets() -> list[str]:
    """The kernel's code paths this processor can run."""
    out = ["c"]
    before = kernel.instruction_set
    try:
        kernel.set_instruction_set("avx2+fma")
        out.append("avx2+fma")
    except ValueError:
        pass
    finally:
        kernel.set_instruction_set(before)
    return out


@pytest.fixture(params=_instruction_sets())
def instruction_set(request):
    before = kernel.set_instruction_set(request.param)
    yield request.param
    kernel.set_instruction_set(before)


def _random_set(rng) -> MuscleSet:
    """Muscles over spans of 1, 3, 4, 7 and 9 coordinates (Z rows of 4, 8 and 12 doubles: the 12 takes the
    generic loop), groups of 1 to 15 members (the AVX blocks of 8, 4, 2 and 1 all run) and degree bands."""
    c = 12
    spans = [((0,), 6, 3), ((1, 2, 3), 8, 15), ((1, 2, 3), 3, 2), ((4, 5, 6, 7), 5, 6),
             ((0, 4, 5, 6, 8, 9, 10), 4, 5), ((0, 1, 2, 3, 4, 5, 6, 7, 11), 3, 3)]
    polys = []
    for span, degree, members in spans:
        exps = monomial_exponents(len(span), degree)
        for _ in range(members):
            keep = rng.random(len(exps)) < 0.8
            keep[0] = True
            polys.append(MusclePolynomial(span, exps[keep], rng.normal(0.0, 0.05, keep.sum())))
    m = len(polys)
    return MuscleSet(names=tuple(f"m{i}" for i in range(m)), coordinate_names=tuple(f"q{j}" for j in range(c)),
                     max_isometric_force=np.full(m, 500.0), optimal_fiber_length=np.full(m, 0.1),
                     tendon_slack_length=np.full(m, 0.2), pennation_at_optimal=np.zeros(m),
                     max_contraction_velocity=np.full(m, 10.0), polynomials=tuple(polys),
                     coordinate_centre=rng.normal(0.0, 0.3, c), coordinate_scale=rng.uniform(0.5, 1.5, c))


def _default_set() -> MuscleSet:
    from takeoff.model import load_model

    return load_model().require_muscles()


@pytest.mark.parametrize("which", ["random", "default model"])
def test_kernel_gives_the_numpy_plan_to_round_off(which, instruction_set):
    rng = np.random.default_rng(11)
    ms = _random_set(rng) if which == "random" else _default_set()
    compiled = SinglePosePlan(ms._blends.view, ms._plan.ma_dst)  # the plans see blended muscles as two halves
    numpy_plan = SinglePosePlan(ms._blends.view, ms._plan.ma_dst, kernel=False)
    assert compiled.uses_kernel and not numpy_plan.uses_kernel
    q = rng.uniform(ms.coordinate_centre - ms.coordinate_scale, ms.coordinate_centre + ms.coordinate_scale,
                    size=(30, len(ms.coordinate_names)))
    got = np.array([compiled.outputs(p).copy() for p in q])
    want = np.array([numpy_plan.outputs(p).copy() for p in q])
    assert np.ptp(want, axis=0).max() > 0.01   # the poses move the outputs
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-12 * max(1.0, np.abs(want).max()))
    # and the whole evaluate() (kernel by default) against the batch plan, which never uses it
    lengths, arms = ms.evaluate(q)
    for i in (0, 7, 29):
        l1, a1 = ms.evaluate(q[i])
        np.testing.assert_allclose(l1, lengths[i], rtol=0, atol=1e-12)
        np.testing.assert_allclose(a1, arms[i], rtol=0, atol=1e-11)


def test_kernel_refuses_buffers_that_do_not_match_its_program():
    ms = _random_set(np.random.default_rng(3))
    plan = SinglePosePlan(ms._blends.view, ms._plan.ma_dst)
    program, constants = plan._program, plan._constants
    q, work, out = ms.coordinate_centre.copy(), np.empty(plan._n_work), np.empty(plan.n_out)
    kernel.poses(program, constants, q, work, out)
    two = np.empty(2 * plan.n_out)
    kernel.poses(program, constants, np.stack([q, q + 0.1]), work, two)   # poses (2, c) into (2, n_out)
    np.testing.assert_array_equal(two[:plan.n_out], out)
    with pytest.raises(ValueError, match="does not match"):
        kernel.poses(program, constants, q[:-1], work, out)          # a pose of the wrong size
    with pytest.raises(ValueError, match="does not match"):
        kernel.poses(program, constants, np.stack([q, q]), work, out)  # two poses, room for one
    with pytest.raises(ValueError, match="does not match"):
        kernel.poses(program, constants, q, work[:10], out)           # too little work space
    with pytest.raises(ValueError, match="does not match"):
        kernel.poses(program, constants, q, work, out[:-1])           # outputs too short
    with pytest.raises(TypeError, match="program"):
        kernel.poses(program.astype(np.int64), constants, q, work, out)
    with pytest.raises(ValueError, match="contiguous"):
        kernel.poses(program, constants, q, work, np.empty(2 * plan.n_out)[::2])
    bad = program.copy()
    last_span = 4 + 6 * (int(bad[2]) - 1)  # header (c, n_out, n_spans, n_groups), then the span records
    rec_off, n_terms = int(bad[last_span + 3]), int(bad[last_span])
    bad[rec_off + n_terms - 1] = (n_terms + 5) << 5                       # a parent after its monomial
    with pytest.raises(ValueError, match="does not match"):
        kernel.check(bad, constants, q, work, out)
    with pytest.raises(ValueError, match="'c' or 'avx2\\+fma'"):
        kernel.set_instruction_set("sse9")


def test_a_set_without_muscles_or_coordinates_evaluates_to_empty_arrays():
    """Nothing for the kernel to do (an imported model without muscles): the plans return empty outputs."""
    e = np.empty(0)
    empty = MuscleSet(names=(), coordinate_names=(), max_isometric_force=e, optimal_fiber_length=e,
                      tendon_slack_length=e, pennation_at_optimal=e, max_contraction_velocity=e, polynomials=(),
                      coordinate_centre=e, coordinate_scale=e)
    for n in (1, 2, 40):
        lengths, arms = empty.evaluate(np.zeros((n, 0)))
        assert lengths.shape == (n, 0) and arms.shape == (n, 0, 0)
        assert empty.evaluate_compact(np.zeros((n, 0)))[1].shape == (n, 0)
    assert not empty._single().uses_kernel
    no_coordinates = _default_set().subset([])
    assert no_coordinates.evaluate(np.zeros((3, len(no_coordinates.coordinate_names))))[0].shape == (3, 0)
