"""GRF from kinematics alone (iteration, least squares, table variant, contact) on the toy model."""
from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from takeoff.dynamics import TableFrame, detect_contact, estimate_grf
from takeoff.errors import InputError
from test_dynamics import toy_model, toy_motion


def _momentum_rate(model, q, qd, qdd, gravity):
    pm, data = model.pin_model, model.create_data()
    out = []
    for k in range(q.shape[0]):
        dh = pin.computeCentroidalMomentumTimeVariation(pm, data, q[k], qd[k], qdd[k])
        out.append(dh.linear - model.mass * np.asarray(gravity))
    return np.array(out)


def test_iteration_closes_the_balance_and_splits_half_half():
    model = toy_model()
    t, q, qd, qdd = toy_motion(model, n=30, seed=1)
    contact = np.ones((30, 2), bool)
    contact[20:, 1] = False            # left foot leaves: right takes all
    contact[25:, :] = False            # flight: no GRF
    est = estimate_grf(model, q, qd, qdd, t, contact=contact)
    assert est.converged and est.iterations <= 5 and est.history[-1] < 1e-3
    assert max(est.residual_rms.values()) < 1e-3
    need = _momentum_rate(model, q, qd, qdd, model.gravity)
    total = est.total_force()
    np.testing.assert_allclose(total[:25], need[:25], atol=1e-6)
    np.testing.assert_allclose(est.grf["right"].force[:20], est.grf["left"].force[:20], atol=1e-9)
    assert np.all(est.grf["left"].force[20:] == 0) and np.all(total[25:] == 0)
    # residual left in flight = the whole momentum rate, reported
    np.testing.assert_allclose(est.id_result.pelvis_residual_force[25:], need[25:], atol=1e-6)
    # the GRF point is the 2nd metatarsal head
    from takeoff.dynamics.grf_estimation import contact_points
    met2 = contact_points(model, q, names=("met2",))[:, 0, 0]
    np.testing.assert_allclose(est.grf["right"].point, met2)


def test_lstsq_equals_iteration_free_variant():
    model = toy_model()
    t, q, qd, qdd = toy_motion(model, n=25, seed=2)
    contact = np.ones((25, 2), bool)
    contact[:5, 0] = False
    it = estimate_grf(model, q, qd, qdd, t, method="iterative", contact=contact, tol=1e-9)
    ls = estimate_grf(model, q, qd, qdd, t, method="lstsq", contact=contact)
    for side in ("right", "left"):
        np.testing.assert_allclose(ls.grf[side].force, it.grf[side].force, atol=1e-6)
        np.testing.assert_allclose(ls.grf[side].moment, it.grf[side].moment, atol=1e-6)
    np.testing.assert_allclose(ls.id_result.generalized_forces.values, it.id_result.generalized_forces.values,
                               atol=1e-6)
    assert max(ls.residual_rms.values()) < 1e-6


def test_table_variant_normal_iterated_friction_along_no_lateral():
    model = toy_model()
    t, q, qd, qdd = toy_motion(model, n=30, seed=4)
    ix = model.coordinate_names.index("pelvis_tx")
    q[:, ix] += 20.0 * t               # sliding forward along the table at 20 m/s
    qd[:, ix] += 20.0
    table = TableFrame.from_degrees(11.0)
    contact = np.ones((30, 2), bool)
    it = estimate_grf(model, q, qd, qdd, t, table=table, mu=0.018, contact=contact, tol=1e-9)
    ls = estimate_grf(model, q, qd, qdd, t, method="lstsq", table=table, mu=0.018, contact=contact)
    need = _momentum_rate(model, q, qd, qdd, table.gravity)
    for est in (it, ls):
        F = est.total_force()
        np.testing.assert_allclose(F[:, 1], need[:, 1], atol=1e-6)          # normal balanced
        np.testing.assert_allclose(F[:, 0], -0.018 * F[:, 1], rtol=1e-3)  # friction opposes sliding
        assert np.all(F[:, 2] == 0)
        for fl in est.grf.values():
            assert np.all(fl.moment == 0)
        assert est.residual_rms["Fy"] < 1e-6 and est.residual_rms["Fx"] > 1.0   # the along residual remains
    np.testing.assert_allclose(ls.total_force(), it.total_force(), atol=1e-6)


def test_contact_detected_from_foot_height_and_table_edge():
    model = toy_model()
    t, q, qd, qdd = toy_motion(model, n=60, seed=5)
    q[:] = np.median(q, axis=0)        # hold a pose
    iy = model.coordinate_names.index("pelvis_ty")
    ix = model.coordinate_names.index("pelvis_tx")
    q[40:, iy] += 1.5 * (t[40:] - t[40]) + 0.2 * (t[40:] - t[40]) ** 2   # lift off at frame 40
    c = detect_contact(model, q, t)
    assert c[:40].all() and not c[44:].any()   # released once 4 cm up (hysteresis)
    # an edge: feet pass x = 0.1 at frame 30 (moving forward at 1 m/s)
    q2 = np.median(q[:40], axis=0)[None].repeat(60, 0)
    from takeoff.dynamics.grf_estimation import contact_points
    x0 = contact_points(model, q2[:1], names=("met2",))[0, :, 0, 0]
    q2[:, ix] += (t - t[30]) + (0.1 - x0.max()) + 1e-3
    c2 = detect_contact(model, q2, t, table=TableFrame(edge_x=0.1))
    x = contact_points(model, q2, names=("met2",))[:, :, 0, 0]
    np.testing.assert_array_equal(c2, x <= 0.1)
    assert c2[:29].all() and not c2[31:, int(np.argmax(x0))].any() and not c2[-10:].any()
    est = estimate_grf(model, q2, np.zeros_like(q2), np.zeros_like(q2), t, table=TableFrame(edge_x=0.1))
    assert np.all(est.total_force()[-10:] == 0) and np.all(est.total_force()[:29, 1] > 0)


def test_body_loads_enter_the_balance():
    """A known aerodynamic lift on the pelvis reduces the estimated GRF by exactly that force."""
    from takeoff.results import BodyPartLoad

    model = toy_model()
    t, q, qd, qdd = toy_motion(model, n=10, seed=6)
    lift = BodyPartLoad("pelvis", np.tile([-5.0, 80.0, 0.0], (10, 1)), np.tile([0.0, 1.0, 0.0], (10, 1)),
                        np.zeros((10, 3)))
    a = estimate_grf(model, q, qd, qdd, t, contact=np.ones(10, bool))
    b = estimate_grf(model, q, qd, qdd, t, contact=np.ones(10, bool), body_loads=[lift])
    np.testing.assert_allclose(a.total_force() - b.total_force(), np.tile([-5.0, 80.0, 0.0], (10, 1)), atol=1e-6)


def test_bad_inputs():
    model = toy_model()
    t, q, qd, qdd = toy_motion(model, n=10)
    with pytest.raises(InputError, match="method"):
        estimate_grf(model, q, qd, qdd, t, method="magic")
    with pytest.raises(InputError, match="contact has shape"):
        estimate_grf(model, q, qd, qdd, t, contact=np.ones((10, 3), bool))
    with pytest.raises(InputError, match="time has shape"):
        estimate_grf(model, q, qd, qdd, t[:5])


def test_com_consistent_kinematics_makes_the_grf_follow_the_filtered_com():
    """Root translations are shifted so that m (a_CoM_filtered - g) is exactly the estimated total GRF;
    joint angles are untouched."""
    from takeoff.dynamics.com_filter import com_consistent_kinematics, com_trajectory
    from takeoff.kinematics.filtering import derivatives

    model = toy_model()
    t, q, qd, qdd = toy_motion(model, n=80, seed=7)
    rng = np.random.default_rng(0)
    q_raw = q + rng.normal(scale=1e-3, size=q.shape)
    q2, qd2, qdd2, info = com_consistent_kinematics(model, q_raw, q, qd, qdd, t, cutoff=6.0)
    assert info.cutoff_hz == (6.0, 6.0, 6.0)
    c_raw, _, _ = com_trajectory(model, q_raw)
    target = np.stack([derivatives(c_raw[:, k], t, 6.0)[2] for k in range(3)], axis=1)
    _, _, a2 = com_trajectory(model, q2, qd2, qdd2)
    np.testing.assert_allclose(a2, target, atol=1e-8)
    roots = [model.coordinate_names.index(c) for c in ("pelvis_tx", "pelvis_ty", "pelvis_tz")]
    others = [i for i in range(q.shape[1]) if i not in roots]
    np.testing.assert_array_equal(q2[:, others], q[:, others])
    est = estimate_grf(model, q2, qd2, qdd2, t, contact=np.ones(80, bool))
    np.testing.assert_allclose(est.total_force(), model.mass * (target - model.gravity), atol=1e-6)
    with pytest.raises(InputError, match="positive"):
        com_consistent_kinematics(model, q_raw, q, qd, qdd, t, cutoff=-1.0)


def test_thigh_knee_shares_place_the_thigh_com_between_hip_and_knee():
    """Per leg the tibia's frame (the knee centre, at the end of the imported walker-knee chain) and m_thigh *
    lam, lam the thigh CoM's place on the hip-knee line: the femur's CoM lies 42 % of the way down in the
    Rajagopal geometry, and the CoM is that point (within 1 cm off the line) in any pose, as the hip joint centre
    and the tibia origin move. A model without knees is a ModelError."""
    import pinocchio as pin

    from takeoff.dynamics.com_filter import bodies_com, frame_origins, thigh_knee_shares
    from takeoff.errors import ModelError
    from takeoff.model import load_model

    with pytest.raises(ModelError, match="knee"):
        thigh_knee_shares(toy_model())
    model = load_model()
    pm = model.pin_model
    shares = thigh_knee_shares(model)
    assert [pm.frames[f].name for f, _ in shares] == ["tibia_r", "tibia_l"]
    t, q, _, _ = toy_motion(model, n=30, seed=3)
    for (frame, share), side in zip(shares, "rl"):
        femur = pm.getJointId(f"hip_rotation_{side}")
        c, m_thigh = bodies_com(model, q, [j for j in pm.subtrees[pm.getJointId(f"hip_flexion_{side}")]
                                           if j not in pm.subtrees[pm.getJointId(f"knee_angle_{side}")]])
        patella = pm.getJointId(f"patellofemoral_{side}:5")
        assert m_thigh == pytest.approx(pm.inertias[femur].mass + pm.inertias[patella].mass)
        lam = share / m_thigh
        assert 0.38 < lam < 0.46
        knee = frame_origins(model, q, [frame])[:, 0]
        data = pm.createData()
        hip = np.array([(pin.forwardKinematics(pm, data, qk), data.oMi[femur].translation.copy())[1] for qk in q])
        assert np.linalg.norm(c - (hip + lam * (knee - hip)), axis=1).max() < 0.01


def test_com_consistent_kinematics_with_a_slow_upper_body():
    """upper_body_cutoff: the upper body's share of the CoM (the subtree of the lowest trunk-pitch joint: lumbar
    vertebrae, torso, head, arms; not the pelvis or legs) along x and z is low-passed at that cutoff instead of
    the CoM's: the CoM's x and z position, velocity and acceleration change by exactly (m_u / m) (d(c_u;
    cutoff) - d(c_u; usual)), y not at all, and a 6 Hz trunk sway leaves the horizontal CoM acceleration.
    Refused: a cutoff outside 0 .. half the frame rate; a model without a trunk pitch is a ModelError."""
    from takeoff.dynamics.com_filter import bodies_com, com_consistent_kinematics, com_trajectory, upper_body_joints
    from takeoff.errors import ModelError
    from takeoff.kinematics.filtering import derivatives
    from takeoff.model import load_model

    with pytest.raises(ModelError, match="trunk-pitch"):
        upper_body_joints(toy_model())
    model = load_model()
    pm = model.pin_model
    joints = upper_body_joints(model)
    names = {pm.names[j] for j in joints}
    assert any(n.startswith("L5_S1") for n in names) and any(n.startswith(("elbow", "arm_")) for n in names)
    assert not any(n.startswith(("hip", "pelvis", "knee")) for n in names)
    c_u, m_u = bodies_com(model, np.zeros((1, pm.nq)), joints)
    assert 0.4 * model.mass < m_u < 0.7 * model.mass
    t, q, qd, qdd = toy_motion(model, n=200, seed=5)
    pitch = model.coordinate_names.index("L5_S1_Flex_Ext")
    sway = q.copy()
    sway[:, pitch] += 0.05 * np.sin(2 * np.pi * 6.0 * t)
    plain = com_consistent_kinematics(model, sway, q, qd, qdd, t, cutoff=12.0)
    slow = com_consistent_kinematics(model, sway, q, qd, qdd, t, cutoff=12.0, upper_body_cutoff=1.0)
    c_u, m_u = bodies_com(model, sway, joints)
    p0, v0, a0 = com_trajectory(model, *plain[:3])
    p1, v1, a1 = com_trajectory(model, *slow[:3])
    for k in (0, 2):
        d = [(m_u / model.mass) * (x - y) for x, y in zip(derivatives(c_u[:, k], t, 1.0),
                                                           derivatives(c_u[:, k], t, 12.0))]
        for got, base, add in ((p1, p0, d[0]), (v1, v0, d[1]), (a1, a0, d[2])):
            np.testing.assert_allclose(got[:, k], base[:, k] + add, atol=1e-8)
    for got, base in ((p1, p0), (v1, v0), (a1, a0)):
        np.testing.assert_allclose(got[:, 1], base[:, 1], atol=1e-10)
    # the sway's share of the horizontal CoM acceleration, away from the clip's ends
    still = com_consistent_kinematics(model, q, q, qd, qdd, t, cutoff=12.0, upper_body_cutoff=1.0)
    _, _, a_still = com_trajectory(model, *still[:3])
    _, _, a_plain_still = com_trajectory(model, *com_consistent_kinematics(model, q, q, qd, qdd, t, cutoff=12.0)[:3])
    mid = slice(40, 160)
    swing_plain = np.abs(a0[mid, 0] - a_plain_still[mid, 0]).max()
    assert swing_plain > 0.2                                             # m/s^2: the sway is seen without it
    assert np.abs(a1[mid, 0] - a_still[mid, 0]).max() < 0.05 * swing_plain
    for bad in (0.0, 50.0):
        with pytest.raises(InputError, match="upper-body cutoff"):
            com_consistent_kinematics(model, sway, q, qd, qdd, t, upper_body_cutoff=bad)


def test_push_weight():
    """push_weight: per run of contact frames, 0 for the first 100 ms and the last 100 ms, 1 in between but for
    30 ms raised-cosine ramps inside; 0 out of contact; a run too short has no push; each run on its own."""
    from takeoff.dynamics.com_filter import push_weight

    t = np.round(np.arange(300) * 0.01, 10)
    on = ((t >= 0.50) & (t <= 1.10)) | ((t >= 1.50) & (t <= 1.65)) | (t >= 2.20)
    w = push_weight(t, on)
    assert np.all((w >= 0) & (w <= 1))
    np.testing.assert_array_equal(w[~on], 0.0)
    run = (t >= 0.50) & (t <= 1.10)
    np.testing.assert_array_equal(w[run & ((t <= 0.60) | (t >= 1.00))], 0.0)   # the impact and the release
    np.testing.assert_array_equal(w[(t >= 0.63) & (t <= 0.97)], 1.0)          # the push
    ramp_in = (t > 0.60) & (t < 0.63)
    assert np.all(np.diff(w[ramp_in]) > 0) and np.all((w[ramp_in] > 0) & (w[ramp_in] < 1))
    np.testing.assert_allclose(w[np.isclose(t, 0.61) | np.isclose(t, 0.62)], [0.25, 0.75], atol=1e-9)
    np.testing.assert_allclose(w[(t > 0.60) & (t < 0.63)], w[(t > 0.97) & (t < 1.00)][::-1], atol=1e-12)
    np.testing.assert_array_equal(w[(t >= 1.50) & (t <= 1.65)], 0.0)         # 150 ms: no push
    late = t >= 2.20                                                            # runs to the record's end
    np.testing.assert_array_equal(w[late & ((t <= 2.30) | (t >= 2.89))], 0.0)
    np.testing.assert_array_equal(w[(t >= 2.33) & (t <= 2.86)], 1.0)
    np.testing.assert_array_equal(push_weight(t, np.zeros(300, bool)), 0.0)


def test_com_consistent_kinematics_with_a_slow_upper_body_in_the_push():
    """upper_body_push_cutoff: the upper body's share of the CoM along the normal axis y is low-passed at that
    cutoff, weighted by push_weight of the contact frames: y's position, velocity and acceleration change by
    exactly w (m_u / m) (d(c_u; cutoff) - d(c_u; usual)), x and z not at all, nothing at the impact or out of
    contact; an 8 Hz bob of a forward-leaning trunk leaves the vertical CoM acceleration in the push and stays at
    the impact. Refused: no contact frames, a cutoff outside 0 .. half the frame rate."""
    from takeoff.dynamics.com_filter import (bodies_com, com_consistent_kinematics, com_trajectory, push_weight,
                                             upper_body_joints)
    from takeoff.kinematics.filtering import derivatives
    from takeoff.model import load_model

    model = load_model()
    t, q, qd, qdd = toy_motion(model, n=200, seed=5)
    pitch = model.coordinate_names.index("L5_S1_Flex_Ext")
    for x in (q, qd, qdd):
        x[:, pitch] = 0.0
    q[:, pitch] = -0.6                                                  # rad: leaning forward
    bob = q.copy()
    bob[:, pitch] += 0.05 * np.sin(2 * np.pi * 8.0 * t)
    on = (t >= 0.30) & (t <= 1.60)
    contact = np.stack([on, on], axis=1)
    w = push_weight(t, on)
    plain = com_consistent_kinematics(model, bob, q, qd, qdd, t, cutoff=12.0)
    slow = com_consistent_kinematics(model, bob, q, qd, qdd, t, cutoff=12.0, contact=contact,
                                     upper_body_push_cutoff=4.0)
    c_u, m_u = bodies_com(model, bob, upper_body_joints(model))
    p0, v0, a0 = com_trajectory(model, *plain[:3])
    p1, v1, a1 = com_trajectory(model, *slow[:3])
    d = [w * (m_u / model.mass) * (x - y) for x, y in zip(derivatives(c_u[:, 1], t, 4.0),
                                                          derivatives(c_u[:, 1], t, 12.0))]
    for got, base, add in ((p1, p0, d[0]), (v1, v0, d[1]), (a1, a0, d[2])):
        np.testing.assert_allclose(got[:, 1], base[:, 1] + add, atol=1e-8)
        np.testing.assert_allclose(got[:, [0, 2]], base[:, [0, 2]], atol=1e-10)
    np.testing.assert_allclose(a1[w == 0, 1], a0[w == 0, 1], atol=1e-10)
    # the bob's share of the vertical CoM acceleration: gone in the push, kept at the impact
    _, _, a_still = com_trajectory(model, *com_consistent_kinematics(model, q, q, qd, qdd, t, cutoff=12.0)[:3])
    push, impact = w == 1, (t >= 0.30) & (t <= 0.40)
    swing = np.abs(a0[:, 1] - a_still[:, 1])
    assert swing[push].max() > 0.5 and swing[impact].max() > 0.5        # m/s^2: the bob is seen without it
    assert np.abs(a1[push, 1] - a_still[push, 1]).max() < 0.15 * swing[push].max()   # 4th order at 4 Hz: 1/17
    np.testing.assert_allclose(a1[impact, 1], a0[impact, 1], atol=1e-10)
    with pytest.raises(InputError, match="needs the contact frames"):
        com_consistent_kinematics(model, bob, q, qd, qdd, t, cutoff=12.0, upper_body_push_cutoff=4.0)
    for bad in (0.0, 50.0):
        with pytest.raises(InputError, match="upper-body push cutoff"):
            com_consistent_kinematics(model, bob, q, qd, qdd, t, contact=contact, upper_body_push_cutoff=bad)


def test_com_consistent_kinematics_with_unfiltered_shanks_and_feet():
    """q_distal: in contact frames the CoM acceleration gets (a_d by central differences - a_d low-passed at the
    same cutoff) / m added, a_d the second derivative of the shanks' and feet's mass moment (default model: the
    bodies below each knee) plus each thigh's share of its knee centre (thigh_knee_shares); elsewhere, and in
    positions and velocities, nothing changes. Refused: a q_distal of other shape or with unsolved frames, no
    contact; a model without knees is a ModelError."""
    from takeoff.dynamics.com_filter import (_central_acceleration, bodies_com, com_consistent_kinematics,
                                             com_trajectory, frame_origins, shank_and_foot_joints,
                                             thigh_knee_shares)
    from takeoff.errors import ModelError
    from takeoff.kinematics.filtering import derivatives
    from takeoff.model import load_model

    with pytest.raises(ModelError, match="knee"):          # the toy's legs have no knee
        shank_and_foot_joints(toy_model())
    model = load_model()
    joints = shank_and_foot_joints(model)
    pm = model.pin_model
    names = {pm.names[j] for j in joints}
    assert any(n.startswith("knee") for n in names) and any(n.startswith("ankle") for n in names)
    assert not any(n.startswith(("hip", "pelvis", "lumbar")) for n in names)
    t, q, qd, qdd = toy_motion(model, n=80, seed=7)
    rng = np.random.default_rng(1)
    q_raw = q + rng.normal(scale=1e-3, size=q.shape)
    q_dist = q + rng.normal(scale=1e-4, size=q.shape)
    contact = np.zeros((80, 2), bool)
    contact[20:60, 0] = True
    contact[30:70, 1] = True
    plain = com_consistent_kinematics(model, q_raw, q, qd, qdd, t, cutoff=6.0)
    q2, qd2, qdd2, info = com_consistent_kinematics(model, q_raw, q, qd, qdd, t, cutoff=6.0, q_distal=q_dist,
                                                    contact=contact)
    c_d, m_d = bodies_com(model, q_dist, joints)
    assert 0.03 * model.mass < m_d < 0.3 * model.mass
    moment = m_d * c_d + sum(share * frame_origins(model, q_dist, [f])[:, 0] for f, share in thigh_knee_shares(model))
    high = np.stack([_central_acceleration(moment[:, k], t) - derivatives(moment[:, k], t, 6.0)[2]
                     for k in range(3)], axis=1)
    _, _, a_plain = com_trajectory(model, *plain[:3])
    _, _, a2 = com_trajectory(model, q2, qd2, qdd2)
    on = contact.any(axis=1)
    np.testing.assert_allclose(a2[on], a_plain[on] + high[on] / model.mass, atol=1e-8)
    np.testing.assert_allclose(a2[~on], a_plain[~on], atol=1e-8)
    np.testing.assert_allclose(q2, plain[0], atol=1e-12)
    np.testing.assert_allclose(qd2, plain[1], atol=1e-12)
    assert np.abs(high[on]).max() > 1e-3                                  # the option changes something
    with pytest.raises(InputError, match="shape"):
        com_consistent_kinematics(model, q_raw, q, qd, qdd, t, q_distal=q_dist[:10], contact=contact)
    with pytest.raises(InputError, match="contact"):
        com_consistent_kinematics(model, q_raw, q, qd, qdd, t, q_distal=q_dist)
    gap = q_dist.copy()
    gap[5] = np.nan
    with pytest.raises(InputError, match="not solved"):
        com_consistent_kinematics(model, q_raw, q, qd, qdd, t, q_distal=gap, contact=contact)


def test_table_centre_of_pressure_balances_the_pitch_moment():
    """Holding still on a level table, the GRF must pass under the centre of mass: cop='balance' moves both
    feet's forces along the table to the CoM's x (the pitch residual vanishes), cop='met2' leaves the residual
    N * (x_com - x_met2); cop_range clips the shift; the free variant has no such option."""
    from takeoff.dynamics.grf_estimation import contact_points
    from takeoff.model import com

    model = toy_model()
    t, q, qd, qdd = toy_motion(model, n=12, seed=6)
    q[:] = np.median(q, axis=0)
    zero = np.zeros_like(q)
    table = TableFrame()
    contact = np.ones((12, 2), bool)
    bal = estimate_grf(model, q, zero, zero, t, table=table, contact=contact, tol=1e-9)
    met = estimate_grf(model, q, zero, zero, t, table=table, contact=contact, tol=1e-9, cop="met2")
    x_com = com(model, q[0], model.create_data())[0]
    x_met2 = contact_points(model, q[:1], names=("met2",))[0, :, 0, 0]
    assert abs(x_com - x_met2.mean()) > 0.01                     # the test means something
    fy = [fl.force[:, 1] for fl in bal.grf.values()]
    x_cop = sum(f * fl.point[:, 0] for f, fl in zip(fy, bal.grf.values())) / sum(fy)   # both feet together
    np.testing.assert_allclose(x_cop, x_com, atol=1e-6)
    for side, fl in bal.grf.items():
        np.testing.assert_array_equal(fl.force, met.grf[side].force)
        np.testing.assert_allclose(fl.point[:, 0] - met.grf[side].point[:, 0], x_com - x_met2.mean(), atol=1e-6)
    assert bal.residual_rms["Mz"] < 1e-6
    weight = model.mass * 9.80665
    assert abs(met.residual_rms["Mz"] - weight * abs(x_com - x_met2.mean())) < 1e-3 * weight
    clipped = estimate_grf(model, q, zero, zero, t, table=table, contact=contact, cop_range=(-0.001, 0.001))
    shift = clipped.grf["right"].point[:, 0] - met.grf["right"].point[:, 0]
    np.testing.assert_allclose(np.abs(shift), 0.001, atol=1e-12)
    with pytest.raises(InputError, match="cop"):
        estimate_grf(model, q, zero, zero, t, contact=contact, cop="balance")
