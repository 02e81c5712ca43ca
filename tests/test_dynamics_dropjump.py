"""Inverse dynamics on the real drop jump (../shared) against OpenSim 4.6's ID of the same trial.

The .osim is imported once per cache by the shared ``dropjump_model`` fixture (tests/conftest.py), so later runs
load it in a second (``pytest --cache-clear`` re-imports).
"""
from __future__ import annotations

import numpy as np
import pytest

from conftest import requires_opensim

WINDOW = (1.45, 2.15)
COMPARED = ("hip_flexion_r_moment", "hip_adduction_r_moment", "knee_angle_r_moment", "ankle_angle_r_moment",
            "hip_flexion_l_moment", "hip_adduction_l_moment", "knee_angle_l_moment", "ankle_angle_l_moment")


def id_vs_opensim(model, dropjump) -> dict[str, float]:
    """RMS difference / peak |OpenSim| (%) in WINDOW for each compared column (the benchmark prints it too)."""
    from takeoff.dynamics import inverse_dynamics, read_grf_mot
    from takeoff.dynamics.filtering import opensim_coordinate_filter
    from takeoff.dynamics.grf_files import resample_loads
    from takeoff.kinematics.motion import read_motion
    from takeoff.opensim_files import read_storage

    time, q = read_motion(dropjump / "DJ1_ik.mot", model)
    q_f, qd, qdd = opensim_coordinate_filter(q, time, 12.0)
    t_grf, loads = read_grf_mot(dropjump / "DJ1_grf.mot", "1:calcn_r,2:calcn_l")
    res = inverse_dynamics(model, q_f, qd, qdd, grf=resample_loads(t_grf, loads, time))
    ref = read_storage(dropjump / "opensim_reference" / "DJ1_id.sto")   # 403 rows: padded past 2.68 s
    w = (time >= WINDOW[0] - 1e-9) & (time <= WINDOW[1] + 1e-9)
    rows = np.searchsorted(ref.time, time[w] - 1e-6)
    assert np.allclose(ref.time[rows], time[w], atol=1e-6)
    out = {}
    for name in COMPARED + ("pelvis_ty_force",):
        a, b = res.generalized_forces[name][w], ref.column(name)[rows]
        out[name] = float(100 * np.sqrt(np.mean((a - b) ** 2)) / np.max(np.abs(b)))
    return out


@requires_opensim
def test_id_matches_opensim_within_5_percent_of_peak(dropjump_model, dropjump):
    errs = id_vs_opensim(dropjump_model, dropjump)
    bad = {k: round(v, 2) for k, v in errs.items() if v > 5.0}
    assert not bad, f"RMS error > 5 % of peak: {bad} (all: {errs})"
    assert errs["pelvis_ty_force"] < 1.0   # same filtering and dynamics: the residual agrees too


@requires_opensim
def test_cli_id_and_bad_inputs(dropjump_model, dropjump, tmp_path, capsys):
    import json

    from cli import main
    from takeoff.model import save_model
    from takeoff.opensim_files import read_storage, write_storage

    model_json = save_model(dropjump_model, tmp_path / "m.json")
    out, summ, est = tmp_path / "id.sto", tmp_path / "s.json", tmp_path / "est.mot"
    rc = main(["id", "--model", str(model_json), "--motion", str(dropjump / "DJ1_ik.mot"),
               "--grf", str(dropjump / "DJ1_grf.mot"), "--grf-map", "1:calcn_r,2:calcn_l",
               "--estimate-grf", "lstsq", "--grf-out", str(est), "--compare-window", "1.45", "2.14",
               "--out", str(out), "--summary-json", str(summ)])
    assert rc == 0
    table = read_storage(out)
    assert "knee_angle_r_moment" in table.names and "pelvis_ty_force" in table.names and len(table.time) == 269
    s = json.loads(summ.read_text())
    cmp = s["grf_estimate"]["vs_measured_in_contact"]["total"]
    assert cmp["frames"] == 70 and 0 < cmp["rmse_bw_pct"][1] < 30
    assert s["grf_estimate"]["grf_map"] == "1:calcn_r,2:calcn_l" and est.exists()
    # a GRF file without the mapped plates: an error naming the file and the plates found, exit code 1
    rc = main(["id", "--model", str(model_json), "--motion", str(dropjump / "DJ1_ik.mot"),
               "--grf", str(dropjump / "DJ1_grf.mot"), "--grf-map", "1:calcn_r,5:calcn_l", "--out", str(out)])
    assert rc == 1
    # a motion whose coordinates do not match the model
    ik = read_storage(dropjump / "DJ1_ik.mot")
    keep = [i for i, n in enumerate(ik.names) if not n.startswith("knee")]
    bad = tmp_path / "bad.mot"
    write_storage(bad, ik.time, [ik.names[i] for i in keep], ik.values[:, keep])
    from takeoff.errors import InputError
    from takeoff.kinematics.motion import read_motion

    with pytest.raises(InputError, match="knee_angle_r"):
        read_motion(bad, dropjump_model)
    assert main(["id", "--model", str(model_json), "--motion", str(bad), "--out", str(out)]) == 1
    # the built-in model ('default', as takeoff ik takes it) against a motion of another model: named error
    capsys.readouterr()
    assert main(["id", "--model", "default", "--motion", str(dropjump / "DJ1_ik.mot"), "--out", str(out)]) == 1
    err = capsys.readouterr().err
    assert "DJ1_ik.mot" in err and "motion lacks" in err and "L5_S1_Flex_Ext" in err
    # refusing to overwrite an input
    assert main(["id", "--model", str(model_json), "--motion", str(bad), "--out", str(bad)]) == 1
