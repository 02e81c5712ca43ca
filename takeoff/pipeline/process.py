"""The main job: every stage of one jump, in order, with a cache per stage and the stage named on failure.

keypoints -> calibration -> sync -> triangulation -> gap filling -> scaling -> IK (+ filtered derivatives) ->
aerodynamic loads -> GRF estimation + inverse dynamics -> static optimisation -> outputs (result .npz, MCAP,
CSV). The per-athlete PDF and the session summary are written by ``run_session`` once all jumps are done.
"""
from __future__ import annotations

import os
import sys
import time
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from takeoff.errors import InputError, TakeoffError
from takeoff.pipeline import quality as qc
from takeoff.pipeline.cache import StageCache, digest, file_digest
from takeoff.pipeline.executor import StageError
from takeoff.pipeline.session import JumpSpec, Session, check_jump_inputs, load_session

MAX_GAP_FRAMES = 12          # gaps up to 0.1 s at 120 fps are spline-filled
DEFAULT_CUTOFF_HZ = 10.0     # when Winter's residual analysis cannot decide (very short clips)
FILLED_POINT_WEIGHT = 0.3    # IK weight of a gap-filled keypoint (a measured one has up to 1)
IN_RUN_ACCELERATION_SD = 2.0  # m/s^2: prior that the clip starts in the steady in-run (no normal CoM acceleration)
TAKEOFF_JERK_SD = 8.0         # m/s^3/sqrt(s): prior roughness of the normal CoM acceleration on the table (a random
                              # walk: 4.4 m/s^2 SD over a 0.3 s push), against REML, which undersmoothed
RELEASE_JERK = (0.08, 3.0, "ramp")   # s, factor: over the last 80 ms before release the jerk allowed rises
                              # smoothly to 3x (the push's force falls ever faster into the release; a step to 3x at
                              # 50 ms, as before, put a kink there and a straight ramp after it). Chosen on seed 0 of
                              # `takeoff validate --jumps 6` from (0.08, 3), (0.10, 4), (0.10, 6): GRF 8.7 -> 7.6 % BW,
                              # last 80 ms 9.9 -> 5.4; held out, seed 1 8.4 -> 8.3 (8.0 -> 6.6), seed 2 8.8 -> 8.0
                              # (12.3 -> 9.1)
RELEASE_KINK = (0.03, 0.03)   # s, factor: within 30 ms of the release the IK smoothing's acceleration penalty is 3 %
                              # (the push ends in a few ms: the joint accelerations change abruptly there); chosen
                              # on seeds 0 and 1 of `takeoff validate --jumps 6`, checked on held-out seed 2


@dataclass(frozen=True)
class JumpJob:
    """What a worker process needs (picklable): the session folder, the jump and where outputs go."""

    session_folder: str
    jump_key: str
    out: str
    force: bool = False
    images: bool = True
    quiet: bool = False


@dataclass
class StageLog:
    """Runs a jump's stages with progress lines on stderr and their times; with ``cache`` (a StageCache) a stage
    whose cached steps were all found says so ("from the cache")."""

    jump: str
    quiet: bool = False
    times: dict[str, float] = field(default_factory=dict)
    cache: Any = None

    def run(self, stage: str, fn, *args, **kwargs):
        start = time.perf_counter()
        hits, misses = (len(self.cache.hits), len(self.cache.misses)) if self.cache is not None else (0, 0)
        if not self.quiet:
            print(f"[{self.jump}] {stage} ...", file=sys.stderr, flush=True)
        try:
            value = fn(*args, **kwargs)
        except TakeoffError as exc:
            raise StageError(stage, str(exc)) from exc
        except Exception as exc:
            raise StageError(stage, f"{type(exc).__name__}: {exc}") from exc
        self.times[stage] = time.perf_counter() - start
        if not self.quiet:
            cached = (self.cache is not None and len(self.cache.hits) > hits and len(self.cache.misses) == misses)
            print(f"[{self.jump}] {stage} done in {self.times[stage]:.2f} s{' (from the cache)' if cached else ''}",
                  file=sys.stderr, flush=True)
        return value


def find_jump(session: Session, key: str) -> JumpSpec:
    for j in session.jumps:
        if j.key == key:
            return j
    raise InputError(f"no jump {key!r} in the session (jumps: {', '.join(j.key for j in session.jumps)})",
                     session.file)


# --- stages --------------------------------------------------------------------------------------------------
def stage_keypoints(session: Session, jump: JumpSpec, cache: StageCache, warnings: list | None = None) -> dict:
    """Camera -> KeypointSeries, from precomputed files or the pose backend; fps checked against the session.
    Precomputed keypoints are read first, and checked against their video's frame count and the release frame
    before any pose estimation runs. Keypoints a few frames short of their video, and keypoints missing in every
    frame of a camera, are warned about on stderr and appended to ``warnings`` if given."""
    from takeoff.keypoints import load_keypoints
    from takeoff.pipeline.input_checks import (check_fps, check_keypoint_frames, check_release_frame,
                                               missing_keypoint_warnings)

    found: list[str] = []

    series = {}
    skeleton = session.processing.skeleton
    for cam in session.cameras.names:
        if cam in jump.keypoints:
            path = jump.keypoints[cam]
            got = cache.run("keypoints", (file_digest(path), skeleton),
                            lambda p=path: load_keypoints([p], skeleton))
            s = next(iter(got.values()))
            series[cam] = replace(s, camera=cam, fps=s.fps or session.cameras.fps)
            if session.processing.pose_backend != "import":   # said, as the user may expect the backend to run
                print(f"[{jump.key}] keypoints of {cam}: read from {path} (precomputed: the "
                      f"{session.processing.pose_backend} pose backend is not run for this camera)",
                      file=sys.stderr, flush=True)
            if cam in jump.videos:
                short = check_keypoint_frames(series[cam], jump.videos[cam])
                if short:   # printed now: a release-frame error just below may need it to be understood
                    print(f"[{jump.key}] warning: {short}", file=sys.stderr, flush=True)
                    found.append(short)
    check_release_frame(session, jump, {c: s.n_frames for c, s in series.items()})
    for cam in session.cameras.names:
        if cam not in series:
            from takeoff.pose import estimate_keypoints
            video = jump.videos[cam]
            s = estimate_keypoints(video, session.processing.pose_backend,
                                   {"skeleton": skeleton, **session.processing.extra.get("pose", {})},
                                   cache_dir=cache.folder / "pose" if cache.folder else None)
            series[cam] = replace(s, camera=cam)
    series = {cam: series[cam] for cam in session.cameras.names}
    for c, s in series.items():
        if s.fps:
            check_fps(session, c, s.fps, jump.videos.get(c, session.file))
    counts = {c: s.n_frames for c, s in series.items()}
    if len(set(counts.values())) > 1 and session.processing.sync == "fixed" and not session.processing.offsets:
        raise InputError(f"cameras have different frame counts {counts}", session.file)
    missing = missing_keypoint_warnings(series)
    for w in missing:
        print(f"[{jump.key}] warning: {w}", file=sys.stderr, flush=True)
    found += missing
    if warnings is not None:
        warnings += found
    return series


def stage_cameras(session: Session, cache: StageCache):
    """Camera name -> calibration.Camera (imported file or DLT from control points) in the table frame, and the
    calibration report. The calibration's world axes are turned into the table frame's by [cameras] up and
    forward (``calibration.to_world_frame``, the rule of `takeoff triangulate --up/--forward`: a Qualisys
    ``.qca.txt`` is read as Z up)."""
    import calibration
    from calibration.io_points import read_frame_csv, read_image_points_csv

    c = session.cameras
    axes = (c.up, c.forward)
    if c.calibration is not None:
        cams = cache.run("calibration", (file_digest(c.calibration), axes),
                         lambda: calibration.to_world_frame(calibration.load_cameras(c.calibration), *axes))
        report = {}
        source = c.calibration
    else:
        def calibrate():
            frame = read_frame_csv(c.calibration_frame)
            pts = {cam: read_image_points_csv(c.calibration_points[cam]) for cam in c.names}
            cams, reports = calibration.calibrate_cameras(frame, pts, lens_distortion=c.lens_distortion,
                                                          paths=c.calibration_points)
            return calibration.to_world_frame(cams, *axes), {k: r.to_dict() for k, r in reports.items()}
        key = (file_digest(c.calibration_frame), [file_digest(c.calibration_points[k]) for k in c.names],
               c.lens_distortion, axes)
        cams, report = cache.run("calibration", key, calibrate)
        source = c.calibration_frame
    missing = [n for n in c.names if n not in cams]
    if missing:
        raise InputError(f"the calibration has no camera {missing} (it has {sorted(cams)}); calibrate those "
                         "cameras or fix [cameras] names", source)
    return {n: cams[n] for n in c.names}, report


SYNC_SEARCH_FRAMES = 5.0   # the 3D refinement searches this far (frames) either side of the 2D method's offset
SYNC_SEARCH_MAX_FRAMES = 15.0   # ... and on, where its best is at the end of that window, up to this far


def stage_sync(session: Session, jump: JumpSpec, series: dict, cameras: dict):
    """Offsets by the session's method, refined by 3D consistency unless fixed by hand; resampled series."""
    from dataclasses import replace

    from takeoff.sync import apply_offsets, refine_offsets_by_reprojection, synchronise_report

    p = session.processing
    kwargs: dict[str, Any] = {}
    if p.sync == "event":
        kwargs["cameras"] = cameras
    if p.sync == "fixed":
        kwargs["offsets"] = p.offsets
        n = min(s.n_frames for s in series.values())
        far = {c: o for c, o in p.offsets.items() if abs(o) >= n - 1}
        if far:
            raise InputError(f"[processing] offsets {far} (frames) reach beyond the clip of jump {jump.key}, which "
                             f"has {n} frames: no frame would be left that every camera shows", session.file)
    report = synchronise_report(series, p.sync, **kwargs)
    if p.sync != "fixed" and p.extra.get("refine_sync", True):
        refined = refine_offsets_by_reprojection(series, cameras, report.offsets, report.reference,
                                                 search_frames=SYNC_SEARCH_FRAMES,
                                                 max_search_frames=SYNC_SEARCH_MAX_FRAMES)
        quality = {**report.quality, "first_estimate_frames": dict(report.offsets)}
        report = replace(report, offsets=refined, method=f"{report.method}+reprojection", quality=quality)
    n_out = min(s.n_frames for s in series.values())
    return apply_offsets(series, report.offsets, n_frames=n_out), report


CALIBRATION_CHECK_GAIN = 0.10   # fall of the reprojection error that flags a calibration which no longer fits


def stage_calibration_check(session: Session, synced: dict, cameras: dict) -> dict | None:
    """With >= 3 cameras: how far each camera would turn about its centre to fit this jump's keypoints and how
    much the reprojection error would fall then (``calibration.refine_orientations``; the cameras used are not
    changed). A fall of more than 10 % flags the calibration: a camera moved since it was calibrated.
    Measured on the synthetic take-off (3 and 4 cameras, 2 seeds): cameras as calibrated 0-2 %; every camera
    nudged by 0.1 deg after calibration 10-54 %, by 0.2 deg 28-71 %, by 0.5 deg 58-78 % (or refused: a camera
    would turn by more than 3 deg). None below 3
    cameras (the reprojection error cannot tell there, see ``calibration.refine``)."""
    import calibration
    from takeoff.errors import CalibrationError

    p = session.processing
    if len(synced) < calibration.refine.MIN_CAMERAS:
        return None
    try:
        r = calibration.refine_orientations(synced, cameras, min_confidence=p.min_confidence,
                                            max_reprojection_px=p.max_reprojection_px)
    except CalibrationError as exc:
        return {"flagged": True, "message": f"calibration does not fit this jump: {exc}"}
    gain = 1.0 - r.error_after_px / r.error_before_px if r.error_before_px > 0 else 0.0
    out = {"error_before_px": r.error_before_px, "error_after_px": r.error_after_px, "fall": gain,
           "rotation_change_deg": r.rotation_change_deg, "flagged": bool(gain > CALIBRATION_CHECK_GAIN)}
    if out["flagged"]:
        worst = max(r.rotation_change_deg, key=r.rotation_change_deg.get)
        out["message"] = (f"calibration may not fit this jump: turning the cameras by up to "
                          f"{r.rotation_change_deg[worst]:.2f} deg ({worst}) would lower the reprojection error "
                          f"{r.error_before_px:.2f} -> {r.error_after_px:.2f} px; check that no camera moved "
                          f"since the calibration, or recalibrate, or refine the orientations on this jump "
                          f"(takeoff triangulate --refine-orientations --refined-cameras calibration/refined.toml "
                          f"on its synchronised keypoints, then [cameras] calibration = that file: README, "
                          f"\"A calibration's world axes\")")
    return out


def stage_triangulate(session: Session, synced: dict, cameras: dict):
    import calibration

    p = session.processing
    return calibration.triangulate(synced, cameras, min_confidence=p.min_confidence,
                                   max_reprojection_px=p.max_reprojection_px)


def trim_triangulation(tri, first: int, last: int):
    """The triangulation result restricted to frames first..last-1."""
    from dataclasses import fields, replace

    arrays = {f.name: getattr(tri, f.name)[first:last] for f in fields(tri)
              if isinstance(getattr(tri, f.name), np.ndarray) and getattr(tri, f.name).ndim >= 1
              and getattr(tri, f.name).shape[0] == tri.points.shape[0]}
    return replace(tri, **arrays)


# held at the model's default by the ski boot on the ski (the sole does not bend, the shell does not let the
# heel roll), and not seen by the keypoints in any case (heel, toe and ankle move with the whole foot)
BOOT_LOCKED = ("subtalar_angle_r", "subtalar_angle_l", "mtp_angle_r", "mtp_angle_l")
# the forearm's and the hand's own rotations, which a skeleton without hand keypoints does not see
HAND_COORDINATES = ("pro_sup_r", "pro_sup_l", "wrist_flex_r", "wrist_flex_l", "wrist_dev_r", "wrist_dev_l")
HAND_KEYPOINTS = ("pinky", "index", "thumb")


def take_off_model(names) -> Any:
    """The default model with ``BOOT_LOCKED`` locked, and ``HAND_COORDINATES`` too when no keypoint of ``names``
    is on a hand: IK holds them at the model's default pose (static optimisation leaves locked coordinates to
    the boot and the ski), instead of letting noise swing them by tens of degrees."""
    import copy

    from takeoff.model import load_model
    from takeoff.model.model import model_from_dict

    base = load_model()
    lock = set(BOOT_LOCKED)
    if not any(h in n for n in names for h in HAND_KEYPOINTS):
        lock |= set(HAND_COORDINATES)
    doc = copy.deepcopy(base.document)
    for c in doc["coordinates"]:
        if c["name"] in lock:
            c["locked"] = True
    return model_from_dict(doc, base.path)


def athlete_fit(height_m: float, mass_kg: float, points: np.ndarray, names, weights, fps: float, skeleton: str,
                penalty_scale=None):
    """The take-off model (``take_off_model``) scaled to the athlete (segments from the 3D keypoints,
    height/mass for the rest) and its inverse kinematics: direction-weighted by the estimated point noise,
    smoothed over the whole trial (``takeoff.kinematics.fit_athlete``; penalty_scale as there)."""
    from takeoff.kinematics.athlete_fit import fit_athlete

    return fit_athlete(take_off_model(names), height_m, mass_kg, points, names, weights, fps, skeleton,
                       penalty_scale=penalty_scale)


def release_penalty_scale(n: int, release: int | None, fps: float) -> np.ndarray | None:
    """(n,) factor on the IK smoothing's acceleration penalty: ``RELEASE_KINK[1]`` within ``RELEASE_KINK[0]`` s
    of the release frame, 1 elsewhere; None without a release."""
    if release is None:
        return None
    half = int(round(RELEASE_KINK[0] * fps))
    scale = np.ones(n)
    scale[max(release - half, 0):release + half + 1] = RELEASE_KINK[1]
    return scale


def picklable_fit(fit):
    """The fit with its model as the model document (a Pinocchio model does not survive pickling: the stage
    cache stores plain data only)."""
    return replace(fit, model=fit.model.document)


def restore_fit(fit):
    """Inverse of ``picklable_fit``: rebuild the Pinocchio model from its document."""
    from takeoff.model import model_from_dict

    return replace(fit, model=model_from_dict(fit.model)) if isinstance(fit.model, dict) else fit


def on_the_table_until_release(detected: np.ndarray) -> np.ndarray:
    """(n, 2) bool: both feet on the table from the clip's first frame to the last frame either foot's contact
    is detected. A take-off clip starts on the in-run and has no flight before the release, so a frame the
    detection misses there (a foot a few cm off the table plane in the kinematics) is still contact; and both skis
    run in the table's tracks and leave its edge together, so one foot's contact ending a frame early (a keypoint
    gap at the heel) is the kinematics', not the jump's."""
    out = np.zeros_like(detected, dtype=bool)
    on = np.flatnonzero(np.asarray(detected, bool).any(axis=1))
    if on.size:
        out[: on[-1] + 1, :] = True
    return out


def body_release_velocity(body_model, q, qd, release: int | None, equipment_kg: float, com_vel) -> list[float]:
    """(3,) m/s: the athlete's own CoM velocity at release (the clip's last frame without one), from the model
    without the equipment; the model's (``com_vel`` (n, 3)) when there is none."""
    k = release if release is not None else len(q) - 1
    if not equipment_kg:
        return [float(v) for v in com_vel[k]]
    from takeoff.pipeline.aero_stage import com_and_velocity

    return [float(v) for v in com_and_velocity(body_model, q[k:k + 1], qd[k:k + 1])[1][0]]


def release_index(model, q, time, table, given: int | None) -> int | None:
    """Frame of release from the table: given, else the last frame a foot is in contact (from kinematics; both skis
    leave the table together, ``on_the_table_until_release``)."""
    from takeoff.dynamics import detect_contact

    if given is not None:
        return int(given)
    contact = detect_contact(model, q, time, table)
    both = np.flatnonzero(contact.any(axis=1))
    return int(both[-1]) if both.size else None


SO_SETTINGS = {"include_passive": False, "min_activation": 0.01}
"""As OpenSim's StaticOptimization, which the study used: the optimiser does not see passive fibre forces
(with a rigid tendon the De Groote passive curve gives soleus thousands of newtons in the in-run's deep ankle
dorsiflexion), activations from 0.01. The De Groote curves carry each muscle's OpenSim active_force_width_scale
(1.5 in the default model); the arms, neck and elbows, which no adequate muscle set spans, are driven by ideal
torque actuators (``torque_actuated='auto'``), not reserves."""


def com_with_flight_physics(model, q_raw, q, qd, qdd, t, contact, table, loads, cameras, com_pos, mu):
    """Fit the CoM of the whole clip with the known physics (ballistic flight under gravity + aerodynamics;
    on the table friction mu*N and no lateral force; smoothing by the jerk prior TAKEOFF_JERK_SD, looser in the
    RELEASE_JERK window; noise scaled by the cameras' triangulation geometry) and move the model's root to
    follow it (takeoff.dynamics.com_smoother)."""
    from calibration.triangulation import point_covariance
    from takeoff.dynamics.com_smoother import flight_acceleration, smooth_com_with_flight

    acc = flight_acceleration(model.mass, table.gravity, loads.total_force())
    geo = np.trace(point_covariance(list(cameras.values()), com_pos), axis1=1, axis2=2)
    return smooth_com_with_flight(model, q_raw, q, qd, qdd, t, contact, acc, ("jerk_sd", TAKEOFF_JERK_SD), "table",
                                  mu, noise_scale=geo, start_acceleration_sd=IN_RUN_ACCELERATION_SD,
                                  release_jerk=RELEASE_JERK)


def _so(model, q, qd, tau, time):
    from takeoff.muscles.from_model import static_optimisation

    return static_optimisation(model, q, qd, tau, time=time, **SO_SETTINGS)


def max_reserve(so) -> float:
    """Largest |reserve| (N·m) on a muscle-driven joint coordinate; the pelvis residuals are reported apart and the
    torque-driven coordinates (arms, neck, elbows: ``so.actuators``) have ideal actuators, not reserves."""
    cols = [i for i, n in enumerate(so.reserves.names) if not n.startswith("pelvis_")]
    return float(np.nanmax(np.abs(so.reserves.values[:, cols]))) if cols else float("nan")


def process_jump(job: JumpJob) -> dict:
    """Run every stage of one jump; write its outputs; return its summary row (plus stage times)."""
    from takeoff.results import Athlete, CameraView, JumpResult, NamedArray

    session = load_session(job.session_folder)
    jump = find_jump(session, job.jump_key)
    out = Path(job.out)
    jump_dir = out / "jumps"
    jump_dir.mkdir(parents=True, exist_ok=True)
    cache = StageCache(out / ".cache", force=job.force)
    log = StageLog(jump.key, job.quiet, cache=cache)
    p = session.processing
    spec = session.athletes[jump.athlete]

    input_warnings = log.run("inputs", check_jump_inputs, session, jump)
    for w in input_warnings:
        print(f"[{jump.key}] warning: {w}", file=sys.stderr, flush=True)
    keypoint_warnings: list[str] = []
    series = log.run("keypoints", stage_keypoints, session, jump, cache, keypoint_warnings)
    cameras, calib_report = log.run("calibration", stage_cameras, session, cache)
    from takeoff.pipeline.input_checks import check_video_sizes

    for w in log.run("video sizes", check_video_sizes, session, jump, cameras):
        print(f"[{jump.key}] warning: {w}", file=sys.stderr, flush=True)
        input_warnings.append(w)
    synced, sync_report = log.run("sync", stage_sync, session, jump, series, cameras)
    for w in sync_report.warnings:     # e.g. a camera whose keypoints end early (the 2D estimate's frames)
        print(f"[{jump.key}] warning: {w}", file=sys.stderr, flush=True)
        input_warnings.append(w)
    if not job.quiet:
        first = sync_report.quality.get("first_estimate_frames")
        print(f"[{jump.key}] sync: {qc.sync_text(sync_report.offsets, sync_report.reference, first)} "
              f"({sync_report.method})", file=sys.stderr, flush=True)
    # the synced keypoints, the cameras and the settings: what the check and the triangulation depend on
    views_key = (digest({c: s.data for c, s in synced.items()}), {c: vars(cam) for c, cam in cameras.items()},
                 p.min_confidence, p.max_reprojection_px)
    check = log.run("calibration check", lambda: cache.run(
        "calibration_check", views_key, lambda: stage_calibration_check(session, synced, cameras)))
    warnings = [check["message"]] if check and check["flagged"] else []
    for w in warnings:
        print(f"[{jump.key}] warning: {w}", file=sys.stderr, flush=True)
    warnings = input_warnings + keypoint_warnings + warnings   # these have been printed
    names = next(iter(synced.values())).names
    fps = session.cameras.fps
    tri = log.run("triangulation", lambda: cache.run(
        "triangulation", views_key, lambda: stage_triangulate(session, synced, cameras)))
    seen = np.isfinite(tri.points).all(axis=2).sum(axis=1) >= 4
    if not seen.any():
        raise StageError("triangulation", "no keypoint could be triangulated (check the calibration and that the "
                                          "cameras see the athlete)")
    # analyse the frames every camera covers after synchronisation (the ends of a shifted clip are empty)
    first, last = int(np.flatnonzero(seen)[0]), int(np.flatnonzero(seen)[-1]) + 1
    tri = trim_triangulation(tri, first, last)
    from takeoff.pipeline.world_frame import check_world_frame   # the body upright along +Y, travelling along +X
    warnings += log.run("world frame", check_world_frame, session, jump, tri)
    synced = {c: replace(s, data=s.data[first:last]) for c, s in synced.items()}
    n = last - first
    t = (first + np.arange(n)) / fps

    from takeoff.kinematics import derivatives, fill_gaps, optimal_cutoff, point_weights
    from takeoff.kinematics.filtering import push_and_flight_derivatives

    gaps = log.run("gap filling", fill_gaps, tri.points, MAX_GAP_FRAMES, t, names)
    points = gaps.data
    from takeoff.pipeline.input_checks import check_observed_frames

    log.run("keypoint coverage", check_observed_frames, session, jump, points, synced, t, MAX_GAP_FRAMES)
    conf = np.nanmean(np.stack([s.data[:n, :, 2] for s in synced.values()]), axis=0)
    weights = point_weights(tri.reprojection_error, conf)
    filled = ~np.isfinite(tri.points).all(axis=2) & np.isfinite(points).all(axis=2)
    weights[filled] = FILLED_POINT_WEIGHT
    from takeoff.dynamics import TableFrame

    h = session.hill
    table = TableFrame(inclination=h.table_inclination_rad, edge_x=0.0)
    given = None if jump.release_frame is None else jump.release_frame - first   # clip frames -> analysed frames
    if given is not None and not 0 <= given < n:
        raise StageError("sync", f"{session.file}: jump {jump.key}: release_frame = {jump.release_frame} lies "
                                 f"outside the frames every camera covers after synchronisation ({first} to "
                                 f"{last - 1}); give a frame in that range")

    def cutoff_for(q_per_frame):   # Winter's analysis on the per-frame IK (the smoothed IK would pick ~2x higher)
        if p.filter_cutoff_hz is not None:
            return p.filter_cutoff_hz
        try:
            return min(optimal_cutoff(q_per_frame, fps), 0.45 * fps / 2)
        except ValueError:
            return DEFAULT_CUTOFF_HZ

    def first_release(model, q_per_frame, cutoff):   # the release as the per-frame IK shows it
        return release_index(model, derivatives(q_per_frame, t, cutoff)[0], t, table, given)

    def release_kink(model, q_per_frame):
        return release_penalty_scale(n, first_release(model, q_per_frame, cutoff_for(q_per_frame)), fps)

    from takeoff.model.model import DEFAULT_MODEL_PATH   # its content is part of the fit's cache key

    fit = log.run("scaling + inverse kinematics", lambda: cache.run(
        "athlete_fit", ("fit_athlete-v6", file_digest(DEFAULT_MODEL_PATH), digest(points), digest(weights),
                        spec.height_m, spec.mass_kg, p.skeleton, given, RELEASE_KINK, p.filter_cutoff_hz),
        lambda: picklable_fit(athlete_fit(spec.height_m, spec.mass_kg, points, names, weights, fps, p.skeleton,
                                          release_kink))))
    fit = restore_fit(fit)
    from takeoff.model.scaling import with_equipment

    # the skis and boots move with the feet: in the inverse dynamics and the exported model, not in the IK's fit
    model, ik = with_equipment(fit.model, spec.equipment_kg), fit.ik
    from takeoff.kinematics.uncertainty import coordinate_sd, median_sd

    # at the per-frame IK solution: what each frame's points determine, before the smoothing over the trial
    sd = log.run("coordinate uncertainty", coordinate_sd, model, fit.per_frame.q, points, names, weights,
                 p.skeleton, fit.noise_cov)
    sd_median = median_sd(sd, model)
    cutoff = cutoff_for(fit.per_frame.q)
    rel0 = first_release(model, fit.per_frame.q, cutoff)
    # the push low-passed on its own (one filter over the push and the flight would round off its end), the
    # flight's frames from the low-pass over the whole clip (a dozen frames filtered apart are all filter edge)
    q, qd, qdd = log.run("derivatives", push_and_flight_derivatives, ik.q, t, cutoff,
                         None if rel0 is None else rel0 + 1)

    import aero_db

    from takeoff.dynamics import detect_contact, estimate_grf
    from takeoff.pipeline.aero_stage import aerodynamic_loads, posture_angles_of

    density = h.air_density_kg_m3 or aero_db.air_density(altitude_m=h.altitude_m, temperature_c=h.temperature_c)
    db = aero_db.default_database()
    loads, angles, com_pos, com_vel = log.run("aerodynamics", aerodynamic_loads, model, q, qd, db, spec.height_m,
                                              density, h.wind_m_s)
    if given is not None:
        contact = np.repeat((np.arange(n) <= given)[:, None], 2, axis=1)
    else:
        contact = on_the_table_until_release(detect_contact(model, q, t, table))
    rel = release_index(model, q, t, table, given)
    q, qd, qdd, com_info = log.run("CoM with flight physics", com_with_flight_physics, model, fit.per_frame.q, q, qd,
                                   qdd, t,
                                   contact, table, loads, cameras, com_pos, h.friction)
    loads, angles, com_pos, com_vel = aerodynamic_loads(model, q, qd, db, spec.height_m, density, h.wind_m_s)
    # the posture the outputs report (figures, CSV, log): the smoothed IK's, without the low-pass the dynamics need
    # (at 4-6 Hz it reads a take-off's peak knee extension velocity 13-25 % slow); the aerodynamic loads keep the
    # posture of the kinematics the inverse dynamics runs on
    reported_angles = posture_angles_of(model, ik.q, np.asarray(h.wind_m_s, dtype=float)[None, :] - com_vel)
    est = log.run("GRF + inverse dynamics", estimate_grf, model, q, qd, qdd, t, "iterative", table, h.friction,
                  contact, list(loads.parts.values()))
    from takeoff.dynamics.angular_momentum import centroidal_angular_momentum

    # the athlete's own body (as the take-off velocity): the skis' and boots' point masses left out, since the
    # skis' own pitch inertia is not modelled and the jumper turns them in the air apart from the body
    # with one low-pass across the release: the angular momentum is continuous there (the GRF's moment stops; the
    # accelerations jump, the velocities do not), and the flight's few frames filtered apart start with the
    # filter's edge (take-off figure over 18 synthetic jumps: RMS error 0.49 -> 0.32 kg·m²/s)
    q_h, qd_h, _ = derivatives(ik.q, t, cutoff)
    spin = log.run("angular momentum", centroidal_angular_momentum, fit.model, q_h, qd_h)
    so = None
    if model.muscles is not None:
        so = log.run("static optimisation", lambda: cache.run(
            "so", ("so-v2 (the model's De Groote curve widths, torque-driven arms)", digest(q), digest(qd),
                   digest(est.id_result.generalized_forces.values), model.name, SO_SETTINGS,
                   digest(model.muscles.optimal_fiber_length, model.muscles.tendon_slack_length,
                          model.muscles.max_isometric_force)),
            lambda: _so(model, q, qd, est.id_result.generalized_forces, t)))

    from takeoff.kinematics.motion import rotational_mask
    from takeoff.model import body_poses
    from takeoff.model.model import lumbar_flexion_gain

    rot = rotational_mask(model)
    data = model.create_data()
    poses = np.array([body_poses(model, qk, data) for qk in q])
    idr = est.id_result
    resid = NamedArray(("force_x", "force_y", "force_z", "moment_x", "moment_y", "moment_z"),
                       np.hstack([idr.pelvis_residual_force, idr.pelvis_residual_moment]), ("N",) * 3 + ("N·m",) * 3)
    contact_frames = est.contact.any(axis=1)
    saturated = qc.saturated_muscles(so.activations if so is not None else None)
    found = [w for w in (qc.gaps_warning(gaps), qc.calibration_fit_warning(calib_report),
                         qc.calibration_warning(calib_report),
                         qc.aero_outside_warning(loads, contact_frames, aero_db.ANGLE_NAMES),
                         qc.saturation_warning(saturated, n),
                         qc.off_force_length_warning(so.off_force_length() if so is not None else {}, n),
                         qc.undetermined_warning(sd_median),
                         qc.sync_warning(sync_report.offsets, sync_report.quality.get("first_estimate_frames"),
                                         SYNC_SEARCH_MAX_FRAMES),
                         qc.fit_warning(float(np.nanmean(ik.rmse))),
                         qc.release_warning(rel, n, fps),
                         qc.before_table_warning(np.column_stack([est.grf[s].point[:, 0] for s in ("right", "left")]),
                                                 est.contact, h.table_length_m, fps)) if w]
    for w in found:
        print(f"[{jump.key}] warning: {w}", file=sys.stderr, flush=True)
    warnings += found
    quality = {
        "reprojection_mean_px": float(np.nanmean(tri.reprojection_error)),
        "marker_rmse_mean_m": float(np.nanmean(ik.rmse)),
        **qc.residual_figures(idr.pelvis_residual_force, idr.pelvis_residual_moment, contact_frames, rel),
        "max_reserve_Nm": max_reserve(so) if so is not None else float("nan"),
        "torque_driven_coordinates": list(so.settings.get("torque_actuated", [])) if so is not None else [],
        "off_force_length_muscles": so.off_force_length() if so is not None else {},
        "so_infeasible_frames": int(len(so.infeasible_frames)) if so is not None else 0,
        "saturated_muscles": saturated,
        "points_filled": int(sum(g.length for g in gaps.filled)),   # keypoint-frames filled in gaps
        "gaps_left": len(gaps.unfilled),
        "filter_cutoff_hz": float(cutoff),
        # per coordinate, the median over the frames of the SD its frame's points allow (deg; mm for translations)
        "coordinate_sd_median": sd_median,
        "sync_offsets_frames": {k: float(v) for k, v in sync_report.offsets.items()},
        # the athlete's own CoM velocity at release (without the skis and boots the model carries), m/s
        "body_com_velocity_at_release_m_s": body_release_velocity(fit.model, q, qd, rel, spec.equipment_kg,
                                                                  com_vel),
        "sync_method": sync_report.method,
        # the 2D method's offsets before the 3D refinement (absent when the offsets are fixed by hand)
        "sync_first_estimate_frames": dict(sync_report.quality.get("first_estimate_frames") or {}),
        "grf_iterations": int(est.iterations),
        "com_fit_dof": float(com_info.fit.dof),
        "com_shift_rms_m": float(com_info.shift_rms_m),
        "aero_frames_outside_database": int(np.sum(loads.outside)) if hasattr(loads, "outside") else 0,
        "calibration": calib_report,
        "calibration_check": check,
        "warnings": warnings,
        "triangulation": tri.summary,
        "status": "ok",
    }
    from takeoff.recording_time import recording_start

    recorded_at, recorded_source = recording_start(jump.recorded_at, jump.videos, sync_report.reference)
    result = JumpResult(
        session=session.name, athlete=Athlete(spec.id, spec.name, spec.height_m, spec.mass_kg, spec.equipment_kg),
        jump=jump.jump,
        time=t, fps=fps, release_index=rel,
        cameras=[CameraView(c, cam.K, cam.dist, cam.R, cam.t, tuple(cam.image_size),
                            str(Path(jump.videos[c]).resolve()) if c in jump.videos else None,
                            float(sync_report.offsets.get(c, 0.0))) for c, cam in cameras.items()],
        keypoint_names=tuple(names), keypoints_2d={c: s.data[:n] for c, s in synced.items()}, points_3d=points,
        reprojection_error=tri.reprojection_error,
        coordinates=NamedArray(model.coordinate_names, q, tuple("rad" if r else "m" for r in rot)),
        marker_error=ik.rmse, body_names=tuple(model.body_names), body_poses=poses,
        posture_angles=NamedArray(aero_db.ANGLE_NAMES,
                                  np.column_stack([reported_angles[k] for k in aero_db.ANGLE_NAMES]), "rad"),
        speed=np.linalg.norm(np.asarray(h.wind_m_s)[None, :] - com_vel, axis=1), com_position=com_pos,
        com_velocity=com_vel, grf=est.grf, aero=loads.parts, joint_moments=idr.joint_moments,
        generalized_forces=idr.generalized_forces, residuals=resid,
        activations=so.activations if so is not None else None, muscle_forces=so.forces if so is not None else None,
        reserves=so.reserves if so is not None else None,
        actuators=so.actuators if so is not None and so.actuators is not None and so.actuators.names else None,
        torque_contributions=so.torque_contributions if so is not None else {}, quality=quality,
        angular_momentum=spin.momentum, rotation_rate=spin.rate,
        settings={"skeleton": p.skeleton, "sync": p.sync, "min_confidence": p.min_confidence,
                  "max_reprojection_px": p.max_reprojection_px, "filter_cutoff_hz": cutoff,
                  "table_inclination_deg": float(np.degrees(h.table_inclination_rad)), "friction": h.friction,
                  "air_density_kg_m3": float(density), "model": model.name,
                  "wind_m_s": [float(w) for w in h.wind_m_s], "table_length_m": float(h.table_length_m),
                  "lumbar_flexion_gain": lumbar_flexion_gain(model)},
        recorded_at=recorded_at, recorded_at_source=recorded_source)
    from takeoff.outputs.figures import takeoff_rotation

    spread = qc.rotation_spread_warning(takeoff_rotation(result))
    if spread:         # the result's warnings list is the quality's: the summary and run.log get it too
        print(f"[{jump.key}] warning: {spread}", file=sys.stderr, flush=True)
        warnings.append(spread)

    def progress(what: str, end: str = " ...") -> None:   # the outputs take seconds (the MCAP's video frames)
        if not job.quiet:
            print(f"[{jump.key}] outputs: {what}{end}", file=sys.stderr, flush=True)

    log.run("outputs", write_jump_outputs, result, model, jump_dir / jump.key, ik, job.images, progress)
    from takeoff.outputs.report_csv import jump_summary

    row = jump_summary(result)
    row["stage_seconds"] = dict(log.times)
    row["warning_list"] = list(result.quality.get("warnings") or [])   # for run.log (not a summary column)
    row["result"] = str(jump_dir / f"{jump.key}.result.npz")
    return row


# the files write_jump_outputs writes, as suffixes of the jump's stem (jumps/<athlete>_<jump>)
JUMP_OUTPUT_SUFFIXES = (".result.npz", ".csv", ".trc", "_ik.mot", "_id.sto", "_generalized_forces.sto", "_grf.mot",
                        "_so_activations.sto",
                        "_model.json", "_model.osim", ".mcap", "_external_loads.mot", "_external_loads.xml")


def jump_output_files(jump_dir: Path, key: str) -> list[Path]:
    """The output files of jump ``key`` that exist in ``jump_dir``."""
    return [p for p in (jump_dir / f"{key}{s}" for s in JUMP_OUTPUT_SUFFIXES) if p.exists()]


def write_jump_outputs(result, model, stem: Path, ik, images: bool, progress=None) -> None:
    """The jump's files (``_write_jump_files``), written into a staging folder beside them and then moved into
    place together, replacing an earlier run's: a run stopped while writing (Ctrl-C, a full disk) leaves the
    earlier set whole, never half new and half old. An earlier file this run does not write (the activations of a
    model now without muscles) is removed; one it writes again byte for byte is left as it was."""
    import shutil
    import tempfile

    from takeoff.fileio import same_bytes

    stem.parent.mkdir(parents=True, exist_ok=True)
    staging = Path(tempfile.mkdtemp(prefix=f".{stem.name}.", suffix=".tmp", dir=stem.parent))
    try:
        _write_jump_files(result, model, staging / stem.name, ik, images, progress or (lambda what, end="": None))
        written = {p.name for p in staging.iterdir()}
        for old in jump_output_files(stem.parent, stem.name):
            if old.name not in written:
                old.unlink()
        for name in sorted(written):       # an unchanged file keeps its modification time (fileio.atomic_path)
            if not same_bytes(staging / name, stem.parent / name):
                os.replace(staging / name, stem.parent / name)
    finally:
        shutil.rmtree(staging, ignore_errors=True)


def _write_jump_files(result, model, stem: Path, ik, images: bool, progress) -> None:
    """The jump's files: result .npz, MCAP log, tidy CSV, each stage in OpenSim formats (.trc, _ik.mot,
    _id.sto: joint moments, _generalized_forces.sto: what SO balances, _grf.mot, _so_activations.sto,
    _external_loads.mot + .xml: every load the ID applied, as OpenSim's ExternalLoads) and the athlete's scaled
    model (_model.json, with which ``takeoff id`` and ``takeoff so`` read those files; _model.osim, its skeleton
    for OpenSim, in which the .trc's keypoints are markers and the _ik.mot sets every coordinate)."""
    from takeoff.dynamics import write_grf_mot
    from takeoff.kinematics import write_model_motion
    from takeoff.model.model import save_model
    from takeoff.model.osim_export import export_osim, osim_only_coordinates
    from takeoff.opensim_files import JOINT_MOMENTS_TITLE, write_storage, write_trc
    from takeoff.outputs import save_result
    from takeoff.outputs.mcap_log import write_mcap
    from takeoff.outputs.report_csv import write_jump_csv

    progress("the result, the CSV and the OpenSim files")
    save_result(result, stem.with_name(stem.name + ".result.npz"))
    write_jump_csv(result, stem.with_suffix(".csv"))
    write_trc(stem.with_suffix(".trc"), result.time, result.keypoint_names, result.points_3d)
    # the table frame is inclined: OpenSim's tools need this gravity (its default is (0, -9.80665, 0))
    from takeoff.dynamics import TableFrame

    gravity = TableFrame(inclination=np.radians(result.settings.get("table_inclination_deg", 0.0))).gravity
    frame = {"frame": "table (X along the table, Y normal up, Z right)",
             "gravity": " ".join(f"{g:.6g}" for g in gravity)}
    # with the .osim's own coupled coordinates too (the fitted knees' axis chains), so that OpenSim places every
    # body from the file alone
    write_model_motion(stem.with_name(stem.name + "_ik.mot"), result.time, result.coordinates.values, model,
                       extra_header=frame, extra_columns=osim_only_coordinates(model, result.coordinates.values))
    # the joint moments, as OpenSim's ID tool reports them for each coordinate at its own joint (the CSV's, the
    # MCAP's and the report's); and the generalised forces, what static optimisation balances (they differ for a
    # coordinate that drives coupled joints: the lumbar spine, the patellae): `takeoff so --id` on that file with
    # the pipeline's SO_SETTINGS and --filter-hz 0 gives its activations
    jm = result.joint_moments
    write_storage(stem.with_name(stem.name + "_id.sto"), result.time, jm.names, jm.values,
                  title=JOINT_MOMENTS_TITLE, extra_header=frame)   # `takeoff so --id` refuses it
    gf = result.generalized_forces if result.generalized_forces is not None else result.joint_moments
    write_storage(stem.with_name(stem.name + "_generalized_forces.sto"), result.time, gf.names, gf.values,
                  title="Inverse Dynamics Generalized Forces", extra_header=frame)
    write_grf_mot(stem.with_name(stem.name + "_grf.mot"), result.time, result.grf)
    # every load the ID applied (both feet + the aerodynamic parts) and the ExternalLoads XML that applies them in
    # OpenSim's tools (ID on _model.osim + _ik.mot replays the generalised forces)
    from takeoff.outputs.opensim_loads import write_external_loads

    write_external_loads(result, stem.with_name(stem.name + "_external_loads.mot"),
                         stem.with_name(stem.name + "_external_loads.xml"), model=model)
    if result.activations is not None:
        write_storage(stem.with_name(stem.name + "_so_activations.sto"), result.time, result.activations.names,
                      result.activations.values, title="Static Optimization")
    save_model(model, stem.with_name(stem.name + "_model.json"))
    export_osim(model, stem.with_name(stem.name + "_model.osim"), gravity=gravity,
                keypoint_skeleton=result.settings.get("skeleton"))
    progress("the MCAP log" + (" with the video frames" if images else ""))
    notes: list[str] = []
    write_mcap(result, stem.with_suffix(".mcap"), images=images, notes=notes)
    for note in notes:
        progress(f"note: {note}", "")
