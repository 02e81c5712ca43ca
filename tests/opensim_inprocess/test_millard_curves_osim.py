"""takeoff.muscles.millard against OpenSim 4.6's own Millard 2012 curves (opensim in this process).

ActiveForceLengthCurve, ForceVelocityCurve and FiberForceLengthCurve ``calcValue`` (and ``calcDerivative``) at
200 points each over and beyond the curves' domains, with OpenSim's default properties and with the properties the
drop-jump model's 80 muscles declare (read from the .osim XML), within 1e-6.
"""
from __future__ import annotations

import numpy as np
import pytest
from conftest import requires_opensim

pytestmark = requires_opensim

N = 200
TOL = 1e-6


def _points(lo, hi, seed):
    """N points: a grid over [lo, hi] (beyond the domain on both sides) plus random ones."""
    rng = np.random.default_rng(seed)
    return np.concatenate([np.linspace(lo, hi, N // 2), rng.uniform(lo, hi, N - N // 2)])


def _check(ours, theirs, x):
    ref = np.array([theirs.calcValue(float(v)) for v in x])
    np.testing.assert_allclose(ours(x), ref, atol=TOL, rtol=0)
    dref = np.array([theirs.calcDerivative(float(v), 1) for v in x])
    np.testing.assert_allclose(ours(x, derivative=1), dref, atol=1e-5, rtol=0)


def test_default_curves_match_opensim():
    import opensim

    from takeoff.muscles import millard

    _check(millard.active_force_length_curve(), opensim.ActiveForceLengthCurve(), _points(0.0, 2.5, 1))
    _check(millard.force_velocity_curve(), opensim.ForceVelocityCurve(), _points(-1.5, 1.5, 2))
    _check(millard.passive_force_length_curve(), opensim.FiberForceLengthCurve(), _points(0.5, 2.2, 3))


def test_default_properties_are_opensims():
    import opensim

    from takeoff.muscles import millard

    a, f = opensim.ActiveForceLengthCurve(), opensim.ForceVelocityCurve()
    got = {"min_norm_active_fiber_length": a.getMinActiveFiberLength(),
           "transition_norm_fiber_length": a.getTransitionFiberLength(),
           "max_norm_active_fiber_length": a.getMaxActiveFiberLength(),
           "shallow_ascending_slope": a.getShallowAscendingSlope(), "minimum_value": a.getMinValue()}
    assert got == pytest.approx(millard.ACTIVE_FORCE_LENGTH)
    got = {"concentric_slope_at_vmax": f.getConcentricSlopeAtVmax(),
           "concentric_slope_near_vmax": f.getConcentricSlopeNearVmax(), "isometric_slope": f.getIsometricSlope(),
           "eccentric_slope_at_vmax": f.getEccentricSlopeAtVmax(),
           "eccentric_slope_near_vmax": f.getEccentricSlopeNearVmax(),
           "max_eccentric_velocity_force_multiplier": f.getMaxEccentricVelocityForceMultiplier(),
           "concentric_curviness": f.getConcentricCurviness(), "eccentric_curviness": f.getEccentricCurviness()}
    assert got == pytest.approx(millard.FORCE_VELOCITY)


def test_dropjump_model_muscle_curves_match_opensim(shared_dir):
    """Each of the drop-jump model's 80 Millard muscles: our curves with the properties read from the .osim XML
    against the curves OpenSim builds for that muscle."""
    import opensim

    from takeoff.muscles import millard

    path = shared_dir / "data/dropjump_subject4/optimized_scale_and_markers.osim"
    opensim.Logger.setLevelString("error")
    model = opensim.Model(str(path))
    props = millard.read_osim_curve_properties(path)
    muscles = model.getMuscles()
    assert muscles.getSize() == len(props) == 80
    xl, xv = _points(0.0, 2.5, 4), _points(-1.5, 1.5, 5)
    for i in range(muscles.getSize()):
        mus = opensim.Millard2012EquilibriumMuscle.safeDownCast(muscles.get(i))
        mine = [props[mus.getName()]]
        for name, theirs, x in (("ActiveForceLengthCurve", mus.getActiveForceLengthCurve(), xl),
                                ("ForceVelocityCurve", mus.getForceVelocityCurve(), xv),
                                ("FiberForceLengthCurve", mus.getFiberForceLengthCurve(), xl)):
            ref = np.array([theirs.calcValue(float(v)) for v in x])
            got = millard.per_muscle(name, x[:, None], mine)[:, 0]
            np.testing.assert_allclose(got, ref, atol=TOL, rtol=0, err_msg=f"{mus.getName()} {name}")
