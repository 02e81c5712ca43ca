"""Gap filling, zero-lag Butterworth, Winter's residual analysis, derivatives."""
import numpy as np
import pytest
from scipy.signal import freqz

from takeoff.kinematics.filtering import (_design, derivatives, lowpass, optimal_cutoff, residual_analysis,
                                          sample_rate)
from takeoff.kinematics.gapfill import fill_gaps, nan_runs


def test_nan_runs():
    assert nan_runs(np.array([0, 1, 1, 0, 1], bool)) == [(1, 3), (4, 5)]
    assert nan_runs(np.zeros(3, bool)) == []


def test_fill_short_gaps_spline_and_report_long():
    t = np.arange(200) / 100.0
    x = np.stack([np.sin(2 * np.pi * t), np.cos(2 * np.pi * t), t ** 2], axis=1)   # one point (n, 3)
    pts = np.repeat(x[:, None, :], 2, axis=1)
    pts[50:55, 0] = np.nan          # short gap (5 frames) -> filled
    pts[100:140, 0, 1] = np.nan     # long gap in one coordinate -> whole point stays NaN there
    pts[:3, 1] = np.nan             # leading gap -> cannot be interpolated
    res = fill_gaps(pts, max_gap=10, time=t, names=["a", "b"])
    assert np.allclose(res.data[50:55, 0], x[50:55], atol=2e-4)
    assert np.isnan(res.data[100:140, 0]).all()
    assert np.isnan(res.data[:3, 1]).all()
    assert [(g.name, g.start, g.stop) for g in res.unfilled] == [("a", 100, 140), ("b", 0, 3)]
    assert [(g.name, g.start, g.stop) for g in res.filled] == [("a", 50, 55)]
    assert res.summary()["frames_left_nan"] == 43
    assert np.isnan(pts[50:55, 0]).all()          # the input is not modified


def test_fill_max_gap_zero_fills_nothing():
    x = np.arange(10.0)
    x[4] = np.nan
    res = fill_gaps(x, max_gap=0)
    assert np.isnan(res.data[4]) and len(res.unfilled) == 1
    assert fill_gaps(x, max_gap=1).data[4] == pytest.approx(4.0)


def test_butterworth_is_minus_3db_at_cutoff_and_zero_lag():
    b, a = _design(100.0, 6.0, 4)
    _, h = freqz(b, a, worN=[6.0], fs=100.0)
    assert abs(h[0]) ** 2 == pytest.approx(np.sqrt(0.5), abs=0.01)   # two passes: |H|^2 at fc
    t = np.arange(0, 4, 0.01)
    x = np.sin(2 * np.pi * 1.0 * t)
    y = lowpass(x, 100.0, 6.0)
    assert np.max(np.abs(y - x)[50:-50]) < 0.01            # passband, no phase lag
    z = lowpass(np.sin(2 * np.pi * 30 * t), 100.0, 6.0)
    assert np.max(np.abs(z[50:-50])) < 0.01                 # stop band


def test_lowpass_keeps_nan_and_filters_segments():
    t = np.arange(0, 2, 0.01)
    x = np.sin(2 * np.pi * t)[:, None] * np.ones((1, 2))
    x[80:90, 0] = np.nan
    y = lowpass(x, 100.0, 10.0)
    assert np.isnan(y[80:90, 0]).all() and not np.isnan(y[:, 1]).any()
    assert np.nanmax(np.abs(y - x)) < 0.05


def test_bad_cutoff_and_order_raise():
    with pytest.raises(ValueError, match="out of range"):
        lowpass(np.zeros(50), 100.0, 60.0)
    with pytest.raises(ValueError, match="even"):
        lowpass(np.zeros(50), 100.0, 6.0, order=3)


def test_residual_analysis_finds_noise_level_and_a_sensible_cutoff():
    rng = np.random.default_rng(0)
    t = np.arange(0, 4, 0.01)
    clean = np.sin(2 * np.pi * 1 * t) + 0.3 * np.sin(2 * np.pi * 3 * t)
    ra = residual_analysis(clean + rng.normal(0, 0.01, t.size), 100.0)
    assert ra.noise_rms == pytest.approx(0.01, rel=0.3)
    assert 3.0 < ra.cutoff < 12.0
    multi = np.stack([clean, 2 * clean, clean + 1], 1) + rng.normal(0, 0.01, (t.size, 3))
    assert 3.0 < optimal_cutoff(multi, 100.0) < 12.0
    with pytest.raises(ValueError):
        optimal_cutoff(np.full((100, 2), np.nan), 100.0)


def test_derivatives_match_analytic_and_filter_noise():
    rng = np.random.default_rng(1)
    t = np.arange(0, 3, 0.01)
    w = 2 * np.pi
    q = np.stack([np.sin(w * t), 0.5 * np.cos(w * t)], 1)
    qf, qd, qdd = derivatives(q + rng.normal(0, 0.002, q.shape), t, cutoff=6.0)
    inner = slice(30, -30)
    assert np.max(np.abs(qf - q)[inner]) < 0.01
    assert np.sqrt(np.mean((qd[inner, 0] - w * np.cos(w * t[inner])) ** 2)) < 0.05 * w
    assert np.sqrt(np.mean((qdd[inner, 0] + w ** 2 * np.sin(w * t[inner])) ** 2)) < 0.05 * w ** 2
    # no filter: exact on a smooth polynomial
    p = 1 + 2 * t + 3 * t ** 2
    pf, pd, pdd = derivatives(p, t, None)
    assert np.allclose(pd, 2 + 6 * t, atol=1e-6) and np.allclose(pdd, 6, atol=1e-4)


def test_derivatives_nan_frames_and_bad_time():
    t = np.arange(0, 1, 0.01)
    q = np.sin(t)
    q[40:45] = np.nan
    qf, qd, qdd = derivatives(q, t, 10.0)
    assert np.isnan(qd[40:45]).all() and np.isfinite(qd[:40]).all() and np.isfinite(qd[45:]).all()
    with pytest.raises(ValueError, match="uniform"):
        sample_rate(np.array([0, 0.01, 0.05, 0.06]))
    with pytest.raises(ValueError, match="frames"):
        derivatives(np.zeros(5), np.arange(6) * 0.01, None)


def test_derivatives_break_keeps_a_velocity_kink():
    """A ramp that stops at frame b (velocity jumps to 0, as joint motion at the release): one low-pass over
    the whole series rounds the corner; a break at b filters each side alone. Breaks closer than
    MIN_FILTER_SEGMENT frames to an end are ignored."""
    from takeoff.kinematics.filtering import MIN_FILTER_SEGMENT

    t = np.arange(60) / 120.0
    b = 40
    q = np.minimum(np.arange(60), b) * 0.02
    whole = derivatives(q, t, 6.0)[0]
    split = derivatives(q, t, 6.0, breaks=(b,))[0]
    near = slice(b - 3, b + 4)
    assert np.max(np.abs(whole - q)[near]) > 0.015     # 0.4 frame of the ramp
    assert np.max(np.abs(split - q)[near]) < 0.35 * np.max(np.abs(whole - q)[near])   # 0.28: edge transient
    np.testing.assert_array_equal(derivatives(q, t, 6.0, breaks=(len(q) - MIN_FILTER_SEGMENT + 1,))[0], whole)
    np.testing.assert_array_equal(derivatives(q, t, 6.0, breaks=(0, len(q)))[0], whole)


def test_derivatives_do_not_ring_at_a_break():
    """Each piece between breaks gets its own spline: one interpolating spline through the kink where two
    separately filtered pieces meet would ring (accelerations alternating in sign around the break; at a
    take-off release that gave lumbar moments of 10^4 N·m). A ramp that stops: both pieces are straight, so
    the accelerations are ~0 on either side, and the velocity steps from the ramp's slope to 0."""
    t = np.arange(60) / 120.0
    b = 40
    q = np.minimum(np.arange(60), b) * 0.02
    _, qd, qdd = derivatives(q, t, 6.0, breaks=(b,))
    # rad/s^2: 7.7 from the filter's edge transients; one spline across the break gave 291 (the velocity step
    # itself is 2.4 rad/s in 1/120 s)
    assert np.max(np.abs(qdd)) < 15.0
    assert np.all(np.abs(qd[b - 10:b] - 2.4) < 0.15) and np.all(np.abs(qd[b:]) < 0.01)


def test_push_and_flight_derivatives_take_the_flight_from_the_whole_clip():
    """The push's rows are the push low-passed on its own (padded "odd-long"), the flight's rows the whole clip's
    low-pass; on a
    12-frame flight whose acceleration steps at the release (2 Hz sway + push at +2, flight at -3 m/s²) the
    flight's accelerations come out several times closer to the truth than from the flight filtered apart."""
    from takeoff.kinematics.filtering import derivatives, push_and_flight_derivatives

    fps, first = 120.0, 49
    t = np.arange(61) / fps
    tb, w = t[first], 2 * np.pi * 2.0
    q = 0.3 * np.sin(w * t) + np.where(t < tb, t ** 2, tb ** 2 + 2 * tb * (t - tb) - 1.5 * (t - tb) ** 2)
    qdd = -0.3 * w ** 2 * np.sin(w * t) + np.where(t < tb, 2.0, -3.0)
    split = derivatives(q, t, 6.0, breaks=(first,), ends="odd-long")
    whole = derivatives(q, t, 6.0)
    got = push_and_flight_derivatives(q, t, 6.0, first)
    for g, s, a in zip(got, split, whole):
        np.testing.assert_array_equal(g[:first], s[:first])
        np.testing.assert_array_equal(g[first:], a[first:])
    rms = lambda x: float(np.sqrt(np.mean(x ** 2)))   # noqa: E731
    assert rms(got[2][first:] - qdd[first:]) < 0.4 * rms(split[2][first:] - qdd[first:])
    for g, a in zip(push_and_flight_derivatives(q, t, 6.0, None), whole):
        np.testing.assert_array_equal(g, a)


def test_lowpass_odd_long_pads_over_twelve_filter_lengths():
    """edges="odd-long": scipy's odd reflection over 12 x the filter's length (36 samples at order 4) instead of
    3 x; capped at the segment's length less one; an unknown name is refused."""
    from scipy.signal import filtfilt

    from takeoff.kinematics.filtering import _design

    rng = np.random.default_rng(1)
    x = np.cumsum(rng.normal(size=(60, 2)), axis=0)
    b, a = _design(120.0, 6.0, 4)
    np.testing.assert_allclose(lowpass(x, 120.0, 6.0, edges="odd-long"),
                               filtfilt(b, a, x, axis=0, padlen=36, padtype="odd"))
    np.testing.assert_allclose(lowpass(x[:20], 120.0, 6.0, edges="odd-long"),
                               filtfilt(b, a, x[:20], axis=0, padlen=19, padtype="odd"))
    np.testing.assert_allclose(lowpass(x, 120.0, 6.0), filtfilt(b, a, x, axis=0, padlen=9, padtype="odd"))
    with pytest.raises(ValueError, match="edges must be one of odd, odd-long"):
        lowpass(x, 120.0, 6.0, edges="even")
