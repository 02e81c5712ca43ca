"""Trunk-first IK (takeoff ik --arms-after-trunk): the arms are fitted after the rest of the body, so that markers
that move with the shoulder blade do not move the trunk. Exact sites of a known motion on the default model,
with the shoulder points and the arm's points displaced as a raised shoulder blade would carry them."""
import dataclasses

import numpy as np
import pytest

import cli
from takeoff.errors import InputError, ModelError
from takeoff.kinematics.ik import inverse_kinematics
from takeoff.kinematics.trunk_first import arm_coordinates, refit_arms_after_trunk
from takeoff.model import load_model, site_positions
from takeoff.opensim_files import write_trc

BLADE = ("left_shoulder", "right_shoulder")
ARM_POINTS = ("left_elbow", "right_elbow", "left_wrist", "right_wrist")


@pytest.fixture(scope="module")
def model():
    return load_model()


def _scene(model, n=6):
    """Known motion (n frames, trunk flexing, arms swinging) and its halpe26 sites with the shoulder blade
    raised 4 cm (shoulder points) carrying the arm 3 cm up (elbow, wrist points)."""
    q = np.tile(model.default_q, (n, 1))
    idx = model.coordinate_index
    s = np.linspace(0, 1, n)
    q[:, idx("L5_S1_Flex_Ext")] = -0.15 * s
    q[:, idx("pelvis_tilt")] = -0.2 * s
    for side in "rl":
        q[:, idx(f"hip_flexion_{side}")] = 0.8 * s
        q[:, idx(f"knee_angle_{side}")] = 0.2 + 1.0 * s
        q[:, idx(f"arm_flex_{side}")] = -0.5 + 2.0 * s
        q[:, idx(f"arm_add_{side}")] = -0.3
        q[:, idx(f"elbow_flex_{side}")] = 0.6
    names = list(model.site_names("halpe26"))
    data = model.create_data()
    pts = np.stack([site_positions(model, data, qi, [f"halpe26:{k}" for k in names]) for qi in q])
    up = np.array([0.0, 1.0, 0.0])
    for k, name in enumerate(names):
        pts[:, k] += 0.04 * up if name in BLADE else 0.03 * up if name in ARM_POINTS else 0.0
    return q, names, pts


def test_arm_coordinates_of_the_default_model(model):
    arms = arm_coordinates(model)
    names = [c for c, a in zip(model.coordinate_names, arms) if a]
    bases = ("arm_flex", "arm_add", "arm_rot", "elbow_flex", "pro_sup", "wrist_flex", "wrist_dev")
    assert set(names) == {f"{b}_{s}" for b in bases for s in "rl"}


def test_displaced_shoulder_blade_leaves_the_trunk_where_it_is(model):
    q, names, pts = _scene(model)
    whole = inverse_kinematics(model, pts, names, q0=q[0])
    refit = refit_arms_after_trunk(model, whole, pts, names, shoulder_blade_markers=BLADE)
    rest = ~arm_coordinates(model)
    err_whole = np.abs(whole.q[:, rest] - q[:, rest]).max()
    err_refit = np.abs(refit.q[:, rest] - q[:, rest]).max()
    print(f"trunk and legs, max coordinate error: whole-body {err_whole:.2e}, trunk first {err_refit:.2e}")
    assert err_whole > 1e-2          # the displaced points tilt and lift the whole-body fit's trunk
    assert err_refit < 1e-5          # the trunk's own points are exact, and nothing else moves it
    off = np.isin(refit.marker_names, BLADE + ARM_POINTS)
    assert np.nanmax(refit.marker_error[:, ~off]) < 1e-5 < 5e-3 < np.nanmax(whole.marker_error[:, ~off])
    # the arms follow their points, 3 cm off the model's fixed shoulder, as closely as the arm's lengths allow
    wrists = np.isin(refit.marker_names, ("left_wrist", "right_wrist"))
    assert np.nanmax(refit.marker_error[:, wrists]) < 0.02
    assert refit.marker_error.shape == whole.marker_error.shape and refit.solved.all()
    assert any("arms fitted after the trunk" in n for n in refit.notes)
    # without the shoulder-blade points left out, the shoulders still pull the trunk
    arms_only = refit_arms_after_trunk(model, whole, pts, names)
    assert np.abs(arms_only.q[:, rest] - q[:, rest]).max() > 10 * err_refit


def test_refusals(model):
    q, names, pts = _scene(model, n=3)
    whole = inverse_kinematics(model, pts, names, q0=q[0])
    with pytest.raises(InputError, match="L_Shoulder"):
        refit_arms_after_trunk(model, whole, pts, names, shoulder_blade_markers=["L_Shoulder"])
    renamed = tuple(c.replace("arm_flex", "shoulder_flex") for c in model.coordinate_names)
    with pytest.raises(ModelError, match="arm_flex"):
        arm_coordinates(dataclasses.replace(model, coordinate_names=renamed))


def test_cli_options(model, tmp_path, capsys):
    q, names, pts = _scene(model, n=8)
    trc = write_trc(tmp_path / "pts.trc", np.arange(len(q)) / 100.0, names, pts)
    out = tmp_path / "q.mot"
    base = ["ik", "--model", "default", "--markers", str(trc), "--out", str(out), "--quiet", "--skeleton",
            "halpe26"]
    assert cli.main(base + ["--arms-after-trunk", "--shoulder-blade-markers", ",".join(BLADE)]) == 0
    assert out.exists()
    capsys.readouterr()
    assert cli.main(base + ["--shoulder-blade-markers", "left_shoulder"]) == 1
    assert "--shoulder-blade-markers needs --arms-after-trunk" in capsys.readouterr().err
    assert cli.main(base + ["--arms-after-trunk", "--shoulder-blade-markers", "C7"]) == 1
    err = capsys.readouterr().err
    assert str(trc) in err and "C7" in err
