"""keypoints.npz: the keypoint stage's output, read by the refinement stage.

A plain NumPy archive, so that any tool can read it (np.load). Arrays, T frames:
  times        (T,)        s, from the container's time stamps (variable rates kept)
  frame_index  (T,)        the frame's index in the video
  pixels       (T, 33, 5)  x, y (pixels: x right, y down, origin at the image's
                           top-left corner), z (pixels, relative to the hips, + away
                           from the camera), visibility and presence (0-1); NaN where
                           no person was found
  world        (T, 33, 3)  metres, hip-centred, camera-aligned axes (x right, y down,
                           z away from the camera); NaN where no person was found
  box          (T, 4)      xmin, ymin, xmax, ymax of the landmarks, pixels
  presence     (T,)        the landmark model's person-presence probability
  usable       (T,)        bool: the frame passed the quality filter
  reason       (T,)        int: index into REASONS, why a frame was not usable (0: it was)
  landmarks    (33,)       the BlazePose landmark names, in order
  info         ()          JSON: video, size, fps, rotation, person track, filter counts
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from drakecap.io.npz import read_npz

FORMAT = "drakecap.keypoints/1"

LANDMARK_NAMES = (
    "nose", "left_eye_inner", "left_eye", "left_eye_outer", "right_eye_inner", "right_eye",
    "right_eye_outer", "left_ear", "right_ear", "mouth_left", "mouth_right", "left_shoulder",
    "right_shoulder", "left_elbow", "right_elbow", "left_wrist", "right_wrist", "left_pinky",
    "right_pinky", "left_index", "right_index", "left_thumb", "right_thumb", "left_hip",
    "right_hip", "left_knee", "right_knee", "left_ankle", "right_ankle", "left_heel",
    "right_heel", "left_foot_index", "right_foot_index",
)

REASONS = ("usable", "no person", "person too small", "person too large", "at the image edge",
           "too few confident landmarks")


@dataclass
class Keypoints:
    """One person's BlazePose landmarks through a video (shapes in the module docstring)."""

    times: np.ndarray
    frame_index: np.ndarray
    pixels: np.ndarray
    world: np.ndarray
    box: np.ndarray
    presence: np.ndarray
    usable: np.ndarray
    reason: np.ndarray
    info: dict = field(default_factory=dict)

    @property
    def width(self) -> int:
        return int(self.info["width"])

    @property
    def height(self) -> int:
        return int(self.info["height"])

    def save(self, path):
        partial = Path(path).with_suffix(".part.npz")
        np.savez_compressed(
            partial, format=FORMAT, times=self.times, frame_index=self.frame_index,
            pixels=self.pixels.astype(np.float32), world=self.world.astype(np.float32),
            box=self.box.astype(np.float32), presence=self.presence.astype(np.float32),
            usable=self.usable, reason=self.reason.astype(np.int8),
            landmarks=np.array(LANDMARK_NAMES), info=json.dumps(self.info))
        partial.replace(path)

    @classmethod
    def load(cls, path) -> "Keypoints":
        what = "a drakecap keypoints file (drakecap keypoints writes OUT/keypoints.npz)"
        with read_npz(path, FORMAT, what) as data:
            return cls(data["times"], data["frame_index"], data["pixels"], data["world"],
                       data["box"], data["presence"], data["usable"], data["reason"],
                       json.loads(str(data["info"])))
