"""The keypoint stage: video -> one person's BlazePose landmarks (keypoints.npz) and camera.yaml.

The landmark pass follows the subject's region from frame to frame as MediaPipe does and
re-detects whenever the person is lost; the detector also scans about five frames a
second to find the people in view and choose the subject. The first landmark pass runs as
MediaPipe's (whoever the detector finds first) and scans on the way: for one person in
view it is the only pass. Where two scanned frames running see someone other than the
person it follows (or from the start, with --person), it stops, the scan goes on alone on
the same decoder, and the chosen person is followed: from there, if the pass was with
them, else by one pass from the start.
Frames are then filtered for quality (person size, image edges, confident landmarks);
the reasons are kept per frame.
"""

from __future__ import annotations

import contextlib
import errno
import os
import shutil
import sys
import threading
from pathlib import Path

import cv2
import numpy as np
from tqdm import tqdm

from drakecap.camera import camera_for_video
from drakecap.errors import DrakecapError
from drakecap.io.keypoints_file import LANDMARK_NAMES, REASONS, Keypoints
from drakecap.io.layout import CAMERA_FILE, KEYPOINTS_FILE, KEYPOINTS_REPORT, OVERLAY_FILE
from drakecap.io.outputs import check_output_folder, staged_output, write_json
from drakecap.io.video import check_person, frames, video_info
from drakecap.pose.blazepose import MIN_PRESENCE, BlazePose, RoiSmoother, roi_from_points
from drakecap.pose.tracking import (FOLLOW_GATE, choose_track, distinct, is_following,
                                     link_tracks, others_in_view, pick_detection)
from drakecap.threads import set_threads

SCAN_RATE_HZ = 5.0
# Frames decoded ahead in a thread of their own: decoding (4 ms a frame at 1080x1920) then
# overlaps the networks. A queue, not a second pool of workers: nothing waits on a barrier,
# so a busy machine costs it no more than the decoding itself.
PREFETCH_FRAMES = 4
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
                  overlay: bool = False, progress: bool = True,
                  model: BlazePose | None = None, threads: int | None = None) -> Keypoints:
    """Writes OUT/keypoints.npz, OUT/camera.yaml, OUT/keypoints_report.json
    (and OUT/overlay.webm with `overlay`); returns the keypoints. `model`: a BlazePose to
    reuse across videos (building one takes about a second); `threads`: see drakecap.threads."""
    threads = set_threads(threads)
    check_output_folder(out_dir)
    info = video_info(video)
    check_person(person, info)
    camera = camera_for_video(info.width, info.height, calibration, device,
                              camera_name or Path(video).stem)
    model = model or BlazePose()

    every = max(1, round(info.fps / SCAN_RATE_HZ))
    # Where someone else is in view, the pass as MediaPipe's may be following the wrong one
    # (the example video: the man on the box, whom the detector hardly sees, for all of it).
    # On one thread, the detector runs in the decoding thread while the landmark network runs
    # here (with more, two networks at once would oversubscribe the cores); alone, the scan
    # detects here, beside the decoding.
    alone = threading.Event()
    if person is not None:
        alone.set()
    source = _frames(video, model, every, detect_in_decoder=threads == 1, alone=alone)
    try:
        landmarks, scan = (None, []) if person is not None else _landmark_pass(
            source, info, model, None, progress, "pose (and people scan)", scan_every=every,
            stop_at_others=True)
        stopped = landmarks is not None and "stopped_at" in landmarks
        if landmarks is None or stopped:
            alone.set()
            scan += _scan(source, info, model, every, progress,
                          initial=0 if landmarks is None else landmarks["stopped_at"] + 1)
    finally:
        source.close()
    tracks = link_tracks(scan, every)
    track, why = choose_track(tracks, len(scan), person)
    if track is None:
        raise DrakecapError(f"{video}: no person found in the video")
    follow = track if len(tracks) > 1 else None
    resumed_at = None
    followed = landmarks is not None and (follow is None or _followed(landmarks, follow))
    if stopped and followed:
        # The first pass was with the chosen person up to the other one's arrival: it goes on
        # from there, guided, and every frame meets the landmark network once.
        resumed_at = landmarks["stopped_at"]
        landmarks, _ = _landmark_pass(_frames(video, model, start=resumed_at, follow=follow), info, model, follow, progress,
                                      "pose (the chosen person)", resume=landmarks)
        # As a pass guided from the start: nobody where the scan did not see the chosen person.
        away = ~np.array([_in_view(follow, index) for index in landmarks["indices"]], bool)
        landmarks["pixels"][away], landmarks["world"][away], landmarks["presence"][away] = np.nan, np.nan, 0
        passes = 1
    elif followed:
        passes = 1
    else:
        # A stopped first pass is not counted: it did not cover the clip.
        passes = 0 if landmarks is None or stopped else 1
        landmarks, _ = _landmark_pass(_frames(video, model, follow=follow), info, model, follow, progress,
                                      "pose (the chosen person)")
        passes += 1
    keypoints = _keypoints(landmarks, info)

    decoded, expected = len(keypoints.times), info.frame_count
    if expected > 0 and decoded < 0.9 * expected:
        raise DrakecapError(f"{video}: only {decoded} of its {expected} frames decode; "
                            f"the file looks truncated or damaged")
    keypoints.info.update({
        "video": str(Path(video).resolve()), "width": info.width, "height": info.height,
        "fps": info.fps, "rotation_applied_deg": info.rotation, "codec": info.codec,
        "frames_in_container": info.frame_count, "frames_decoded": decoded, "landmark_passes": passes,
        "first_pass_resumed_at_frame": resumed_at,
        "person": {"chosen": track.summary(len(scan)), "why": why,
                   "candidates": [t.summary(len(scan)) for t in tracks]},
        "filter": {name: int((keypoints.reason == i).sum()) for i, name in enumerate(REASONS)},
        "camera": camera.source,
    })
    # Judged where the chosen person is in view: someone who walks through part of the
    # clip is not "lost" for the rest of it.
    in_view = np.array([_in_view(track, index) for index in keypoints.frame_index], bool)
    usable = keypoints.usable[in_view].mean()
    keypoints.info["person"]["frames_in_view"] = int(in_view.sum())
    if usable < MIN_USABLE_SHARE:
        counts = ", ".join(f"{k}: {v}" for k, v in keypoints.info["filter"].items() if v)
        raise DrakecapError(f"{video}: the person is usable in only {usable:.0%} of the frames "
                            f"they are in view ({counts}); film the whole body, 15-95 % of the "
                            f"image height")

    with staged_output(out_dir) as staging:
        keypoints.save(staging / KEYPOINTS_FILE)
        camera.save(staging / CAMERA_FILE)
        write_json(staging / KEYPOINTS_REPORT, keypoints.info)
        if overlay:
            _write_overlay(video, info, keypoints.pixels, staging / OVERLAY_FILE, progress)
    return keypoints


def _frames(video, model: BlazePose, scan_every: int | None = None, start: int = 0,
            detect_in_decoder: bool = False, alone: threading.Event | None = None, follow=None):
    """`frames` decoded ahead, each with the detector's answer where the scan looks at it
    (every `scan_every`-th frame) if found in the decoding thread (`detect_in_decoder`: the
    scan then costs the landmark pass nothing on a second core), else None. Once `alone` is
    set (the scan going on without the pass), only the scanned frames are converted; with
    `follow` (a track), only the frames the track says the person is in view in."""
    def detect(index, time, rgb):
        if detect_in_decoder and rgb is not None and scan_every and index % scan_every == 0 \
                and not (alone and alone.is_set()):
            return model.detect(rgb)
        return None

    def wanted(index):
        if follow is not None and not _in_view(follow, index):
            return False
        return not (alone and alone.is_set()) or bool(scan_every) and index % scan_every == 0

    return frames(video, prefetch=PREFETCH_FRAMES, start=start, prepare=detect, wanted=wanted)


def _in_view(track, index: int) -> bool:
    """Whether the scan saw the person of `track` around frame `index`."""
    return track.frames[0] - track.every <= index <= track.frames[-1] + track.every


def _scan(source, info, model: BlazePose, every: int, progress, initial: int = 0) -> list:
    """The rest of `source` (from _frames) read for the detections on every `every`-th frame
    alone, taken from `source` where it has them, else found here (beside the decoding
    thread): [(frame, time, distinct detections)], as _landmark_pass's scan."""
    scan = []
    with tqdm(total=info.frame_count, initial=initial, desc="people scan", unit="frame",
              disable=not progress, leave=False) as bar:
        for index, time, rgb, detections in source:
            bar.update()
            detections = _scanned(model, every, index, rgb, detections)
            if detections is not None:
                scan.append((index, time, distinct(detections)))
    return scan


def _scanned(model: BlazePose, every: int | None, index: int, rgb, detections):
    """A scanned frame's detections: the decoding thread's, else found here; None off the scan."""
    if detections is None and every and index % every == 0:
        detections = model.detect(rgb)
    return detections


def _landmark_pass(source, info, model: BlazePose, follow, progress, label: str, scan_every: int | None = None,
                   stop_at_others: bool = False, resume: dict | None = None):
    """One pass of the landmark tracker over `source` (from _frames) -> (per-frame arrays, scan).

    follow: the track to stay with (None: the detector's first person, as MediaPipe);
    scan_every: also scan every so many frames (the detections `source` carries, else found
    here) and return what it found, [(frame, time, distinct detections)]; the tracker takes
    those detections where it needs one;
    stop_at_others: stop where two scanned frames running see someone other than the person
    followed -> (the arrays so far, with "stopped_at", the frame, and "tracker", its state
    there; the scan so far), `source` left at that frame;
    resume: such a stopped pass, to go on with (`source` starting at its frame).
    """
    times, indices, pixels, world, presence, scan = [], [], [], [], [], []
    roi, smoother, last_centre = None, RoiSmoother(), None
    start, seen_others = 0, 0
    if resume is not None:
        times, indices, pixels, world = (list(resume[k]) for k in ("times", "indices", "pixels", "world"))
        presence = list(resume["presence"])
        roi, smoother, last_centre = resume["tracker"]
        start = resume["stopped_at"]
    # A bar updated by hand: a bar wrapping `source` would close it on an early return.
    with tqdm(total=info.frame_count, initial=start, desc=label, unit="frame", disable=not progress,
              leave=False) as bar:
        for index, time, rgb, detections in source:
            bar.update()
            detections = _scanned(model, scan_every, index, rgb, detections)
            if detections is not None:
                scan.append((index, time, distinct(detections)))
                if stop_at_others:
                    others = others_in_view(scan[-1][2], last_centre if roi is not None else None)
                    seen_others = seen_others + 1 if others else 0
                if seen_others >= 2:
                    return {**_arrays(times, indices, pixels, world, presence), "stopped_at": index,
                            "tracker": (roi, smoother, last_centre)}, scan
            pose = None
            # Guided by a track, nobody is looked for where the scan saw the person out of view.
            in_view = follow is None or _in_view(follow, index)
            for _ in range(2 if in_view else 0):   # a lost or swapped person is re-detected at once
                if roi is None:
                    if detections is None:
                        detections = model.detect(rgb)
                    detection = pick_detection(detections, follow, index, last_centre)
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
    return _arrays(times, indices, pixels, world, presence), scan


def _arrays(times, indices, pixels, world, presence) -> dict:
    return dict(times=np.array(times), indices=np.array(indices, int), pixels=np.array(pixels).reshape(-1, 33, 5),
                world=np.array(world).reshape(-1, 33, 3), presence=np.array(presence, np.float32))


def _followed(landmarks: dict, track) -> bool:
    """Whether a pass stayed with `track` wherever the scan saw it (in the frames the pass has)."""
    hips = landmarks["pixels"][:, 23:25, :2].mean(axis=1)
    row = {frame: i for i, frame in enumerate(landmarks["indices"])}
    return all(np.linalg.norm(hips[row[frame]] - centre) <= FOLLOW_GATE * track.size
               for frame, centre in zip(track.frames, track.centres) if frame in row)


def _keypoints(landmarks: dict, info) -> Keypoints:
    pixels = landmarks["pixels"]
    box = np.column_stack([np.min(pixels[:, :, 0], 1), np.min(pixels[:, :, 1], 1),
                           np.max(pixels[:, :, 0], 1), np.max(pixels[:, :, 1], 1)])
    reason = frame_quality(pixels, box, info.width, info.height)
    return Keypoints(landmarks["times"], landmarks["indices"], pixels, landmarks["world"], box,
                     landmarks["presence"], reason == 0, reason)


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


# px: the report shows it 480 wide; VP8 encoding, most of the overlay's cost, scales with the
# pixels (the demo: 47 ms a frame at 960, 21 at 640).
OVERLAY_LONG_SIDE = 640


def _write_overlay(video, info, pixels: np.ndarray, path: Path, progress: bool):
    """WebM (VP8): the one format both OpenCV's wheels write and browsers play (report.html).
    Each frame is shrunk and drawn in the decoding thread while the last one is encoded here."""
    scale = min(1.0, OVERLAY_LONG_SIDE / max(info.width, info.height))
    size = (int(round(info.width * scale / 2)) * 2, int(round(info.height * scale / 2)) * 2)
    shrink = np.array([size[0] / info.width, size[1] / info.height, 1, 1, 1], np.float32)

    def drawn(index, time, rgb):
        small = cv2.resize(rgb, size, interpolation=cv2.INTER_AREA)
        return _draw(small, pixels[index] * shrink if index < len(pixels) else np.full((33, 5), np.nan))

    with _stderr_silenced():                # "tag VP80 is not supported": then VP8 is written anyway
        writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"VP80"), info.fps, size)
    if not writer.isOpened():
        raise DrakecapError(f"{path}: OpenCV cannot write a WebM video here")
    # The writer reports no failed write but a warning per frame (a full disk: one a frame);
    # the file is checked instead, once written.
    level = cv2.utils.logging.getLogLevel()
    cv2.utils.logging.setLogLevel(cv2.utils.logging.LOG_LEVEL_ERROR)
    written = 0
    try:
        for _, _, _, image in tqdm(frames(video, prefetch=PREFETCH_FRAMES, prepare=drawn), total=len(pixels),
                                   desc="overlay", unit="frame", disable=not progress, leave=False):
            writer.write(image)
            written += 1
    finally:
        writer.release()
        cv2.utils.logging.setLogLevel(level)
    _check_written(path, written)


def _check_written(path: Path, written: int) -> None:
    """Raises where the video at `path` holds fewer than `written` frames: ENOSPC where the
    disk is full (the command line says so in one line), else a DrakecapError."""
    capture = cv2.VideoCapture(str(path))
    count = 0
    while capture.isOpened() and capture.grab():
        count += 1
    capture.release()
    if count >= written:
        return
    if shutil.disk_usage(path.parent).free < (1 << 20):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(path))
    raise DrakecapError(f"{path}: the overlay video holds {count} of its {written} frames; "
                        f"run again, or leave the overlay out")


@contextlib.contextmanager
def _stderr_silenced():
    """OpenCV's FFmpeg wrapper prints straight to file descriptor 2, past Python's sys.stderr."""
    sys.stderr.flush()
    saved = os.dup(2)
    with open(os.devnull, "w") as null:
        os.dup2(null.fileno(), 2)
        try:
            yield
        finally:
            os.dup2(saved, 2)
            os.close(saved)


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
