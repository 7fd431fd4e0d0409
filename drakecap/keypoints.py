"""The keypoint stage: video -> one person's BlazePose landmarks (keypoints.npz) and camera.yaml.

Two passes over the video: a sparse scan with the detector (about five frames a
second) to find the people in view and choose the subject, then the landmark
pass, which follows the subject's region from frame to frame as MediaPipe does
and re-detects, near the chosen track, whenever the person is lost.
Frames are then filtered for quality (person size, image edges, confident
landmarks); the reasons are kept per frame.
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
from tqdm import tqdm

from drakecap.camera import camera_for_video
from drakecap.errors import DrakecapError
from drakecap.io.keypoints_file import LANDMARK_NAMES, REASONS, Keypoints
from drakecap.io.outputs import staged_output, write_json
from drakecap.io.video import frames, video_info
from drakecap.pose.blazepose import MIN_PRESENCE, BlazePose, RoiSmoother, roi_from_points
from drakecap.pose.tracking import choose_track, is_following, link_tracks, pick_detection

SCAN_RATE_HZ = 5.0
# Frame filter, after OpenCap Monocular: the person fills 15-95 % of the image height,
# stays clear of the edges, and most landmarks are confidently seen.
MIN_BOX_HEIGHT, MAX_BOX_HEIGHT = 0.15, 0.95
EDGE_MARGIN = 0.005             # of the image size
MIN_VISIBILITY = 0.5
MIN_CONFIDENT_LANDMARKS = 17    # of 33
MIN_USABLE_SHARE = 0.5          # below this the clip is refused: the person is mostly lost

CONNECTIONS = (
    (0, 1), (1, 2), (2, 3), (3, 7), (0, 4), (4, 5), (5, 6), (6, 8), (9, 10),
    (11, 12), (11, 13), (13, 15), (15, 17), (15, 19), (15, 21), (17, 19),
    (12, 14), (14, 16), (16, 18), (16, 20), (16, 22), (18, 20),
    (11, 23), (12, 24), (23, 24), (23, 25), (24, 26), (25, 27), (26, 28),
    (27, 29), (28, 30), (29, 31), (30, 32), (27, 31), (28, 32),
)


def run_keypoints(video, out_dir, calibration=None, device: str | None = None,
                  camera_name: str | None = None, person: tuple[float, float] | None = None,
                  overlay: bool = False, progress: bool = True) -> Keypoints:
    """Writes OUT/keypoints.npz, OUT/camera.yaml, OUT/keypoints_report.json
    (and OUT/overlay.mp4 with `overlay`); returns the keypoints."""
    info = video_info(video)
    camera = camera_for_video(info.width, info.height, calibration, device,
                              camera_name or Path(video).stem)
    model = BlazePose()

    every = max(1, round(info.fps / SCAN_RATE_HZ))
    scan = [(index, time, model.detect(rgb))
            for index, time, rgb in tqdm(frames(video, every), total=info.frame_count,
                                         desc="finding people", unit="frame", disable=not progress,
                                         leave=False)
            if rgb is not None]
    tracks = link_tracks(scan)
    track, why = choose_track(tracks, len(scan), person)
    if track is None:
        raise DrakecapError(f"{video}: no person found in the video")

    with staged_output(out_dir) as staging:
        writer = _overlay_writer(staging / "overlay.mp4", info) if overlay else None
        try:
            keypoints = _landmark_pass(video, info, model, track, tracks, progress, writer)
        finally:
            if writer is not None:
                writer.release()
        keypoints.info.update({
            "video": str(Path(video).resolve()), "width": info.width, "height": info.height,
            "fps": info.fps, "rotation_applied_deg": info.rotation, "codec": info.codec,
            "frames_in_container": info.frame_count, "frames_decoded": int(len(keypoints.times)),
            "person": {"chosen": track.summary(len(scan)), "why": why,
                       "candidates": [t.summary(len(scan)) for t in tracks]},
            "filter": {name: int((keypoints.reason == i).sum()) for i, name in enumerate(REASONS)},
            "camera": camera.source,
        })
        # Judged where the chosen person is in view: someone who walks through part of the
        # clip is not "lost" for the rest of it.
        in_view = ((keypoints.frame_index >= track.frames[0] - every)
                   & (keypoints.frame_index <= track.frames[-1] + every))
        usable = keypoints.usable[in_view].mean()
        keypoints.info["person"]["frames_in_view"] = int(in_view.sum())
        if usable < MIN_USABLE_SHARE:
            counts = ", ".join(f"{k}: {v}" for k, v in keypoints.info["filter"].items() if v)
            raise DrakecapError(f"{video}: the person is usable in only {usable:.0%} of the frames "
                                f"they are in view "
                                f"({counts}); film the whole body, 15-95 % of the image height")
        keypoints.save(staging / "keypoints.npz")
        camera.save(staging / "camera.yaml")
        write_json(staging / "keypoints_report.json", keypoints.info)
    return keypoints


def _landmark_pass(video, info, model: BlazePose, track, tracks, progress, writer) -> Keypoints:
    follow = track if len(tracks) > 1 else None
    times, indices, pixels, world, presence = [], [], [], [], []
    roi, smoother, last_centre = None, RoiSmoother(), None
    for index, time, rgb in tqdm(frames(video), total=info.frame_count, desc="pose", unit="frame",
                                 disable=not progress, leave=False):
        pose = None
        for _ in range(2):      # a lost or swapped person is re-detected in the same frame
            if roi is None:
                detection = pick_detection(model.detect(rgb), follow, index, last_centre)
                if detection is None:
                    break
                roi = model.roi_from_detection(detection)
                smoother.reset()
            pose = model.landmarks(rgb, roi)
            if pose.presence >= MIN_PRESENCE and is_following(pose.auxiliary[0], follow, index):
                break
            pose, roi = None, None
            smoother.reset()
        times.append(time)
        indices.append(index)
        if pose is None:
            pixels.append(np.full((33, 5), np.nan, np.float32))
            world.append(np.full((33, 3), np.nan, np.float32))
            presence.append(0.0)
        else:
            pixels.append(pose.landmarks)
            world.append(pose.world)
            presence.append(pose.presence)
            last_centre = pose.auxiliary[0]
            filtered = smoother(pose.auxiliary)
            roi = roi_from_points(filtered[0], filtered[1])
        if writer is not None:
            writer.write(_draw(rgb, pixels[-1]))
    pixels, world = np.array(pixels), np.array(world)
    box = np.column_stack([np.min(pixels[:, :, 0], 1), np.min(pixels[:, :, 1], 1),
                           np.max(pixels[:, :, 0], 1), np.max(pixels[:, :, 1], 1)])
    reason = frame_quality(pixels, box, info.width, info.height)
    return Keypoints(np.array(times), np.array(indices), pixels, world, box,
                     np.array(presence, np.float32), reason == 0, reason)


def frame_quality(pixels: np.ndarray, box: np.ndarray, width: int, height: int) -> np.ndarray:
    """(T,) index into REASONS for each frame: 0 where usable, else the first failed rule."""
    reason = np.zeros(len(pixels), np.int8)
    found = np.isfinite(pixels[:, 0, 0])
    box_height = (box[:, 3] - box[:, 1]) / height
    margin_x, margin_y = EDGE_MARGIN * width, EDGE_MARGIN * height
    at_edge = ((box[:, 0] < margin_x) | (box[:, 1] < margin_y)
               | (box[:, 2] > width - margin_x) | (box[:, 3] > height - margin_y))
    confident = (pixels[:, :, 3] >= MIN_VISIBILITY).sum(axis=1)
    rules = [~found, box_height < MIN_BOX_HEIGHT, box_height > MAX_BOX_HEIGHT, at_edge,
             confident < MIN_CONFIDENT_LANDMARKS]
    for code, failed in reversed(list(enumerate(rules, start=1))):   # the first rule wins
        reason[failed] = code
    return reason


def _overlay_writer(path: Path, info) -> cv2.VideoWriter:
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), info.fps,
                             (info.width, info.height))
    if not writer.isOpened():
        raise DrakecapError(f"{path}: OpenCV cannot write an MP4 here")
    return writer


def _draw(rgb: np.ndarray, landmarks: np.ndarray) -> np.ndarray:
    """The frame (BGR, for the writer) with the skeleton drawn; left side blue, right orange."""
    image = cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR)
    if not np.isfinite(landmarks[0, 0]):
        return image
    scale = max(1, round(max(image.shape[:2]) / 640))
    point = lambda k: (int(round(landmarks[k, 0])), int(round(landmarks[k, 1])))  # noqa: E731
    for a, b in CONNECTIONS:
        side = LANDMARK_NAMES[b].split("_")[0]
        color = {"left": (255, 160, 0), "right": (0, 140, 255)}.get(side, (230, 230, 230))
        cv2.line(image, point(a), point(b), color, 2 * scale, cv2.LINE_AA)
    for k in range(33):
        seen = landmarks[k, 3] >= MIN_VISIBILITY
        cv2.circle(image, point(k), 3 * scale, (255, 255, 255) if seen else (90, 90, 90), -1, cv2.LINE_AA)
    return image
