"""Trunk-first IK (takeoff ik --arms-after-trunk): the arms are fitted after the rest of the body, so that markers
that move with the shoulder blade do not move the trunk. Exact sites of a known motion on the default model,
with the shoulder points and the arm's points displaced as a raised shoulder blade would carry them."""
import dataclasses

import numpy as np
import pytest

import cli
from takeoff.errors import InputError, ModelError
from takeoff.kinematics.ik import inverse_kinematics
from takeoff.kinematics.trunk_first import (arm_coordinates, blend_trunk_pitch, refit_arms_after_trunk,
                                            trunk_pitch_coordinates)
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


def test_trunk_pitch_blend_takes_each_band_from_its_fit(model):
    """blend_trunk_pitch: the trunk's fit carries the true slow pitch plus 20 Hz ringing, the whole-body fit the
    true pitch (slow plus a 15 Hz part) plus a 0.4 Hz pull of the arms: crossing at 5 Hz keeps the slow pitch
    from the one and the 15 Hz part from the other, without the ringing or the pull (a tenth of either error
    at most, away from the ends); the other coordinates stay the trunk fit's. Refused: a crossover outside
    0 .. rate/2; a model without a trunk-pitch coordinate."""
    rate, n = 100.0, 300
    t = np.arange(n) / rate
    cols = trunk_pitch_coordinates(model)
    assert [c for c, p in zip(model.coordinate_names, cols) if p] == ["L5_S1_Flex_Ext"]
    rng = np.random.default_rng(0)
    q_trunk = np.tile(model.default_q, (n, 1)) + rng.normal(scale=0.01, size=(n, len(cols)))
    q_whole = q_trunk + rng.normal(scale=0.01, size=q_trunk.shape)
    slow, fast = 0.3 * np.sin(2 * np.pi * 1.0 * t), 0.02 * np.sin(2 * np.pi * 15.0 * t)
    ringing, pull = 0.03 * np.sin(2 * np.pi * 20.0 * t), 0.1 * np.sin(2 * np.pi * 0.4 * t)
    q_trunk[:, cols] = (slow + ringing)[:, None]
    q_whole[:, cols] = (slow + fast + pull)[:, None]
    out = blend_trunk_pitch(model, q_trunk, q_whole, rate, 5.0)
    mid = slice(50, n - 50)
    err = np.abs(out[mid][:, cols][:, 0] - (slow + fast)[mid])
    assert err.max() < 0.1 * min(np.abs(ringing).max(), np.abs(pull).max())
    np.testing.assert_array_equal(out[:, ~cols], q_trunk[:, ~cols])
    for bad in (0.0, 50.0, -1.0):
        with pytest.raises(InputError, match="crossover"):
            blend_trunk_pitch(model, q_trunk, q_whole, rate, bad)
    renamed = tuple("trunk_flex" if p else c for c, p in zip(model.coordinate_names, cols))
    with pytest.raises(ModelError, match="lumbar_extension"):
        trunk_pitch_coordinates(dataclasses.replace(model, coordinate_names=renamed))


def test_cli_trunk_pitch_crossover(model, tmp_path, capsys):
    """takeoff ik --trunk-pitch-crossover HZ: with --arms-after-trunk it runs and the summary records it;
    without, or out of range, it is refused before any work, naming the option."""
    import json

    q, names, pts = _scene(model, n=20)
    trc = write_trc(tmp_path / "pts.trc", np.arange(len(q)) / 100.0, names, pts)
    out, summ = tmp_path / "q.mot", tmp_path / "s.json"
    base = ["ik", "--model", "default", "--markers", str(trc), "--out", str(out), "--quiet", "--skeleton",
            "halpe26", "--summary-json", str(summ)]
    tf = ["--arms-after-trunk", "--shoulder-blade-markers", ",".join(BLADE)]
    assert cli.main(base + tf + ["--trunk-pitch-crossover", "5"]) == 0
    s = json.loads(summ.read_text())
    assert s["trunk_pitch_crossover_hz"] == 5.0 and any("trunk pitch blended" in n for n in s["notes"])
    capsys.readouterr()
    assert cli.main(base + ["--trunk-pitch-crossover", "5"]) == 1
    assert "--trunk-pitch-crossover needs --arms-after-trunk" in capsys.readouterr().err
    assert cli.main(base + tf + ["--trunk-pitch-crossover", "80"]) == 1
    assert "crossover" in capsys.readouterr().err
