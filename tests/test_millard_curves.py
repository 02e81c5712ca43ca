"""Millard 2012 curves (takeoff.muscles.millard) against their defining properties and OpenSim 4.6 values.

No opensim import here: the OpenSim values are hard-coded (tests/opensim_inprocess/test_millard_curves_osim.py
compares against opensim itself at 600 points).
"""
from __future__ import annotations

import numpy as np
import pytest

from takeoff.muscles import millard

# OpenSim 4.6 (Python package opensim 4.6), calcValue of default-constructed ActiveForceLengthCurve(),
# ForceVelocityCurve(), FiberForceLengthCurve(), and of ActiveForceLengthCurve(0.25, 0.77, 1.9, 0.75, 0.0), the
# active force-length properties of every muscle of dropjump_subject4/optimized_scale_and_markers.osim.
OSIM_ACTIVE_FORCE_LENGTH = [
    (0.3, 0.1), (0.45, 0.10000418040849339), (0.6, 0.4511018783255816), (0.75, 0.8260375363513255),
    (0.9, 0.9567598325429589), (1.0, 1.0), (1.2, 0.823680970871459), (1.34, 0.6279398833580132),
    (1.6, 0.2636616762635045), (2.0, 0.1)]
OSIM_ACTIVE_FORCE_LENGTH_DROPJUMP = [
    (0.3, 0.013814140735836812), (0.45, 0.307780057261813), (0.6, 0.6190281092381013),
    (0.75, 0.848289663878955), (0.9, 0.9624369240686057), (1.0, 1.0), (1.2, 0.8427783429003511),
    (1.34, 0.6686910461709787), (1.6, 0.34376507463461686), (2.0, 0.0)]
DROPJUMP_AFL = dict(min_norm_active_fiber_length=0.25, transition_norm_fiber_length=0.77,
                    max_norm_active_fiber_length=1.9, shallow_ascending_slope=0.75, minimum_value=0.0)
OSIM_FORCE_VELOCITY = [
    (-1.2, 0.0), (-1.0, 0.0), (-0.95, 0.0028515625000000164), (-0.6, 0.10408841810335902),
    (-0.2, 0.4518981699924525), (0.0, 1.0), (0.1, 1.225153837753858), (0.5, 1.3311315693144758),
    (0.95, 1.3991328124999998), (1.2, 1.4)]
OSIM_FIBER_FORCE_LENGTH = [
    (0.9, 0.0), (1.0, 0.0), (1.02, 0.000877438740108086), (1.1, 0.01704483509737836),
    (1.3, 0.12611118348262854), (1.5, 0.4602615047912092), (1.65, 0.857425125459553), (1.7, 1.0),
    (1.8, 1.285714285714286), (2.0, 1.8571428571428572)]


@pytest.mark.parametrize("fn, table, props", [
    (millard.active_force_length, OSIM_ACTIVE_FORCE_LENGTH, {}),
    (millard.active_force_length, OSIM_ACTIVE_FORCE_LENGTH_DROPJUMP, DROPJUMP_AFL),
    (millard.force_velocity, OSIM_FORCE_VELOCITY, {}),
    (millard.passive_force_length, OSIM_FIBER_FORCE_LENGTH, {}),
])
def test_values_match_opensim(fn, table, props):
    x, y = np.array(table).T
    np.testing.assert_allclose(fn(x, **props), y, atol=1e-6, rtol=0)


def test_defaults_are_opensims():
    assert millard.ACTIVE_FORCE_LENGTH["min_norm_active_fiber_length"] == pytest.approx(0.4441)
    assert millard.FORCE_VELOCITY["max_eccentric_velocity_force_multiplier"] == 1.4
    c = millard.passive_force_length_curve()
    assert (c.x0, c.x1, c.dydx1) == pytest.approx((1.0, 1.7, 2.0 / 0.7))


def test_known_values():
    assert millard.active_force_length(1.0) == pytest.approx(1.0, abs=1e-12)
    assert millard.active_force_length(1.0, **DROPJUMP_AFL) == pytest.approx(1.0, abs=1e-12)
    assert millard.force_velocity(0.0) == pytest.approx(1.0, abs=1e-12)
    assert millard.force_velocity(-1.0) == pytest.approx(0.0, abs=1e-12)     # maximal shortening velocity
    assert millard.force_velocity(-1.5) == pytest.approx(0.0, abs=1e-12)     # concentric_slope_at_vmax = 0
    assert millard.force_velocity(1.0) == pytest.approx(1.4, abs=1e-12)      # eccentric asymptote
    assert millard.force_velocity(3.0) == pytest.approx(1.4, abs=1e-12)
    assert millard.force_velocity(1.0, max_eccentric_velocity_force_multiplier=1.8) == pytest.approx(1.8)
    # passive: 0 below its slack length 1 + strain_at_zero_force, 1 at 1 + strain_at_one_norm_force
    assert np.all(millard.passive_force_length(np.linspace(0.0, 1.0, 50)) == 0.0)
    assert millard.passive_force_length(1.7) == pytest.approx(1.0, abs=1e-12)
    assert np.all(millard.passive_force_length(np.linspace(0.5, 0.9, 9), strain_at_zero_force=-0.1) == 0.0)
    assert millard.passive_force_length(0.95, strain_at_zero_force=-0.1) > 0.0
    # the active curve's floor: minimum_value below and above the active range
    assert millard.active_force_length(0.2) == pytest.approx(0.1) and millard.active_force_length(2.5) == 0.1


def test_shapes_and_element_wise():
    x = np.linspace(0.3, 1.9, 24).reshape(2, 3, 4)
    for fn in (millard.active_force_length, millard.passive_force_length):
        out = fn(x)
        assert out.shape == x.shape
        np.testing.assert_allclose(out.ravel(), [fn(v) for v in x.ravel()], atol=1e-14)
    assert np.shape(millard.force_velocity(0.3)) == ()
    assert millard.force_velocity(np.zeros((0, 3))).shape == (0, 3)


@pytest.mark.parametrize("curve", [millard.active_force_length_curve(), millard.force_velocity_curve(),
                                   millard.passive_force_length_curve(),
                                   millard.active_force_length_curve(**DROPJUMP_AFL)])
def test_continuous_with_smooth_derivative_at_segment_joints(curve):
    joints = np.concatenate([curve.ctrl_x[:, 0], curve.ctrl_x[-1:, 5]])
    h = 1e-7
    for xj in joints:
        left, right = curve(np.array([xj - h, xj + h]))
        assert abs(right - left) < 1e-5
        d_left, d_right = curve(np.array([xj - h, xj + h]), derivative=1)
        assert abs(d_right - d_left) < 1e-4 * max(1.0, abs(d_left))
    # the derivative is the slope of the values
    x = np.linspace(curve.x0 - 0.1, curve.x1 + 0.1, 301)
    num = (curve(x + 1e-6) - curve(x - 1e-6)) / 2e-6
    np.testing.assert_allclose(curve(x, derivative=1), num, atol=1e-5)


def test_force_velocity_monotonic_and_active_force_length_unimodal():
    fv = millard.force_velocity(np.linspace(-1.0, 1.0, 2001))
    assert np.all(np.diff(fv) > 0)
    ln = np.linspace(0.5, 1.75, 2001)
    fl = millard.active_force_length(ln)
    peak = np.argmax(fl)
    assert ln[peak] == pytest.approx(1.0, abs=1e-3) and fl.max() <= 1.0 + 1e-12
    assert np.all(np.diff(fl[:peak]) >= 0) and np.all(np.diff(fl[peak:]) <= 0)


def test_per_muscle_properties_and_osim_reader(dropjump):
    props = millard.read_osim_curve_properties(dropjump / "optimized_scale_and_markers.osim")
    assert len(props) == 80
    vaslat = props["vaslat_r"]
    assert vaslat["ActiveForceLengthCurve"] == pytest.approx(DROPJUMP_AFL)
    assert vaslat["ForceVelocityCurve"]["max_eccentric_velocity_force_multiplier"] == pytest.approx(1.4)
    assert set(vaslat["FiberForceLengthCurve"]) == set(millard.FIBER_FORCE_LENGTH)
    x = np.array([[1.34, 1.34, 1.1]])
    out = millard.per_muscle("ActiveForceLengthCurve", x, [vaslat, None, {}])
    assert out[0, 0] == pytest.approx(0.6686910461709787, abs=1e-9)          # 0.669 with the model's curve
    assert out[0, 1] == pytest.approx(0.6279398833580132, abs=1e-9)          # 0.628 with OpenSim's defaults
    assert out[0, 2] == pytest.approx(millard.active_force_length(1.1))
    with pytest.raises(ValueError):
        millard.per_muscle("ActiveForceLengthCurve", x, [vaslat])
    with pytest.raises(TypeError):
        millard.active_force_length(1.0, not_a_property=1.0)


_OSIM = """<?xml version="1.0" encoding="UTF-8" ?>
<OpenSimDocument Version="40000"><Model name="two_knee_muscles"><ForceSet><objects>
<Millard2012EquilibriumMuscle name="vaslat_r"><ActiveForceLengthCurve name="vaslat_r_ActiveForceLengthCurve">
<min_norm_active_fiber_length>0.25</min_norm_active_fiber_length>
<transition_norm_fiber_length>0.77</transition_norm_fiber_length>
<max_norm_active_fiber_length>1.9</max_norm_active_fiber_length>
<shallow_ascending_slope>0.75</shallow_ascending_slope><minimum_value>0</minimum_value></ActiveForceLengthCurve>
<ForceVelocityCurve name="vaslat_r_ForceVelocityCurve"/><FiberForceLengthCurve name="vaslat_r_FiberForceLengthCurve">
<strain_at_zero_force>-0.1</strain_at_zero_force><strain_at_one_norm_force>0.6</strain_at_one_norm_force>
</FiberForceLengthCurve></Millard2012EquilibriumMuscle>
<Millard2012EquilibriumMuscle name="bfsh_r"><ActiveForceLengthCurve/><ForceVelocityCurve/><FiberForceLengthCurve/>
</Millard2012EquilibriumMuscle></objects></ForceSet></Model></OpenSimDocument>
"""


@pytest.fixture(scope="module")
def millard_model(tmp_path_factory):
    """Default skeleton with two Millard knee muscles whose source .osim declares vaslat_r's curve properties;
    the knee sweeps vaslat_r's fibre over l/lopt 1.0-1.4, where the curve families differ most."""
    from takeoff.model.model import load_model, save_model
    from takeoff.model.muscles import MusclePolynomial, MuscleSet

    folder = tmp_path_factory.mktemp("millard")
    osim = folder / "two_knee_muscles.osim"
    osim.write_text(_OSIM)
    base = load_model()
    ms = MuscleSet(names=("vaslat_r", "bfsh_r"), coordinate_names=("knee_angle_r",),
                   max_isometric_force=np.array([3000.0, 1500.0]), optimal_fiber_length=np.array([0.1, 0.1]),
                   tendon_slack_length=np.array([0.2, 0.2]), pennation_at_optimal=np.array([0.0, 0.0]),
                   max_contraction_velocity=np.array([10.0, 10.0]),
                   polynomials=(MusclePolynomial((0,), np.array([[0], [1]]), np.array([0.3, -0.04])),
                                MusclePolynomial((0,), np.array([[0], [1]]), np.array([0.3, 0.03]))),
                   coordinate_centre=np.zeros(1), coordinate_scale=np.ones(1),
                   muscle_classes=("Millard2012EquilibriumMuscle",) * 2, source=str(osim))
    path = folder / "model.json"
    save_model(base.with_muscles(ms), path)
    return path, base, osim


def test_so_cli_with_millard_curves(millard_model, tmp_path, capsys):
    import json

    import cli
    from takeoff.model.model import load_model
    from takeoff.muscles.from_model import model_curves
    from takeoff.muscles.static_optimisation import muscle_force_terms
    from takeoff.opensim_files import read_storage, write_storage

    path, base, osim = millard_model
    n = 30
    t = np.arange(n) / 100.0
    q = np.tile(np.asarray(base.default_q, float), (n, 1))
    k = base.coordinate_index("knee_angle_r")
    q[:, k] = -np.linspace(0.0, 1.0, n)                          # vaslat_r: l = 0.3 - 0.04 q -> l/lopt 1.0..1.4
    motion = write_storage(tmp_path / "q.mot", t, base.coordinate_names, q, title="Coordinates")
    tau = np.zeros((n, base.n_coordinates))
    tau[:, k] = 40.0
    names = [f"{c}_force" if c.startswith("pelvis_t") else f"{c}_moment" for c in base.coordinate_names]
    ident = write_storage(tmp_path / "id.sto", t, names, tau, title="Inverse Dynamics")
    acts = {}
    for curves, extra in (("degroote", []), ("millard", []), ("model", []),
                          ("millard", ["--curve-properties", "defaults"])):
        out = tmp_path / f"so_{curves}_{len(extra)}"
        rc = cli.main(["so", "--model", str(path), "--motion", str(motion), "--id", str(ident), "--out", str(out),
                       "--summary-json", str(out / "s.json"), "--filter-hz", "0", "--curves", curves, *extra])
        assert rc == 0
        text = capsys.readouterr().out
        summary = json.loads((out / "s.json").read_text())
        label = summary["settings"]["curves"]
        assert label in text
        if curves == "degroote":
            assert label == "De Groote et al. 2016"
        elif extra:
            assert label.startswith("Millard 2012") and label.endswith("curve properties: OpenSim defaults")
        else:
            assert label.startswith("Millard 2012") and osim.name in label
        bal = read_storage(out / "moment_balance.sto")
        assert np.abs(bal.column("knee_angle_r_error")).max() < 1e-4
        acts[(curves, len(extra))] = read_storage(out / "activations.sto").column("vaslat_r")
    assert model_curves(load_model(path).muscles) == "millard"
    np.testing.assert_allclose(acts[("model", 0)], acts[("millard", 0)])
    # the Millard curves give vaslat_r more force at long fibres than De Groote's: less activation for 40 N·m
    assert np.all(acts[("millard", 0)][-5:] < acts[("degroote", 0)][-5:] - 0.02)
    # the force terms are F0 f_L f_V cos(alpha) with the muscle's own curve (vaslat_r) and the defaults (bfsh_r)
    ms = load_model(path).muscles
    lengths, rates = np.array([[0.34, 0.28]]), np.array([[0.05, -0.05]])
    props = [millard.read_osim_curve_properties(osim)[name] for name in ms.names]
    active, passive, state = muscle_force_terms(ms, lengths, rates, curves="millard", curve_properties=props)
    assert state["norm_fibre_length"][0] == pytest.approx([1.4, 0.8])
    expected = [3000 * millard.active_force_length(1.4, **props[0]["ActiveForceLengthCurve"])
                * millard.force_velocity(0.05), 1500 * millard.active_force_length(0.8) * millard.force_velocity(-0.05)]
    np.testing.assert_allclose(active[0], expected, rtol=1e-12)
    np.testing.assert_allclose(passive[0], [3000 * millard.passive_force_length(1.4, strain_at_zero_force=-0.1,
                                                                               strain_at_one_norm_force=0.6), 0.0])
    from takeoff.errors import InputError
    with pytest.raises(InputError):
        muscle_force_terms(ms, lengths, rates, curves="hill")


def test_so_uses_curve_properties_stored_with_the_model(millard_model, tmp_path):
    """Properties stored in the MuscleSet (as ``takeoff model import`` keeps them) serve curves='millard' with
    no .osim anywhere: the model JSON moved to another folder, its source .osim gone. An explicit curve_source
    still wins."""
    import dataclasses

    from takeoff.model.model import load_model, save_model
    from takeoff.muscles.from_model import static_optimisation
    from takeoff.results import NamedArray

    path, base, osim = millard_model
    stored = millard.read_osim_curve_properties(osim)
    ms = load_model(path).muscles
    ms = dataclasses.replace(ms, curve_properties=tuple(stored[n] for n in ms.names),
                             source="../gone/two_knee_muscles.osim")
    moved = tmp_path / "elsewhere" / "model.json"
    moved.parent.mkdir()
    save_model(base.with_muscles(ms), moved)
    model = load_model(moved)
    assert model.muscles.curve_properties[0] == stored["vaslat_r"]
    n = 20
    q = np.tile(np.asarray(base.default_q, float), (n, 1))
    k = base.coordinate_index("knee_angle_r")
    q[:, k] = -np.linspace(0.0, 1.0, n)                          # vaslat_r at l/lopt 1.0..1.4
    qd = np.zeros_like(q)
    tau = np.zeros((n, base.n_coordinates))
    tau[:, k] = 40.0
    tau = NamedArray(tuple(base.coordinate_names), tau, "N·m")
    runs = {src: static_optimisation(model, q, qd, tau, curves="millard", curve_source=src)
            for src in (None, "defaults", str(osim))}
    assert runs[None].settings["curves"] == "Millard 2012 (OpenSim), curve properties: stored with the model"
    assert runs["defaults"].settings["curves"].endswith("curve properties: OpenSim defaults")
    assert runs[str(osim)].settings["curves"].endswith(f"curve properties: {osim.name}")
    np.testing.assert_allclose(runs[None].activations["vaslat_r"], runs[str(osim)].activations["vaslat_r"],
                               rtol=1e-9, atol=1e-12)
    # vaslat_r's stored curves differ from the defaults at long fibres: so do the activations
    diff = np.abs(runs[None].activations["vaslat_r"] - runs["defaults"].activations["vaslat_r"])
    assert diff[-5:].min() > 0.01
    # the same set without stored properties and its .osim gone falls back to the defaults, saying so
    bare = base.with_muscles(dataclasses.replace(ms, curve_properties=()))
    fallback = static_optimisation(bare, q, qd, tau, curves="millard")
    assert "not found" in fallback.settings["curves"]
    np.testing.assert_allclose(fallback.activations["vaslat_r"], runs["defaults"].activations["vaslat_r"])
