"""`takeoff.model.osim_export` against OpenSim 4.6 in this process: the exported model's body poses, mass, CoM
and inverse dynamics equal takeoff's (the default model, a scaled one and a small model with chains, mimics and
welds), assembly rebuilds the chains' coupled coordinates, and the pipeline's _ik.mot columns are its
coordinates."""
import numpy as np
import pytest
from conftest import requires_opensim

from takeoff.model import export_osim
from takeoff.model.osim_export import check_against_opensim
from test_osim_export import _small_model_doc, default_model, scaled_model  # noqa: F401 (fixtures)

pytestmark = requires_opensim


@pytest.mark.parametrize("which", ["default_model", "scaled_model"])
def test_opensim_kinematics_mass_com_and_inverse_dynamics(which, request, tmp_path):
    model = request.getfixturevalue(which)
    g = [0.4, -9.79, -0.2]
    path = export_osim(model, tmp_path / "m.osim", gravity=g)
    err = check_against_opensim(model, path, n_poses=20, seed=3, gravity=g)
    assert err["n_poses"] == 21
    assert err["mass_kg"] < 1e-12   # the model's bodies (the link bodies' LINK_MASS_KG each apart)
    # the fitted patellofemoral joints place revolutes up to 2.4e6 m from the knee (near-translations): a 1e-16
    # rounding of an angle (in either program, or of the exported Euler angles) moves the patella by ~1e-10 m,
    # up to ~1e-9 m over hundreds of poses; every other body agrees to 1e-9 m
    by_body = err["body_position_by_body_m"]
    assert set(by_body) == set(model.body_names)
    assert max(v for b, v in by_body.items() if not b.startswith("patella")) < 1e-9
    assert err["body_position_m"] < 3e-9 and err["body_rotation_rad"] < 1e-9
    assert err["com_m"] < 1e-9
    assert err["id_rel"] < 1e-6   # with the link bodies' 1e-6 kg (measured 1.4e-7; 1.9e-11 without them)
    # forward dynamics (gravity, velocity terms, couplers): OpenSim's accelerations need at most 1.4e-3 of the
    # gravity and velocity forces in takeoff's ID (measured; massless links made it singular: 10, 3e4 N·m)
    assert err["fd_rel"] < 1e-2
    # the muscles on FunctionBasedPaths (302; 14 blended ones as ExpressionBasedFunctions): OpenSim's lengths and
    # moment arms (-dl/dq of the exported functions) are takeoff's (measured 7.5e-10 m and 9.7e-10 m)
    assert err["muscles"] == model.muscles.n_muscles == 302
    assert err["muscle_length_m"] < 1e-8 and err["muscle_moment_arm_m"] < 1e-8


def test_opensim_polynomial_term_order():
    """osim_export_muscles writes coefficients in MultivariatePolynomialFunction's own term order: each term's
    value at x = (2, 3, 5, 7, 11, 13) is the product of those primes to its exponents."""
    import opensim as osim

    from takeoff.model.osim_export_muscles import opensim_term_exponents

    primes = np.array([2.0, 3.0, 5.0, 7.0, 11.0, 13.0])
    for dim, order in ((1, 4), (3, 2), (4, 6), (6, 5)):
        f = osim.MultivariatePolynomialFunction()
        f.setDimension(dim)
        f.setOrder(order)
        terms = opensim_term_exponents(dim, order)
        f.setCoefficients(osim.Vector(len(terms), 0.0))
        x = osim.Vector(dim, 0.0)
        for k in range(dim):
            x.set(k, primes[k])
        got = f.getTermValues(x)
        assert got.size() == len(terms)
        want = np.prod(primes[:dim][None, :] ** terms, axis=1)
        assert np.allclose([got.get(i) for i in range(got.size())], want, rtol=1e-12, atol=0)


def test_opensim_assembly_recovers_coupled_coordinates(default_model, tmp_path):
    """A motion with only the takeoff coordinates (the extra chain coordinates absent): assembly restores them."""
    import opensim as osim

    import pinocchio as pin

    model = default_model
    om = osim.Model(str(export_osim(model, tmp_path / "m.osim")))
    state = om.initSystem()
    cs = om.getCoordinateSet()
    q = np.random.default_rng(5).uniform(model.coordinate_ranges[:, 0], model.coordinate_ranges[:, 1])
    q[model.locked] = model.default_q[model.locked]
    for i, n in enumerate(model.coordinate_names):
        cs.get(n).setValue(state, q[i], False)
    om.assemble(state)
    data = model.create_data()
    pin.framesForwardKinematics(model.pin_model, data, q)
    for b in model.body_names:
        p = om.getBodySet().get(b).getTransformInGround(state).p()
        assert np.allclose([p.get(k) for k in range(3)], data.oMf[model.body_frame_id(b)].translation, atol=1e-6)



def test_small_model_against_opensim(tmp_path):
    from takeoff.model import model_from_dict

    model = model_from_dict(_small_model_doc())
    path = export_osim(model, tmp_path / "small.osim")
    err = check_against_opensim(model, path, n_poses=20, seed=1)
    assert err["body_position_m"] < 1e-12 and err["body_rotation_rad"] < 1e-12 and err["com_m"] < 1e-12
    # the two link bodies' 1e-6 kg against bodies of 0.5-2 kg: inverse dynamics 1e-6 of the peak (1e-9 without)
    assert err["mass_kg"] < 1e-12 and err["id_rel"] < 1e-5
    assert err["fd_rel"] < 1e-2


def test_ik_mot_sets_every_coordinate_of_the_export(default_model, tmp_path):
    """The pipeline's _ik.mot (its dependent columns, and the .osim's own coupled ones: osim_only_coordinates) has
    one column per coordinate of the exported model; set from a row alone (radians, as the pipeline writes it),
    without assembly, every body is where takeoff's skeleton puts it."""
    import opensim as osim
    import pinocchio as pin

    from takeoff.kinematics.motion import write_model_motion
    from takeoff.model.osim_export import osim_only_coordinates

    model = default_model
    rng = np.random.default_rng(8)
    q = rng.uniform(model.coordinate_ranges[:, 0], model.coordinate_ranges[:, 1], (3, model.n_coordinates))
    q[:, model.locked] = model.default_q[model.locked]
    mot = write_model_motion(tmp_path / "jump_ik.mot", np.array([0.0, 0.01, 0.02]), q, model,
                             extra_columns=osim_only_coordinates(model, q))
    om = osim.Model(str(export_osim(model, tmp_path / "m.osim")))
    state = om.initSystem()
    table = osim.TimeSeriesTable(str(mot))
    labels = list(table.getColumnLabels())
    cs = om.getCoordinateSet()
    assert sorted(labels) == sorted(cs.get(i).getName() for i in range(cs.getSize()))
    data = model.create_data()
    for k in range(3):
        row = table.getRowAtIndex(k)
        for i, name in enumerate(labels):
            cs.get(name).setValue(state, row[i], False)
        om.realizePosition(state)
        pin.framesForwardKinematics(model.pin_model, data, q[k])
        for b in model.body_names:
            p = om.getBodySet().get(b).getPositionInGround(state)
            assert np.allclose([p.get(0), p.get(1), p.get(2)], data.oMf[model.body_frame_id(b)].translation,
                               atol=1e-6), (k, b)


def test_opensim_link_bodies_hold_their_mass_at_the_child_mass_centre(default_model, tmp_path):
    """Each link body of a joint chain carries LINK_MASS_KG at its chain's child body's mass centre (default pose):
    OpenSim's own kinematics put the two points together, so the links add no lever arm of their own."""
    import opensim as osim

    from takeoff.model.osim_export import LINK_MASS_KG, link_bodies

    path = export_osim(default_model, tmp_path / "m.osim")
    om = osim.Model(str(path))
    state = om.initSystem()
    om.realizePosition(state)
    bodies = om.getBodySet()
    links = link_bodies(default_model)
    assert len(links) == 20
    for name in links:
        link = bodies.get(name)
        assert link.getMass() == LINK_MASS_KG
        child = bodies.get(_chain_child(om, name))
        p = link.findStationLocationInGround(state, link.getMassCenter())
        c = child.findStationLocationInGround(state, child.getMassCenter())
        assert max(abs(p.get(i) - c.get(i)) for i in range(3)) < 1e-9, name


def _chain_child(om, link: str) -> str:
    """The model body that ends the joint chain through ``link``."""
    joints = om.getJointSet()
    child_of = {}
    for i in range(joints.getSize()):
        j = joints.get(i)
        child_of[j.getParentFrame().findBaseFrame().getName()] = j.getChildFrame().findBaseFrame().getName()
    body = link
    while body.split("_link")[0] != body and "_link" in body:
        body = child_of[body]
    return body
