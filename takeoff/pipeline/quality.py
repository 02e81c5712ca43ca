"""A jump's quality figures beyond the per-stage errors, and the warnings they raise: what the report's cover,
the summary CSV and the run log tell a user before they trust a curve."""
from __future__ import annotations

import numpy as np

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


def sync_text(offsets: dict[str, float], reference: str) -> str:
    """The cameras' time offsets as one line: 'cam2 -0.38, cam3 +1.20 frames against cam1'."""
    others = [f"{c} {o:+.2f}" for c, o in offsets.items() if c != reference]
    return f"{', '.join(others) or 'no other camera'} frames against {reference}"


def sync_warning(offsets: dict[str, float], first: dict[str, float] | None, search_frames: float) -> str | None:
    """A warning for cameras whose offset the 3D refinement (``takeoff.sync.refine_offsets_by_reprojection``)
    moved more than ``SYNC_DISAGREE_FRAMES`` from the 2D method's estimate ``first`` (the two disagree: one of
    them locked onto the wrong motion), or left at the edge of its search, ``search_frames`` either side of it
    (the best offset may lie beyond). offsets, first: camera -> frames; first None when not refined."""
    if not first:
        return None
    edge, moved = [], []
    for cam, o in offsets.items():
        d = o - first.get(cam, o)
        if abs(d) >= search_frames - 0.05:
            edge.append(f"{cam} {o:+.2f}")
        elif abs(d) > SYNC_DISAGREE_FRAMES:
            moved.append(f"{cam} {first[cam]:+.2f} -> {o:+.2f}")
    parts = []
    if edge:
        parts.append(f"{_listed(edge)} frames at the edge of the 3D search ({search_frames:g} frames either side of "
                     "the 2D estimate), so the true offset may lie beyond it")
    if moved:
        parts.append(f"the 2D estimate and the 3D consistency disagree for {_listed(moved)} frames")
    if not parts:
        return None
    return (f"sync: {'; '.join(parts)}; check the cameras' timing (set processing.sync = 'fixed' with the offsets "
            "if they are known)")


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
    ``UNDETERMINED_SD_DEG`` (sd_median from ``takeoff.kinematics.uncertainty.median_sd``)."""
    bad = sorted(((n, v) for n, v in sd_median.get("deg", {}).items() if v > UNDETERMINED_SD_DEG),
                 key=lambda kv: -kv[1])
    if not bad:
        return None
    listed = _listed([f"{n} {v:.0f}°" for n, v in bad])
    return (f"kinematics: the keypoints hardly determine {len(bad)} coordinate(s) (median SD per frame: {listed}); "
            "their curves come from the smoothing, the joint limits and the start pose, not from the data")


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
