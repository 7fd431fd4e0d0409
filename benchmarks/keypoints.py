"""Speed of the keypoint stage against MediaPipe 0.10.21 on the same frames, same machine, same run.

    python benchmarks/keypoints.py [--data ../shared/data] [--mediapipe-python /tmp/mpvenv/bin/python]

For each shared clip it prints:
- landmarks only: the tracking loop (detector when lost, landmark model, region
  filter) over frames decoded beforehand, which is exactly what MediaPipe's
  Pose.process() does and what benchmarks/mediapipe_reference.py times for it;
- the whole stage: `run_keypoints` from the file, decoding, the people scan and the
  frame filter included, which is what a user waits for (after the one-off start-up,
  printed first), against MediaPipe's whole command: the video decoded with OpenCV and
  every frame through Pose.process.
MediaPipe runs from its own venv (--mediapipe-python; see mediapipe_reference.py for its
set-up); without it only drakecap's figures are printed.
"""

from __future__ import annotations

import argparse
import re
import subprocess
import tempfile
import time
from pathlib import Path

import numpy as np

from common import DEFAULT_DATA
from drakecap.io.video import frames
from drakecap.keypoints import run_keypoints
from drakecap.pose.blazepose import MIN_PRESENCE, BlazePose, RoiSmoother, roi_from_points

CLIPS = ["video/pose2sim_single_person/videos/cam01.mp4", "video/pose2sim_single_person/videos/cam02.mp4",
         "video/sports2d_demo/demo.mp4"]


def landmarks_only(model: BlazePose, images: list[np.ndarray]) -> float:
    """Seconds per frame of the tracking loop on frames already in memory."""
    roi, smoother = None, RoiSmoother()
    start = time.perf_counter()
    for rgb in images:
        if roi is None:
            detections = model.detect(rgb)
            if not detections:
                continue
            roi = model.roi_from_detection(detections[0])
            smoother.reset()
        pose = model.landmarks(rgb, roi)
        if pose.presence < MIN_PRESENCE:
            roi = None
            continue
        filtered = smoother(pose.auxiliary)
        roi = roi_from_points(filtered[0], filtered[1])
    return (time.perf_counter() - start) / len(images)


def mediapipe_fps(python: str, video: Path) -> tuple[float, float] | None:
    """MediaPipe's frames/s: its landmark loop over decoded frames, its whole command."""
    script = Path(__file__).with_name("mediapipe_reference.py")
    result = subprocess.run([python, str(script), str(video), "--timing-only"],
                            capture_output=True, text=True)
    match = re.search(r"mediapipe ([0-9.]+) frames/s, whole command ([0-9.]+) frames/s", result.stdout)
    return (float(match.group(1)), float(match.group(2))) if match else None


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--data", type=Path, default=DEFAULT_DATA)
    parser.add_argument("--mediapipe-python", help="python of a venv with mediapipe==0.10.21")
    args = parser.parse_args()
    start = time.perf_counter()
    model = BlazePose()
    print(f"start-up: the networks built and warmed in {time.perf_counter() - start:.1f} s (once per run)")
    for clip in CLIPS:
        video = args.data / clip
        if not video.exists():
            print(f"{clip}: not found, skipped")
            continue
        images = [rgb for _, _, rgb in frames(video)]
        height, width = images[0].shape[:2]
        landmarks_only(model, images[:10])                      # warm-up
        ours = 1 / landmarks_only(model, images)
        stage = {}
        for threads in (1, 2):
            with tempfile.TemporaryDirectory() as out:
                start = time.perf_counter()
                run_keypoints(video, out, progress=False, model=model, threads=threads)
                stage[threads] = len(images) / (time.perf_counter() - start)
        line = (f"{video.name} ({width}x{height}, {len(images)} frames): landmarks only {ours:.1f} "
                f"frames/s (Torch's default threads), whole stage {stage[1]:.1f} frames/s with --threads 1 "
                f"(the default), {stage[2]:.1f} with --threads 2")
        if args.mediapipe_python:
            theirs = mediapipe_fps(args.mediapipe_python, video)
            if theirs:
                line += (f"; MediaPipe {theirs[0]:.1f} / {theirs[1]:.1f} frames/s; ratios {ours / theirs[0]:.2f}x "
                         f"landmarks, {stage[1] / theirs[1]:.2f}x / {stage[2] / theirs[1]:.2f}x whole")
        print(line)


if __name__ == "__main__":
    main()
