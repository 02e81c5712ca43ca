"""A jump's quality figures beyond the per-stage errors, and the warnings they raise: what the report's cover,
the summary CSV and the run log tell a user before they trust a curve."""
from __future__ import annotations

import numpy as np

from takeoff.kinematics.uncertainty import SD_CAP_RAD

LOO_WARN_M = 0.05            # a control point reconstructed this far off when left out of the calibration
SATURATED_ACTIVATION = 0.99  # an activation at least this high counts as full
LISTED = 6                   # names listed in a warning before "and N more"


def _listed(items: list[str]) -> str:
    """The first ``LISTED`` items, comma-separated, then "and N more"."""
    more = f" and {len(items) - LISTED} more" if len(items) > LISTED else ""
    return ", ".join(items[:LISTED]) + more


def residual_figures(force: np.ndarray, moment: np.ndarray, contact: np.ndarray, release: int | None) -> dict:
    """Pelvis residual RMS (all three axes pooled, N and N·m) over the contact frames, and over the flight after
    release: the table contact is where the GRF estimate makes them small; in the flight nothing can, so there
    they measure how far the kinematics are from dynamically consistent. force, moment (n, 3); contact (n,) bool."""
    n = force.shape[0]
    flight = np.zeros(n, bool)
    if release is not None:
        flight[release + 1:] = True
    flight &= ~contact

    def rms(x, mask):
        return float(np.sqrt(np.nanmean(x[mask] ** 2))) if mask.any() else float("nan")

    on = contact if contact.any() else np.ones(n, bool)
    return {"residual_force_rms_N": rms(force, on), "residual_moment_rms_Nm": rms(moment, on),
            "residual_force_rms_flight_N": rms(force, flight), "residual_moment_rms_flight_Nm": rms(moment, flight)}


def aero_outside_warning(loads, contact: np.ndarray, angle_names: tuple[str, ...]) -> str | None:
    """A warning when the posture lies outside the aerodynamic database in any contact frame: which angles,
    by how much (deg), in how many frames. loads: ``aero_db.AeroLoads`` (``outside`` (n,), ``clamp`` (n, 7) rad)."""
    outside = np.asarray(loads.outside, bool) & contact
    if not outside.any():
        return None
    clamp = np.degrees(np.nan_to_num(np.abs(loads.clamp[outside])))
    worst = clamp.max(axis=0)
    angles = ", ".join(f"{name} by up to {w:.0f}°" for name, w in zip(angle_names, worst) if w > 0.5)
    return (f"aerodynamics: the posture lies outside the database in {int(outside.sum())} of {int(contact.sum())} "
            f"contact frames ({angles}); there the forces are those of the nearest posture in it")


def calibration_warning(report: dict) -> str | None:
    """A warning naming the control points that a DLT calibration reconstructs worse than ``LOO_WARN_M`` when
    each is left out: the calibration extrapolates there. report: camera -> its ``to_dict()``, or {} (imported)."""
    worst: dict[str, float] = {}
    for cam in (report or {}).values():
        for point, err in (cam.get("loo_3d_error_m") or {}).items():
            if err is not None and np.isfinite(err) and err > LOO_WARN_M:
                worst[point] = max(worst.get(point, 0.0), float(err))
    if not worst:
        return None
    ranked = sorted(worst.items(), key=lambda kv: -kv[1])
    listed = _listed([f"{p} {100 * e:.0f} cm" for p, e in ranked])
    return (f"calibration: control points reconstructed more than {100 * LOO_WARN_M:.0f} cm off when left out "
            f"({listed}): 3D points near them are less accurate; add control points around them")


SYNC_DISAGREE_FRAMES = 1.0   # the 3D refinement moved a camera's offset this far from the 2D method's


def sync_text(offsets: dict[str, float], reference: str, first: dict[str, float] | None = None) -> str:
    """The cameras' time offsets as one line: 'cam2 -0.38, cam3 +0.53 frames against cam1', and the cameras whose
    offset the 3D refinement moved more than ``SYNC_DISAGREE_FRAMES`` from the 2D method's (``first``): the 2D
    signal had locked onto the wrong motion, as cross-correlation does for a camera that sees little of it."""
    others = [f"{c} {o:+.2f}" for c, o in offsets.items() if c != reference]
    text = f"{', '.join(others) or 'no other camera'} frames against {reference}"
    moved = [f"{c} from {first[c]:+.2f}" for c, o in offsets.items()
             if first and c in first and abs(o - first[c]) > SYNC_DISAGREE_FRAMES]
    return text + (f" (the 3D fit moved {_listed(moved)})" if moved else "")


def sync_warning(offsets: dict[str, float], first: dict[str, float] | None, search_frames: float) -> str | None:
    """A warning for cameras whose offset the 3D refinement (``takeoff.sync.refine_offsets_by_reprojection``)
    left at the edge of its search, ``search_frames`` either side of the 2D method's estimate ``first``: the best
    offset may lie beyond. (An offset it moved far from the 2D estimate but not to the edge is its purpose: it
    recovers from a 2D signal locked onto the wrong motion; ``sync_text`` reports those.) offsets, first: camera
    -> frames; first None when not refined."""
    if not first:
        return None
    edge = [f"{c} {o:+.2f}" for c, o in offsets.items() if abs(o - first.get(c, o)) >= search_frames - 0.05]
    if not edge:
        return None
    return (f"sync: {_listed(edge)} frames at the edge of the 3D search ({search_frames:g} frames either side of "
            "the 2D estimate), so the true offset may lie beyond it; check the cameras' timing (set "
            "processing.sync = 'fixed' with the offsets if they are known)")


def saturated_muscles(activations) -> dict[str, int]:
    """Muscle -> number of frames at full activation (>= ``SATURATED_ACTIVATION``), for those that reach it."""
    if activations is None:
        return {}
    full = np.nan_to_num(activations.values) >= SATURATED_ACTIVATION
    return {n: int(k) for n, k in zip(activations.names, full.sum(axis=0)) if k > 0}


def saturation_warning(saturated: dict[str, int], n_frames: int) -> str | None:
    if not saturated:
        return None
    ranked = sorted(saturated.items(), key=lambda kv: -kv[1])
    listed = _listed([f"{n} {k}" for n, k in ranked])
    return (f"static optimisation: {len(ranked)} muscles reach full activation (frames of {n_frames}: {listed}); "
            "there the model's strength limits the solution, and their activations and torques are lower bounds")


UNDETERMINED_SD_DEG = 30.0   # a rotation whose frames' points allow a median SD above this is not measured


def undetermined_warning(sd_median: dict[str, dict[str, float]]) -> str | None:
    """A warning naming the rotations the keypoints hardly determine: median SD per frame above
    ``UNDETERMINED_SD_DEG`` (sd_median from ``takeoff.kinematics.uncertainty.median_sd``); those at the SD's cap
    (180°: no keypoint moves them in most frames) are named as not observed."""
    cap = np.degrees(SD_CAP_RAD) - 0.01
    rot = sd_median.get("deg", {})
    unseen = sorted(n for n, v in rot.items() if v >= cap)
    bad = sorted(((n, v) for n, v in rot.items() if UNDETERMINED_SD_DEG < v < cap), key=lambda kv: -kv[1])
    if not bad and not unseen:
        return None
    parts = []
    if bad:
        parts.append(f"hardly determine {len(bad)} coordinate(s) (median SD per frame: "
                     f"{_listed([f'{n} {v:.0f}°' for n, v in bad])})")
    if unseen:
        parts.append(f"do not observe {_listed(unseen)} (no keypoint moves them)")
    return (f"kinematics: the keypoints {' and '.join(parts)}; their curves come from the smoothing, the joint "
            "limits and the start pose, not from the data")


def gaps_warning(gaps) -> str | None:
    """A warning listing the keypoint gaps left NaN (longer than the fill limit, or at the clip's ends).
    gaps: ``GapFillResult``."""
    if not gaps.unfilled:
        return None
    names = sorted({str(g.name if g.name is not None else g.point) for g in gaps.unfilled})
    listed = _listed(names)
    return (f"keypoints: {len(gaps.unfilled)} gap(s) left unfilled, too long or at the clip's ends "
            f"({int(sum(g.length for g in gaps.unfilled))} keypoint-frames in all; {listed}): the model fit does "
            "without those points there")


def release_warning(release: int | None, n_frames: int, fps: float) -> str | None:
    """A warning when the clip shows no release from the table: a foot is on it in the last frame (or in none),
    so the summary leaves the take-off figures (speed, angle, angular momentum, angles at release) blank."""
    if release is not None and release < n_frames - 1:
        return None
    where = "in no frame" if release is None else "up to the clip's last frame"
    return (f"release: no take-off in the clip (the feet are on the table {where} of {n_frames}, "
            f"{n_frames / fps:.2f} s): the take-off figures (at and after release) are left blank; film on past the "
            "table edge or give release_frame in session.toml")


def before_table_warning(foot_x: np.ndarray, contact: np.ndarray, table_length_m: float, fps: float) -> str | None:
    """A warning when the feet are in contact before the table's start (x < -table_length_m; the table frame's
    origin is the edge): there a real hill's in-run curves, and the analysis, which models a plane, leaves out its
    centripetal force. foot_x (n, 2) m, the contact points' X; contact (n, 2) bool."""
    before = (np.nan_to_num(foot_x, nan=0.0) < -table_length_m) & contact
    frames = before.any(axis=1)
    if not frames.any():
        return None
    return (f"table: in {int(frames.sum())} contact frame(s) ({frames.sum() / fps:.2f} s) the feet are before the "
            f"table's start ({table_length_m:g} m from the edge, up to {-np.nanmin(foot_x[before]):.1f} m): the "
            "analysis takes the in-run there as the table's plane and leaves out the force of its curve; check "
            "table_length_m or start the clip on the table")


POOR_FIT_M = 0.06   # mean marker RMSE above this: the model cannot follow the 3D keypoints (typical 2.5-3.5 cm)


def fit_warning(marker_rmse_mean_m: float) -> str | None:
    """A warning when the model fits the 3D keypoints poorly on average: every later stage inherits it. The
    demo's and Pose2Sim's real 4-camera keypoints give 2.8-3.3 cm; a swapped calibration or keypoints stuck at a
    fixed pixel give 19-62 cm."""
    if not np.isfinite(marker_rmse_mean_m) or marker_rmse_mean_m <= POOR_FIT_M:
        return None
    return (f"kinematics: the model fits the 3D keypoints poorly (mean marker RMSE {100 * marker_rmse_mean_m:.0f} cm, "
            f"expected below {100 * POOR_FIT_M:.0f} cm): the joint angles, forces and activations are not to be "
            "trusted; check the calibration (camera names, swapped point files) and the keypoints (detections at "
            "a fixed pixel, another person)")


def off_force_length_warning(off: dict[str, int], n_frames: int) -> str | None:
    """Muscles activated while their fibre works off the active force-length curve (``SOResult.off_force_length``:
    muscle -> frames)."""
    if not off:
        return None
    ranked = sorted(off.items(), key=lambda kv: -kv[1])
    listed = _listed([f"{n} {k}" for n, k in ranked])
    return (f"static optimisation: {len(ranked)} muscle(s) work off their active force-length curve (f_L < 0.1 "
            f"while activated; frames of {n_frames}: {listed}): with the model's rigid tendon their fibres are too "
            "long (or short) to make force (the model's soleus lies at 2.0-2.2 optimal lengths with the ankle "
            "dorsiflexed, as OpenSim computes it), so their activations say little about effort; read their "
            "torque contributions, not their activations")


def calibration_fit_warning(report: dict) -> str | None:
    """A warning naming the cameras whose control points reproject worse than ``calibration.dlt.MAX_RMS_PX``
    (a point misnamed, two rows swapped). report: camera -> its ``to_dict()``, or {} (imported)."""
    from calibration.dlt import MAX_RMS_PX

    bad = {c: r for c, r in (report or {}).items() if (r.get("rms_px") or 0.0) > MAX_RMS_PX}
    if not bad:
        return None
    listed = _listed([f"{c} {r['rms_px']:.1f} px" for c, r in bad.items()])
    return (f"calibration: control points reproject poorly ({listed} RMS, expected about 1 px): a point is "
            "misnamed or two rows of a points file are swapped; the 3D points are not to be trusted")


SPREAD_WARN_KGM2_S = 5.0     # the take-off angular momentum's range over its flight frames: above this...
SPREAD_WARN_SHARE = 0.25     # ...and this share of its value, the flight does not pin it down


def rotation_spread_warning(spin: dict) -> str | None:
    """A warning when the angular momentum taken into the flight (``takeoff.outputs.figures.takeoff_rotation``)
    changes over its flight frames by more than 5 kg·m²/s and a quarter of its value: the air's moment cannot do
    that in 0.1 s, so the kinematics there (few frames, keypoints lost in the flight, the clip's end) are in doubt."""
    h, spread = spin.get("forward_kgm2_s"), spin.get("spread_kgm2_s")
    if h is None or spread is None or not np.isfinite(spread):
        return None
    if spread <= SPREAD_WARN_KGM2_S or spread <= SPREAD_WARN_SHARE * abs(h):
        return None
    return (f"angular momentum: over the {spin.get('frames')} flight frames it is taken from it varies by "
            f"{spread:.1f} kg·m²/s (median {h:.1f}), more than the air's moment can change it: the take-off's "
            "angular momentum and rotation rate are uncertain; film more of the flight, or check its keypoints")

