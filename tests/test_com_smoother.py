"""Flight-constrained CoM smoother: exact integration, exact flight physics, lambda choice, errors, model shift."""
import numpy as np
import pytest

from calibration.triangulation import point_covariance
from takeoff.dynamics.com_smoother import (fit_com, fit_com_axis, fit_com_table, flight_acceleration,
                                           flight_noise_rms, integration_matrices, smooth_com_with_flight)
from takeoff.errors import InputError

FPS = 120.0
G = -9.6


def _takeoff_signal(n_contact=48, n_flight=12):
    """CoM height of a push (acceleration 0 -> +1.2 g -> release) then ballistic flight; exact on a fine grid."""
    from scipy.integrate import cumulative_trapezoid as ct

    t = np.arange(n_contact + n_flight) / FPS
    T = (n_contact - 0.5) / FPS
    tf = np.linspace(0, t[-1], 40001)
    x = np.clip(tf / T, 0, 1)
    af = np.where(tf > T, G, -G * (1 - x ** 8) * (1 + 1.3 * (2 * x - x * x)) + G)
    vf = ct(af, tf, initial=0) + 0.3
    cf = ct(vf, tf, initial=0) + 1.0
    return t, np.interp(t, tf, cf), np.interp(t, tf, af), t > T


def test_integration_matrices_exact_for_cubic():
    t = np.cumsum(np.r_[0, np.full(9, 0.01), np.full(5, 0.02)])      # uneven steps
    a = 2.0 - 3.0 * t                                                 # linear acceleration -> cubic position
    c = 1.0 + 0.5 * t + t ** 2 - 0.5 * t ** 3
    v = 0.5 + 2.0 * t - 1.5 * t ** 2
    Cm, Vm = integration_matrices(t)
    theta = np.r_[1.0, 0.5, a]
    np.testing.assert_allclose(Cm @ theta, c, atol=1e-12)
    np.testing.assert_allclose(Vm @ theta, v, atol=1e-12)


def test_flight_frames_follow_known_acceleration_and_recover_release_state():
    t, c, a, flight = _takeoff_signal()
    rng = np.random.default_rng(1)
    y = c + 0.005 * rng.standard_normal(t.size)
    f = fit_com_axis(t, y, flight, np.full(t.size, G))
    np.testing.assert_allclose(f.acceleration[flight], G)            # exact physics in flight
    r = np.flatnonzero(flight)[0]
    v_true = np.gradient(c, t)[r]
    assert abs(f.velocity[r] - v_true) < 0.05                        # 12 flight frames pin the release speed
    assert 2.5 < float(f.dof) < 20


def test_noise_free_contact_acceleration_close_to_truth():
    t, c, a, flight = _takeoff_signal()
    f = fit_com_axis(t, c, flight, np.full(t.size, G), smoothing=1e-9)
    err = np.sqrt(np.mean((f.acceleration - a)[~flight][:-6] ** 2))  # away from the abrupt end of the push
    assert err < 0.02 * 9.81


def test_reml_beats_gcv_and_heavy_smoothing_on_noisy_push():
    t, c, a, flight = _takeoff_signal()
    rng = np.random.default_rng(2)
    errs = {"reml": [], "gcv": [], 1e4: []}
    for _ in range(6):
        y = c + 0.005 * rng.standard_normal(t.size)
        for sm in errs:
            f = fit_com_axis(t, y, flight, np.full(t.size, G), smoothing=sm)
            errs[sm].append(np.sqrt(np.mean((f.acceleration - a)[~flight] ** 2)))
    reml = np.mean(errs["reml"])
    assert reml < np.mean(errs[1e4])               # heavy smoothing = constant acceleration in contact: biased
    assert reml < 1.5 * np.mean(errs["gcv"])       # REML is at least about as good as GCV on white noise


def test_constant_acceleration_edges_are_not_forced_to_zero():
    # a uniformly accelerating in-run with no flight: the fit keeps the acceleration at both clip ends
    t = np.arange(40) / FPS
    y = 0.5 * 3.0 * t ** 2 + np.random.default_rng(3).normal(0, 0.002, t.size)
    f = fit_com_axis(t, y)
    assert abs(f.acceleration[0] - 3.0) < 1.0 and abs(f.acceleration[-1] - 3.0) < 1.0


def test_flight_noise_estimate_and_missing_samples():
    t, c, a, flight = _takeoff_signal(n_contact=20, n_flight=40)
    rng = np.random.default_rng(4)
    y = c + 0.004 * rng.standard_normal(t.size)
    assert 0.003 < flight_noise_rms(t, y, flight, np.full(t.size, G)) < 0.005
    y[[3, 30]] = np.nan
    f = fit_com(t, np.stack([y, y, y], 1), flight, (G, G, G))
    assert f.position.shape == (t.size, 3) and np.isfinite(f.position).all()
    f2 = fit_com_axis(t, y, flight, np.full(t.size, G), smoothing="noise")
    assert np.isfinite(f2.acceleration).all()


def test_bad_inputs():
    t = np.arange(10) / FPS
    with pytest.raises(InputError):
        fit_com_axis(t, np.zeros(9))
    with pytest.raises(InputError):
        fit_com_axis(t[::-1], np.zeros(10))
    with pytest.raises(InputError):
        fit_com_axis(t, np.zeros(10), smoothing="magic")
    with pytest.raises(InputError):
        fit_com_axis(t, np.zeros(10), smoothing=-1.0)
    with pytest.raises(InputError):
        fit_com_axis(t, np.zeros(10), flight=None, smoothing="noise")      # no flight frames
    with pytest.raises(InputError):
        fit_com_axis(t, np.full(10, np.nan))
    with pytest.raises(InputError):
        fit_com(t, np.zeros((10, 2)))


def test_flight_acceleration_adds_external_force():
    acc = flight_acceleration(60.0, (1.0, -9.0, 0.0), np.array([[60.0, 0.0, np.nan]]))
    np.testing.assert_allclose(acc, [[2.0, -9.0, 0.0]])


def test_model_follows_fitted_com_and_grf_vanishes_in_flight():
    """On the default model: shifted kinematics have the fitted CoM, and estimate_grf gives ~0 in flight."""
    from takeoff.dynamics import estimate_grf
    from takeoff.dynamics.com_filter import com_trajectory
    from takeoff.model import load_model

    model = load_model()
    n = 30
    t = np.arange(n) / FPS
    rng = np.random.default_rng(5)
    q = np.tile(np.zeros(model.pin_model.nq), (n, 1))
    idx = [model.coordinate_index(c) for c in ("pelvis_tx", "pelvis_ty", "pelvis_tz")]
    g = np.asarray(model.gravity, dtype=float)
    q[:, idx[0]] = 2.0 * t
    q[:, idx[1]] = 1.0 + 0.5 * g[1] * t ** 2 + 0.004 * rng.standard_normal(n)
    contact = np.zeros((n, 2), bool)
    qd, qdd = np.zeros_like(q), np.zeros_like(q)
    q2, qd2, qdd2, info = smooth_com_with_flight(model, q, q, qd, qdd, t, contact, g)
    c, v, a = com_trajectory(model, q2, qd2, qdd2)
    np.testing.assert_allclose(c, info.fit.position, atol=1e-9)
    np.testing.assert_allclose(a, np.tile(g, (n, 1)), atol=1e-6)
    est = estimate_grf(model, q2, qd2, qdd2, t, contact=np.ones((n, 2), bool))   # forced contact: force ~ 0
    assert np.abs(est.total_force()).max() < 1e-3 * model.mass * 9.81
    with pytest.raises(InputError):
        smooth_com_with_flight(model, q, q, qd, qdd, t, np.zeros(n - 1, bool), g)


def _table_signal(rng, n_contact=48, n_flight=12, mu=0.018):
    """3-axis take-off on a table: a_y push (as above), a_x = g_x - mu N / m, a_z = 0; noise whose Y part is
    correlated with X (as the IK CoM errors are)."""
    t, cy, ay, flight = _takeoff_signal(n_contact, n_flight)
    gx = 1.79
    known = np.tile([gx, G, 0.0], (t.size, 1))
    ax = np.where(flight, gx, gx - mu * (ay - G))
    from scipy.integrate import cumulative_trapezoid as ct

    vx = ct(ax, t, initial=0) + 23.0
    cx = ct(vx, t, initial=0) - 10.0
    c = np.stack([cx, cy, np.full(t.size, 0.1)], axis=1)
    ex = 0.007 * rng.standard_normal(t.size)
    ez = 0.02 * rng.standard_normal(t.size)
    ey = -0.8 * ex + 0.002 * rng.standard_normal(t.size)
    return t, c, c + np.stack([ex, ey, ez], axis=1), ay, ax, known, ~flight


def test_table_fit_obeys_friction_and_uses_cross_axis_noise():
    rng = np.random.default_rng(7)
    e_table, e_free = [], []
    for _ in range(8):
        t, c, y, ay, ax, known, on = _table_signal(rng)
        ft = fit_com_table(t, y, on, known, mu=0.018)
        ff = fit_com(t, y, ~on, known)
        # physics: friction relation in contact, known acceleration in flight, no lateral acceleration
        np.testing.assert_allclose(ft.acceleration[on, 0], known[on, 0] - 0.018 * (ft.acceleration[on, 1] - G))
        np.testing.assert_allclose(ft.acceleration[~on], known[~on])
        np.testing.assert_allclose(ft.acceleration[:, 2], 0.0)
        e_table.append(np.sqrt(np.mean((ft.acceleration[on, 1] - ay[on]) ** 2)))
        e_free.append(np.sqrt(np.mean((ff.acceleration[on, 1] - ay[on]) ** 2)))
    assert np.mean(e_table) < 0.9 * np.mean(e_free)


def test_table_fit_bad_inputs_and_geometry_covariance():
    rng = np.random.default_rng(8)
    t, c, y, ay, ax, known, on = _table_signal(rng)
    with pytest.raises(InputError):
        fit_com_table(t, y[:, :2], on, known)
    with pytest.raises(InputError):
        fit_com_table(t, y, on[:-1], known)
    with pytest.raises(InputError):
        fit_com_table(t, y, on, known, noise_covariance=np.zeros((3, 3)))
    with pytest.raises(InputError):
        fit_com_table(t, y, on, known, smoothing="magic")

    class Cam:
        def __init__(self, R, tv):
            self.K, self.R, self.t = np.array([[1000.0, 0, 960], [0, 1000.0, 540], [0, 0, 1]]), R, tv

    # two cameras looking along +Z and along +X from 10 m: depth error of each is along its own axis
    cams = [Cam(np.eye(3), np.array([0.0, 0.0, 10.0])),
            Cam(np.array([[0.0, 0, -1], [0, 1, 0], [1, 0, 0]]), np.array([0.0, 0.0, 10.0]))]
    S = point_covariance(cams, np.zeros((1, 3)))
    assert S.shape == (1, 3, 3)
    assert S[0, 1, 1] < S[0, 0, 0] and S[0, 1, 1] < S[0, 2, 2]       # Y seen by both cameras' image rows
    f = fit_com_table(t, y, on, known, noise_covariance=np.tile(np.eye(3), (t.size, 1, 1)))
    assert np.isfinite(f.acceleration).all()


def test_noise_scale_and_table_physics_through_model_shift():
    from takeoff.model import load_model

    rng = np.random.default_rng(9)
    t, c, y, ay, ax, known, on = _table_signal(rng, n_contact=20, n_flight=10)
    scale = np.linspace(2.0, 0.5, t.size)                 # farther at the start: noisier
    f = fit_com_table(t, y, on, known, noise_scale=scale)
    assert np.isfinite(f.acceleration).all()
    with pytest.raises(InputError):
        fit_com_table(t, y, on, known, noise_scale=-scale)
    model = load_model()
    n = t.size
    idx = [model.coordinate_index(k) for k in ("pelvis_tx", "pelvis_ty", "pelvis_tz")]
    q = np.zeros((n, model.pin_model.nq))
    q[:, idx] = y
    z = np.zeros_like(q)
    q2, qd2, qdd2, info = smooth_com_with_flight(model, q, q, z, z, t, on, known, physics="table", mu=0.018)
    np.testing.assert_allclose(qdd2[~on][:, idx[1]], G, atol=1e-6)   # the root follows the fitted CoM
    with pytest.raises(InputError):
        smooth_com_with_flight(model, q, q, z, z, t, on, known, physics="ice")


def test_in_run_prior_steadies_the_clip_start():
    """The prior that the first (in-run) frame has no normal acceleration fixes the ill-determined start of
    the clip without spoiling the rest of the fit."""
    rng = np.random.default_rng(11)
    start_free, start_prior, all_free, all_prior = [], [], [], []
    for _ in range(8):
        t, c, y, ay, ax, known, on = _table_signal(rng)
        assert abs(ay[0]) < 1e-6                      # the synthetic push starts from a steady in-run
        ff = fit_com_table(t, y, on, known, mu=0.018)
        fp = fit_com_table(t, y, on, known, mu=0.018, start_acceleration_sd=2.0)
        start_free.append(abs(ff.acceleration[0, 1] - ay[0]))
        start_prior.append(abs(fp.acceleration[0, 1] - ay[0]))
        all_free.append(np.sqrt(np.mean((ff.acceleration[on, 1] - ay[on]) ** 2)))
        all_prior.append(np.sqrt(np.mean((fp.acceleration[on, 1] - ay[on]) ** 2)))
    assert np.mean(start_prior) < 0.5 * np.mean(start_free)
    assert np.mean(all_prior) <= 1.05 * np.mean(all_free)


def test_jerk_prior_and_release_window_beat_reml_on_a_noisy_push():
    """The pipeline's smoothing: a jerk prior (TAKEOFF_JERK_SD) with a looser window before release gives a
    smaller normal-acceleration error than REML over repeated noise draws (REML undersmooths a push whose
    force falls fastest at the end); the prior's lambda follows the noise level (no fixed lambda)."""
    from takeoff.pipeline.process import RELEASE_JERK, TAKEOFF_JERK_SD

    rng = np.random.default_rng(5)
    err_reml, err_prior = [], []
    for k in range(8):
        t, c, y, ay, ax, known, on = _table_signal(rng)
        fr = fit_com_table(t, y, on, known, mu=0.018, start_acceleration_sd=2.0)
        fp = fit_com_table(t, y, on, known, mu=0.018, start_acceleration_sd=2.0,
                           smoothing=("jerk_sd", TAKEOFF_JERK_SD), release_jerk=RELEASE_JERK)
        err_reml.append(np.sqrt(np.mean((fr.acceleration[on, 1] - ay[on]) ** 2)))
        err_prior.append(np.sqrt(np.mean((fp.acceleration[on, 1] - ay[on]) ** 2)))
    assert np.mean(err_prior) < np.mean(err_reml)
    t, c, y, ay, ax, known, on = _table_signal(np.random.default_rng(1))
    quiet = c + 0.1 * (y - c)                             # same motion, a tenth of the noise
    f1 = fit_com_table(t, y, on, known, smoothing=("jerk_sd", 8.0))
    f2 = fit_com_table(t, quiet, on, known, smoothing=("jerk_sd", 8.0))
    assert float(f2.lam) < 0.1 * float(f1.lam)            # lambda = noise variance / jerk_sd^2
    with pytest.raises(InputError, match="jerk_sd"):
        fit_com_table(t, y, on, known, smoothing=("jerk_sd", -1.0))


def test_ramped_release_window_loosens_the_jerk_penalty_smoothly():
    """("ramp"): the jerk penalty's rows are divided by a factor that rises from 1 at the window's start to the
    full factor at the release (a raised cosine), instead of stepping to it; outside the window they are as
    without a window (what it does to the pipeline's GRF: process.RELEASE_JERK)."""
    from takeoff.dynamics.com_smoother import _Design

    t = np.arange(60) / 120.0
    flight = t > 0.4                                   # release after the frame at 0.4 s
    y = np.zeros(60)
    plain = _Design(t, y, flight, np.full(60, -9.8), None, 1, True, None)
    step = _Design(t, y, flight, np.full(60, -9.8), None, 1, True, (0.08, 3.0))
    ramp = _Design(t, y, flight, np.full(60, -9.8), None, 1, True, (0.08, 3.0, "ramp"))
    row_norm = [np.linalg.norm(d.D, axis=1) for d in (plain, step, ramp)]
    gain_step, gain_ramp = row_norm[0] / row_norm[1], row_norm[0] / row_norm[2]
    in_window = np.flatnonzero(np.abs(gain_step - 3.0) < 1e-9)
    assert in_window.size >= 9 and np.allclose(gain_step[:in_window[0]], 1.0)
    ramp_in = gain_ramp[in_window]
    assert ramp_in[0] == pytest.approx(1.0, abs=0.05) and ramp_in[-1] == pytest.approx(3.0, abs=1e-9)
    assert np.all(np.diff(ramp_in) > 0) and np.allclose(gain_ramp[:in_window[0]], 1.0)
    for bad in ((0.08, 0.5), (0.0, 3.0), (0.08, 3.0, "Ramp")):
        with pytest.raises(InputError, match="release_jerk"):
            _Design(t, y, flight, np.full(60, -9.8), None, 1, True, bad)
