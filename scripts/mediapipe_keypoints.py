"""BlazePose-33 keypoints of videos with MediaPipe's own bundled pose model, as takeoff's plain keypoint CSVs.

    python scripts/mediapipe_keypoints.py VIDEO_DIR OUT_DIR [--mode image|video] [--complexity 0|1|2]

A second, independent pose estimator for checks (e.g. ``benchmarks/bench_sync_demo.py``): mediapipe 0.10.14 ships
the BlazePose weights inside its wheel (pose_detection.tflite, pose_landmark_*.tflite), so nothing is downloaded.
It needs opencv-contrib-python and an older protobuf, which clash with takeoff's own packages: install it in its own
environment and run this script there (it imports nothing from takeoff):

    python3 -m venv /tmp/mpenv && /tmp/mpenv/bin/pip install mediapipe==0.10.14
    /tmp/mpenv/bin/python scripts/mediapipe_keypoints.py ../shared/data/pose2sim_demo/videos /tmp/mp_image

``--mode image`` detects every frame on its own (no temporal smoothing: frames are independent, so a lag between
cameras cannot come from the estimator); ``video`` tracks and smooths as MediaPipe's video mode does. Writes
``<camera>.csv`` (``frame,keypoint,x,y,confidence``; pixels of the upright frame, confidence = MediaPipe's
visibility) per ``<camera>.mp4`` and prints frames per second of the pose model on this machine.
"""
from __future__ import annotations

import argparse
import csv
import sys
import time
from pathlib import Path

# MediaPipe's landmark order = takeoff.keypoints BLAZEPOSE
NAMES = ("nose", "left_eye_inner", "left_eye", "left_eye_outer", "right_eye_inner", "right_eye", "right_eye_outer",
         "left_ear", "right_ear", "mouth_left", "mouth_right", "left_shoulder", "right_shoulder", "left_elbow",
         "right_elbow", "left_wrist", "right_wrist", "left_pinky", "right_pinky", "left_index", "right_index",
         "left_thumb", "right_thumb", "left_hip", "right_hip", "left_knee", "right_knee", "left_ankle", "right_ankle",
         "left_heel", "right_heel", "left_foot_index", "right_foot_index")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("videos", type=Path)
    ap.add_argument("out", type=Path)
    ap.add_argument("--mode", choices=("image", "video"), default="image")
    ap.add_argument("--complexity", type=int, choices=(0, 1, 2), default=1, help="0 lite, 1 full, 2 heavy")
    args = ap.parse_args(argv)
    try:
        import cv2
        import mediapipe as mp
    except ImportError as exc:
        print(f"needs mediapipe (0.10.14 bundles the weights) in this Python: {exc}", file=sys.stderr)
        return 2
    videos = sorted(args.videos.glob("*.mp4"))
    if not videos:
        print(f"no .mp4 videos in {args.videos}", file=sys.stderr)
        return 2
    args.out.mkdir(parents=True, exist_ok=True)
    for video in videos:
        cap = cv2.VideoCapture(str(video))
        if not cap.isOpened():
            print(f"{video}: cannot be opened as a video", file=sys.stderr)
            return 2
        cap.set(cv2.CAP_PROP_ORIENTATION_AUTO, 1)
        pose = mp.solutions.pose.Pose(static_image_mode=args.mode == "image", model_complexity=args.complexity,
                                      smooth_landmarks=args.mode == "video")
        rows, frame_no, seconds = [], 0, 0.0
        while True:
            ok, frame = cap.read()
            if not ok:
                break
            h, w = frame.shape[:2]
            t0 = time.perf_counter()
            res = pose.process(cv2.cvtColor(frame, cv2.COLOR_BGR2RGB))
            seconds += time.perf_counter() - t0
            if res.pose_landmarks:
                rows += [(frame_no, NAMES[i], lm.x * w, lm.y * h, lm.visibility)
                         for i, lm in enumerate(res.pose_landmarks.landmark)]
            frame_no += 1
        tmp = args.out / f".{video.stem}.csv.tmp"
        with open(tmp, "w", newline="") as f:
            writer = csv.writer(f)
            writer.writerow(["frame", "keypoint", "x", "y", "confidence"])
            writer.writerows(rows)
        tmp.replace(args.out / f"{video.stem}.csv")
        print(f"{video.stem}: {frame_no} frames, person in {len(rows) // len(NAMES)}, "
              f"{frame_no / max(seconds, 1e-9):.1f} frames/s ({args.mode} mode, complexity {args.complexity})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
