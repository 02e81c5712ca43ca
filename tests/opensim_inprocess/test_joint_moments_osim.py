"""Joint moments of the default model vs OpenSim 4.6's InverseDynamicsSolver on the model it is built from
(Model_Pose2Sim_muscles_flex.osim, forces off, as the ID tool runs), at random poses, speeds and accelerations.

OpenSim's ID ignores constraints: each coordinate gets its own joint's torque. ``IDResult.joint_moments`` is that;
``generalized_forces`` adds what the coordinate drives through coupler constraints (the lumbar spine: 4-14x the
L5-S1 moment under gravity). The spine and the arms are modelled exactly and must agree to round-off; the legs within the
walker-knee approximation of the default model, which every leg joint's moment passes through (its subtree or the
accelerations it sees): hundredths of N·m, the knee itself a few tenths at speeds of 1 rad/s and accelerations of
10 rad/s^2.
"""
from __future__ import annotations

import numpy as np
import pytest
from conftest import requires_opensim

pytestmark = requires_opensim

MODEL = "models/Model_Pose2Sim_muscles_flex.osim"
EXACT = ("L5_S1_Flex_Ext", "L5_S1_Lat_Bending", "L5_S1_axial_rotation", "arm_flex_r", "arm_add_l", "elbow_flex_l")
THROUGH_KNEE = {"hip_flexion_r": 0.1, "hip_adduction_r": 0.1, "hip_rotation_l": 0.1, "ankle_angle_r": 0.1,
                "subtalar_angle_l": 0.1, "knee_angle_r": 0.5, "knee_angle_l": 0.5}   # N·m


@pytest.fixture(scope="module")
def both(shared_dir):
    import opensim as osim

    from takeoff.dynamics import inverse_dynamics
    from takeoff.model import load_model
    from takeoff.model.osim_compare import random_poses

    model = load_model()
    rng = np.random.default_rng(4)
    q = random_poses(model, 8, seed=3)
    qd = rng.normal(0.0, 1.0, q.shape)
    qdd = rng.normal(0.0, 10.0, q.shape)
    ours = inverse_dynamics(model, q, qd, qdd)

    om = osim.Model(str(shared_dir / MODEL))
    forces = om.getForceSet()
    for i in range(forces.getSize()):
        forces.get(i).set_appliesForce(False)
    state = om.initSystem()
    cs = om.getCoordinateSet()
    u_index = {}
    for i in range(cs.getSize()):      # which entry of U each coordinate's speed is
        state.updU().setToZero()
        cs.get(i).setSpeedValue(state, 1.0)
        hits = [k for k in range(state.getNU()) if state.getU().get(k) != 0.0]
        if len(hits) == 1:
            u_index[cs.get(i).getName()] = hits[0]
    solver = osim.InverseDynamicsSolver(om)
    slope = {d: (model.coordinate_index(v["independent"]), v["slope"]) for d, v in model.dependent_coordinates.items()}
    theirs = np.zeros((len(q), len(model.coordinate_names)))
    for k in range(len(q)):
        state.updU().setToZero()
        udot = osim.Vector(state.getNU(), 0.0)
        for j, name in enumerate(model.coordinate_names):
            cs.get(name).setValue(state, float(q[k, j]), False)
            cs.get(name).setSpeedValue(state, float(qd[k, j]))
            udot.set(u_index[name], float(qdd[k, j]))
        for name, (j, s) in slope.items():   # linear couplers: value, speed and acceleration follow
            cs.get(name).setValue(state, s * float(q[k, j]), False)
            cs.get(name).setSpeedValue(state, s * float(qd[k, j]))
            udot.set(u_index[name], s * float(qdd[k, j]))
        om.realizeVelocity(state)
        tau = solver.solve(state, udot)
        theirs[k] = [tau.get(u_index[name]) for name in model.coordinate_names]
    return model, ours, theirs


def test_joint_moments_match_opensim_id(both):
    model, ours, theirs = both
    for name in EXACT:
        j = model.coordinate_index(name)
        np.testing.assert_allclose(ours.joint_moments[f"{name}_moment"], theirs[:, j], atol=1e-6, rtol=1e-7,
                                   err_msg=name)
    for name, tol in THROUGH_KNEE.items():   # measured: hips/ankle <= 0.03, knees <= 0.37 N·m (the 6-revolute fit)
        j = model.coordinate_index(name)
        assert np.max(np.abs(ours.joint_moments[f"{name}_moment"] - theirs[:, j])) < tol, name


def test_lumbar_generalised_force_carries_the_coupled_joints(both):
    """The lumbar generalised force (what the spine muscles balance) is several times the L5-S1 moment."""
    model, ours, theirs = both
    gf = np.abs(ours.generalized_forces["L5_S1_Flex_Ext_moment"])
    own = np.abs(ours.joint_moments["L5_S1_Flex_Ext_moment"])
    assert np.median(gf / own) > 3.0
    np.testing.assert_array_equal(ours.generalized_forces["hip_flexion_r_moment"],
                                  ours.joint_moments["hip_flexion_r_moment"])

