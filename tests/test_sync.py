"""Synchronisation: cross-correlation on the real 4-camera demo, event (heels leaving the table edge) with a
calibrated synthetic scene, fixed offsets, fractional resampling, errors."""
from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from takeoff.errors import InputError
from takeoff.keypoints import HALPE26, KeypointSeries, load_keypoints
from takeoff.pose.cleaning import clean_track
from takeoff.sync import (apply_offsets, release_frame, shift_series, synchronise, synchronise_report,
                          table_edge_in_image)


@pytest.fixture(scope="module")
def demo(pose2sim_demo):
    raw = load_keypoints(pose2sim_demo / "keypoints_blazepose")
    return {c: replace(s, data=clean_track(s.data, s.names, 60.0)[0], fps=60.0) for c, s in raw.items()}


def test_xcorr_real_demo(demo):
    r = synchronise_report(demo, "xcorr")
    assert r.reference == "cam01" and r.offsets["cam01"] == 0.0
    print({c: round(o, 2) for c, o in r.offsets.items()}, {c: round(q, 2) for c, q in r.quality.items()})
    assert abs(r.offsets["cam02"]) <= 1.0
    assert abs(r.offsets["cam04"]) <= 1.0
    # cam03's BlazePose points lag the others' by 2-3 frames: triangulating the four cameras excludes cam03
    # least often when it is shifted by +2..+3 frames (benchmarks/bench_pose.py --sync-check prints it).
    assert 2.0 <= r.offsets["cam03"] <= 3.5
    assert r.quality["cam03"] > 0.8 and r.quality["cam04"] > 0.8
    # the pairwise fit does not depend on which camera is the reference
    for ref in ("cam02", "cam03", "cam04"):
        other = synchronise(demo, "xcorr", reference=ref)
        for cam in demo:
            assert other[cam] - other["cam01"] == pytest.approx(r.offsets[cam], abs=1e-6)
    direct = synchronise(demo, "xcorr", combine="reference")     # Pose2Sim-style star from cam01
    assert abs(direct["cam03"] - direct["cam04"] - (r.offsets["cam03"] - r.offsets["cam04"])) > 0.3


def test_xcorr_recovers_known_fractional_shift(demo):
    shifted = dict(demo)
    shifted["cam04"] = replace(demo["cam04"], data=shift_series(demo["cam04"].data, -6.5, 100))
    base = synchronise(demo, "xcorr")["cam04"]
    found = synchronise(shifted, "xcorr")["cam04"]
    assert found - base == pytest.approx(6.5, abs=0.35)     # events now 6.5 frames later in cam04
    back = apply_offsets(shifted, {"cam01": 0.0, "cam02": 0.0, "cam03": 0.0, "cam04": 6.5})
    err = np.abs(back["cam04"].data[10:90, :, :2] - demo["cam04"].data[10:90, :, :2])
    assert np.nanmedian(err) < 1.0          # two half-frame interpolations smooth a little, nothing more
    whole = {c: replace(s, data=shift_series(s.data, -6, 100)) for c, s in demo.items()}
    back = apply_offsets(whole, {c: 6.0 for c in demo})
    np.testing.assert_array_equal(back["cam02"].data[:94], demo["cam02"].data[:94])


def test_pose2sim_signal_fails_on_swapped_points(demo):
    # The plain Pose2Sim curve (sum of |vertical speed|) is thrown off by cam02's left/right flips;
    # documented here so that a change of default is a conscious one.
    r = synchronise_report(demo, "xcorr", signal="pose2sim", combine="reference")
    assert abs(r.offsets["cam02"]) > 5


def test_shift_series_fractional_interpolation():
    data = np.zeros((5, 1, 3))
    data[:, 0, 0] = np.arange(5) * 10.0
    data[:, 0, 1] = 1.0
    data[:, 0, 2] = [1, 0.5, 1, 1, 1]
    out = shift_series(data, 0.25, 5)
    np.testing.assert_allclose(out[:4, 0, 0], [2.5, 12.5, 22.5, 32.5])
    np.testing.assert_allclose(out[:4, 0, 2], [0.5, 0.5, 1, 1])
    assert np.isnan(out[4, 0, 0]) and out[4, 0, 2] == 0     # beyond the recording
    np.testing.assert_allclose(shift_series(data, -1, 5)[1:, 0, 0], [0, 10, 20, 30])


def _calibrated_scene(n=60, fps=120.0, speed=25.0, release_time=0.2, lags=(0.0, 3.4)):
    """Heels of a jumper sliding along the table (X) and leaving its edge at ``release_time`` s, seen by two
    calibrated cameras; camera k's video starts lags[k] frames earlier (so events appear later)."""
    from calibration.camera import synthetic_camera

    cams = {"camL": synthetic_camera("camL", (2.0, 1.5, 8.0), (0.0, 0.3, 0.0), 1400.0),
            "camR": synthetic_camera("camR", (-3.0, 2.0, 9.0), (0.5, 0.0, 0.0), 1600.0)}
    series = {}
    for (cam, c), lag in zip(cams.items(), lags):
        t = (np.arange(n) - lag) / fps
        x = speed * (t - release_time)                        # heel X, m (0 = edge)
        data = np.full((n, len(HALPE26), 3), np.nan)
        data[..., 2] = 0.0
        for name, z, dx in (("left_heel", -0.1, 0.0), ("right_heel", 0.1, -0.03)):
            p = np.stack([x + dx, np.zeros(n), np.full(n, z)], axis=1)   # on the table surface
            data[:, HALPE26.index(name), :2] = c.project(p)
            data[:, HALPE26.index(name), 2] = 0.9
        series[cam] = KeypointSeries(cam, HALPE26, data, fps)
    return cams, series


def test_event_sync_from_calibrated_table_edge():
    cams, series = _calibrated_scene()
    r = synchronise_report(series, "event", cameras=cams)
    # release when the rear heel (dx = -0.03 m) reaches the edge: 0.2 s + 0.03/25 s = 24.144 frames at 120 fps
    assert r.quality["camL"] == pytest.approx(24.144, abs=0.05)
    assert r.offsets["camR"] == pytest.approx(3.4, abs=0.05)
    edge_a, edge_b, travel = table_edge_in_image(cams["camL"])
    assert release_frame(series["camL"], edge_a, edge_b, travel) == pytest.approx(r.quality["camL"])
    by_hand = synchronise(series, "event", events={"camL": 10.0, "camR": 12.5})
    assert by_hand == {"camL": 0.0, "camR": 2.5}


def test_event_and_fixed_errors():
    cams, series = _calibrated_scene()
    still = {c: replace(s, data=s.data[:20]) for c, s in series.items()}    # clip ends before the release
    with pytest.raises(InputError, match="never cross the table edge"):
        synchronise(still, "event", cameras=cams)
    with pytest.raises(InputError, match="camR: event sync needs"):
        synchronise(series, "event", events={"camL": 3.0})
    coco = {c: replace(s, names=tuple(f"p{i}" for i in range(26))) for c, s in series.items()}
    with pytest.raises(InputError, match="no \\['left_heel', 'right_heel'\\] keypoints"):
        synchronise(coco, "event", cameras=cams)
    assert synchronise(series, "fixed", offsets={"camL": 1.0, "camR": 3.5}) == {"camL": 0.0, "camR": 2.5}
    with pytest.raises(InputError, match="unknown cameras"):
        synchronise(series, "fixed", offsets={"camZ": 1.0})
    with pytest.raises(InputError, match="unknown synchronisation method"):
        synchronise(series, "flash")
    other = dict(series)
    other["camR"] = replace(series["camR"], fps=100.0)
    with pytest.raises(InputError, match=r"different frame rates \(camL: 120 fps, camR: 100 fps\)"):
        synchronise(other, "xcorr")


def test_cli_sync_event_with_calibration(tmp_path, capsys):
    import json

    from calibration.io_toml import save_cameras_toml
    from cli import main
    from takeoff.keypoints import write_keypoints_csv

    cams, series = _calibrated_scene()
    save_cameras_toml(cams, tmp_path / "cameras.toml")
    kp = tmp_path / "kp"
    for cam, s in series.items():
        write_keypoints_csv(kp / f"{cam}.csv", s)
    assert main(["sync", "--keypoints", str(kp), "--method", "event", "--calibration",
                 str(tmp_path / "cameras.toml"), "--fps", "120", "--json", "--out", str(tmp_path / "synced")]) == 0
    res = json.loads(capsys.readouterr().out)
    assert res["offsets_frames"]["camR"] == pytest.approx(3.4, abs=0.05)
    synced = load_keypoints(tmp_path / "synced")
    heel = HALPE26.index("left_heel")
    np.testing.assert_allclose(synced["camR"].data[10:40, heel, :2],      # camR now shows camL's instants:
                               shift_series(series["camR"].data, res["offsets_frames"]["camR"], 60)[10:40, heel, :2],
                               atol=1e-6)
    assert main(["sync", "--keypoints", str(kp), "--method", "event", "--event", "camL=oops"]) == 1
    assert "expected CAM=NUMBER" in capsys.readouterr().err


def test_xcorr_offsets_improve_triangulation(demo, pose2sim_demo):
    """Independent check of the demo offsets: with them, triangulation drops cameras less often."""
    from calibration.io_qualisys import read_qca
    from calibration.triangulation import triangulate

    cams = read_qca(pose2sim_demo / "calibration" / "Calib.qca.txt")
    names = demo["cam01"].names

    def exclusions(offsets):
        synced = apply_offsets(demo, offsets)
        s = triangulate({c: k.data[5:95] for c, k in synced.items()}, cams, keypoint_names=names).summary
        return sum(s["camera_excluded_count"].values()), s["mean_reprojection_error_px"]

    none = exclusions({c: 0.0 for c in demo})
    synced = exclusions(synchronise(demo, "xcorr"))
    assert synced[0] < 0.9 * none[0] and synced[1] < none[1]     # 1838 vs 2104 exclusions, 9.99 vs 10.17 px


def test_reprojection_refinement_goes_past_its_first_window():
    """A 2D estimate 8 frames off (a side camera's cross-correlation can be 7 off): the 3D refinement walks on
    past its 5-frame window to the true lag, and says where it stopped when held to the window."""
    from takeoff.sync import refine_offsets_by_reprojection

    cams, series = _calibrated_scene(lags=(0.0, 3.4))
    far = refine_offsets_by_reprojection(series, cams, {"camL": 0.0, "camR": 11.4}, "camL", search_frames=5.0)
    assert far["camR"] == pytest.approx(3.4, abs=0.05)
    held = refine_offsets_by_reprojection(series, cams, {"camL": 0.0, "camR": 11.4}, "camL", search_frames=5.0,
                                          max_search_frames=5.0)
    assert held["camR"] == pytest.approx(6.4, abs=0.5)
    near = refine_offsets_by_reprojection(series, cams, {"camL": 0.0, "camR": 2.0}, "camL", search_frames=5.0)
    assert near["camR"] == pytest.approx(3.4, abs=0.05)
    few = {c: replace(s, data=s.data[:8]) for c, s in series.items()}     # 16 points: no cost anywhere
    assert refine_offsets_by_reprojection(few, cams, {"camL": 0.0, "camR": 2.0}, "camL")["camR"] == 2.0
