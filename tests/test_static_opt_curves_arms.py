"""Static optimisation: the model's own De Groote curves (OpenSim's active_force_width_scale), muscles that work off
their force-length curve, and coordinates driven by ideal torque actuators (the arms of a lower-limb model)."""
from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from takeoff.errors import InputError
from takeoff.muscles import curves
from takeoff.muscles.millard import DEGROOTE, read_osim_curve_properties
from takeoff.muscles.static_optimisation import (degroote_properties, muscle_force_terms, solve_static_optimisation,
                                                 solve_static_optimisation_forces)
from takeoff.opensim_files import read_storage

# OpenSim 4.6, DeGrooteFregly2016Muscle soleus_r of Model_Pose2Sim_muscles_flex.osim (active_force_width_scale 1.5):
# calcActiveForceLengthMultiplier(l) and calcForceVelocityMultiplier(v).
OSIM_FL_WIDTH_15 = {0.3: 0.09074976047837352, 0.5: 0.5838369206515921, 1.0: 1.0000000000000002,
                    1.3: 0.7936897180660011, 1.6: 0.3802428537960303, 2.0: 0.08033610986599568,
                    2.1: 0.05066200730076464, 2.4: 0.011395107382211517}
OSIM_FV = {-1.0: 0.0, -0.6: 0.1719636742834172, 0.0: 0.9999999999999999, 0.6: 1.6413188837395336,
           1.0: 1.7943429635553223}


def test_de_groote_curves_equal_opensim_with_the_width_scale():
    l = np.array(list(OSIM_FL_WIDTH_15))
    np.testing.assert_allclose(curves.active_force_length(l, 1.5), list(OSIM_FL_WIDTH_15.values()), rtol=1e-12)
    v = np.array(list(OSIM_FV))
    np.testing.assert_allclose(curves.force_velocity(v), list(OSIM_FV.values()), atol=1e-12)
    # width 1 at 2.1 optimal lengths is ~16x smaller: the soleus of the demo made no force because of it
    assert curves.active_force_length(2.1) < 0.004 < 0.05 < curves.active_force_length(2.1, 1.5)
    np.testing.assert_allclose(curves.active_force_length(np.array([[2.1, 2.1]]), np.array([1.0, 1.5])),
                               [[curves.active_force_length(2.1), OSIM_FL_WIDTH_15[2.1]]])


def test_osim_reader_keeps_the_de_groote_properties(tmp_path):
    path = tmp_path / "m.osim"
    path.write_text("""<?xml version="1.0"?><OpenSimDocument><Model><ForceSet><objects>
      <DeGrooteFregly2016Muscle name="soleus_r"><optimal_fiber_length>0.044</optimal_fiber_length>
        <active_force_width_scale>1.5</active_force_width_scale>
        <passive_fiber_strain_at_one_norm_force>0.7</passive_fiber_strain_at_one_norm_force>
      </DeGrooteFregly2016Muscle>
      <DeGrooteFregly2016Muscle name="plain_r"><optimal_fiber_length>0.1</optimal_fiber_length>
      </DeGrooteFregly2016Muscle></objects></ForceSet></Model></OpenSimDocument>""")
    props = read_osim_curve_properties(path)
    assert props["soleus_r"] == {DEGROOTE: {"active_force_width_scale": 1.5,
                                            "passive_fiber_strain_at_one_norm_force": 0.7}}
    assert props["plain_r"] == {DEGROOTE: {}}
    params = SimpleNamespace(names=("soleus_r", "plain_r", "none_r"), max_isometric_force=np.ones(3))
    width, strain = degroote_properties(params, props)
    np.testing.assert_allclose(width, [1.5, 1.0, 1.0])
    np.testing.assert_allclose(strain, [0.7, 0.6, 0.6])
    with pytest.raises(InputError):
        degroote_properties(params, "something")


def test_default_model_soleus_force_length_as_opensim():
    """The demo's in-run pose of A01_J1 frame 31 (ankle 24.6 deg dorsiflexion, knee 90 deg): OpenSim 4.6 on the
    source model gives soleus_r MTU 0.3677 m, l/lopt 2.100, f_L 0.0506, moment arm -33.2 mm. The default model
    has that path; with the source model's lengths (optimal fibre 0.044 m, tendon slack 0.2768 m) its curves give
    OpenSim's figures, and with its own, scaled by 1.106 to its geometry (takeoff.model.muscle_calibration), the
    fibre lies at 1.32 optimal lengths, where it makes 0.8 of its force."""
    from dataclasses import replace

    from takeoff.model import load_model

    model = load_model()
    ms = model.muscles
    i = ms.index("soleus_r")
    assert ms.curve_properties[i][DEGROOTE]["active_force_width_scale"] == 1.5
    q = np.asarray(model.default_q, dtype=float).copy()
    for name, value in (("hip_flexion_r", 1.8342), ("knee_angle_r", 1.6067), ("ankle_angle_r", 0.4295)):
        q[model.coordinate_index(name)] = value
    sel = [model.coordinate_names.index(c) for c in ms.coordinate_names]
    lengths, arms = ms.evaluate(q[None, sel])
    assert lengths[0, i] == pytest.approx(0.3677, abs=5e-4)
    factor = model.import_report["muscle_length_calibration"]["muscles"]["soleus_r"]["factor"]
    assert ms.optimal_fiber_length[i] == pytest.approx(0.044 * factor, rel=1e-9)
    assert ms.tendon_slack_length[i] == pytest.approx(0.27675587237597599 * factor, rel=1e-9)
    source = replace(ms, optimal_fiber_length=ms.optimal_fiber_length / factor,
                     tendon_slack_length=ms.tendon_slack_length / factor)
    _, _, state = muscle_force_terms(source, lengths, np.zeros_like(lengths))
    assert state["norm_fibre_length"][0, i] == pytest.approx(2.100, abs=0.01)
    assert state["force_length_multiplier"][0, i] == pytest.approx(0.0506, rel=0.05)
    _, _, paper = muscle_force_terms(source, lengths, np.zeros_like(lengths), curve_properties="defaults")
    assert paper["force_length_multiplier"][0, i] < 0.005
    _, _, own = muscle_force_terms(ms, lengths, np.zeros_like(lengths))
    assert own["norm_fibre_length"][0, i] == pytest.approx(1.32, abs=0.02)
    assert own["force_length_multiplier"][0, i] > 0.7


def _off_range_problem(n=4):
    """One knee: a strong muscle (A = 2000 N, r = 0.04 m) and one whose fibre is at 2.1 optimal lengths (the demo's
    soleus: f_L ~ 0.003 with width 1) with r = 0.04 m; the knee needs a little more than the strong one can give."""
    params = SimpleNamespace(names=("strong", "offcurve"), max_isometric_force=np.array([2000.0, 8000.0]),
                             optimal_fiber_length=np.array([0.1, 0.04]), tendon_slack_length=np.array([0.2, 0.2]),
                             pennation_at_optimal=np.zeros(2), max_contraction_velocity=np.full(2, 10.0),
                             curve_properties=())
    lengths = np.tile([0.3, 0.2 + 2.1 * 0.04], (n, 1))
    arms = np.zeros((n, 2, 1))
    arms[:, :, 0] = 0.04
    tau = np.full((n, 1), 80.5)    # strong muscle: 80 N·m at full activation
    return params, lengths, arms, tau


def test_off_curve_muscle_activation_is_a_stand_in_reserve_and_is_flagged():
    params, lengths, arms, tau = _off_range_problem()
    r = solve_static_optimisation(params, lengths, np.zeros_like(lengths), arms, tau, ("knee_angle_r",),
                                  min_activation=0.01, include_passive=False)
    a = r.activations["offcurve"]
    capacity = (r.forces["offcurve"] / a * 0.04)[0]        # N·m per unit activation, ~1 N·m
    assert capacity < 2.0
    # KKT of sum a^2 + e^2 with R = 1 N·m: a = capacity * reserve; it is optimal, not a solver failure
    np.testing.assert_allclose(a, capacity * r.reserves["knee_angle_r"], rtol=1e-4)
    assert 0.2 < a.min() and a.max() < 1.0 and r.status[0] != "solver failed"
    assert r.forces["offcurve"].max() < 0.01 * 8000.0
    assert r.off_force_length() == {"offcurve": 4}
    assert r.summary()["off_force_length"] == {"offcurve": 4}
    assert r.force_length_multiplier["offcurve"].max() < 0.01


def _arm_problem(n=3):
    """A trunk coordinate with two opposed strong muscles and an arm coordinate crossed only by a weak one-sided
    'latissimus' that also extends the trunk."""
    active = np.tile([3000.0, 3000.0, 100.0], (n, 1))
    arms = np.zeros((n, 3, 2))
    arms[:, 0, 0], arms[:, 1, 0] = 0.05, -0.05        # trunk agonist / antagonist
    arms[:, 2, 0], arms[:, 2, 1] = 0.03, -0.05        # the latissimus: trunk +, arm - only
    tau = np.zeros((n, 2))
    tau[:, 0] = 30.0
    tau[:, 1] = -25.0                                   # holding the arm: only the weak latissimus pulls that way
    return active, np.zeros((n, 3)), arms, tau


def test_torque_actuated_arm_is_not_a_reserve_and_does_not_saturate_its_muscle():
    active, passive, arms, tau = _arm_problem()
    coords, muscles = ("L5_S1_Flex_Ext", "arm_add_r"), ("ext", "flex", "LD")
    before = solve_static_optimisation_forces(active, passive, arms, tau, coords, muscles, min_activation=0.01)
    assert before.reserves["arm_add_r"].max() < -19.0 and before.activations["LD"].min() > 0.99
    after = solve_static_optimisation_forces(active, passive, arms, tau, coords, muscles, min_activation=0.01,
                                             torque_actuated=("arm_add_r",))
    assert after.reserves.names == ("L5_S1_Flex_Ext",) and after.actuators.names == ("arm_add_r",)
    np.testing.assert_allclose(after.actuators["arm_add_r"],
                               tau[:, 1] - after.forces["LD"] * -0.05, atol=1e-9)
    assert np.abs(after.moment_error.values).max() < 1e-6
    assert after.activations["LD"].max() < 0.05
    assert "arm_add_r" in after.torque_contributions and after.settings["torque_actuated"] == ["arm_add_r"]
    assert not after.reserve_report
    assert after.summary()["peak_abs_actuator"]["arm_add_r"] > 20.0
    with pytest.raises(InputError):
        solve_static_optimisation_forces(active, passive, arms, tau, coords, muscles, torque_actuated=("elbow",))


def test_so_files_write_the_actuators(tmp_path):
    from takeoff.muscles.so_files import write_so_outputs

    active, passive, arms, tau = _arm_problem()
    r = solve_static_optimisation_forces(active, passive, arms, tau, ("L5_S1_Flex_Ext", "arm_add_r"),
                                         ("ext", "flex", "LD"), torque_actuated=("arm_add_r",))
    files = write_so_outputs(r, tmp_path)
    np.testing.assert_allclose(read_storage(files["actuators"]).column("actuator_arm_add_r"), r.actuators["arm_add_r"],
                               rtol=1e-5)
    bal = read_storage(files["moment_balance"])
    assert "arm_add_r_actuator" in bal.names and "arm_add_r_reserve" not in bal.names
    assert np.abs(bal.column("arm_add_r_error")).max() < 1e-5


def test_default_model_arms_neck_and_elbows_are_torque_driven():
    from takeoff.muscles.from_model import static_optimisation, torque_driven_coordinates
    from takeoff.muscles.static_optimisation import PELVIS_RESIDUALS
    from takeoff.results import NamedArray

    model = load_default()
    coords = tuple(c for c, locked in zip(model.coordinate_names, model.locked) if not locked) \
        if hasattr(model, "locked") else tuple(model.coordinate_names)
    q = np.tile(np.asarray(model.default_q, dtype=float), (3, 1))
    driven = set(torque_driven_coordinates(model.muscles, model.coordinate_names, q, coords,
                                           residuals=PELVIS_RESIDUALS))
    upper = {f"{c}_{s}" for c in ("arm_flex", "arm_add", "arm_rot", "elbow_flex", "pro_sup", "wrist_flex",
                                   "wrist_dev") for s in "rl"} | {"neck_flexion", "neck_bending", "neck_rotation"}
    # the arms and neck, and the abdomen's translations that no muscle spans; not the toes (weak, +6.4 / -3.3
    # N·m, but a leg joint: their reserve shows what their muscles cannot do), the legs, the spine, the pelvis
    assert driven == (upper | {"Abs_t1", "Abs_t2"}) & set(coords)
    # holding the arms: before, the latissimus bundles saturated and the arm was the largest "reserve"
    tau = np.zeros((3, len(model.coordinate_names)))
    tau[:, model.coordinate_index("arm_add_r")] = 20.0
    tau[:, model.coordinate_index("arm_flex_r")] = 10.0
    table = NamedArray(tuple(model.coordinate_names), tau, "N·m")
    old = static_optimisation(model, q, np.zeros_like(q), table, min_activation=0.01, include_passive=False,
                              torque_actuated=None)
    new = static_optimisation(model, q, np.zeros_like(q), table, min_activation=0.01, include_passive=False)
    ld = [n for n in model.muscles.names if n.startswith("LD_") and n.endswith("_r")]
    assert max(old.activations[n].max() for n in ld) > 0.99
    assert max(new.activations[n].max() for n in ld) < 0.05
    assert "arm_add_r" in old.reserves.names and "arm_add_r" not in new.reserves.names
    np.testing.assert_allclose(new.actuators["arm_add_r"], 20.0 - new.muscle_moments["arm_add_r"], atol=1e-9)
    legs = [j for j, n in enumerate(new.reserves.names) if not n.startswith("pelvis_")]
    assert np.abs(new.reserves.values[:, legs]).max() < 1.0
    assert "active_force_width_scale 1.5" in new.settings["curves"]


def load_default():
    from takeoff.model import load_model

    return load_model()
