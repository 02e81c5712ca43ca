"""Momentum check of a contact from the flights on either side (takeoff.dynamics.momentum)."""
import numpy as np
import pytest

from takeoff.dynamics.momentum import ballistic_fit, contact_momentum, impulse
from takeoff.errors import InputError

G = np.array([0.0, -9.80665, 0.0])
RATE = 100.0


def _jump(v_before=(0.3, -2.4, 0.05), v_after=(0.6, 2.1, -0.02), contact=(0.5, 1.0), end=1.6):
    """A CoM (n, 3) m on exact parabolas before and after a contact of frames contact[0] <= t < contact[1] s (its
    edges half a frame outside them); in contact a smooth path that joins them. Returns time, com, on, t0, t1."""
    time = np.arange(0.0, end, 1 / RATE)
    on = (time >= contact[0] - 1e-9) & (time < contact[1] - 1e-9)
    t0, t1 = contact[0] - 0.5 / RATE, contact[1] - 0.5 / RATE
    c0, c1 = np.array([0.0, 1.0, 0.0]), np.array([0.4, 0.9, 0.01])
    com = np.empty((time.size, 3))
    pre, post = time < t0, time > t1
    com[pre] = c0 + np.outer(time[pre] - t0, v_before) + 0.5 * np.outer((time[pre] - t0) ** 2, G)
    com[post] = c1 + np.outer(time[post] - t1, v_after) + 0.5 * np.outer((time[post] - t1) ** 2, G)
    s = (time[on] - t0) / (t1 - t0)
    com[on] = c0 + np.outer(s, c1 - c0) + 0.02 * np.sin(np.pi * s)[:, None]   # whatever the contact does
    return time, com, on, t0, t1


def test_exact_flights_give_the_impulse_and_velocities():
    """On exact parabolas the fit returns the touchdown and lift-off velocities and J = m (v1 - v0) - m g T to
    round-off, per axis, for a contact given per foot too."""
    time, com, on, t0, t1 = _jump()
    (run,) = contact_momentum(time, com, np.c_[on, on & (time > 0.6)], 70.0, G)
    assert run.start_s == pytest.approx(t0) and run.end_s == pytest.approx(t1)
    np.testing.assert_allclose(run.velocity_before, [0.3, -2.4, 0.05], atol=1e-9)
    np.testing.assert_allclose(run.velocity_after, [0.6, 2.1, -0.02], atol=1e-9)
    np.testing.assert_allclose(run.impulse_Ns, 70.0 * (np.array([0.3, 4.5, -0.07]) - G * (t1 - t0)), atol=1e-7)
    assert run.fit_rms_m < 1e-10 and run.duration_s == pytest.approx(0.5)
    # a force with exactly that impulse (constant over the contact frames) has no mean offset; one 10 N more has 10
    force = np.where(on[:, None], run.impulse_Ns / run.duration_s, 0.0)
    np.testing.assert_allclose(impulse(time, force, run), run.impulse_Ns, atol=1e-9)
    np.testing.assert_allclose(run.mean_offset(impulse(time, force + [0, 10, 0], run)), [0, 10, 0], atol=1e-9)


def test_noisy_flights_and_the_fit_rms():
    """With 0.5 mm of marker-like noise on the CoM the vertical impulse stays within 1 % of m (dv + g T) and the
    fit RMS reads the noise."""
    time, com, on, t0, t1 = _jump()
    exact = contact_momentum(time, com, on, 70.0, G)[0].impulse_Ns
    noisy = com + np.random.default_rng(3).normal(0, 5e-4, com.shape)
    run = contact_momentum(time, noisy, on, 70.0, G)[0]
    assert abs(run.impulse_Ns[1] - exact[1]) < 0.01 * exact[1]
    assert 3e-4 < run.fit_rms_m < 8e-4


def test_contacts_without_flight_on_both_sides_are_left_out():
    """A clip that starts in contact (a take-off from a table), a flight shorter than the fit window, or NaN
    frames in a window: no check for that run; the other runs are still checked."""
    time, com, on, *_ = _jump()
    starts_on = on | (time < 0.2)
    assert len(contact_momentum(time, com, starts_on, 70.0, G)) == 1          # the run from the clip start: out
    assert contact_momentum(time, com, on, 70.0, G, flight_s=0.5) == []        # 0.5 s + 20 ms before: not there
    gap = com.copy()
    gap[35] = np.nan
    assert contact_momentum(time, gap, on, 70.0, G) == []
    assert len(contact_momentum(time, gap, on, 70.0, G, flight_s=0.08)) == 1   # the window clear of the NaN frame


def test_ballistic_fit_and_errors():
    t = np.linspace(0, 0.1, 11)
    c = np.c_[t, 1 + 2 * t - 4.903325 * t ** 2, 0 * t]
    v, rms = ballistic_fit(t, c, 0.05, G)
    np.testing.assert_allclose(v, [1.0, 2 - 9.80665 * 0.05, 0.0], atol=1e-12)
    assert rms < 1e-12
    time, com, on, *_ = _jump()
    with pytest.raises(InputError, match="expected"):
        contact_momentum(time, com[:, :2], on, 70.0, G)
    with pytest.raises(InputError, match="contact has"):
        contact_momentum(time, com, on[:-1], 70.0, G)
    with pytest.raises(InputError, match="at least 3"):
        contact_momentum(time, com, on, 70.0, G, flight_s=0.02)


def test_cli_check_on_the_drop_jump_and_skipped_on_a_coarse_record(dropjump_model, dropjump, tmp_path, capsys):
    """takeoff id --estimate-grf on OpenSim's IK of DJ1: one momentum check (the landing; the second landing has no
    flight after it in the record), printed and in the summary, and the plates' part with --grf. At 10 Hz the
    flights hold too few frames: the check is skipped with a message and the rest of the run stands."""
    import json

    from cli import main as takeoff_main
    from takeoff.model import save_model
    from takeoff.opensim_files import read_storage, write_storage

    mj = save_model(dropjump_model, tmp_path / "m.json")
    summ = tmp_path / "s.json"
    base = ["id", "--model", str(mj), "--estimate-grf", "iterative", "--out", str(tmp_path / "id.sto"),
            "--summary-json", str(summ)]
    assert takeoff_main(base + ["--motion", str(dropjump / "DJ1_ik.mot"), "--grf", str(dropjump / "DJ1_grf.mot")]) == 0
    assert "momentum check, contact 1.4" in capsys.readouterr().out
    (mc,) = json.loads(summ.read_text())["grf_estimate"]["momentum_check"]
    assert mc["flights_impulse_Ns"][1] / mc["plates_impulse_Ns"][1] == pytest.approx(1.017, abs=0.005)
    table = read_storage(dropjump / "DJ1_ik.mot")
    coarse = tmp_path / "coarse.mot"
    write_storage(coarse, table.time[::10], table.names, table.values[::10],
                  in_degrees=table.in_degrees)
    assert takeoff_main(base + ["--motion", str(coarse), "--cutoff", "0", "--com-cutoff", "off"]) == 0
    assert "momentum check skipped" in capsys.readouterr().err
    assert json.loads(summ.read_text())["grf_estimate"]["momentum_check"] == []
