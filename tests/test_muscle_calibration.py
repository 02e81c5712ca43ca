"""Musculotendon length parameters scaled to a model's own geometry (takeoff.model.muscle_calibration), and the
default model's leg muscles at physiological fibre lengths."""
import numpy as np
import pytest

from takeoff.model import load_model
from takeoff.model.muscle_calibration import length_scale_factors, normalised_fibre_length
from takeoff.muscles.from_model import muscle_kinematics


def test_a_geometry_scaled_without_its_parameters_gets_the_factor_back():
    """A reference muscle's path made 9 % longer with its lengths left as they were (as Pose2Sim's shank kept
    Rajagopal's values): the factor is 1.09, and with both lengths scaled by it the normalised fibre lengths are
    the reference's at every pose; a muscle whose parameters fit its path already gets 1."""
    rng = np.random.default_rng(3)
    lo, ls, pen = np.array([0.044, 0.10]), np.array([0.28, 0.12]), np.array([0.38, 0.05])
    lf_ref = rng.uniform(0.5, 1.5, (50, 2))
    ref_len = ls + lo * np.sqrt(lf_ref ** 2 - np.sin(pen) ** 2)
    lengths = ref_len * np.array([1.09, 1.0])
    s, rms = length_scale_factors(lengths, lf_ref, lo, ls, pen)
    np.testing.assert_allclose(s, [1.09, 1.0], rtol=1e-12)
    assert np.all(rms < 1e-12)
    np.testing.assert_allclose(normalised_fibre_length(lengths, s * lo, s * ls, pen), lf_ref, rtol=1e-10)
    assert normalised_fibre_length(lengths, lo, ls, pen)[:, 0].mean() > lf_ref[:, 0].mean() + 0.5   # too long


def _normalised_fibre(model, name, degrees):
    ms = model.require_muscles()
    q = model.default_q.copy()
    for coord, deg in degrees.items():
        q[model.coordinate_index(coord)] = np.radians(deg)
    lengths, _, _ = muscle_kinematics(ms, model.coordinate_names, q[None], np.zeros_like(q)[None], [])
    i = ms.names.index(name)
    return float(normalised_fibre_length(lengths[0, i], ms.optimal_fiber_length[i], ms.tendon_slack_length[i],
                                         ms.pennation_at_optimal[i]))


@pytest.mark.parametrize("side", ["r", "l"])
def test_default_models_shank_muscles_work_near_their_optimal_length(side):
    """The default model's soleus and tibialis anterior with a rigid tendon, knee at 90 deg: at 0 deg of ankle
    dorsiflexion near 1 optimal length (they were 1.74 and 1.42 with Pose2Sim's lengths), and the soleus below
    1.5 in the in-run's 30 deg (was 2.17, where it can make no active force). OpenCap's LaiUhlrich2022 model,
    the reference of the calibration, gives 1.01, 0.98 and 1.38."""
    model = load_model()
    ankle, knee = f"ankle_angle_{side}", f"knee_angle_{side}"
    assert _normalised_fibre(model, f"soleus_{side}", {ankle: 0, knee: 90}) == pytest.approx(1.0, abs=0.1)
    assert _normalised_fibre(model, f"tibant_{side}", {ankle: 0, knee: 90}) == pytest.approx(1.0, abs=0.1)
    assert _normalised_fibre(model, f"soleus_{side}", {ankle: 30, knee: 90}) < 1.5
    report = model.import_report["muscle_length_calibration"]["muscles"]
    assert len(report) == 80
    assert report[f"soleus_{side}"]["factor"] == pytest.approx(1.106, abs=0.01)
    # the mean |normalised fibre length - the reference's| over the sampled poses: 0.22 -> 0.05 on average, and no
    # muscle more than 0.01 further off (the factor minimises the length residual, not this figure)
    before, after = (np.array([r[k] for r in report.values()]) for k in ("deviation_before", "deviation_after"))
    assert after.mean() < 0.3 * before.mean() and np.all(after <= before + 0.01)


def _unscaled_soleus(model):
    """The default model with its soleus' lengths back at Pose2Sim's (the calibration factor undone)."""
    from dataclasses import replace

    ms = model.require_muscles()
    f = np.ones(len(ms.names))
    for side in "rl":
        f[ms.index(f"soleus_{side}")] = model.import_report["muscle_length_calibration"]["muscles"][
            f"soleus_{side}"]["factor"]
    return model.with_muscles(replace(ms, optimal_fiber_length=ms.optimal_fiber_length / f,
                                      tendon_slack_length=ms.tendon_slack_length / f))


def test_stretched_fibres_at_the_default_pose_are_found():
    """With Pose2Sim's soleus lengths the soleus' fibre lies at 1.74 optimal lengths standing; the default model's
    leg muscles lie within 1.6 (only two lumbar external obliques, which no reference scales, reach 1.67)."""
    from takeoff.model.muscle_calibration import stretched_at_default_pose

    model = load_model()
    found = dict(stretched_at_default_pose(_unscaled_soleus(model)))
    assert found["soleus_r"] == pytest.approx(1.74, abs=0.02) and found["soleus_l"] == pytest.approx(1.74, abs=0.02)
    assert {n for n, _ in stretched_at_default_pose(model)} <= {"EO5_r", "EO5_l"}


def test_model_import_warns_of_stretched_fibres_and_rescales_with_a_reference(tmp_path, capsys, monkeypatch):
    """``takeoff model import`` (import_osim and the OpenSim sampling monkeypatched: no opensim needed) warns of
    muscles stretched at the default pose and names --length-reference; with it the lengths are scaled, the
    factors are in the written model's import report, and the warning is gone for them."""
    import takeoff.model as tm
    import takeoff.model.muscle_calibration as mc
    from cli import main

    model = load_model()
    stretched = _unscaled_soleus(model)
    monkeypatch.setattr(tm, "import_osim", lambda *a, **k: stretched)
    osim = tmp_path / "m.osim"
    osim.write_text("<OpenSimDocument/>")
    assert main(["model", "import", str(osim), "--out", str(tmp_path / "a.json")]) == 0
    err = capsys.readouterr().err
    assert "soleus_r 1.7" in err and "--length-reference" in err

    report = {"soleus_r": {"factor": 1.106, "rms_m": 0.001, "deviation_before": 0.7, "deviation_after": 0.01}}
    monkeypatch.setattr(mc, "calibrate_muscle_lengths", lambda ms, src, ref: (model.require_muscles(), report))
    ref = tmp_path / "ref.osim"
    ref.write_text("<OpenSimDocument/>")
    assert main(["model", "import", str(osim), "--out", str(tmp_path / "b.json"), "--length-reference",
                 str(ref)]) == 0
    out, err = capsys.readouterr()
    assert "length parameters scaled" in out and "soleus" not in err
    written = load_model(tmp_path / "b.json")
    assert written.import_report["muscle_length_calibration"] == {"reference": "ref.osim", "muscles": report}
    i = written.muscles.index("soleus_r")
    assert written.muscles.tendon_slack_length[i] == pytest.approx(model.muscles.tendon_slack_length[i])
