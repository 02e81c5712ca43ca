"""Skis, bindings and boots carried at the feet: the model's mass and CoM, the dynamics, and session.toml."""
from __future__ import annotations

import re

import numpy as np
import pytest

from takeoff.errors import InputError
from takeoff.model import load_model
from takeoff.model.scaling import with_equipment


def test_the_equipment_sits_at_the_feet_and_adds_its_weight_to_the_dynamics():
    from takeoff.dynamics import inverse_dynamics

    base = load_model()
    kit = with_equipment(base, 9.0)
    assert kit.mass == pytest.approx(base.mass + 9.0)
    assert with_equipment(base, 0.0) is base
    for side, body in (("right", "calcn_r"), ("left", "calcn_l")):
        b0 = next(b for b in base.document["bodies"] if b["name"] == body)
        b1 = next(b for b in kit.document["bodies"] if b["name"] == body)
        p = np.asarray(base.document["contacts"][side]["met2"]["offset"])
        expected = (b0["mass"] * np.asarray(b0["com"]) + 4.5 * p) / (b0["mass"] + 4.5)
        np.testing.assert_allclose(b1["com"], expected)
        assert np.all(np.linalg.eigvalsh(np.asarray(b1["inertia"])) > 0)
    # standing still in the air with no ground force: the pelvis residual carries the whole weight, kit included
    q = np.tile(base.default_q, (3, 1))
    zero = np.zeros_like(q)
    f0 = inverse_dynamics(base, q, zero, zero).pelvis_residual_force[:, 1]
    f1 = inverse_dynamics(kit, q, zero, zero).pelvis_residual_force[:, 1]
    np.testing.assert_allclose(np.abs(f1) - np.abs(f0), 9.0 * 9.80665, rtol=1e-6)
    with pytest.raises(InputError, match="equipment mass must be >= 0 kg"):
        with_equipment(base, -1.0)


def test_session_toml_equipment_kg(tmp_path):
    from takeoff.pipeline.session import load_session

    from test_session_validation import BASE, _edit, _session

    _session(tmp_path, _edit("mass_kg = 60.0", "mass_kg = 60.0\nequipment_kg = 9.5", BASE))
    assert load_session(tmp_path).athletes["A01"].equipment_kg == 9.5
    _session(tmp_path)
    assert load_session(tmp_path).athletes["A01"].equipment_kg == 0.0
    _session(tmp_path, _edit("mass_kg = 60.0", "mass_kg = 60.0\nequipment_kg = 95", BASE))
    with pytest.raises(InputError, match=re.escape("equipment_kg must be 0-30 kg (skis, bindings and boots")):
        load_session(tmp_path)


def test_the_ski_inertia_benchmark_turns_the_right_ski_with_the_right_ankle():
    """benchmarks/bench_ski_inertia.py's torque: the right ankle alone accelerating at 20 rad/s² from rest turns
    the right ski about an axis nearly across it (I alpha, I = m L^2/12 = 1.25 kg·m²), the left ski not at all."""
    import importlib.util
    from pathlib import Path

    path = Path(__file__).resolve().parents[1] / "benchmarks" / "bench_ski_inertia.py"
    spec = importlib.util.spec_from_file_location("bench_ski_inertia", path)
    bench = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(bench)
    model = load_model()
    q = model.default_q[None]
    qdd = np.zeros_like(q)
    qdd[0, model.coordinate_index("ankle_angle_r")] = 20.0
    tau = bench.ski_torques(model, q, np.zeros_like(q), qdd, 2.5, 2.45)
    assert tau.shape == (1, 2, 3)
    inertia = 2.5 * 2.45 ** 2 / 12
    assert 0.9 * inertia * 20 < np.linalg.norm(tau[0, 0]) <= inertia * 20 * (1 + 1e-9)
    np.testing.assert_allclose(tau[0, 1], 0.0, atol=1e-9)
