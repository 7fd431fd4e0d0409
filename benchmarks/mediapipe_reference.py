"""Makes the oracle files for the keypoint tests: MediaPipe 0.10.21's legacy Pose solution.

Run once, in a venv of its own (mediapipe pins its own numpy and protobuf):
    python -m venv /tmp/mpvenv && /tmp/mpvenv/bin/pip install mediapipe==0.10.21
    /tmp/mpvenv/bin/python benchmarks/mediapipe_reference.py ../shared/data/video/.../cam01.mp4 ... \
        -o tests/data/mediapipe_reference
Per video it writes NAME.npz: landmarks (T, 33, 5) as x, y in pixels, z, visibility, presence
(NaN where MediaPipe found nobody), world (T, 33, 3) in metres, roi (T, 4): the region the
landmark model ran on in that frame, x, y, size in pixels and rotation (NaN where none), seconds, the time MediaPipe
took per frame, and frame_sums (T,), each decoded frame's pixel sum: VP9 decoders differ between
OpenCV builds, and the test compares only where it decodes the very same frames. Landmark smoothing is off: drakecap smooths in its own refinement stage.
With --timing-only it prints frames per second, of the landmark loop over decoded frames and of the
whole command (decoding included), and writes nothing (benchmarks/keypoints.py). With --process-only
it is MediaPipe's whole command as a user runs it, to be timed from outside (benchmarks/speed.py):
import, graph start-up, decoding and Pose.process on every frame, nothing printed or written.
"""

import argparse
import time
from pathlib import Path

import cv2
import numpy as np
from mediapipe.python.solution_base import SolutionBase
from mediapipe.python.solutions import pose as mp_pose


class PoseWithRegions(SolutionBase):
    """mp.solutions.pose.Pose (video mode, full model, no smoothing, 0.5 thresholds), also
    returning the regions its graph computes, so that each frame can be checked alone."""

    def __init__(self):
        super().__init__(
            binary_graph_path=mp_pose._BINARYPB_FILE_PATH,
            side_inputs={"model_complexity": 1, "smooth_landmarks": False, "enable_segmentation": False,
                         "smooth_segmentation": False, "use_prev_landmarks": True},
            calculator_params={
                "posedetectioncpu__TensorsToDetectionsCalculator.min_score_thresh": 0.5,
                "poselandmarkbyroicpu__tensorstoposelandmarksandsegmentation__"
                "ThresholdingCalculator.threshold": 0.5},
            outputs=["pose_landmarks", "pose_world_landmarks", "pose_rect_from_detection",
                     "pose_rect_from_landmarks"])


def run(video: Path):
    capture = cv2.VideoCapture(str(video))
    frames = []
    while True:
        ok, frame = capture.read()
        if not ok:
            break
        frames.append(cv2.cvtColor(frame, cv2.COLOR_BGR2RGB))
    frame_sums = np.array([frame.sum(dtype=np.int64) for frame in frames])
    height, width = frames[0].shape[:2]
    landmarks = np.full((len(frames), 33, 5), np.nan, np.float32)
    world = np.full((len(frames), 33, 3), np.nan, np.float32)
    roi = np.full((len(frames), 4), np.nan)
    previous = None                           # the region tracked from the previous frame
    with PoseWithRegions() as pose:
        start = time.perf_counter()
        for index, frame in enumerate(frames):
            result = pose.process(frame)
            used = result.pose_rect_from_detection or previous
            previous = result.pose_rect_from_landmarks
            if result.pose_landmarks is None:
                continue
            roi[index] = (used.x_center * width, used.y_center * height, used.width * width,
                          used.rotation)
            for k, lm in enumerate(result.pose_landmarks.landmark):
                landmarks[index, k] = (lm.x * width, lm.y * height, lm.z * width, lm.visibility, lm.presence)
            for k, lm in enumerate(result.pose_world_landmarks.landmark):
                world[index, k] = (lm.x, lm.y, lm.z)
        seconds = (time.perf_counter() - start) / len(frames)
    return landmarks, world, roi, seconds, frame_sums


def whole_command_seconds(video: Path) -> float:
    """Seconds per frame of what a user of MediaPipe waits for: the video decoded and each
    frame through Pose.process, in one loop."""
    with PoseWithRegions() as pose:
        pose.process(np.zeros((64, 64, 3), np.uint8))            # the graph's start-up, not timed here
        start = time.perf_counter()
        capture = cv2.VideoCapture(str(video))
        count = 0
        while True:
            ok, frame = capture.read()
            if not ok:
                break
            pose.process(cv2.cvtColor(frame, cv2.COLOR_BGR2RGB))
            count += 1
        return (time.perf_counter() - start) / count


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("videos", nargs="+", type=Path)
    parser.add_argument("-o", "--output", type=Path)
    parser.add_argument("--timing-only", action="store_true")
    parser.add_argument("--process-only", action="store_true")
    args = parser.parse_args()
    if args.process_only:
        for video in args.videos:
            whole_command_seconds(video)
        return
    for video in args.videos:
        landmarks, world, roi, seconds, frame_sums = run(video)
        whole = f", whole command {1 / whole_command_seconds(video):.1f} frames/s" if args.timing_only else ""
        print(f"{video.name}: mediapipe {1 / seconds:.1f} frames/s{whole}, "
              f"{np.isfinite(landmarks[:, 0, 0]).sum()}/{len(landmarks)} frames with a person")
        if not args.timing_only:
            args.output.mkdir(parents=True, exist_ok=True)
            name = f"{video.parent.parent.name}_{video.stem}" if video.parent.name == "videos" else video.stem
            np.savez_compressed(args.output / f"{name}.npz", landmarks=landmarks, world=world, roi=roi,
                                seconds=np.float64(seconds), frame_sums=frame_sums)


if __name__ == "__main__":
    main()
