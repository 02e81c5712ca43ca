"""``takeoff so`` end to end on the default skeleton with two knee muscles, plus its input errors."""
from __future__ import annotations

import json

import numpy as np
import pytest

from takeoff.opensim_files import read_storage, write_storage


@pytest.fixture(scope="module")
def model_file(tmp_path_factory):
    from takeoff.model.model import load_model, save_model
    from takeoff.model.muscles import MusclePolynomial, MuscleSet

    base = load_model()
    # length = l0 - r * q_knee (r = 0.04 m) and l0 + 0.03 q_knee (a flexor); fibres near optimal at q = 0
    ms = MuscleSet(names=("vaslat_r", "bfsh_r"), coordinate_names=("knee_angle_r",),
                   max_isometric_force=np.array([3000.0, 1500.0]), optimal_fiber_length=np.array([0.1, 0.1]),
                   tendon_slack_length=np.array([0.2, 0.2]), pennation_at_optimal=np.array([0.0, 0.0]),
                   max_contraction_velocity=np.array([10.0, 10.0]),
                   polynomials=(MusclePolynomial((0,), np.array([[0], [1]]), np.array([0.3, -0.04])),
                                MusclePolynomial((0,), np.array([[0], [1]]), np.array([0.3, 0.03]))),
                   coordinate_centre=np.zeros(1), coordinate_scale=np.ones(1))
    path = tmp_path_factory.mktemp("m") / "model.json"
    save_model(base.with_muscles(ms), path)
    return path, base


def _inputs(tmp_path, base, knee_moment):
    n = 40
    t = np.arange(n) / 100.0
    q = np.tile(np.asarray(base.default_q, float), (n, 1))
    q[:, base.coordinate_index("knee_angle_r")] = 0.2 * np.sin(2 * np.pi * t)
    motion = write_storage(tmp_path / "q.mot", t, base.coordinate_names, q, title="Coordinates")
    tau = np.zeros((n, base.n_coordinates))
    tau[:, base.coordinate_index("knee_angle_r")] = knee_moment
    tau[:, base.coordinate_index("pelvis_ty")] = 600.0
    names = [f"{c}_force" if c.startswith("pelvis_t") else f"{c}_moment" for c in base.coordinate_names]
    ident = write_storage(tmp_path / "id.sto", t, names, tau, title="Inverse Dynamics")
    return motion, ident


def test_cli_writes_tables_and_reports_reserves(model_file, tmp_path, capsys):
    import cli

    path, base = model_file
    knee = np.full(40, 30.0)
    knee[25:28] = 200.0                            # beyond the 120 N·m the extensor can give
    motion, ident = _inputs(tmp_path, base, knee)
    out = tmp_path / "so"
    rc = cli.main(["so", "--model", str(path), "--motion", str(motion), "--id", str(ident), "--out", str(out),
                   "--summary-json", str(tmp_path / "s.json"), "--filter-hz", "0"])
    assert rc == 0
    text = capsys.readouterr().out
    assert "need reserves" in text and "knee_angle_r" in text
    act = read_storage(out / "activations.sto")
    assert act.names == ("vaslat_r", "bfsh_r")
    assert 0.2 < act.column("vaslat_r")[0] < 0.3 and act.column("vaslat_r")[26] == pytest.approx(1.0, abs=1e-4)
    res = read_storage(out / "reserves.sto")
    assert res.column("reserve_knee_angle_r")[26] > 70
    assert res.column("reserve_pelvis_ty")[0] == pytest.approx(600.0, rel=1e-6)
    bal = read_storage(out / "moment_balance.sto")
    assert np.abs(bal.column("knee_angle_r_error")).max() < 1e-4
    summary = json.loads((tmp_path / "s.json").read_text())
    assert summary["frames_needing_reserves"] == [25, 26, 27]
    assert (out / "torque_contributions.csv").read_text().startswith("time,knee_angle_r:vaslat_r,knee_angle_r:bfsh_r")
    assert (out / "muscle_groups.csv").exists()


def test_cli_input_errors(model_file, tmp_path, capsys):
    import cli

    path, base = model_file
    motion, ident = _inputs(tmp_path, base, 10.0)
    assert cli.main(["so", "--model", str(tmp_path / "none.json"), "--motion", str(motion), "--id", str(ident),
                     "--out", str(tmp_path / "o")]) == 1
    assert "model file not found" in capsys.readouterr().err
    rc = cli.main(["so", "--model", str(path), "--motion", str(motion), "--grf", str(ident), "--out",
                   str(tmp_path / "o")])
    assert rc == 1 and "--grf-map" in capsys.readouterr().err
    bad = write_storage(tmp_path / "bad.sto", np.arange(40) / 100.0, ["knee_angle_r_moment"], np.zeros((40, 1)))
    rc = cli.main(["so", "--model", str(path), "--motion", str(motion), "--id", str(bad), "--out",
                   str(tmp_path / "o")])
    assert rc == 1 and "lack the model coordinates" in capsys.readouterr().err
    rc = cli.main(["so", "--model", str(path), "--motion", str(motion), "--id", str(ident), "--out",
                   str(tmp_path / "o"), "--start", "5"])
    assert rc == 1 and "no frames between 5.0" in capsys.readouterr().err


def test_grf_map_from_external_loads_and_pairs(dropjump):
    from takeoff.muscles.cli import parse_grf_map, read_grf

    m = parse_grf_map(str(dropjump / "opensim_reference" / "DJ1_external_loads.xml"))
    assert m == {"calcn_r": "ground_force_1", "calcn_l": "ground_force_2"}
    assert parse_grf_map("r=ground_force_1,left=ground_force_2") == {"right": "ground_force_1",
                                                                     "left": "ground_force_2"}
    t = np.array([1.6, 1.605, 1.61])
    loads = read_grf(dropjump / "DJ1_grf.mot", m, t)
    grf = read_storage(dropjump / "DJ1_grf.mot")
    np.testing.assert_allclose(loads["calcn_r"].force[0, 1], np.interp(1.6, grf.time, grf.column("ground_force_1_vy")))
    assert loads["calcn_l"].force[1, 1] > 300          # both feet on the plates during push-off
    with pytest.raises(Exception, match="right=PREFIX"):
        parse_grf_map("ground_force_1")


def test_cli_grf_path_runs_inverse_dynamics(model_file, tmp_path, capsys):
    import cli

    path, base = model_file
    motion, _ = _inputs(tmp_path, base, 0.0)
    n = 40
    cols = {"time": np.arange(n) / 100.0}
    names, vals = [], []
    for key, v in (("vx", 0.0), ("vy", 800.0), ("vz", 0.0), ("px", 0.1), ("py", 0.0), ("pz", 0.1)):
        names.append(f"ground_force_1_{key}")
        vals.append(np.full(n, v))
    grf = write_storage(tmp_path / "grf.mot", cols["time"], names, np.column_stack(vals))
    out = tmp_path / "so_grf"
    rc = cli.main(["so", "--model", str(path), "--motion", str(motion), "--grf", str(grf), "--grf-map",
                   "right=ground_force_1", "--out", str(out), "--filter-hz", "0"])
    assert rc == 0, capsys.readouterr().err
    res = read_storage(out / "reserves.sto")
    assert np.isfinite(res.values).all()
    # a standing 800 N load on the right foot: the pelvis residual carries the rest of the weight
    assert abs(res.column("reserve_pelvis_ty")).max() > 1.0


def test_dependent_coordinate_moments_are_folded():
    from types import SimpleNamespace

    from takeoff.errors import InputError
    from takeoff.muscles.from_model import moments_on_independent_coordinates
    from takeoff.results import NamedArray

    model = SimpleNamespace(coordinate_names=("pelvis_ty", "knee_angle_r"),
                            coordinate_types=("translational", "rotational"),
                            dependent_coordinates={"knee_angle_r_beta": {"independent": "knee_angle_r",
                                                                         "function": "linear", "slope": 2.0}})
    tau = NamedArray(("pelvis_ty_force", "knee_angle_r_moment", "knee_angle_r_beta_force", "extra_moment"),
                     np.array([[600.0, 10.0, 1.5, 9.0]]), "N·m")
    out = moments_on_independent_coordinates(model, tau)
    assert out.names == ("pelvis_ty", "knee_angle_r") and out.units == ("N", "N·m")
    np.testing.assert_allclose(out.values, [[600.0, 13.0]])
    with pytest.raises(InputError, match="knee_angle_r"):
        moments_on_independent_coordinates(model, NamedArray(("pelvis_ty_force",), np.zeros((1, 1)), "N"))


def test_cli_reserve_limit_marks_frames_infeasible(model_file, tmp_path, capsys):
    import cli

    path, base = model_file
    knee = np.full(40, 30.0)
    knee[10:12] = 300.0
    motion, ident = _inputs(tmp_path, base, knee)
    rc = cli.main(["so", "--model", str(path), "--motion", str(motion), "--id", str(ident), "--out",
                   str(tmp_path / "o"), "--filter-hz", "0", "--reserve-limit", "5", "--summary-json",
                   str(tmp_path / "s.json")])
    assert rc == 0
    assert "INFEASIBLE: 2 frame(s)" in capsys.readouterr().out
    summary = json.loads((tmp_path / "s.json").read_text())
    assert summary["infeasible_frames"] == [10, 11]
    res = read_storage(tmp_path / "o" / "reserves.sto")
    assert res.column("reserve_knee_angle_r")[10] > 150       # the reserve the frame needed


def test_glue_volume_weighting_and_shape_errors(model_file):
    from takeoff.errors import InputError
    from takeoff.model.model import load_model
    from takeoff.muscles.from_model import static_optimisation
    from takeoff.results import NamedArray

    path, base = model_file
    model = load_model(path)
    n = 3
    q = np.tile(np.asarray(model.default_q, float), (n, 1))
    names = [f"{c}_moment" for c in model.coordinate_names]
    tau = np.zeros((n, model.n_coordinates))
    tau[:, model.coordinate_index("knee_angle_r")] = 40.0
    tau = NamedArray(names, tau, "N·m")
    plain = static_optimisation(model, q, np.zeros_like(q), tau, include_passive=False)
    vol = static_optimisation(model, q, np.zeros_like(q), tau, weighting="volume", include_passive=False)
    assert vol.settings["weights"] == "volume" and plain.settings["weights"] == "none"
    # vaslat (the only extensor) has weight 4/3 with volume weighting: its activation costs more, so the knee
    # reserve grows from 40 / (g^2 + 1) to 40 / (g^2 / (4/3) + 1) N·m
    from takeoff.muscles.curves import active_force_length, force_velocity

    ln = (0.3 - 0.04 * model.default_q[model.coordinate_index("knee_angle_r")] - 0.2) / 0.1
    g = 0.04 * 3000.0 * active_force_length(ln) * force_velocity(0.0)     # N·m per unit activation
    assert plain.reserves["knee_angle_r"][0] == pytest.approx(40.0 / (g ** 2 + 1), rel=1e-4)
    assert vol.reserves["knee_angle_r"][0] == pytest.approx(40.0 / (g ** 2 * 0.75 + 1), rel=1e-4)
    with pytest.raises(InputError, match="weighting"):
        static_optimisation(model, q, np.zeros_like(q), tau, weighting="pcsa")
    with pytest.raises(InputError, match="q and qd"):
        static_optimisation(model, q[:, :5], np.zeros_like(q[:, :5]), tau)
