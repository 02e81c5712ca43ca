"""A GRF or motion file that does not go with the other (another trial, another model): `takeoff id` and
`takeoff so` refuse a GRF that does not cover the motion and warn of what they would otherwise ignore silently.

Small files are written here; the real drop jump (../shared, skipped when absent) gives the normal case, which
must stay quiet, and the quiet-standing GRF of the same subject, which must not pass as the jump's."""
from __future__ import annotations

import numpy as np
import pytest

from takeoff.errors import InputError
from takeoff.opensim_files import read_storage, write_storage


@pytest.fixture(scope="module")
def model():
    from takeoff.model.resolve import load_model_arg

    return load_model_arg("default", osim=False)


def _motion(model, path, n=101, extra=()):
    time = np.arange(n) / 100.0
    names = list(model.coordinate_names) + list(extra)
    values = np.hstack([np.tile(model.default_q, (n, 1)), np.zeros((n, len(extra)))])
    return time, write_storage(path, time, names, values)


def _grf(path, time, plates=(1, 2), loaded=(1, 2), extra=()):
    """Plates ``plates`` (400 N up on those ``loaded``, the point under the default pose's feet) + columns."""
    names, cols = [], []
    for plate in plates:
        for kind in "vpm":
            for a in "xyz":
                names.append(f"ground_force_{plate}_{kind}{a}")
                cols.append(np.full(len(time), 400.0 if plate in loaded and kind == "v" and a == "y" else 0.0))
    names += list(extra)
    cols += [np.zeros(len(time)) for _ in extra]
    return write_storage(path, time, names, np.column_stack(cols))


def _id(tmp_path, motion, grf, *more):
    import cli

    return cli.main(["id", "--model", "default", "--motion", str(motion), "--grf", str(grf),
                     "--out", str(tmp_path / "id.sto"), *more])


# -- the GRF must cover the motion ------------------------------------------------------------------------------

def test_id_grf_covering_part_of_the_motion_is_an_error_naming_both_files(model, tmp_path, capsys):
    time, mot = _motion(model, tmp_path / "q.mot")
    part = _grf(tmp_path / "part.mot", time[:40])
    assert _id(tmp_path, mot, part) == 1
    err = capsys.readouterr().err
    assert "takeoff id: error:" in err and str(part) in err and str(mot) in err
    assert "covers only part of the motion" in err and "0-0.39 s" in err and "0-1 s" in err
    assert not (tmp_path / "id.sto").exists()


def test_id_grf_ending_unloaded_before_the_motion_is_warned_not_refused(model, tmp_path, capsys):
    """Plates loaded in the middle and unloaded where the file stops (the athlete already in the air): no load
    beyond the file is right, so the run goes on, with a warning that names both spans."""
    time, mot = _motion(model, tmp_path / "q.mot")
    t = time[:40]
    names = [f"ground_force_{p}_{k}{a}" for p in (1, 2) for k in "vpm" for a in "xyz"]
    values = np.zeros((len(t), len(names)))
    for p in (1, 2):
        values[10:30, names.index(f"ground_force_{p}_vy")] = 400.0
    grf = write_storage(tmp_path / "contact_only.mot", t, names, values)
    assert _id(tmp_path, mot, grf) == 0
    err = capsys.readouterr().err
    assert "the GRF spans 0-0.39 s, the motion" in err
    assert "edge value is held, next to no load (its plates carry under 20 N at its end)" in err
    assert (tmp_path / "id.sto").exists()


def test_id_grf_within_the_end_tolerance_is_accepted(model, tmp_path, capsys):
    """Half a motion frame (or one GRF sample) short at either end is no mismatch; the edge value is held."""
    time, mot = _motion(model, tmp_path / "q.mot")
    fine = np.arange(2, 998) / 1000.0              # 0.002-0.997 s at 1 kHz for a 0-1 s motion at 100 Hz
    grf = _grf(tmp_path / "fine.mot", fine)
    assert _id(tmp_path, mot, grf) == 0, capsys.readouterr().err
    assert "warning" not in capsys.readouterr().err
    short = _grf(tmp_path / "short.mot", np.arange(0, 980) / 1000.0)     # 20 ms = two frames short
    assert _id(tmp_path, mot, short) == 1
    assert "covers only part of the motion" in capsys.readouterr().err


def test_check_helper_errors_and_holds_edges(tmp_path):
    """The shared helper (grf_files.check_grf_for_motion): no overlap / part are InputErrors naming both files."""
    from takeoff.dynamics.grf_files import check_grf_for_motion
    from takeoff.results import FootLoad

    t_grf = np.arange(50) / 100.0
    load = {"calcn_r": FootLoad(force=np.tile([0.0, 500.0, 0.0], (50, 1)), point=np.zeros((50, 3)),
                                moment=np.zeros((50, 3)))}
    with pytest.raises(InputError, match="no overlap") as exc:
        check_grf_for_motion(t_grf, load, t_grf + 5.0, "g.mot", "q.mot")
    assert "g.mot" in str(exc.value) and "q.mot" in str(exc.value)
    with pytest.raises(InputError, match="covers only part"):
        check_grf_for_motion(t_grf, load, np.arange(80) / 100.0, "g.mot", "q.mot")
    assert check_grf_for_motion(t_grf, load, t_grf[5:20], "g.mot", "q.mot") == []


def test_so_read_grf_uses_the_same_check(model, tmp_path):
    from takeoff.muscles.cli import read_grf

    time = np.arange(40) / 100.0
    part = _grf(tmp_path / "part.mot", time[:20], plates=(1,), loaded=(1,))
    with pytest.raises(InputError, match="covers only part of the motion") as exc:
        read_grf(part, {"right": "ground_force_1"}, time, motion=tmp_path / "q.mot")
    assert str(part) in str(exc.value) and str(tmp_path / "q.mot") in str(exc.value)
    assert "--start/--end" in str(exc.value)
    got = read_grf(part, {"right": "ground_force_1"}, time[:20])        # the window the GRF covers: fine
    assert got["right"].force[:, 1] == pytest.approx(400.0)


# -- a GRF without load over the motion ---------------------------------------------------------------------------

def test_zero_grf_over_the_motion_warns(model, tmp_path, capsys):
    time, mot = _motion(model, tmp_path / "q.mot")
    empty = _grf(tmp_path / "empty.mot", time, loaded=())
    assert _id(tmp_path, mot, empty) == 0
    err = capsys.readouterr().err
    assert f"warning: {empty}: no load on the mapped plates during the motion (total force below 1 N" in err
    warned = []
    from takeoff.muscles.cli import read_grf

    read_grf(empty, {"right": "ground_force_1", "left": "ground_force_2"}, time, warn=warned.append)
    assert len(warned) == 1 and "no load on the mapped plates" in warned[0]


def test_grf_load_only_outside_the_motion_warns(tmp_path):
    """Loaded before the motion begins, zero during it (a trial cut elsewhere): warned as without load."""
    from takeoff.dynamics.grf_files import check_grf_for_motion
    from takeoff.results import FootLoad

    t_grf = np.arange(200) / 100.0
    force = np.zeros((200, 3))
    force[:100, 1] = 700.0
    load = {"calcn_r": FootLoad(force=force, point=np.zeros((200, 3)), moment=np.zeros((200, 3)))}
    msgs = check_grf_for_motion(t_grf, load, t_grf[120:180], "g.mot", "q.mot")
    assert len(msgs) == 1 and "no load on the mapped plates during the motion" in msgs[0]


# -- columns that would be ignored --------------------------------------------------------------------------------

def test_unknown_motion_column_warns(model, tmp_path, capsys):
    from takeoff.kinematics.motion import read_motion
    from takeoff.muscles.cli import read_motion as so_read_motion

    time, mot = _motion(model, tmp_path / "q.mot", extra=("foo_angle", "emg_1"))
    warned = []
    read_motion(mot, model, warn=warned.append)
    assert len(warned) == 1 and "foo_angle, emg_1" in warned[0] and model.name in warned[0]
    warned.clear()
    so_read_motion(model, mot, None, None, warn=warned.append)
    assert len(warned) == 1 and "foo_angle, emg_1" in warned[0]
    grf = _grf(tmp_path / "grf.mot", time)
    assert _id(tmp_path, mot, grf) == 0
    assert f"warning: {mot}: column(s) foo_angle, emg_1 are not coordinates of the model" in capsys.readouterr().err


def test_derived_motion_columns_do_not_warn(model, tmp_path):
    """The coupled coordinates a takeoff-written .mot lists too (write_model_motion with the .osim export's
    extra columns) and state paths of speeds are no unknown columns."""
    from takeoff.kinematics.motion import read_motion, write_model_motion
    from takeoff.model.osim_export import osim_only_coordinates

    time = np.arange(20) / 100.0
    q = np.tile(model.default_q, (20, 1))
    mot = write_model_motion(tmp_path / "ik.mot", time, q, model, extra_columns=osim_only_coordinates(model, q))
    table = read_storage(mot)
    assert len(table.names) > model.n_coordinates + 20
    speeds = write_storage(tmp_path / "states.sto", time, [*table.names, "/jointset/hip_r/hip_flexion_r/speed"],
                           np.hstack([table.values, np.zeros((20, 1))]))
    warned = []
    for path in (mot, speeds):
        read_motion(path, model, warn=warned.append)
    assert warned == []


def test_missing_model_coordinate_is_still_an_error(model, tmp_path, capsys):
    time = np.arange(30) / 100.0
    mot = write_storage(tmp_path / "q.mot", time, model.coordinate_names[1:], np.tile(model.default_q[1:], (30, 1)))
    grf = _grf(tmp_path / "grf.mot", time)
    assert _id(tmp_path, mot, grf) == 1
    assert "motion lacks 1 coordinate(s) of the model: pelvis_tx" in capsys.readouterr().err


def test_unmapped_loaded_plate_and_unknown_grf_columns_warn(model, tmp_path, capsys):
    from takeoff.dynamics import read_grf_mot

    time, mot = _motion(model, tmp_path / "q.mot")
    three = _grf(tmp_path / "three.mot", time, plates=(1, 2, 3), loaded=(1, 2, 3), extra=("sync_pulse",))
    warned = []
    read_grf_mot(three, "1:calcn_r,2:calcn_l", warn=warned.append)
    assert len(warned) == 2
    assert "plate(s) ground_force_3 (up to 400 N) not in --grf-map" in warned[0]
    assert "column(s) sync_pulse match no plate's" in warned[1]
    assert _id(tmp_path, mot, three) == 0
    err = capsys.readouterr().err
    assert f"warning: {three}: plate(s) ground_force_3 (up to 400 N) not in --grf-map" in err
    assert f"warning: {three}: column(s) sync_pulse" in err
    # a spare plate that stays at zero (the drop jump's plate 3) is no news
    spare = _grf(tmp_path / "spare.mot", time, plates=(1, 2, 3), loaded=(1, 2))
    warned.clear()
    read_grf_mot(spare, "1:calcn_r,2:calcn_l", warn=warned.append)
    assert warned == []
    from takeoff.muscles.cli import read_grf

    read_grf(three, {"right": "ground_force_1"}, time, warn=warned.append)
    assert "ground_force_2 (up to 400 N), ground_force_3 (up to 400 N) not in --grf-map" in warned[0]


# -- the real drop jump ---------------------------------------------------------------------------------------

def _dj1_checks(dropjump_model, dropjump, grf_name):
    from takeoff.dynamics import read_grf_mot
    from takeoff.dynamics.grf_files import check_grf_for_motion
    from takeoff.kinematics.motion import read_motion

    warned = []
    time, q = read_motion(dropjump / "DJ1_ik.mot", dropjump_model, warn=warned.append)
    t_grf, loads = read_grf_mot(dropjump / grf_name, "1:calcn_r,2:calcn_l", warn=warned.append)
    warned += check_grf_for_motion(t_grf, loads, time, dropjump / grf_name, dropjump / "DJ1_ik.mot",
                                   model=dropjump_model, q=q)
    return warned


def test_dropjump_normal_case_is_quiet(dropjump_model, dropjump):
    assert _dj1_checks(dropjump_model, dropjump, "DJ1_grf.mot") == []


def test_dropjump_with_the_quiet_standing_grf_warns(dropjump_model, dropjump):
    """static1_grf.mot covers the jump's 0-2.68 s and is loaded throughout, but its centre of pressure stays on
    the plates while the feet stand on the box, 1.1 m away, before the drop."""
    warned = _dj1_checks(dropjump_model, dropjump, "static1_grf.mot")
    assert len(warned) == 2
    for msg, body in zip(warned, ("calcn_r", "calcn_l")):
        assert f"from {body} in the motion" in msg and "GRF of another trial" in msg
