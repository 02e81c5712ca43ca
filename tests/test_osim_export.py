"""`takeoff.model.osim_export`: the .osim file as XML (bodies, masses, coordinates, couplers, markers, gravity),
the small-model chains, and `takeoff model export`. The checks against OpenSim itself (body poses, mass, CoM,
inverse dynamics, assembly, the _ik.mot's columns) are in tests/opensim_inprocess/test_osim_export_opensim.py:
opensim cannot share a process with the casadi tests."""
import xml.etree.ElementTree as ET

import numpy as np
import pytest

import cli
from takeoff.errors import InputError
from takeoff.model import export_osim, load_model, save_model
from takeoff.model.osim_export import LINK_MASS_KG, coupled_coordinates, link_bodies, marker_points
from takeoff.model.scaling import scale_model


@pytest.fixture(scope="module")
def default_model():
    return load_model()


@pytest.fixture(scope="module")
def scaled_model(default_model):
    return scale_model(default_model, height_m=1.85, mass_kg=70)


def _parse(path):
    root = ET.parse(path).getroot()
    assert root.tag == "OpenSimDocument" and root.get("Version") == "40000"
    return root.find("Model")


@pytest.mark.parametrize("which", ["default_model", "scaled_model"])
def test_xml_bodies_mass_coordinates_markers(which, request, tmp_path):
    model = request.getfixturevalue(which)
    out = export_osim(model, tmp_path / "m.osim")
    m = _parse(out)
    bodies = {b.get("name"): b for b in m.find("BodySet/objects").findall("Body")}
    assert set(bodies) == set(model.body_names) | set(link_bodies(model))
    assert len(bodies) == len(model.body_names) + len(link_bodies(model))
    assert all(float(bodies[b].findtext("mass")) == LINK_MASS_KG for b in link_bodies(model))
    assert sum(float(b.findtext("mass")) for b in bodies.values()) == pytest.approx(
        model.mass + LINK_MASS_KG * len(link_bodies(model)), rel=1e-12)
    coords = {c.get("name"): c for c in m.iter("Coordinate")}
    assert set(model.coordinate_names) <= set(coords)
    assert set(model.dependent_coordinates) <= set(coords)   # the _ik.mot's dependent columns load by name
    assert set(coords) == set(model.coordinate_names) | set(coupled_coordinates(model))
    for i, n in enumerate(model.coordinate_names):
        assert float(coords[n].findtext("default_value")) == model.default_q[i]
        assert (coords[n].findtext("locked") == "true") == bool(model.locked[i])
        assert [float(v) for v in coords[n].findtext("range").split()] == pytest.approx(model.coordinate_ranges[i])
    cons = m.find("ConstraintSet/objects").findall("CoordinateCouplerConstraint")
    assert {c.findtext("dependent_coordinate_name") for c in cons} == set(coupled_coordinates(model))
    markers = {mk.get("name") for mk in m.iter("Marker")}
    assert markers == set(marker_points(model))
    assert "halpe26:left_knee" in markers and "contact:right_heel" in markers
    n_sites = sum(len(p) for p in model.sites.values())
    n_contacts = sum(len(p) for p in model.contacts.values())
    assert len(markers) == len(model.markers) + n_sites + n_contacts
    assert [float(v) for v in m.findtext("gravity").split()] == pytest.approx(model.gravity)


def test_gravity_and_keypoint_skeleton(default_model, tmp_path):
    m = _parse(export_osim(default_model, tmp_path / "g.osim", gravity=[0.3, -9.7, 0.1], keypoint_skeleton="coco17"))
    assert [float(v) for v in m.findtext("gravity").split()] == [0.3, -9.7, 0.1]
    names = {mk.get("name") for mk in m.iter("Marker")}
    assert "left_knee" in names and "coco17:left_knee" not in names and "halpe26:left_knee" in names
    with pytest.raises(InputError, match=r"\.osim"):
        export_osim(default_model, tmp_path / "m.json")


def test_cli_export_and_refusals(default_model, tmp_path, capsys):
    src = save_model(default_model, tmp_path / "athlete.json")
    out = tmp_path / "athlete.osim"
    assert cli.main(["model", "export", str(src), "--out", str(out), "--gravity", "0", "-9.81", "0"]) == 0
    text = capsys.readouterr().out
    assert out.is_file() and "302 muscles (DeGrooteFregly2016, rigid tendons) on FunctionBasedPath" in text
    assert [float(v) for v in _parse(out).findtext("gravity").split()] == [0.0, -9.81, 0.0]
    assert cli.main(["model", "export", str(src), "--out", str(src)]) == 1
    err = capsys.readouterr().err
    assert "refusing to overwrite an input" in err and src.read_text().startswith("{")
    assert cli.main(["model", "export", "--out", str(tmp_path / "m.txt")]) == 1
    err = capsys.readouterr().err
    assert "m.txt" in err and ".osim" in err and not (tmp_path / "m.txt").exists()


def _small_model_doc():
    """Rotation-then-translation joint (a chain), a cross-joint mimic with a dependent name, a CustomJoint
    reusing its own coordinate (scale 2, -1), a weld with an end placement."""
    import pinocchio as pin

    rng = np.random.default_rng(11)

    def tf():
        R = pin.exp3(rng.normal(size=3))
        return np.vstack([np.hstack([R, rng.normal(scale=0.3, size=(3, 1))]), [0, 0, 0, 1]]).tolist()

    def body(name, mass):
        a = rng.normal(size=(3, 3))
        return {"name": name, "mass": mass, "com": rng.normal(scale=0.1, size=3).tolist(),
                "inertia": (a @ a.T * 0.01 + np.eye(3) * 0.02).tolist()}

    def ax(c, kind, axis, scale=1.0, offset=0.0, placement=None):
        d = {"coordinate": c, "type": kind, "axis": axis, "scale": scale, "offset": offset}
        if placement is not None:
            d["placement"] = placement
        return d

    joints = [
        {"name": "j0", "type": "CustomJoint", "parent_body": "ground", "child_body": "a", "placement": tf(),
         "axes": [ax("c0", "rotation", [0, 0.6, 0.8]), ax("c1", "translation", [1, 0, 0])], "child_frame": tf()},
        {"name": "j1", "type": "CustomJoint", "parent_body": "a", "child_body": "b", "placement": tf(),
         "axes": [ax("c2", "translation", [0, 1, 0], placement=tf()), ax("c0", "rotation", [1, 0, 0], 0.5, 0.1)],
         "end_placement": tf(), "child_frame": tf()},
        {"name": "j2", "type": "WeldJoint", "parent_body": "b", "child_body": "c", "placement": tf(), "axes": [],
         "end_placement": tf(), "child_frame": tf()},
        {"name": "j3", "type": "CustomJoint", "parent_body": "a", "child_body": "d", "placement": tf(),
         "axes": [ax("c3", "translation", [1, 0, 0]), ax("c3", "translation", [0, 0, 1], 2.0),
                  ax("c4", "rotation", [0, 1, 0]), ax("c3", "rotation", [0, 0, 1], -1.0, 0.2)],
         "child_frame": tf()},
    ]
    coords = [{"name": "c0", "type": "rotation", "range": [-1.0, 1.0], "locked": False, "default": 0.1},
              {"name": "c1", "type": "translation", "range": [-0.5, 0.5], "locked": False, "default": 0.0},
              {"name": "c2", "type": "translation", "range": [-0.2, 0.3], "locked": True, "default": 0.05},
              {"name": "c3", "type": "translation", "range": [-0.4, 0.4], "locked": False, "default": 0.0},
              {"name": "c4", "type": "rotation", "range": [-2.0, 2.0], "locked": False, "default": 0.0}]
    return {"format": "takeoff-model", "version": 1, "name": "small test", "gravity": [0, -9.81, 0],
            "bodies": [body("a", 2.0), body("b", 1.0), body("c", 0.5), body("d", 0.7)], "joints": joints,
            "coordinates": coords,
            "dependent_coordinates": {"c0_dep": {"independent": "c0", "constraint": "c0_dep_con",
                                                 "function": "linear", "slope": 0.5, "intercept": 0.1}},
            "markers": {"m1": {"body": "c", "offset": [0.1, 0.2, 0.3]}}, "sites": {}, "contacts": {},
            "muscles": None}


def test_small_model_chains_mimics_and_welds(tmp_path):
    from takeoff.model import model_from_dict

    model = model_from_dict(_small_model_doc())
    path = export_osim(model, tmp_path / "small.osim")
    assert link_bodies(model) == ["j0_link0", "j1_link0"]
    assert coupled_coordinates(model) == {"c0_dep": ("c0", 0.5, 0.1)}
    m = _parse(path)
    assert m.get("name") == "small_test"
    assert [j.get("name") for j in m.find("JointSet/objects")] == ["j0_axis0", "j0", "j1_axis0", "j1", "j2", "j3"]


def test_muscles_are_exported_as_function_based_paths(scaled_model, tmp_path):
    """Every muscle of the (scaled) model is a DeGrooteFregly2016Muscle on a FunctionBasedPath whose coordinate
    paths name the exported joints' coordinates; its parameters are the model's (the athlete's scaled, doubled
    strength); --no-muscles / muscles=False leaves the ForceSet out."""
    model = scaled_model
    ms = model.muscles
    root = _parse(export_osim(model, tmp_path / "m.osim"))
    muscles = root.findall("ForceSet/objects/DeGrooteFregly2016Muscle")
    assert [m.get("name") for m in muscles] == list(ms.names)
    joints = {j.get("name"): {c.get("name") for c in j.findall("coordinates/Coordinate")}
              for j in root.find("JointSet/objects")}
    kinds = {"MultivariatePolynomialFunction": 0, "ExpressionBasedFunction": 0}
    for m in muscles:
        i = ms.index(m.get("name"))
        path = m.find("FunctionBasedPath")
        for cp in path.find("coordinate_paths").text.split():
            _, jointset, joint, coord = cp.split("/")
            assert jointset == "jointset" and coord in joints[joint]
        fn = path.find("length_function")[0]
        kinds[fn.tag] += 1
        assert float(m.find("max_isometric_force").text) == pytest.approx(ms.max_isometric_force[i], rel=1e-12)
        assert float(m.find("tendon_slack_length").text) == pytest.approx(ms.tendon_slack_length[i], rel=1e-12)
        assert m.find("ignore_tendon_compliance").text == "true"
        assert float(m.find("active_force_width_scale").text) == 1.5
    assert kinds == {"MultivariatePolynomialFunction": 288, "ExpressionBasedFunction": 14}
    bare = _parse(export_osim(model, tmp_path / "bare.osim", muscles=False))
    assert bare.find("ForceSet") is None
    assert cli.main(["model", "export", "default", "--out", str(tmp_path / "c.osim"), "--no-muscles"]) == 0
    assert _parse(tmp_path / "c.osim").find("ForceSet") is None


def test_exported_length_functions_equal_the_model_polynomials(scaled_model):
    """The re-expansion in q (and the blended paths' expression) gives takeoff's lengths at random poses over the
    coordinates' ranges, to round-off; the blended ones' Lepton expression evaluates to the same in Python."""
    import math

    from takeoff.model.osim_export_muscles import opensim_term_exponents, path_function

    model = scaled_model
    ms = model.muscles
    rng = np.random.default_rng(4)
    q = rng.uniform(model.coordinate_ranges[:, 0], model.coordinate_ranges[:, 1], (50, model.n_coordinates))
    lengths, _ = ms.evaluate(q[:, [model.coordinate_names.index(c) for c in ms.coordinate_names]])
    assert opensim_term_exponents(3, 2).tolist() == [[0, 0, 0], [0, 0, 1], [0, 0, 2], [0, 1, 0], [0, 1, 1],
                                                     [0, 2, 0], [1, 0, 0], [1, 0, 1], [1, 1, 0], [2, 0, 0]]
    for i in range(ms.n_muscles):
        fn = path_function(ms, i)
        qs = q[:, [model.coordinate_names.index(c) for c in fn.coordinates]]
        assert np.allclose(fn.evaluate(qs), lengths[:, i], rtol=0, atol=1e-8), ms.names[i]
        if fn.blend is not None:
            expression, variables = fn.expression()
            env = {"tanh": math.tanh, **{v: float(qs[0, k]) for k, v in enumerate(variables)}}
            assert eval(expression.replace("^", "**"), {"__builtins__": {}}, env) == pytest.approx(lengths[0, i],
                                                                                                  abs=1e-8)
