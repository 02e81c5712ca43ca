"""Whole-body angular momentum about the CoM (takeoff.dynamics.angular_momentum): the definition summed body by
body, a rigid body's rate, its conservation in the real drop jump's flight, and the outputs that carry it."""
from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from takeoff.dynamics.angular_momentum import centroidal_angular_momentum
from takeoff.model import load_model


@pytest.fixture(scope="module")
def model():
    return load_model()


def _by_bodies(model, q, qd):
    """H about the CoM and I_c, summed over the bodies from their placements and spatial velocities."""
    pm, data = model.pin_model, model.create_data()
    pin.forwardKinematics(pm, data, q, qd)
    c = pin.centerOfMass(pm, data, q)
    h, inertia = np.zeros(3), np.zeros((3, 3))
    for j in range(1, pm.njoints):
        body, place, vel = pm.inertias[j], data.oMi[j], data.v[j]
        R = place.rotation
        ci = place.act(body.lever)
        w = R @ vel.angular
        v_com = R @ (vel.linear + np.cross(vel.angular, body.lever))
        Ii = R @ body.inertia @ R.T
        r = ci - c
        h += body.mass * np.cross(r, v_com) + Ii @ w
        inertia += Ii + body.mass * (r @ r * np.eye(3) - np.outer(r, r))
    return h, inertia


def test_equals_the_sum_over_the_bodies(model):
    rng = np.random.default_rng(3)
    pm = model.pin_model
    q = pin.neutral(pm) + rng.normal(0.0, 0.3, (5, pm.nq))
    qd = rng.normal(0.0, 2.0, (5, pm.nv))
    am = centroidal_angular_momentum(model, q, qd)
    for k in range(5):
        h, inertia = _by_bodies(model, q[k], qd[k])
        assert np.allclose(am.momentum[k], h, rtol=1e-7, atol=1e-7)
        assert np.allclose(am.inertia[k], inertia, rtol=1e-7, atol=1e-7)
    assert np.allclose(am.forward, -am.momentum[:, 2])


def test_a_rigid_body_rotates_at_its_own_rate(model):
    """Only the pelvis' rotations move, so the whole body turns as one: its average angular velocity is the
    pelvis's, whatever the posture, and forward rotation (head towards the skis) is -z."""
    pm = model.pin_model
    q = pin.neutral(pm) + np.random.default_rng(1).normal(0.0, 0.4, pm.nq)
    qd = np.zeros(pm.nv)
    rot = [model.coordinate_index(n) for n in ("pelvis_tilt", "pelvis_list", "pelvis_rotation")]
    qd[rot] = (-1.5, 0.4, 0.7)
    data = model.create_data()
    pin.forwardKinematics(pm, data, q, qd)
    fid = model.body_frame_id("pelvis")
    w = pin.getFrameVelocity(pm, data, fid, pin.LOCAL_WORLD_ALIGNED).angular
    am = centroidal_angular_momentum(model, q[None], qd[None])
    assert np.allclose(am.rate[0], w, atol=1e-9)
    # a pure pelvis tilt rate at zero list and rotation: about the table's Z, negative = forward
    q0, qd0 = pin.neutral(pm), np.zeros(pm.nv)
    qd0[rot[0]] = -2.0
    fwd = centroidal_angular_momentum(model, q0[None], qd0[None])
    assert fwd.forward_rate_deg_s[0] == pytest.approx(np.degrees(2.0), rel=1e-9)
    assert fwd.forward[0] > 0


def test_nan_frames_stay_nan(model):
    pm = model.pin_model
    q = np.repeat(pin.neutral(pm)[None], 3, axis=0)
    qd = np.zeros((3, pm.nv))
    q[1, 4] = np.nan
    am = centroidal_angular_momentum(model, q, qd)
    assert np.isnan(am.momentum[1]).all() and np.isnan(am.rate[1]).all()
    assert np.allclose(am.momentum[[0, 2]], 0.0)


def test_conserved_in_the_real_drop_jumps_flight(dropjump_model, dropjump):
    """DJ1 of ../shared, OpenSim's IK at 6 Hz: in the flight after the push-off (the plates unloaded from 2.18 s)
    the sagittal angular momentum stays within 0.5 kg·m²/s (SD; measured 0.32) of its mean over 2.20-2.50 s, as it
    must with no external moment but the air's. (Over the contact it is not compared with the plates' moment: this
    trial's kinematics and plates disagree there by a pitch moment, as OpenSim's own ID residual shows.)"""
    from takeoff.dynamics.filtering import opensim_coordinate_filter
    from takeoff.kinematics.motion import read_motion

    time, q = read_motion(dropjump / "DJ1_ik.mot", dropjump_model)
    qf, qd, _ = opensim_coordinate_filter(q, time, 6.0)
    h = centroidal_angular_momentum(dropjump_model, qf, qd).momentum[:, 2]
    flight = (time >= 2.20) & (time <= 2.50)
    contact = (time >= 1.45) & (time <= 2.15)
    assert np.std(h[flight]) < 0.5
    assert np.ptp(h[flight]) < 1.5
    assert np.ptp(h[contact]) > 5 * np.ptp(h[flight])    # it does change where the feet push


def test_outputs_carry_it(tmp_path):
    """The CSV's per-frame columns, the summary's take-off figures (the first 0.1 s of flight), the saved
    result and a result saved without it (NaN figures)."""
    from dataclasses import replace

    from example_result import example_result
    from takeoff.outputs import load_result, save_result
    from takeoff.outputs.figures import takeoff_rotation
    from takeoff.outputs.report_csv import jump_summary, jump_timeseries

    r = example_result()
    n = r.n_frames
    h = np.zeros((n, 3))
    h[:, 2] = -np.linspace(0.0, 30.0, n)
    rel = r.release_index
    h[rel + 1:, 2] = -20.0                               # conserved in the flight
    h[rel, 2] = -35.0                                    # the release frame itself is not what is reported
    h[-2:, 2] = -90.0                                    # the clip's last frames (the low-pass's edge): left out
    rate = h / 10.0
    r = replace(r, angular_momentum=h, rotation_rate=rate)
    spin = takeoff_rotation(r)
    flight = (r.time > r.time[rel]) & (r.time - r.time[rel] <= 0.1 + 1e-9)
    flight[-2:] = False
    assert spin["frames"] == int(flight.sum()) >= 2
    assert spin["forward_kgm2_s"] == pytest.approx(20.0)
    assert spin["spread_kgm2_s"] == pytest.approx(0.0)
    assert spin["forward_rate_deg_s"] == pytest.approx(np.degrees(2.0))
    m, height = r.athlete.mass_kg, r.athlete.height_m
    assert spin["forward_dimensionless"] == pytest.approx(20.0 / (m * height * np.sqrt(9.80665 * height)))
    ts = jump_timeseries(r)
    assert np.allclose(ts["angular_momentum_z_kgm2_s"], h[:, 2])
    assert np.allclose(ts["forward_rotation_rate_deg_s"], -np.degrees(rate[:, 2]))
    row = jump_summary(r)
    assert row["takeoff_forward_angular_momentum_kgm2_s"] == pytest.approx(20.0)
    back = load_result(save_result(r, tmp_path / "j.result.npz"))
    assert np.array_equal(back.angular_momentum, h) and np.array_equal(back.rotation_rate, rate)
    old = load_result(save_result(replace(r, angular_momentum=None, rotation_rate=None), tmp_path / "o.result.npz"))
    assert old.angular_momentum is None
    assert np.isnan(jump_summary(old)["takeoff_forward_angular_momentum_kgm2_s"])
    assert "angular_momentum_z_kgm2_s" not in jump_timeseries(old)
    # fewer than two flight frames: no figure (a frame on the table holds the push's value, not the flight's)
    short = replace(r, release_index=n - 3)
    assert np.isnan(takeoff_rotation(short)["forward_kgm2_s"]) and takeoff_rotation(short)["frames"] == 0
    # a flight whose value wanders: the spread shows it, and the run warns
    from takeoff.pipeline.quality import rotation_spread_warning

    h2 = h.copy()
    h2[rel + 1:n - 2, 2] = -np.linspace(10.0, 30.0, n - 3 - rel)
    wandering = takeoff_rotation(replace(r, angular_momentum=h2))
    assert wandering["spread_kgm2_s"] > 5.0
    assert "angular momentum: over the" in rotation_spread_warning(wandering)
    assert rotation_spread_warning(spin) is None
