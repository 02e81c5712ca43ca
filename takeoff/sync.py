"""Time synchronisation of the cameras: per-camera frame offsets, and resampling onto a common time base.

Convention: ``offsets[cam]`` (frames, may be fractional) is how much later an instant appears in ``cam``'s
video than in the reference camera's: the reference's frame ``f`` shows what ``cam`` shows at frame
``f + offsets[cam]``. The reference camera has offset 0. :func:`apply_offsets` resamples every camera onto
the reference's frames: ``synced[cam][f] = original[cam][f + offsets[cam]]`` (linear interpolation between
frames; NaN outside the recording).

Methods (``synchronise(series, method=...)``):

- ``"event"``: the frame in which the heels leave the table edge, as the ski-jump study did. Found from the
  keypoints and the image line of the table edge (``table_edge_in_image`` projects the edge with the
  calibration), or given by hand (``events={cam: frame}``). The release is the first frame in which both
  heels (the one still behind the edge) have crossed the edge line in the direction of travel and stay
  beyond it; sub-frame by linear interpolation of the signed distance. The edge line is the image of the
  table surface's edge: a heel keypoint a few cm above the surface is seen slightly shifted (parallax), the
  same bias in every camera only if they view the edge alike; hand-given events avoid it.
- ``"xcorr"``: cross-correlation of keypoint vertical image speeds (low-pass filtered, zero-lag Butterworth)
  with the reference camera's: either Pose2Sim's curve (sum over keypoints of |speed|) or, by default, the
  median over keypoints of per-keypoint correlations (robust to flipped/mislabelled points); the lag with
  the highest correlation, refined to sub-frame by a parabola through the peak. With 3+ cameras every pair
  is correlated and the offsets are fitted to all well-correlated pairs at once (weighted least squares), so
  the result does not depend on the choice of reference.
- ``"fixed"``: offsets given (e.g. by the session file): ``offsets={cam: frames}``.

With a calibration, :func:`refine_offsets_by_reprojection` refines any of them to sub-frame precision by the 3D
consistency of the triangulation (the pipeline does this unless the offsets are fixed).
"""
from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Any, Mapping

import numpy as np

from takeoff.errors import InputError
from takeoff.keypoints import KeypointSeries

HEELS = ("left_heel", "right_heel")
COVERAGE_SLACK_FRAMES = 3   # xcorr: a camera whose keypoints cover more frames fewer than the best one's: a warning
MIN_COVERED_FRAMES = 8      # xcorr: fewer frames with keypoints than this in a camera is an error
METHODS = ("event", "xcorr", "fixed")
# what to do when event sync cannot find the release, by where the sync was asked for: `takeoff process`
# (session.toml) or `takeoff sync` (its options); ``event_offsets(advice=...)`` picks one
NO_EVENT_ADVICE = {
    "session": "in session.toml set [processing] sync = \"xcorr\" (cross-correlation of the keypoints' motion, "
               "refined in 3D: needs no release) or sync = \"fixed\" with offsets = { CAM = FRAMES, ... } "
               "(e.g. from takeoff sync --event CAM=FRAME ...); a [[jumps.list]] release_frame sets the release for "
               "the dynamics only, not the sync",
    "cli": "use --method xcorr (needs no release), or give every camera's release frame by hand: --event CAM=FRAME "
           "(repeat per camera)",
}


@dataclass
class SyncResult:
    """Offsets (frames) per camera, the reference camera, the method and its quality figures:
    ``quality[cam]`` = peak correlation (xcorr) or the release frame found in that camera (event);
    ``warnings``: what the user should know about the estimate (e.g. a camera whose keypoints cover fewer frames)."""

    offsets: dict[str, float]
    reference: str
    method: str
    quality: dict[str, Any] = field(default_factory=dict)
    warnings: list[str] = field(default_factory=list)


def _check_fps(series: Mapping[str, KeypointSeries], tolerance: float = 1e-3) -> None:
    """InputError for fewer than 2 cameras, a frame rate <= 0 or cameras at different frame rates."""
    if len(series) == 1:
        cam, s = next(iter(series.items()))
        raise InputError(f"only one camera ({cam}): nothing to synchronise (needs at least 2 cameras)", s.source)
    rates = {cam: s.fps for cam, s in series.items() if s.fps is not None}
    bad = {cam: r for cam, r in rates.items() if not r > 0}
    if bad:
        listing = (f"{next(iter(bad.values())):g}" if len(set(bad.values())) == 1 and len(bad) == len(series)
                   else ", ".join(f"{c}: {r:g}" for c, r in bad.items()))
        raise InputError(f"the frame rate (--fps) must be > 0, found {listing} fps")
    if rates:
        ref = next(iter(rates.values()))
        if any(abs(r - ref) > tolerance * ref for r in rates.values()):
            listing = ", ".join(f"{c}: {r:g} fps" for c, r in rates.items())
            raise InputError(f"cameras have different frame rates ({listing}); cannot synchronise by frames")


def _folder(series: Mapping[str, KeypointSeries]):
    """The folder holding every camera's keypoints (None when they lie in different folders or are unknown)."""
    parents = {s.source.parent for s in series.values() if s.source is not None}
    return parents.pop() if len(parents) == 1 else None


def _reference(series: Mapping[str, KeypointSeries], reference: str | None) -> str:
    if not series:
        raise InputError("no camera to synchronise")
    if reference is None:
        return next(iter(series))
    if reference not in series:
        raise InputError(f"reference camera {reference!r} not among the cameras {list(series)}")
    return reference


# ---------------------------------------------------------------------------------------- cross-correlation
def _fill_nan(y: np.ndarray) -> np.ndarray:
    """Linear interpolation over NaN (constant at the ends); all-NaN -> zeros."""
    y = np.asarray(y, dtype=float).copy()
    ok = np.isfinite(y)
    if not ok.any():
        return np.zeros_like(y)
    idx = np.arange(len(y))
    y[~ok] = np.interp(idx[~ok], idx[ok], y[ok])
    return y


def _lowpass_observed(y: np.ndarray, fps: float | None, cutoff_hz: float, order: int) -> np.ndarray:
    """(n_frames,) y after a zero-lag Butterworth low-pass over the span from its first to its last finite
    sample only (gaps inside bridged linearly for the filter); NaN outside that span. A track that ends (or
    starts) early thus gives the same values as the shorter clip would: no constant is extrapolated into the
    frames the camera did not see, and the filter's edge handling acts at the real end of the data."""
    ok = np.isfinite(y)
    out = np.full(len(y), np.nan)
    if not ok.any():
        return out
    f0, f1 = int(np.argmax(ok)), len(y) - int(np.argmax(ok[::-1]))
    yj = _fill_nan(y[f0:f1])
    if fps and cutoff_hz < 0.5 * fps and len(yj) > 3 * (order + 1):
        from scipy.signal import butter, filtfilt

        b, a = butter(max(1, order // 2), cutoff_hz / (0.5 * fps))  # filtfilt doubles the order
        yj = filtfilt(b, a, yj, padlen=min(3 * max(len(a), len(b)), len(yj) - 1))
    out[f0:f1] = yj
    return out


def speed_signal(series: KeypointSeries, keypoints: list[str] | None = None, min_confidence: float = 0.4,
                 cutoff_hz: float = 6.0, fps: float | None = None, order: int = 4) -> np.ndarray:
    """(n_frames,) sum over keypoints of |vertical image speed| (px/frame), after a zero-lag Butterworth
    low-pass of each keypoint's y (``cutoff_hz``; skipped when the frame rate is unknown or too low). Each
    keypoint counts between its first and last confident frame (gaps inside bridged); NaN in frames that no
    keypoint covers (a track that ends early is missing there, not still)."""
    names = list(series.names) if keypoints is None else list(keypoints)
    missing = [n for n in names if n not in series.names]
    if missing:
        raise InputError(f"camera {series.camera}: keypoints {missing} not in its skeleton", series.source)
    idx = [series.names.index(n) for n in names]
    y = series.data[:, idx, 1].copy()
    y[~(series.data[:, idx, 2] >= min_confidence)] = np.nan
    fps = fps or series.fps
    total = np.zeros(series.n_frames)
    covered = np.zeros(series.n_frames, dtype=bool)
    for j in range(y.shape[1]):
        if np.isfinite(y[:, j]).sum() < max(4, series.n_frames // 4):
            continue
        v = np.abs(_gradient(_lowpass_observed(y[:, j], fps, cutoff_hz, order)))
        covered |= np.isfinite(v)
        total += np.where(np.isfinite(v), v, 0.0)
    total[~covered] = np.nan
    return total


def _gradient(y: np.ndarray) -> np.ndarray:
    """np.gradient over the finite span of y (NaN outside it; one-sample spans give NaN)."""
    out = np.full(len(y), np.nan)
    ok = np.flatnonzero(np.isfinite(y))
    if len(ok) >= 2:
        out[ok[0]:ok[-1] + 1] = np.gradient(y[ok[0]:ok[-1] + 1])
    return out


def vertical_velocities(series: KeypointSeries, keypoints: list[str] | None = None, min_confidence: float = 0.4,
                        cutoff_hz: float = 6.0, fps: float | None = None, order: int = 4) -> np.ndarray:
    """(n_frames, n_keypoints) signed vertical image speed (px/frame) of each keypoint after a zero-lag
    Butterworth low-pass of its y (over its observed span only); NaN where the point was missing (gaps are
    bridged only for filtering)."""
    names = list(series.names) if keypoints is None else list(keypoints)
    idx = [series.names.index(n) for n in names]
    y = series.data[:, idx, 1].copy()
    y[~(series.data[:, idx, 2] >= min_confidence)] = np.nan
    fps = fps or series.fps
    out = np.full(y.shape, np.nan)
    for j in range(y.shape[1]):
        ok = np.isfinite(y[:, j])
        if ok.sum() < max(4, series.n_frames // 4):
            continue
        v = _gradient(_lowpass_observed(y[:, j], fps, cutoff_hz, order))
        v[~ok] = np.nan
        out[:, j] = v
    return out


def _overlaps(ref: np.ndarray, other: np.ndarray, lags: np.ndarray, min_overlap: int):
    """(i, ref[f], other[f + lag]) over the frames both cover, for every lag with at least ``min_overlap``."""
    n_ref, n_oth = len(ref), len(other)
    for i, lag in enumerate(lags):
        f0, f1 = max(0, -lag), min(n_ref, n_oth - lag)
        if f1 - f0 >= min_overlap:
            yield i, ref[f0:f1], other[f0 + lag:f1 + lag]


def _median_pearson_at_lags(ref: np.ndarray, other: np.ndarray, lags: np.ndarray, min_overlap: int) -> np.ndarray:
    """r[lag] = median over keypoints of the Pearson correlation of ref[f, k] and other[f + lag, k], each over
    the frames where both are present. ref, other: (n_frames, n_keypoints)."""
    r = np.full(len(lags), np.nan)
    for i, a, b in _overlaps(ref, other, lags, min_overlap):
        m = np.isfinite(a) & np.isfinite(b)
        n = m.sum(axis=0)
        a0, b0 = np.where(m, a, 0.0), np.where(m, b, 0.0)
        with np.errstate(invalid="ignore", divide="ignore"):
            ma, mb = a0.sum(0) / n, b0.sum(0) / n
            da, db = np.where(m, a0 - ma, 0.0), np.where(m, b0 - mb, 0.0)
            rk = (da * db).sum(0) / np.sqrt((da * da).sum(0) * (db * db).sum(0))
        rk = rk[(n >= min_overlap) & np.isfinite(rk)]
        if rk.size:
            r[i] = float(np.median(rk))
    return r


def _pearson_at_lags(ref: np.ndarray, other: np.ndarray, lags: np.ndarray, min_overlap: int) -> np.ndarray:
    """r[lag] = Pearson correlation of ref[f] and other[f + lag] over the frames both have (finite), NaN where
    fewer than ``min_overlap``. ref, other: (n_frames,)."""
    r = np.full(len(lags), np.nan)
    for i, a, b in _overlaps(ref, other, lags, min_overlap):
        m = np.isfinite(a) & np.isfinite(b)    # only the frames both cameras observed
        if m.sum() < min_overlap or a[m].std() == 0 or b[m].std() == 0:
            continue
        r[i] = np.corrcoef(a[m], b[m])[0, 1]
    return r


def _covered_frames(signal: np.ndarray) -> np.ndarray:
    """(n_frames,) bool: the frames a camera's xcorr signal covers. signal: (n_frames,) or (n_frames, n_keypoints);
    a frame counts when at least half of the keypoints that have any motion signal have it there."""
    ok = np.isfinite(signal)
    if ok.ndim == 1:
        return ok
    used = ok.any(axis=0)
    if not used.any():
        return np.zeros(len(signal), dtype=bool)
    return ok[:, used].sum(axis=1) >= 0.5 * used.sum()


def _coverage_text(covered: np.ndarray) -> str:
    """'frames 0-88, 89 of 100' for a camera's covered frames (bool (n_frames,))."""
    idx = np.flatnonzero(covered)
    if not idx.size:
        return f"no frame of {len(covered)}"
    return f"frames {idx[0]}-{idx[-1]}, {idx.size} of {len(covered)}"


def coverage_warnings(covered: Mapping[str, np.ndarray], slack: int = COVERAGE_SLACK_FRAMES) -> list[str]:
    """One warning per camera whose keypoints cover more than ``slack`` frames fewer than the best-covered
    camera's (a track that ends or starts early, or a long gap): its offset rests on fewer frames of motion.
    covered: camera -> (n_frames,) bool (:func:`_covered_frames`)."""
    counts = {c: int(v.sum()) for c, v in covered.items()}
    best = max(counts, key=counts.get)
    out = []
    for cam, n in counts.items():
        if counts[best] - n > slack and covered[cam].all():     # tracked throughout: its clip is the shorter
            out.append(f"sync: {cam}'s clip has {n} frames, {counts[best] - n} fewer than {best}'s keypoints cover "
                       f"({_coverage_text(covered[best])}): its offset rests on those frames alone and is less "
                       "certain (or give the offsets by hand: method fixed)")
        elif counts[best] - n > slack:
            out.append(f"sync: {cam}'s keypoints cover only {_coverage_text(covered[cam])}, "
                       f"{counts[best] - n} fewer than {best}'s ({_coverage_text(covered[best])}): its offset rests "
                       "on those frames alone and is less certain; check that its keypoints are complete (or give "
                       "the offsets by hand: method fixed)")
    return out


def xcorr_offsets(series: Mapping[str, KeypointSeries], reference: str | None = None, max_lag: int | None = None,
                  keypoints: list[str] | None = None, min_confidence: float = 0.4, cutoff_hz: float = 6.0,
                  fps: float | None = None, signal: str = "robust", combine: str = "pairs",
                  min_pair_correlation: float = 0.5) -> SyncResult:
    """Offsets by cross-correlating keypoint vertical speeds with the reference camera's.

    ``signal="pose2sim"``: Pose2Sim's curve, the sum over keypoints of |vertical speed|, one Pearson
    correlation per lag. ``signal="robust"`` (default): one Pearson correlation per keypoint of its signed
    vertical speed (over the frames where both cameras have it), and the median over keypoints per lag, so a
    few mislabelled or flipped points (left/right swaps) cannot move the peak. ``max_lag`` frames (default:
    a third of the shortest clip). Sub-frame: parabola through the peak and its two neighbours.

    ``combine="pairs"`` (default, 3+ cameras): every camera pair is correlated; the largest group of cameras
    linked by pairs whose peak correlation is at least ``min_pair_correlation`` is fitted by weighted least
    squares (weight = correlation squared), so each offset rests on every good view rather than on the
    reference alone; any other camera is attached through its best-correlated pair.
    ``combine="reference"``: direct estimates only (as Pose2Sim). ``quality[cam]``: the peak correlation with the
    reference camera. Every correlation uses only the frames both cameras observed (a track that ends early is
    the same as a shorter clip); a camera whose keypoints cover more than ``COVERAGE_SLACK_FRAMES`` frames fewer
    than another's gets a warning in ``warnings`` (its covered frames), one with fewer than ``MIN_COVERED_FRAMES``
    an InputError."""
    _check_fps(series)
    ref = _reference(series, reference)
    if signal not in ("robust", "pose2sim"):
        raise InputError(f"unknown xcorr signal {signal!r}; expected robust or pose2sim")
    if combine not in ("pairs", "reference"):
        raise InputError(f"unknown xcorr combination {combine!r}; expected pairs or reference")
    if keypoints is None:   # keypoints every camera has
        keypoints = [n for n in series[ref].names if all(n in s.names for s in series.values())]
    for cam, s in series.items():
        missing = [n for n in keypoints if n not in s.names]
        if missing:
            raise InputError(f"camera {cam}: keypoints {missing} not in its skeleton", s.source)
    if signal == "pose2sim":
        signals = {cam: speed_signal(s, keypoints, min_confidence, cutoff_hz, fps) for cam, s in series.items()}
    else:
        signals = {cam: vertical_velocities(s, keypoints, min_confidence, cutoff_hz, fps)
                   for cam, s in series.items()}
    covered = {cam: _covered_frames(v) for cam, v in signals.items()}
    for cam, c in covered.items():
        if c.sum() < MIN_COVERED_FRAMES:
            raise InputError(f"camera {cam}: its keypoints cover {_coverage_text(c)} with enough confident points "
                             f"to follow their motion; cross-correlation needs at least {MIN_COVERED_FRAMES} (check "
                             "its keypoints, or give the offsets with --method fixed)", series[cam].source)
    n_min = min(len(v) for v in signals.values())
    max_lag = int(max_lag if max_lag is not None else max(1, n_min // 3))
    lags = np.arange(-max_lag, max_lag + 1)
    corr = _pearson_at_lags if signal == "pose2sim" else _median_pearson_at_lags
    # the overlap every lag needs: a third of the frames the least-covered camera has (a track that ends early
    # must not lower the bar below what a shorter clip would have, nor raise it beyond what it can give)
    min_overlap = max(MIN_COVERED_FRAMES, min(n_min, min(int(c.sum()) for c in covered.values())) // 3)

    def pair(a: str, b: str) -> tuple[float, float]:
        r = corr(signals[a], signals[b], lags, min_overlap=min_overlap)
        if not np.isfinite(r).any():
            raise InputError(f"camera {b}: no usable keypoint motion to cross-correlate with {a} (too few confident "
                             f"points, no movement, or too little overlap: {b} covers {_coverage_text(covered[b])}, "
                             f"{a} {_coverage_text(covered[a])}; each lag needs {min_overlap} frames both "
                             "observed)", series[b].source)
        i = int(np.nanargmax(r))
        frac = 0.0
        if 0 < i < len(r) - 1 and np.isfinite(r[i - 1]) and np.isfinite(r[i + 1]):
            denom = r[i - 1] - 2 * r[i] + r[i + 1]
            if denom < 0:
                frac = float(np.clip(0.5 * (r[i - 1] - r[i + 1]) / denom, -0.5, 0.5))
        return float(lags[i] + frac), float(r[i])

    cams = list(series)
    direct = {cam: (0.0, 1.0) if cam == ref else pair(ref, cam) for cam in cams}
    offsets = {cam: direct[cam][0] for cam in cams}
    quality = {cam: direct[cam][1] for cam in cams}
    if combine == "pairs" and len(cams) > 2:
        edges = {(ref, c): direct[c] for c in cams if c != ref}
        others = [c for c in cams if c != ref]
        for i, a in enumerate(others):
            for b in others[i + 1:]:
                edges[(a, b)] = pair(a, b)
        offsets = _combine_pairs(cams, ref, edges, offsets, min_pair_correlation)
    return SyncResult(offsets, ref, "xcorr", quality, coverage_warnings(covered))


def _combine_pairs(cams: list[str], ref: str, edges: dict, star: dict[str, float], min_q: float) -> dict[str, float]:
    """Offsets from all camera pairs (``edges[(a, b)] = (o_b - o_a, peak correlation)``).

    The cameras linked by pairs with correlation >= ``min_q`` into the largest group are fitted together by
    weighted least squares (weight = correlation squared); every other camera is attached through its best
    pair to a camera already placed; finally all are expressed relative to ``ref``."""
    good = {k: v for k, v in edges.items() if v[1] >= min_q}
    groups: list[set[str]] = []
    for c in cams:
        group, grew = {c}, True
        while grew:
            grew = False
            for a, b in good:
                if (a in group) != (b in group):
                    group |= {a, b}
                    grew = True
        if group not in groups:
            groups.append(group)
    strength = lambda g: sum(q for (a, b), (_, q) in good.items() if a in g and b in g)  # noqa: E731
    group = max(groups, key=lambda g: (len(g), strength(g)))
    if len(group) < 2:
        return dict(star)
    comp = [c for c in cams if c in group]
    idx = {c: i for i, c in enumerate(comp)}
    rows, rhs = [], []
    for (a, b), (d, q) in good.items():
        if a in idx and b in idx:
            row = np.zeros(len(comp))
            row[idx[b]], row[idx[a]] = q, -q
            rows.append(row)
            rhs.append(q * d)
    row = np.zeros(len(comp))
    row[0] = 1e3
    rows.append(row)
    rhs.append(0.0)
    sol = np.linalg.lstsq(np.array(rows), np.array(rhs), rcond=None)[0]
    placed = {c: float(sol[idx[c]]) for c in comp}
    while len(placed) < len(cams):
        best = None
        for (a, b), (d, q) in edges.items():
            if (a in placed) != (b in placed) and (best is None or q > best[2]):
                best = (a, b, q, d)
        a, b, _, d = best[0], best[1], best[2], best[3]
        if a in placed:
            placed[b] = placed[a] + d
        else:
            placed[a] = placed[b] - d
    base = placed[ref]
    return {c: placed[c] - base for c in cams}


# -------------------------------------------------------------------------------------------------- events
def table_edge_in_image(camera, half_width: float = 1.0, step_forward: float = 0.5):
    """Image position of the table edge for one calibrated camera (``calibration.Camera``; world = table
    frame, edge along Z through the origin). Returns (edge_a, edge_b, travel): two pixel points on the edge
    line and the unit image direction of travel (+X)."""
    pts = np.array([[0.0, 0.0, -half_width], [0.0, 0.0, half_width], [0.0, 0.0, 0.0], [step_forward, 0.0, 0.0]])
    uv = np.asarray(camera.project(pts), dtype=float)
    if not np.isfinite(uv).all():
        raise InputError(f"camera {getattr(camera, 'name', '?')}: the table edge is behind the camera; "
                         "check the calibration's world frame")
    travel = uv[3] - uv[2]
    return uv[0], uv[1], travel / np.linalg.norm(travel)


def release_frame(series: KeypointSeries, edge_a, edge_b, travel, heels=HEELS, min_confidence: float = 0.3,
                  hold: int = 3, advice: str = "session") -> float:
    """Fractional frame at which the heels leave the table edge in this camera (see module doc).
    edge_a, edge_b: (2,) px on the edge line; travel: (2,) image direction of travel. advice: which of
    ``NO_EVENT_ADVICE`` (or a text of its own) the InputError gives when there is no release."""
    todo = NO_EVENT_ADVICE.get(advice, advice)
    a, b = np.asarray(edge_a, float), np.asarray(edge_b, float)
    along = (b - a) / np.linalg.norm(b - a)
    normal = np.array([-along[1], along[0]])
    if normal @ np.asarray(travel, float) < 0:
        normal = -normal
    missing = [h for h in heels if h not in series.names]
    if missing:
        raise InputError(f"camera {series.camera}: no {missing} keypoints in this skeleton ({len(series.names)} "
                         f"points); event sync needs heels (Halpe-26 or BlazePose keypoints); or {todo}",
                         series.source)
    d = []
    for h in heels:
        p = series.point(h)
        dist = (p[:, :2] - a) @ normal
        dist[~(p[:, 2] >= min_confidence)] = np.nan
        d.append(dist)
    d = np.nanmin(np.stack(d), axis=0) if len(d) > 1 else d[0]   # the heel still furthest behind
    beyond = d > 0
    for f in range(1, len(d)):
        if beyond[f] and np.isfinite(d[f - 1]) and d[f - 1] <= 0 and beyond[f:f + hold].all():
            return float(f - 1 + (-d[f - 1]) / (d[f] - d[f - 1]))
    raise InputError(f"camera {series.camera}: the heels never cross the table edge in this clip "
                     f"(heel distance to the edge line {np.nanmin(d):.0f}..{np.nanmax(d):.0f} px, the direction of "
                     f"travel positive), so event sync cannot time it: {todo}", series.source)


def event_offsets(series: Mapping[str, KeypointSeries], events: Mapping[str, float] | None = None,
                  cameras: Mapping[str, Any] | None = None, edges: Mapping[str, tuple] | None = None,
                  reference: str | None = None, advice: str = "session", **kwargs) -> SyncResult:
    """Offsets from the release frame of each camera: given by hand in ``events`` (frames), else found from
    ``edges[cam] = (edge_a, edge_b, travel)`` or from ``cameras[cam]`` (a calibration.Camera) projection.
    advice: 'session' (takeoff process) or 'cli' (takeoff sync): the fix the errors suggest (``NO_EVENT_ADVICE``)."""
    _check_fps(series)
    ref = _reference(series, reference)
    unknown = [c for c in (events or {}) if c not in series]
    if unknown:
        raise InputError(f"release frame (--event) given for unknown camera(s) {', '.join(unknown)}; the keypoints "
                         f"have cameras {', '.join(series)}", _folder(series))
    found = {}
    for cam, s in series.items():
        if events and cam in events:
            found[cam] = float(events[cam])
        elif edges and cam in edges:
            found[cam] = release_frame(s, *edges[cam], advice=advice, **kwargs)
        elif cameras and cam in cameras:
            found[cam] = release_frame(s, *table_edge_in_image(cameras[cam]), advice=advice, **kwargs)
        else:
            how = ("give --calibration (to find the release where the heels cross the table edge) or --event "
                   f"{cam}=FRAME, or use --method xcorr" if advice == "cli" else NO_EVENT_ADVICE.get(advice, advice))
            raise InputError(f"camera {cam}: event sync needs its release frame, the table edge's image line or "
                             f"its calibration: {how}", s.source)
    offsets = {cam: found[cam] - found[ref] for cam in series}
    return SyncResult(offsets, ref, "event", {cam: f for cam, f in found.items()})


# -------------------------------------------------------------------------------------------------- public
def synchronise_report(series: Mapping[str, KeypointSeries], method: str = "xcorr", *,
                       offsets: Mapping[str, float] | None = None, reference: str | None = None,
                       **kwargs) -> SyncResult:
    """Offsets and their quality figures (:class:`SyncResult`) with ``method`` 'event', 'xcorr' or 'fixed'."""
    if method == "xcorr":
        return xcorr_offsets(series, reference=reference, **kwargs)
    if method == "event":
        return event_offsets(series, reference=reference, **kwargs)
    if method == "fixed":
        _check_fps(series)
        ref = _reference(series, reference)
        offsets = dict(offsets or {})
        unknown = [c for c in offsets if c not in series]
        if unknown:
            raise InputError(f"offsets given for unknown cameras {unknown}; cameras are {list(series)}")
        base = float(offsets.get(ref, 0.0))
        return SyncResult({c: float(offsets.get(c, 0.0)) - base for c in series}, ref, "fixed", {})
    raise InputError(f"unknown synchronisation method {method!r}; expected one of {', '.join(METHODS)}")


def synchronise(series: Mapping[str, KeypointSeries], method: str = "xcorr", **kwargs) -> dict[str, float]:
    """Frame offset of each camera relative to the reference (the first camera unless ``reference=``);
    see the module doc for the methods and the sign convention."""
    return synchronise_report(series, method, **kwargs).offsets


def shift_series(data: np.ndarray, offset: float, n_out: int) -> np.ndarray:
    """``out[f] = data[f + offset]`` for f < n_out: linear interpolation of x, y between the two frames
    around (NaN if either is missing), confidence = the smaller of the two; NaN outside the data."""
    n = data.shape[0]
    out = np.full((n_out,) + data.shape[1:], np.nan)
    out[..., 2] = 0.0
    t = np.arange(n_out) + float(offset)
    i0 = np.floor(t + 1e-9).astype(int)
    w = np.clip(t - i0, 0.0, 1.0)
    exact = w < 1e-9
    i1 = np.where(exact, i0, i0 + 1)
    ok = (i0 >= 0) & (i1 < n)
    a, b, wk = data[i0[ok]], data[i1[ok]], w[ok][:, None]
    xy = a[..., :2] * (1 - wk[..., None]) + b[..., :2] * wk[..., None]
    conf = np.minimum(a[..., 2], b[..., 2])
    bad = ~np.isfinite(xy).all(axis=-1)
    xy[bad] = np.nan
    conf = np.where(bad, 0.0, conf)
    out[ok, :, :2] = xy
    out[ok, :, 2] = conf
    return out


def apply_offsets(series: Mapping[str, KeypointSeries], offsets: Mapping[str, float],
                  n_frames: int | None = None) -> dict[str, KeypointSeries]:
    """Every camera resampled onto the reference's frames (see module doc). ``n_frames``: length of the
    result (default: the shortest clip)."""
    missing = [c for c in series if c not in offsets]
    if missing:
        raise InputError(f"no offset for cameras {missing}")
    n_out = int(n_frames if n_frames is not None else min(s.n_frames for s in series.values()))
    return {cam: replace(s, data=shift_series(s.data, offsets[cam], n_out)) for cam, s in series.items()}


def refine_offsets_by_reprojection(series: dict, cameras: dict, offsets: dict, reference: str,
                                   search_frames: float = 5.0, max_search_frames: float | None = None
                                   ) -> dict[str, float]:
    """Sub-frame camera offsets from the 3D consistency of the triangulation: for each camera, the offset
    (a coarse grid within ``search_frames`` of its first estimate, then a bounded 1-D search) that minimises
    the mean squared reprojection error of the keypoints triangulated from that camera and the reference.
    At 24 m/s a 0.1-frame error (120 fps) moves a point by 2 cm, which two views disagree on, so this pins
    the offset down more finely than the 2D signals do, and it recovers from a cross-correlation that locked
    onto the wrong peak (a camera filming the athlete head-on sees little vertical image motion). Where the
    grid's best offset is at its end and the cost still falls there, the grid goes on that way,
    ``search_frames`` at a time, up to ``max_search_frames`` (default 3 x ``search_frames``, at least
    ``search_frames``) from the first estimate: a cross-correlation can be further off than one window (a side
    camera at 0.45 peak correlation: 7.3 frames). A camera with too few points to triangulate anywhere in the
    window keeps its first estimate."""
    import calibration
    from scipy.optimize import minimize_scalar

    best = dict(offsets)
    for cam in series:
        if cam == reference:
            continue
        pair = {reference: series[reference], cam: series[cam]}
        pair_cams = {reference: cameras[reference], cam: cameras[cam]}
        n_out = min(s.n_frames for s in pair.values())

        def cost(o, cam=cam, pair=pair, pair_cams=pair_cams, n_out=n_out):
            syn = apply_offsets(pair, {reference: 0.0, cam: o}, n_frames=n_out)
            e = calibration.triangulate(syn, pair_cams, max_reprojection_px=1e9).reprojection_error
            return float(np.nanmean(e ** 2)) if np.isfinite(e).sum() > 20 else 1e12

        start = best[cam]
        limit = max(3 * search_frames if max_search_frames is None else max_search_frames, search_frames)
        grid = list(start + np.arange(-search_frames, search_frames + 1e-9, 0.5))
        costs = [cost(o) for o in grid]
        if min(costs) >= 1e12:     # too few points triangulate anywhere in the window: keep the first estimate
            continue
        while True:    # on past an end that is the best and still falling (not a flat or failed cost)
            k = int(np.argmin(costs))
            side = -1 if k == 0 else 1 if k == len(grid) - 1 else 0
            steps = np.arange(0.5, min(search_frames, limit - abs(grid[k] - start)) + 1e-9, 0.5)
            if side == 0 or steps.size == 0 or len(grid) < 2 or not costs[k] < min(costs[k - side], 1e12):
                break
            more = [grid[k] + side * d for d in steps]
            grid = grid + more if side > 0 else more[::-1] + grid
            costs = costs + [cost(o) for o in more] if side > 0 else [cost(o) for o in more[::-1]] + costs
        lo, hi = max(grid[k] - 0.5, start - limit), min(grid[k] + 0.5, start + limit)
        res = minimize_scalar(cost, bounds=(lo, hi), method="bounded", options={"xatol": 0.005})
        best[cam] = float(res.x) if res.fun <= costs[k] else float(grid[k])
    return best
