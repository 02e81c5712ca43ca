"""Inverse dynamics with external loads on a small model whose answers are known exactly."""
from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from takeoff.dynamics import TableFrame, generalized_force_names, inverse_dynamics
from takeoff.dynamics.external_loads import wrench_about_origin
from takeoff.errors import InputError
from takeoff.model import model_from_dict
from takeoff.results import BodyPartLoad, FootLoad

I4 = np.eye(4).tolist()


def _tf(x=0.0, y=0.0, z=0.0):
    m = np.eye(4)
    m[:3, 3] = (x, y, z)
    return m.tolist()


def toy_document() -> dict:
    """A floating pelvis (OpenSim ground_pelvis: 3 translations then tilt/list/rotation) with two legs
    (hip and ankle hinges about Z) ending in feet calcn_r / calcn_l with heel, met2 and toe contacts."""
    def body(name, mass, com, inertia):
        return dict(name=name, mass=mass, com=list(com), inertia=np.diag(inertia).tolist())

    bodies = [body("pelvis", 10.0, (0.0, 0.05, 0.0), (0.2, 0.15, 0.18))]
    joints = [dict(name="ground_pelvis", parent_body="ground", child_body="pelvis", placement=I4, child_frame=I4,
                   axes=[dict(coordinate="pelvis_tx", type="translation", axis=[1, 0, 0]),
                         dict(coordinate="pelvis_ty", type="translation", axis=[0, 1, 0]),
                         dict(coordinate="pelvis_tz", type="translation", axis=[0, 0, 1]),
                         dict(coordinate="pelvis_tilt", type="rotation", axis=[0, 0, 1]),
                         dict(coordinate="pelvis_list", type="rotation", axis=[1, 0, 0]),
                         dict(coordinate="pelvis_rotation", type="rotation", axis=[0, 1, 0])])]
    coords = [dict(name=c, type="translation" if c.endswith(("tx", "ty", "tz")) else "rotation", range=[-5, 5])
              for c in ("pelvis_tx", "pelvis_ty", "pelvis_tz", "pelvis_tilt", "pelvis_list", "pelvis_rotation")]
    contacts = {}
    for side, s, z in (("right", "r", 0.1), ("left", "l", -0.1)):
        bodies += [body(f"femur_{s}", 3.0, (0.0, -0.2, 0.0), (0.03, 0.005, 0.03)),
                   body(f"calcn_{s}", 1.0, (0.05, -0.03, 0.0), (0.002, 0.003, 0.003))]
        joints += [dict(name=f"hip_{s}", parent_body="pelvis", child_body=f"femur_{s}", placement=_tf(0, -0.1, z),
                        child_frame=I4, axes=[dict(coordinate=f"hip_flexion_{s}", type="rotation", axis=[0, 0, 1])]),
                   dict(name=f"ankle_{s}", parent_body=f"femur_{s}", child_body=f"calcn_{s}",
                        placement=_tf(0, -0.45, 0), child_frame=I4,
                        axes=[dict(coordinate=f"ankle_angle_{s}", type="rotation", axis=[0.1, 0.2, 1.0])])]
        coords += [dict(name=f"hip_flexion_{s}", type="rotation", range=[-3, 3]),
                   dict(name=f"ankle_angle_{s}", type="rotation", range=[-3, 3])]
        contacts[side] = {"heel": dict(body=f"calcn_{s}", offset=[-0.05, -0.05, 0.0]),
                          "met2": dict(body=f"calcn_{s}", offset=[0.15, -0.05, 0.01]),
                          "toe": dict(body=f"calcn_{s}", offset=[0.2, -0.05, 0.0])}
    return dict(format="takeoff-model", version=1, name="toy", bodies=bodies, joints=joints, coordinates=coords,
                contacts=contacts, gravity=[0.0, -9.80665, 0.0])


def toy_model():
    return model_from_dict(toy_document())


def toy_motion(model, n=40, seed=0, standing_height=0.55):
    """A smooth random motion: q, qd, qdd (analytic sinusoids) and time at 100 Hz."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) * 0.01
    nq = model.pin_model.nq
    amp = rng.uniform(0.05, 0.3, nq)
    w = rng.uniform(2.0, 8.0, nq)
    ph = rng.uniform(0, 2 * np.pi, nq)
    base = np.zeros(nq)
    base[model.coordinate_names.index("pelvis_ty")] = standing_height
    q = base + amp * np.sin(w * t[:, None] + ph)
    qd = amp * w * np.cos(w * t[:, None] + ph)
    qdd = -amp * w ** 2 * np.sin(w * t[:, None] + ph)
    return t, q, qd, qdd


def point_jacobian(model, q, body, offset, eps=1e-6):
    """Finite-difference world Jacobians (linear (3, nv), angular (3, nv)) of a material point of ``body``."""
    pm = model.pin_model
    data = pm.createData()
    fid = model.body_frame_id(body)

    def pose(qq):
        pin.framesForwardKinematics(pm, data, qq)
        M = data.oMf[fid]
        return M.act(np.asarray(offset, float)), M.rotation.copy()

    p0, R0 = pose(q)
    Jv, Jw = np.zeros((3, pm.nv)), np.zeros((3, pm.nv))
    for i in range(pm.nv):
        dq = np.zeros(pm.nv)
        dq[i] = eps
        p1, R1 = pose(q + dq)
        p2, R2 = pose(q - dq)
        Jv[:, i] = (p1 - p2) / (2 * eps)
        Jw[:, i] = (pin.log3(R1 @ R0.T) - pin.log3(R2 @ R0.T)) / (2 * eps)
    return p0, Jv, Jw


def test_names_follow_opensim():
    model = toy_model()
    names = generalized_force_names(model)
    assert "pelvis_ty_force" in names and "hip_flexion_r_moment" in names and "pelvis_tilt_moment" in names


def test_world_force_at_point_equals_jacobian_transpose():
    """A world force F at world point p on a body plus a free moment M adds -(Jv^T F + Jw^T M) to tau."""
    model = toy_model()
    t, q, qd, qdd = toy_motion(model, n=3)
    k = 1
    off = np.array([0.12, -0.04, 0.02])
    p, Jv, Jw = point_jacobian(model, q[k], "calcn_r", off)
    F, M = np.array([30.0, 600.0, -20.0]), np.array([1.5, -2.0, 4.0])
    grf = {"right": FootLoad(force=np.tile(F, (3, 1)), point=np.tile(p, (3, 1)), moment=np.tile(M, (3, 1)))}
    base = inverse_dynamics(model, q, qd, qdd).generalized_forces.values[k]
    with_load = inverse_dynamics(model, q, qd, qdd, grf=grf).generalized_forces.values[k]
    np.testing.assert_allclose(with_load, base - Jv.T @ F - Jw.T @ M, atol=1e-5)
    # the same force as a body load on the body (BodyPartLoad: moment about the point) gives the same tau
    bl = BodyPartLoad(body="calcn_r", force=grf["right"].force, point=grf["right"].point, moment=grf["right"].moment)
    with_body = inverse_dynamics(model, q, qd, qdd, body_loads=[bl]).generalized_forces.values[k]
    np.testing.assert_allclose(with_body, with_load, atol=1e-9)


def test_static_residual_is_weight_about_the_pelvis():
    model = toy_model()
    _, q, _, _ = toy_motion(model, n=2)
    z = np.zeros_like(q)
    res = inverse_dynamics(model, q, z, z)
    mg = model.mass * 9.80665
    np.testing.assert_allclose(res.pelvis_residual_force, np.tile([0.0, mg, 0.0], (2, 1)), atol=1e-8)
    pm, data = model.pin_model, model.create_data()
    for k in range(2):
        c = pin.centerOfMass(pm, data, q[k])
        arm = c - res.residual_point[k]
        np.testing.assert_allclose(res.pelvis_residual_moment[k], np.cross(arm, [0.0, mg, 0.0]), atol=1e-8)


def test_residual_vanishes_with_the_exact_ground_reaction():
    """Residual = rate of momentum - gravity - loads; a GRF equal to it leaves zero residual."""
    model = toy_model()
    t, q, qd, qdd = toy_motion(model, n=5, seed=3)
    res0 = inverse_dynamics(model, q, qd, qdd)
    pm, data = model.pin_model, model.create_data()
    for k in range(5):
        dh = pin.computeCentroidalMomentumTimeVariation(pm, data, q[k], qd[k], qdd[k])
        np.testing.assert_allclose(res0.pelvis_residual_force[k],
                                   dh.linear - model.mass * np.array([0.0, -9.80665, 0.0]), atol=1e-7)
    # apply the residual at an arbitrary world point with the matching free moment on the right foot
    point = np.tile([0.3, 0.0, 0.1], (5, 1))
    w = np.concatenate([res0.pelvis_residual_force, res0.pelvis_residual_moment], 1)
    moment = w[:, 3:] - np.cross(point - res0.residual_point, w[:, :3])
    res = inverse_dynamics(model, q, qd, qdd, grf={"calcn_r": FootLoad(w[:, :3], point, moment)})
    assert np.abs(res.pelvis_residual_force).max() < 1e-8
    assert np.abs(res.pelvis_residual_moment).max() < 1e-8
    np.testing.assert_allclose(res.moments_per_kg.values, res.generalized_forces.values / model.mass)


def test_table_gravity_and_inclined_id():
    table = TableFrame.from_degrees(10.0)
    g = 9.80665
    np.testing.assert_allclose(table.gravity, [g * np.sin(np.radians(10)), -g * np.cos(np.radians(10)), 0.0])
    np.testing.assert_allclose(table.rotation @ [0, -g, 0], table.gravity)
    model = toy_model()
    _, q, _, _ = toy_motion(model, n=1)
    z = np.zeros_like(q)
    res = inverse_dynamics(model, q, z, z, gravity=table.gravity)
    np.testing.assert_allclose(res.pelvis_residual_force[0], -model.mass * table.gravity, atol=1e-8)


def test_wrench_about_origin():
    w = wrench_about_origin([[0.0, 10.0, 0.0]], [[1.0, 0.0, 0.0]], [[0.0, 0.0, 1.0]])
    np.testing.assert_allclose(w, [[0, 10, 0, 0, 0, 11]])


def test_bad_inputs_are_errors():
    model = toy_model()
    _, q, qd, qdd = toy_motion(model, n=4)
    with pytest.raises(InputError, match="expected \\(n_frames, 10\\)"):
        inverse_dynamics(model, q[:, :5], qd, qdd)
    bad = BodyPartLoad(body="skis", force=np.zeros((4, 3)), point=np.zeros((4, 3)), moment=np.zeros((4, 3)))
    with pytest.raises(InputError, match="skis"):
        inverse_dynamics(model, q, qd, qdd, body_loads=[bad])
    with pytest.raises(InputError, match="shape"):
        inverse_dynamics(model, q, qd, qdd, grf={"right": FootLoad(np.zeros((3, 3)), np.zeros((4, 3)),
                                                                    np.zeros((4, 3)))})
    with pytest.raises(InputError, match="neither a body"):
        inverse_dynamics(model, q, qd, qdd, grf={"middle": FootLoad(np.zeros((4, 3)), np.zeros((4, 3)),
                                                                     np.zeros((4, 3)))})


def test_nan_frames_stay_nan():
    model = toy_model()
    _, q, qd, qdd = toy_motion(model, n=4)
    q[2, 3] = np.nan
    res = inverse_dynamics(model, q, qd, qdd)
    assert np.isnan(res.generalized_forces.values[2]).all() and np.isfinite(res.generalized_forces.values[[0, 1, 3]]).all()


def test_joint_moments_are_the_own_joint_torques():
    """``joint_moments`` is each coordinate's torque at its own joint (OpenSim ID's convention, checked against
    OpenSim in tests/opensim_inprocess/test_joint_moments_osim.py); it equals the generalised force wherever a
    coordinate drives no coupled joint, and is a fraction of it for the coupled lumbar spine."""
    from takeoff.model import load_model
    from takeoff.model.osim_compare import random_poses

    model = load_model()
    q = random_poses(model, 5, seed=2)
    rng = np.random.default_rng(0)
    r = inverse_dynamics(model, q, rng.normal(size=q.shape), rng.normal(size=q.shape))
    coupled = {d["independent"] for d in model.dependent_coordinates.values()}
    for name in model.coordinate_names:
        col = r.generalized_forces.names[model.coordinate_index(name)]
        if name not in coupled:
            np.testing.assert_allclose(r.joint_moments[col], r.generalized_forces[col], rtol=1e-12, atol=1e-9)
    static = inverse_dynamics(model, q, np.zeros_like(q), np.zeros_like(q))   # gravity alone: all joints bend alike
    ratio = np.abs(static.generalized_forces["L5_S1_Flex_Ext_moment"] / static.joint_moments["L5_S1_Flex_Ext_moment"])
    assert np.all(ratio > 2.0)
