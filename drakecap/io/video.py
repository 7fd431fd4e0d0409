"""Reading videos with OpenCV: size, rate and rotation from the container, per-frame times.

Phones store portrait clips as landscape frames plus a rotation tag; OpenCV's FFmpeg
backend applies that tag, so frames come out as the user saw them, and `rotation`
records what was applied (the size is read from a decoded frame, which has it applied).
Variable-frame-rate files (most phone clips) get each frame's own time stamp rather than
index / fps.
"""

from __future__ import annotations

import os
import queue
import threading
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Iterator

import numpy as np

from drakecap.errors import DrakecapError

# FFmpeg's own complaints about damaged files would land on the user's terminal; the
# errors raised here say the same in one line.
os.environ.setdefault("OPENCV_FFMPEG_LOGLEVEL", "-8")
import cv2  # noqa: E402  (reads the setting above when it loads FFmpeg)


@dataclass
class VideoInfo:
    """What the container says. width, height: of the frames as delivered (rotation applied)."""

    path: Path
    width: int
    height: int
    fps: float
    frame_count: int
    rotation: int            # degrees the container asked for, already applied to the frames
    codec: str


def open_video(path) -> tuple[cv2.VideoCapture, float]:
    """The capture of a readable video file, and its frame rate."""
    path = Path(path)
    if not path.exists():
        raise DrakecapError(f"{path}: no such file")
    if path.is_dir():
        raise DrakecapError(f"{path}: is a folder, not a video")
    capture = cv2.VideoCapture(str(path))
    if not capture.isOpened():
        raise DrakecapError(f"{path}: not a video OpenCV can read")
    fps = float(capture.get(cv2.CAP_PROP_FPS))
    if not np.isfinite(fps) or fps <= 0:
        capture.release()
        raise DrakecapError(f"{path}: no video stream ({fps} fps)")
    return capture, fps


def check_person(person: tuple[float, float] | None, info: VideoInfo) -> None:
    """Refuses a --person pixel outside the video's frames."""
    if person is not None and not (0 <= person[0] < info.width and 0 <= person[1] < info.height):
        raise DrakecapError(f"--person {person[0]:g},{person[1]:g} is outside the video's "
                            f"{info.width}x{info.height} pixels (x right, y down from the top-left corner)")


def video_info(path) -> VideoInfo:
    """What the container says, the size from its first decoded frame: whether the reported
    size has the rotation applied differs between OpenCV versions (4.14 applies it, older
    ones did not). A file of one frame (a still image) is refused."""
    path = Path(path)
    capture, fps = open_video(path)
    try:
        fourcc = int(capture.get(cv2.CAP_PROP_FOURCC))
        frame_count = int(capture.get(cv2.CAP_PROP_FRAME_COUNT))
        rotation = int(capture.get(cv2.CAP_PROP_ORIENTATION_META))
        ok, frame = capture.read()
        if not ok:
            raise DrakecapError(f"{path}: the video has no frames that can be decoded")
        if not capture.grab():
            raise DrakecapError(f"{path}: a single image, not a video")
    finally:
        capture.release()
    height, width = frame.shape[:2]
    return VideoInfo(path=path, width=width, height=height, fps=fps, frame_count=frame_count, rotation=rotation,
                     codec="".join(chr((fourcc >> 8 * i) & 0xFF) for i in range(4)).strip("\0"))


def frames(path, every: int = 1, prefetch: int = 0, start: int = 0, prepare: Callable | None = None,
           wanted: Callable[[int], bool] | None = None) -> Iterator[tuple[int, float, np.ndarray | None]]:
    """(index, time in s, RGB frame) for every frame from `start` on; the frame is None where
    index % every != 0, or where `wanted(index)` is false when given (those are decoded but not
    converted, which is most of the cost of skipping them; frames before `start` are decoded
    and not yielded). `prefetch` > 0: decode
    in a thread of its own, up to that many frames ahead (OpenCV's decoder releases the GIL,
    so decoding overlaps the caller's work on another core); `prepare`, with `prefetch`: a
    function of (index, time, frame) run in that thread too, its answer yielded as a fourth
    item (work on a frame that does not depend on the caller's, done ahead)."""
    if prefetch > 0:
        yield from _prefetched(path, every, prefetch, start, prepare, wanted)
        return
    if prepare is not None:
        raise ValueError("prepare runs in the decoding thread: give prefetch > 0")
    capture, fps = open_video(path)
    wanted = wanted or (lambda index: index % every == 0)
    index = 0
    previous_time = -np.inf
    try:
        while capture.grab():
            time = capture.get(cv2.CAP_PROP_POS_MSEC) / 1000.0
            if not np.isfinite(time) or time <= previous_time:
                time = index / fps                          # containers without usable stamps
            previous_time = time
            if index >= start:
                if wanted(index):
                    ok, frame = capture.retrieve()
                    if not ok:
                        raise DrakecapError(f"{path}: frame {index} could not be decoded")
                    yield index, time, cv2.cvtColor(frame, cv2.COLOR_BGR2RGB)
                else:
                    yield index, time, None
            index += 1
    finally:
        capture.release()
    if index == 0:
        raise DrakecapError(f"{path}: the video has no frames that can be decoded")


def _prefetched(path, every: int, depth: int, start: int, prepare: Callable | None,
                wanted: Callable[[int], bool] | None):
    """`frames` decoded by a thread into a queue of `depth`; the thread stops when the reader
    stops reading (a generator closed early) and its errors are raised in the reader."""
    done = object()
    ahead: queue.Queue = queue.Queue(maxsize=depth)
    stop = threading.Event()

    def produce():
        try:
            for item in frames(path, every, start=start, wanted=wanted):
                if prepare is not None:
                    item = (*item, prepare(*item))
                while not stop.is_set():
                    try:
                        ahead.put(item, timeout=0.1)
                        break
                    except queue.Full:
                        continue
                if stop.is_set():
                    return
            ahead.put(done)
        except BaseException as error:          # noqa: BLE001  (handed to the reader)
            ahead.put(error)

    worker = threading.Thread(target=produce, name="drakecap-decode", daemon=True)
    worker.start()
    try:
        while True:
            item = ahead.get()
            if item is done:
                return
            if isinstance(item, BaseException):
                raise item
            yield item
    finally:
        stop.set()
        worker.join()
