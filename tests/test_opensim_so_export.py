"""OpenSim's StaticOptimization on a pipeline output (the jump's _model.osim, _ik.mot, _external_loads.xml) agrees
with takeoff's own static optimisation on the push. OpenSim runs in a subprocess
(``takeoff.muscles.opensim_reference so``): opensim and casadi cannot share a process."""
from __future__ import annotations

import pytest

from conftest import requires_opensim
from takeoff.muscles.opensim_compare import compare_with_opensim, push_window, run_opensim_so
from takeoff.synthetic.session import run_one_synthetic_jump


@requires_opensim
@pytest.mark.filterwarnings("ignore::DeprecationWarning")
def test_opensim_static_optimization_on_the_export_matches_takeoffs(tmp_path):
    """Four mid-push frames of a one-jump synthetic run: OpenSim's tool (squared activations, 1 N·m reserves on
    every coordinate, pelvis residuals 1000, no coordinate filter, 2000 IPOPT iterations) converges on every frame,
    needs no reserve at the hips, knees, ankles or L5/S1, and gives the 28 major leg muscles' activations within
    0.10 RMS of takeoff's (measured on demo A01_J1: 28 of 28, mean 0.018, worst glmax3_l 0.051; reserves <= 0.03
    N·m). With the export's joint-chain links massless (before), OpenSim's forward dynamics was singular at the knees
    and the tool (100 iterations) failed on 15 of 49 frames of that jump and left 300-10000 N on the pelvis."""
    from takeoff.outputs import load_result

    stem = run_one_synthetic_jump(tmp_path)
    t0, t1 = push_window(load_result(f"{stem}.result.npz"))        # 60 % into the contact: the push
    log = run_opensim_so(stem, t0, t1, tmp_path / "osim_so", max_iterations=2000)
    fig = compare_with_opensim(tmp_path / "osim_so", f"{stem}_so_activations.sto", log)
    assert fig["frames"] >= 4 and len(fig["converged"]) == fig["frames"], fig["violations"]
    assert fig["max_time_offset"] < 1e-6
    assert len(fig["rms_major"]) == 28
    assert max(fig["rms_major"].values()) <= 0.10, fig["rms_major"]
    assert fig["peak_major_activation"] > 0.2          # an active push, not idle muscles
    assert fig["max_leg_reserve"] < 1.0, fig["reserves"]


def test_a_frame_the_optimizer_gave_up_on_is_not_converged():
    """OpenSim records its last iterate where IPOPT fails ("Restoration failed"); on the demo's early push that
    iterate met the constraints to 3e-11 with the dorsiflexors at full activation against 500 N·m of reserve at
    the hips and ankles. The tool's warning marks it failed, whatever its constraint violation."""
    from takeoff.muscles.opensim_compare import parse_frames

    log = """[warning] SimTK Exception thrown at InteriorPointOptimizer.cpp:265:
  Optimizer failed: Ipopt: Restoration failed (status -2)
[warning] StaticOptimization.record: The optimizer could not find a solution at time = 0.1.
time = 0.1 Performance = 1098723.6721399087 Constraint violation = 3.437238708468109e-11
time = 0.2333333 Performance = 251.36 Constraint violation = 2.0e-12
"""
    frames = parse_frames(log)
    assert frames[0.1] == {"cost": 1098723.6721399087, "violation": 3.437238708468109e-11, "failed": True}
    assert frames[0.233333]["failed"] is False
