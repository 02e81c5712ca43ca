"""Cross-correlation sync when a camera's keypoints cover fewer frames than the others' (its track ends or starts
early): the estimate uses only the frames both cameras observed, a NaN-filled tail is the same as a shorter clip,
and the user is warned, naming the camera and its covered frames."""
from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pytest

from takeoff.errors import InputError
from takeoff.keypoints import HALPE26, KeypointSeries, load_keypoints, write_keypoints_csv
from takeoff.pose.cleaning import clean_track
from takeoff.sync import xcorr_offsets

CUT = 11    # frames removed (the audit's case)


@pytest.fixture(scope="module")
def demo(pose2sim_demo):
    raw = load_keypoints(pose2sim_demo / "keypoints_blazepose")
    return {c: replace(s, data=clean_track(s.data, s.names, 60.0)[0], fps=60.0) for c, s in raw.items()}


def _cut(series: dict, cam: str, how: str, n: int = CUT) -> dict:
    """series with ``cam``'s first/last ``n`` frames missing (NaN, confidence 0) or dropped from its clip."""
    d = series[cam].data.copy()
    if how in ("nan_end", "nan_start"):
        sl = slice(-n, None) if how == "nan_end" else slice(0, n)
        d[sl, :, :2] = np.nan
        d[sl, :, 2] = 0.0
    else:
        d = d[:-n] if how == "short_end" else d[n:]
    return {**series, cam: replace(series[cam], data=d)}


@pytest.mark.parametrize("cam", ["cam02", "cam03", "cam04"])
def test_missing_tail_is_a_shorter_clip(demo, cam):
    # before the fix the NaN tail was extrapolated as a constant into the filter: cam02 -1.26 (NaN) vs -1.67 (short)
    for signal in ("robust", "pose2sim"):
        nan = xcorr_offsets(_cut(demo, cam, "nan_end"), signal=signal, combine="reference")
        short = xcorr_offsets(_cut(demo, cam, "short_end"), signal=signal, combine="reference")
        assert nan.offsets[cam] == pytest.approx(short.offsets[cam], abs=1e-9)
        # a camera that starts CUT frames late shows everything CUT frames earlier in its own frames
        nan = xcorr_offsets(_cut(demo, cam, "nan_start"), signal=signal, combine="reference")
        short = xcorr_offsets(_cut(demo, cam, "short_start"), signal=signal, combine="reference")
        assert short.offsets[cam] == pytest.approx(nan.offsets[cam] - CUT, abs=1e-9)


def test_truncated_camera_is_warned_of(demo):
    full = xcorr_offsets(demo)
    assert full.warnings == []
    end = xcorr_offsets(_cut(demo, "cam02", "nan_end"))
    assert len(end.warnings) == 1
    assert "cam02" in end.warnings[0] and "frames 0-88, 89 of 100" in end.warnings[0]
    start = xcorr_offsets(_cut(demo, "cam04", "short_start"))
    # a shorter clip tracked throughout: said so, without doubting its keypoints
    assert len(start.warnings) == 1 and "cam04's clip has 89 frames, 11 fewer than" in start.warnings[0]
    # a few frames fewer is not worth a warning
    assert xcorr_offsets(_cut(demo, "cam02", "nan_end", 3)).warnings == []


def test_truncated_end_keeps_cam03_offset(demo):
    # cam03 correlates well with cam01 (0.88): 11 frames fewer move its estimate by a fraction of a frame
    full = xcorr_offsets(demo).offsets["cam03"]
    cut = xcorr_offsets(_cut(demo, "cam03", "nan_end")).offsets["cam03"]
    assert abs(cut - full) <= 0.5


def _synthetic(n=120, fps=60.0, lag=2.3, seed=0):
    """Two cameras seeing the same vertical motion of 12 points (sum of sines + noise); camB sees it ``lag`` frames
    later."""
    rng = np.random.default_rng(seed)
    freqs, phases = rng.uniform(0.3, 2.5, (12, 3)), rng.uniform(0, 2 * np.pi, (12, 3))
    out = {}
    for cam, shift in (("camA", 0.0), ("camB", lag)):
        t = (np.arange(n) - shift) / fps
        y = 40 * np.sin(2 * np.pi * freqs[None] * t[:, None, None] + phases[None]).sum(-1)
        data = np.full((n, len(HALPE26), 3), np.nan)
        data[..., 2] = 0.0
        data[:, :12, 0] = 500.0
        data[:, :12, 1] = 500 + y + rng.normal(0, 0.5, y.shape)
        data[:, :12, 2] = 0.9
        out[cam] = KeypointSeries(cam, HALPE26, data, fps)
    return out


@pytest.mark.parametrize("signal", ["robust", "pose2sim"])
def test_synthetic_truncation(signal):
    s = _synthetic()
    full = xcorr_offsets(s, signal=signal).offsets["camB"]
    assert full == pytest.approx(2.3, abs=0.25)
    for how in ("nan_end", "short_end", "nan_start"):
        r = xcorr_offsets(_cut(s, "camB", how, 20), signal=signal)
        assert r.offsets["camB"] == pytest.approx(full, abs=0.25), how
        assert len(r.warnings) == 1 and "camB" in r.warnings[0]
    r = xcorr_offsets(_cut(s, "camB", "short_start", 20), signal=signal)
    assert r.offsets["camB"] == pytest.approx(full - 20, abs=0.25)


def test_hopeless_coverage_is_an_error():
    s = _synthetic()
    d = s["camB"].data.copy()
    d[5:, :, :2], d[5:, :, 2] = np.nan, 0.0
    with pytest.raises(InputError, match=r"camera camB: its keypoints cover no frame of 120"):
        xcorr_offsets({**s, "camB": replace(s["camB"], data=d)})


def test_cli_prints_the_coverage_warning(tmp_path, capsys):
    from cli import main

    s = _cut(_synthetic(), "camB", "short_end", 20)
    for cam, series in s.items():
        write_keypoints_csv(tmp_path / f"{cam}.csv", series)
    assert main(["sync", "--keypoints", str(tmp_path), "--raw", "--json"]) == 0
    out = capsys.readouterr()
    res = json.loads(out.out)
    assert res["offsets_frames"]["camB"] == pytest.approx(2.3, abs=0.3)
    assert len(res["warnings"]) == 1 and "camB" in res["warnings"][0]
    assert "warning: sync: camB's clip has 100 frames, 20 fewer than camA's" in out.err
