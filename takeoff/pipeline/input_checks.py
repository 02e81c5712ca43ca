"""Checks of a jump's videos and keypoints that ``takeoff process`` makes before the heavy stages.

Each video is opened once (:func:`video_info` remembers its header until the file changes): it must decode,
run at session.toml's ``[cameras] fps`` (within 1 %), hold as many frames as its precomputed keypoints and
contain the jump's ``release_frame``. Keypoints that are missing in every frame of a camera give warnings.
"""
from __future__ import annotations

import functools
from pathlib import Path

import numpy as np

from takeoff.errors import InputError

FPS_TOLERANCE = 0.01   # relative difference between a video's frame rate and [cameras] fps


def video_info(path: Path):
    """``takeoff.pose.video.VideoInfo`` of ``path`` (InputError if OpenCV cannot read it); read once per file
    version."""
    st = Path(path).stat()
    return _video_info(str(path), st.st_mtime_ns, st.st_size)


@functools.lru_cache(maxsize=64)
def _video_info(path: str, mtime_ns: int, size: int):
    from takeoff.pose.video import read_video_info

    return read_video_info(path)


def check_fps(session, camera: str, fps: float, path: Path) -> None:
    """InputError naming ``path`` when camera's frame rate differs from session.toml's [cameras] fps."""
    expected = session.cameras.fps
    if abs(fps - expected) > FPS_TOLERANCE * expected:
        raise InputError(f"camera {camera} runs at {fps:g} fps but {session.file.name} says [cameras] fps = "
                         f"{expected:g}; all cameras of a jump must share that frame rate (fix fps or "
                         "resample the video)", path)


def check_release_frame(session, jump, n_frames: dict[str, int]) -> None:
    """InputError naming session.toml when the jump's release_frame lies outside its clip (camera -> frames)."""
    if jump.release_frame is None or not n_frames:
        return
    n = min(n_frames.values())
    if not 0 <= jump.release_frame < n:
        counts = ", ".join(f"{c}: {k}" for c, k in n_frames.items())
        raise InputError(f"[[jumps.list]] jump {jump.key}: release_frame = {jump.release_frame} is outside the "
                         f"clip, which has {n} frames (0 to {n - 1}; {counts})", session.file)


def expected_keypoints(session, jump, camera: str) -> str:
    """Where the keypoints of ``camera`` for ``jump`` are looked for, relative to the session folder."""
    folder = f"keypoints/{jump.athlete}_{jump.jump}"
    return f"{folder}/{camera}.csv or {folder}/{camera}_json/"


def check_videos(session, jump) -> dict[str, int]:
    """Open every video of the jump once: decodable, at [cameras] fps. Returns camera -> frame count."""
    counts = {}
    for cam, path in jump.videos.items():
        if not path.exists():
            raise InputError(f"video of camera {cam} for jump {jump.key} not found", path)
        info = video_info(path)
        check_fps(session, cam, info.fps, path)
        counts[cam] = info.n_frames
    return counts


def missing_keypoint_warnings(series: dict) -> list[str]:
    """One warning per camera naming the keypoints missing (NaN or confidence 0) in every frame, and the file."""
    out = []
    for cam, s in series.items():
        data = np.asarray(s.data)
        seen = (np.isfinite(data[..., :2]).all(axis=-1) & (data[..., 2] > 0)).any(axis=0)
        never = [n for n, ok in zip(s.names, seen) if not ok]
        if never and data.shape[0]:
            source = s.source if s.source is not None else f"camera {cam}"
            out.append(f"camera {cam}: {len(never)} of {len(s.names)} keypoints are missing in every frame of "
                       f"{source} ({', '.join(never)}); they cannot be triangulated")
    return out
