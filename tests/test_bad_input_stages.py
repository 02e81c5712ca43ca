"""Bad input to the stage commands ik, id, so, aero, model: clear errors naming the file, warnings where the
result would otherwise be silently wrong."""
import json

import numpy as np
import pytest

import cli
from takeoff.model import load_model, site_positions
from takeoff.opensim_files import read_trc, write_storage, write_trc


@pytest.fixture(scope="module")
def model():
    return load_model()


def _points(model, n=8):
    """BlazePose keypoints of the default model over a small knee / hip motion, and their names."""
    q = np.tile(model.default_q, (n, 1))
    s = np.linspace(0, 1, n)
    for side in "rl":
        q[:, model.coordinate_index(f"hip_flexion_{side}")] = 0.4 * s
        q[:, model.coordinate_index(f"knee_angle_{side}")] = 0.3 + 0.5 * s
    names = list(model.site_names("blazepose"))
    data = model.create_data()
    return np.stack([site_positions(model, data, qi, [f"blazepose:{k}" for k in names]) for qi in q]), names


def _ik(tmp_path, trc, *extra):
    return cli.main(["ik", "--model", "default", "--markers", str(trc), "--out", str(tmp_path / "q.mot"),
                     "--quiet", *extra])


def test_ik_warns_about_unobserved_coordinates_and_case_only_name_mismatches(model, tmp_path, capsys):
    """B4: a leg whose keypoint names differ only in case is not silently fitted as measured."""
    pts, names = _points(model)
    odd = [n.upper() if n.startswith("left_") and n != "left_hip" else n for n in names]
    trc = tmp_path / "upper.trc"
    write_trc(trc, np.arange(len(pts)) / 60.0, odd, pts)
    assert _ik(tmp_path, trc, "--skeleton", "blazepose", "--summary-json", str(tmp_path / "s.json")) == 0
    err = capsys.readouterr().err
    assert str(trc) in err and "left_knee for LEFT_KNEE" in err and "knee_angle_l" in err
    summary = json.loads((tmp_path / "s.json").read_text())
    assert "knee_angle_l" in summary["unobserved_coordinates"] and "knee_angle_r" not in summary[
        "unobserved_coordinates"]
    assert summary["name_hints"]["LEFT_KNEE"] == "left_knee"


def test_ik_refuses_millimetres_labelled_metres(model, tmp_path, capsys):
    """B5: values in mm with Units m."""
    pts, names = _points(model)
    trc = tmp_path / "mm.trc"
    write_trc(trc, np.arange(len(pts)) / 60.0, names, 1000 * pts)
    assert _ik(tmp_path, trc) == 1
    err = capsys.readouterr().err
    assert str(trc) in err and "Units" in err and "millimetres" in err
    assert not (tmp_path / "q.mot").exists()


def test_ik_refuses_an_absurd_fit(model, tmp_path, capsys):
    """B5: a mean marker RMSE over 0.5 m (markers of another body) is an error, not a result."""
    pts, names = _points(model)
    rng = np.random.default_rng(0)
    scrambled = pts + rng.normal(0.0, 1.5, size=(1,) + pts.shape[1:])   # each point moved by metres
    trc = tmp_path / "scrambled.trc"
    write_trc(trc, np.arange(len(pts)) / 60.0, names, scrambled)
    import takeoff.kinematics.cli as kcli
    spread = kcli.MAX_MARKER_SPREAD_M
    kcli.MAX_MARKER_SPREAD_M = 1e9          # past the units check, to the fit check
    try:
        assert _ik(tmp_path, trc) == 1
    finally:
        kcli.MAX_MARKER_SPREAD_M = spread
    err = capsys.readouterr().err
    assert str(trc) in err and "mean marker RMSE" in err


def test_trc_with_header_but_no_rows(model, tmp_path):
    """D: a header without data rows is named as such."""
    pts, names = _points(model, n=2)
    trc = tmp_path / "full.trc"
    write_trc(trc, np.arange(2) / 60.0, names, pts)
    head = tmp_path / "hdr_only.trc"
    head.write_text("\n".join(trc.read_text().splitlines()[:5]) + "\n")
    from takeoff.errors import InputError
    with pytest.raises(InputError, match="no data rows after the header") as exc:
        read_trc(head)
    assert exc.value.path == head


def test_negative_cutoffs_are_refused(model, tmp_path, capsys):
    """B10: ik --cutoff, id --cutoff, so --filter-hz, aero --speed."""
    pts, names = _points(model)
    trc = tmp_path / "ok.trc"
    write_trc(trc, np.arange(len(pts)) / 60.0, names, pts)
    assert _ik(tmp_path, trc, "--cutoff", "-3") == 1
    assert "--cutoff must be > 0" in capsys.readouterr().err
    mot = write_storage(tmp_path / "q.mot", np.arange(20) / 100.0, model.coordinate_names,
                        np.tile(model.default_q, (20, 1)))
    assert cli.main(["id", "--model", "default", "--motion", str(mot), "--cutoff", "-3",
                     "--out", str(tmp_path / "id.sto")]) == 1
    assert "--cutoff must not be negative" in capsys.readouterr().err
    assert cli.main(["so", "--model", "default", "--motion", str(mot), "--id", str(mot), "--filter-hz", "-1",
                     "--out", str(tmp_path / "so")]) == 1
    assert "takeoff so: error: --filter-hz must not be negative" in capsys.readouterr().err
    assert cli.main(["aero", "query", "default", "--angles", "knee=120", "--speed", "-24"]) == 1
    assert "--speed must be >= 0" in capsys.readouterr().err


def _id_inputs(model, tmp_path, n=101):
    time = np.arange(n) / 100.0
    mot = write_storage(tmp_path / "q.mot", time, model.coordinate_names, np.tile(model.default_q, (n, 1)))
    return time, mot


def _grf(path, time, load_on=(1, 2)):
    names, cols = [], []
    for plate in (1, 2, 3):
        for kind in "vpm":
            for a in "xyz":
                names.append(f"ground_force_{plate}_{kind}{a}")
                on = plate in load_on and kind == "v" and a == "y"
                cols.append(np.full(len(time), 400.0 if on else 0.0))
    return write_storage(path, time, names, np.column_stack(cols))


def test_id_grf_not_covering_the_motion(model, tmp_path, capsys):
    """B8: a GRF file that misses the motion, or covers it only in part."""
    time, mot = _id_inputs(model, tmp_path)
    late = _grf(tmp_path / "late.mot", time + 5.0)
    args = ["id", "--model", "default", "--motion", str(mot), "--out", str(tmp_path / "id.sto")]
    assert cli.main(args + ["--grf", str(late)]) == 1
    err = capsys.readouterr().err
    assert str(late) in err and "no overlap" in err and "5-6 s" in err
    zero_early = _grf(tmp_path / "early.mot", time[:40], load_on=())
    assert cli.main(args + ["--grf", str(zero_early)]) == 0     # a flight-only window is legitimate: warned
    assert "no load on the mapped plates during the motion" in capsys.readouterr().err
    part = _grf(tmp_path / "part.mot", time[:40])    # loaded where it stops: zero beyond it would be wrong
    assert cli.main(args + ["--grf", str(part)]) == 1
    err = capsys.readouterr().err
    assert str(part) in err and "covers only part of the motion: the GRF spans 0-0.39 s" in err
    assert "carry 800 N at its end" in err


def test_id_grf_map_plate_twice_or_zero(model, tmp_path, capsys):
    """B8: one plate mapped to two bodies is an error; a mapped plate that is zero throughout a warning."""
    time, mot = _id_inputs(model, tmp_path)
    grf = _grf(tmp_path / "grf.mot", time)
    args = ["id", "--model", "default", "--motion", str(mot), "--grf", str(grf), "--out", str(tmp_path / "id.sto")]
    assert cli.main(args + ["--grf-map", "1:calcn_r,1:calcn_l"]) == 1
    assert "maps plate '1' twice" in capsys.readouterr().err
    assert cli.main(args + ["--grf-map", "1:calcn_r,ground_force_1:calcn_l"]) == 1
    assert "both the columns ground_force_1_*" in capsys.readouterr().err
    assert cli.main(args + ["--grf-map", "1:calcn_r,3:calcn_l"]) == 0
    assert f"warning: {grf}: plate 3 (--grf-map to calcn_l) is zero throughout" in capsys.readouterr().err


def test_so_id_table_checks(model, tmp_path, capsys):
    """B9 and D: an --id without *_moment / *_force columns, one of another model; `so` errors use the CLI's
    `takeoff so: error:` (rc 1) and --model default is the shipped model."""
    time, mot = _id_inputs(model, tmp_path)
    args = ["so", "--model", "default", "--motion", str(mot), "--out", str(tmp_path / "so")]
    assert cli.main(args + ["--id", str(mot)]) == 1
    err = capsys.readouterr().err
    assert err.startswith(f"takeoff so: error: {mot}: no *_moment / *_force columns")
    other = write_storage(tmp_path / "other_id.sto", time, ["pelvis_ty_force", "knee_angle_r_moment"],
                          np.zeros((len(time), 2)))
    assert cli.main(args + ["--id", str(other)]) == 1
    err = capsys.readouterr().err
    assert f"{other}: joint moments lack the model coordinates" in err and "another model" in err


def test_moment_arms_of_a_model_without_muscles(model, tmp_path, capsys):
    """D: moment-arms on a model whose muscle set is empty."""
    from takeoff.model.muscles import MuscleSet

    empty = MuscleSet(names=(), coordinate_names=(), max_isometric_force=[], optimal_fiber_length=[],
                      tendon_slack_length=[], pennation_at_optimal=[], max_contraction_velocity=[],
                      polynomials=(), coordinate_centre=[], coordinate_scale=[])
    from takeoff.model import save_model
    path = tmp_path / "nomus.json"
    save_model(model.with_muscles(empty), path)
    poses = tmp_path / "poses.csv"
    poses.write_text("knee_angle_r\n0.5\n")
    assert cli.main(["model", "moment-arms", str(path), "--poses", str(poses)]) == 1
    err = capsys.readouterr().err
    assert "the model has no muscles" in err and "nomus.json" in err


def test_model_import_prints_its_stages(model, tmp_path, capsys, monkeypatch):
    """E: model import shows its stages with timings (import_osim monkeypatched: no opensim needed)."""
    import takeoff.model as tm
    import takeoff.model.osim_muscles as om

    monkeypatch.setattr(tm, "import_osim", lambda *a, **k: model)
    monkeypatch.setattr(om, "default_muscle_selection", lambda osim: ["a", "b"])
    osim = tmp_path / "m.osim"
    osim.write_text("<OpenSimDocument/>")
    assert cli.main(["model", "import", str(osim), "--muscles", "default", "--out", str(tmp_path / "m.json")]) == 0
    err = capsys.readouterr().err
    assert "model import: selecting the default (leg and lumbar) muscles" in err
    assert "importing" in err and "2 muscles" in err and "done in" in err and "writing" in err
