"""The jump's external loads for OpenSim (``takeoff.outputs.opensim_loads``): the .mot's columns, the
ExternalLoads XML, and (with opensim installed) OpenSim's InverseDynamicsTool replaying a pipeline output."""
from __future__ import annotations

import importlib.util
import xml.etree.ElementTree as ET

import numpy as np
import pytest

from example_result import example_result
from takeoff.errors import InputError
from takeoff.opensim_files import read_storage
from takeoff.outputs.opensim_loads import write_external_loads


def test_the_mot_has_force_point_and_torque_columns_of_every_load(tmp_path):
    res = example_result()
    res.aero["trunk"].point = res.aero["trunk"].point.copy()
    res.aero["trunk"].point[3, 1] = np.nan           # an absent value is no load, in takeoff's ID and here
    mot, xml = write_external_loads(res, tmp_path / "j_external_loads.mot", tmp_path / "j_external_loads.xml")
    table = read_storage(mot)
    prefixes = ["ground_force_1", "ground_force_2", "aero_trunk", "aero_thigh_r", "aero_calf_r"]
    assert list(table.names) == [f"{p}_{k}{a}" for p in prefixes for k in "vpm" for a in "xyz"]
    np.testing.assert_allclose(table.time, res.time, atol=1e-8)
    col = {n: table.values[:, j] for j, n in enumerate(table.names)}
    np.testing.assert_allclose(np.column_stack([col[f"ground_force_1_v{a}"] for a in "xyz"]), res.grf["right"].force,
                               rtol=1e-7)
    np.testing.assert_allclose(np.column_stack([col[f"ground_force_2_p{a}"] for a in "xyz"]), res.grf["left"].point,
                               rtol=1e-7, atol=1e-9)
    calf = res.aero["calf_r"]
    for k, arr in (("v", calf.force), ("p", calf.point), ("m", calf.moment)):
        np.testing.assert_allclose(np.column_stack([col[f"aero_calf_r_{k}{a}"] for a in "xyz"]), arr, rtol=1e-7,
                                   atol=1e-9)
    assert col["aero_trunk_py"][3] == 0.0 and np.isfinite(table.values).all()
    header = mot.read_text().split("endheader")[0]
    assert "frame=table" in header and "aero_trunk:torso" in header
    # the feet's columns read back with takeoff's own GRF reader
    from takeoff.dynamics.grf_files import read_grf_mot

    _, feet = read_grf_mot(mot, "1:calcn_r,2:calcn_l")
    np.testing.assert_allclose(feet["calcn_l"].force, res.grf["left"].force, rtol=1e-7)


def test_the_xml_is_an_opensim_external_loads_document_with_one_force_per_load(tmp_path):
    res = example_result()
    mot, xml = write_external_loads(res, tmp_path / "j_external_loads.mot", tmp_path / "j_external_loads.xml",
                                    foot_bodies={"right": "toes_r"})
    root = ET.parse(xml).getroot()
    assert root.tag == "OpenSimDocument" and root.get("Version") == "40000"
    loads = root.find("ExternalLoads")
    assert loads.findtext("datafile") == mot.name          # same folder: relative to the XML (OpenSim's rule)
    forces = loads.find("objects").findall("ExternalForce")
    got = {f.get("name"): {c.tag: c.text for c in f} for f in forces}
    assert list(got) == ["grf_right", "grf_left", "aero_trunk", "aero_thigh_r", "aero_calf_r"]
    assert got["grf_right"]["applied_to_body"] == "toes_r" and got["grf_left"]["applied_to_body"] == "calcn_l"
    assert got["aero_calf_r"]["applied_to_body"] == "tibia_r"
    names = set(read_storage(mot).names)
    for f in got.values():
        assert f["force_expressed_in_body"] == f["point_expressed_in_body"] == "ground"
        assert f["data_source_name"] == mot.name
        for ident in ("force_identifier", "point_identifier", "torque_identifier"):
            assert {f[ident] + a for a in "xyz"} <= names, (f, ident)


def test_a_load_of_the_wrong_shape_names_the_file(tmp_path):
    res = example_result()
    res.aero["trunk"].force = res.aero["trunk"].force[:-1]
    with pytest.raises(InputError, match=r"j\.mot: aero_trunk: force has shape \(39, 3\)"):
        write_external_loads(res, tmp_path / "j.mot", tmp_path / "j.xml")
    assert not (tmp_path / "j.mot").exists() and not (tmp_path / "j.xml").exists()


@pytest.mark.skipif(importlib.util.find_spec("opensim") is None, reason="opensim is not installed")
def test_opensim_inverse_dynamics_replays_takeoffs_loads_and_model(tmp_path):
    """A one-jump synthetic run: OpenSim's InverseDynamicsTool (no filter) on the jump's _model.osim, _ik.mot and
    _external_loads.xml equals takeoff's ID of the same q with OpenSim's own spline qd, qdd and the same loads, to
    0.05 N·m / N + 1e-4 of each group's peak (measured on the demo: 0.0046 N·m at most, 1.2e-6 of the peak; the
    files' 8 significant digits leave ~1e-3 N·m through the twice-differentiated q). A torque column written as
    the moment about the origin (m + p x f) instead of the free moment would be off by hundreds of N·m."""
    from takeoff.dynamics import TableFrame
    from takeoff.dynamics.inverse_dynamics import inverse_dynamics
    from takeoff.kinematics.motion import read_motion
    from takeoff.model import load_model
    from takeoff.outputs import load_result
    from takeoff.outputs.opensim_loads import agreement_by_group, opensim_to_takeoff, run_opensim_id
    from takeoff.synthetic.session import run_one_synthetic_jump

    stem = run_one_synthetic_jump(tmp_path)
    model, res = load_model(f"{stem}_model.json"), load_result(f"{stem}.result.npz")
    xml = stem.with_name("A01_J1_external_loads.xml")
    assert xml.is_file() and stem.with_name("A01_J1_external_loads.mot").is_file()   # the pipeline wrote them
    t, q = read_motion(f"{stem}_ik.mot", model)
    osr = run_opensim_id(f"{stem}_model.osim", f"{stem}_ik.mot", xml, tmp_path / "osim", t[0], t[-1])
    sto = read_storage(osr["sto"])
    np.testing.assert_allclose(sto.time, t, atol=1e-6)
    tau_os = opensim_to_takeoff(model, sto.names, sto.values)
    qd = np.column_stack([osr["qd"][c] for c in model.coordinate_names])
    qdd = np.column_stack([osr["qdd"][c] for c in model.coordinate_names])
    g = TableFrame(inclination=np.radians(res.settings["table_inclination_deg"])).gravity
    ref = inverse_dynamics(model, q, qd, qdd, grf=res.grf, body_loads=list(res.aero.values()),
                           gravity=g).generalized_forces.values
    contact = np.flatnonzero(np.linalg.norm(res.grf["right"].force, axis=1) + np.linalg.norm(
        res.grf["left"].force, axis=1) > 0)
    assert len(contact) > 20
    agree = agreement_by_group(model, ref, tau_os, contact)
    assert {"hip", "knee", "ankle", "pelvis residuals (moment)", "lumbar (moment)"} <= set(agree)
    for group, e in agree.items():
        assert e["max_abs"] <= 0.05 + 1e-4 * e["peak"], (group, e)
    assert agree["knee"]["peak"] > 50.0          # a real push, not an empty comparison

    # sensitivity: the same tool with the torques about the origin is far off
    table = read_storage(stem.with_name("A01_J1_external_loads.mot"))
    vals = table.values.copy()
    for j, name in enumerate(table.names):
        if name.endswith("_mx"):
            p, f = vals[:, j - 3:j], vals[:, j - 6:j - 3]
            vals[:, j:j + 3] += np.cross(p, f)
    from takeoff.opensim_files import write_storage

    wrong = tmp_path / "wrong"
    wrong.mkdir()
    write_storage(wrong / "A01_J1_external_loads.mot", table.time, table.names, vals)
    (wrong / "A01_J1_external_loads.xml").write_text(xml.read_text())
    bad = run_opensim_id(f"{stem}_model.osim", f"{stem}_ik.mot", wrong / "A01_J1_external_loads.xml",
                         tmp_path / "osim_wrong", t[0], t[-1])
    bad_sto = read_storage(bad["sto"])
    tau_bad = opensim_to_takeoff(model, bad_sto.names, bad_sto.values)
    assert agreement_by_group(model, ref, tau_bad, contact)["knee"]["max_abs"] > 10.0
