"""Write a complete synthetic session folder with ground truth: session.toml, a calibration frame with its
digitised control points, per-camera 2D keypoint files (with noise, missing points and time offsets),
optional stick-figure videos, and ``truth/<athlete>_<jump>.npz`` (motion, 3D keypoints, loads, moments,
activations) for ``takeoff validate``."""
from __future__ import annotations

import csv
import io
from dataclasses import dataclass, replace
from datetime import datetime, timedelta, timezone
from pathlib import Path

import numpy as np

from takeoff.fileio import atomic_path, atomic_write_text
from takeoff.keypoints import skeleton_names, write_keypoints_csv
from takeoff.synthetic.motion import TakeoffSpec
from takeoff.synthetic.render import (RenderSetup, camera_rig, control_frame, digitise_control_points,
                                      nudged_rig, render_keypoints, write_stick_video)


@dataclass(frozen=True)
class SyntheticAthlete:
    id: str
    name: str
    height_m: float
    mass_kg: float


DEMO_ATHLETES = (SyntheticAthlete("A01", "Anna Demo", 1.66, 52.0), SyntheticAthlete("B02", "Ben Demo", 1.80, 63.0))
SKELETON = "halpe26"
DENSITY = 1.10
# the synthetic hill's in-run is the table's plane, so its table spans the whole clip (which starts about 9.5 m
# before the edge); a real HS105 table is about 6.5 m long, with the in-run's curve before it
TABLE_LENGTH_M = 10.0
# the sample videos' recording times, written into their containers (a jump every 15 minutes from 09:00 UTC)
SESSION_START = datetime(2026, 2, 14, 9, 0, tzinfo=timezone.utc)
JUMP_INTERVAL = timedelta(minutes=15)


def jump_spec(base: TakeoffSpec, athlete_index: int, jump_index: int, table_inclination_deg: float) -> TakeoffSpec:
    """Deterministic jump-to-jump variation: speed, crouch depth and timing."""
    k = athlete_index * 2 + jump_index
    return replace(base, speed=23.4 + 0.6 * (k % 3) + 0.2 * athlete_index,
                   knee_flexion_deg=(base.knee_flexion_deg[0] - 4.0 * (k % 2) + 2.0 * athlete_index,
                                     base.knee_flexion_deg[1] + 2.0 * (k % 2)),
                   contact_time=base.contact_time + 0.01 * ((k + 1) % 2) - 0.01 * athlete_index,
                   table_inclination_deg=table_inclination_deg)


def athlete_model(athlete: SyntheticAthlete):
    """The default model scaled to the athlete (height and mass; strength per the model stage)."""
    from takeoff.model import load_model, scale_model

    return scale_model(load_model(), height_m=athlete.height_m, mass_kg=athlete.mass_kg)


def _points_csv(path: Path, rows: dict[str, np.ndarray], columns: tuple[str, ...]) -> None:
    out = io.StringIO()
    w = csv.writer(out, lineterminator="\n")
    w.writerow(("name",) + columns)
    for name, v in rows.items():
        w.writerow([name] + [f"{x:.4f}" for x in v])
    atomic_write_text(path, out.getvalue())


def _session_toml(name: str, athletes, cameras, inclination_deg: float, calibration_points: dict[str, str]) -> str:
    pts = ", ".join(f'{c} = "{p}"' for c, p in calibration_points.items())
    lines = [
        "# Synthetic ski-jump session written by takeoff.synthetic (ground truth in truth/).",
        "# Frame: table frame (X along the table, Y normal up, Z right); SI units.",
        "[session]", f'name = "{name}"', "",
        "[hill]", 'name = "synthetic HS105"', f"table_inclination_deg = {inclination_deg}",
        f"table_length_m = {TABLE_LENGTH_M}",
        "friction = 0.018", f"air_density_kg_m3 = {DENSITY}", "wind_m_s = [0.0, 0.0, 0.0]", "",
        "[cameras]", "names = [" + ", ".join(f'"{c}"' for c in cameras) + "]", "fps = 120.0",
        'calibration_frame = "calibration/frame.csv"', f"calibration_points = {{ {pts} }}", "lens_distortion = true", "",
    ]
    for a in athletes:
        lines += ["[[athletes]]", f'id = "{a.id}"', f'name = "{a.name}"', f"height_m = {a.height_m}",
                  f"mass_kg = {a.mass_kg}", ""]
    lines += ["[jumps]", 'rule = "{athlete}_{jump}_{camera}.mp4"', "",
              "[processing]", 'pose_backend = "import"', f'skeleton = "{SKELETON}"', 'sync = "xcorr"',
              "min_confidence = 0.3", "max_reprojection_px = 15.0", ""]
    return "\n".join(lines)


def write_synthetic_session(folder: str | Path, athletes=DEMO_ATHLETES, jumps_per_athlete: int = 2,
                            setup: RenderSetup = RenderSetup(), spec: TakeoffSpec = TakeoffSpec(),
                            videos: bool = False, truth: bool = True, name: str = "synthetic") -> Path:
    """Write the session into ``folder`` (created; existing files of the same names are replaced, nothing
    else is touched). Deterministic for a given ``setup.seed``. Returns the folder."""
    folder = Path(folder)
    for sub in ("calibration", "keypoints", "truth", "videos"):
        (folder / sub).mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(setup.seed)
    cameras = camera_rig(setup)
    frame = control_frame()
    _points_csv(folder / "calibration" / "frame.csv", frame, ("x", "y", "z"))
    digitised = digitise_control_points(cameras, frame, setup, rng)
    filming = nudged_rig(cameras, setup)
    calib_points = {}
    for cam, pts in digitised.items():
        rel = f"calibration/{cam}_points.csv"
        _points_csv(folder / rel, pts, ("u", "v"))
        calib_points[cam] = rel
    names = skeleton_names(SKELETON)
    for a_i, athlete in enumerate(athletes):
        model = athlete_model(athlete)
        for j in range(jumps_per_athlete):
            jspec = jump_spec(spec, a_i, j, spec.table_inclination_deg)
            from takeoff.synthetic.truth import build_motion, clip_times, jump_truth

            motion = build_motion(model, jspec, athlete, DENSITY)
            times = clip_times(motion, setup.fps)
            key = f"{athlete.id}_J{j + 1}"
            series = render_keypoints(motion, filming, SKELETON, names, times, setup, rng)
            for cam, s in series.items():
                write_keypoints_csv(folder / "keypoints" / key / f"{cam}.csv", s)
                if videos:
                    with atomic_path(folder / "videos" / f"{key}_{cam}.mp4") as tmp:   # tmp ends in .mp4
                        write_stick_video(tmp, s, filming[cam], setup.fps,
                                          recorded_at=SESSION_START + (a_i * jumps_per_athlete + j) * JUMP_INTERVAL)
            if truth:
                t = jump_truth(model, motion, athlete, times, SKELETON, names, DENSITY)
                t["camera_offsets_frames"] = np.array(setup.offsets_frames[: setup.n_cameras])
                with atomic_path(folder / "truth" / f"{key}.npz") as tmp, open(tmp, "wb") as fh:
                    np.savez_compressed(fh, **t)
    atomic_write_text(folder / "session.toml", _session_toml(name, athletes, cameras, spec.table_inclination_deg,
                                                             calib_points))
    return folder


def run_one_synthetic_jump(folder: str | Path, n_cameras: int = 2) -> Path:
    """A one-jump synthetic session (demo athlete A01, ``n_cameras`` cameras, no truth) written to
    ``folder/session`` and run through the pipeline into ``folder/out``. Returns the jump's output stem
    ``folder/out/jumps/A01_J1`` (append ``_model.osim``, ``.result.npz``, ...); RuntimeError if the jump failed."""
    from takeoff.pipeline.run import run_session

    folder = Path(folder)
    write_synthetic_session(folder / "session", athletes=DEMO_ATHLETES[:1], jumps_per_athlete=1,
                            setup=RenderSetup(n_cameras=n_cameras), truth=False)
    run = run_session(folder / "session", folder / "out", images=False, quiet=True)
    if run["rows"][0]["status"] != "ok":
        raise RuntimeError(f"the synthetic jump failed: {run['rows'][0]}")
    return folder / "out" / "jumps" / "A01_J1"
