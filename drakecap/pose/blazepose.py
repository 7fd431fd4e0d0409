"""BlazePose GHUM (full) around the two networks, as MediaPipe's legacy Pose graph runs it.

Detector: the whole frame letterboxed to 224x224, SSD anchors, boxes and four
keypoints decoded, weighted non-maximum suppression. Region of interest: a
square, rotated box from the detector's first two keypoints (hip centre and a
point on the body's enclosing circle), enlarged 1.25x. Landmarks: that region
warped to 256x256, 39 landmarks refined on the heatmap, mapped back to the
image; the next frame's region comes from the two auxiliary landmarks, and the
detector runs again only when the landmark model loses the person.

The rules and constants follow MediaPipe's graphs (pose_detection_cpu.pbtxt,
pose_landmark_cpu.pbtxt and their calculators); the oracle test checks the whole
against MediaPipe 0.10.21 itself.

Coordinates: pixels of the input image, x right, y down; landmark z is on the
same scale as x, relative to the hips (MediaPipe's z times the image width).
"""

from __future__ import annotations

import hashlib
import math
import platform
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
import torch

from drakecap.pose import network, weights

DETECTOR_SIZE = 224
LANDMARK_SIZE = 256
# The graph text says 7, but the graph compiled into mediapipe 0.10.21 refines over 9x9
# (the calculator's default): measured, 9 reproduces its landmarks to 1e-4 px, 7 to 0.5 px.
HEATMAP_KERNEL = 9
MIN_DETECTION_SCORE = 0.5
MIN_PRESENCE = 0.5
NMS_IOU = 0.3
ROI_SCALE = 1.25
N_LANDMARKS = 33


@dataclass
class Detection:
    """A person found by the detector, in image pixels.

    box: (4,) xmin, ymin, xmax, ymax; keypoints: (4, 2), of which 0 is the hip
    centre and 1 sets the body's size and rotation.
    """

    score: float
    box: np.ndarray
    keypoints: np.ndarray


@dataclass
class Roi:
    """A rotated square region of the image (pixels; rotation in radians, clockwise on screen)."""

    x: float
    y: float
    size: float
    rotation: float

    def as_array(self) -> np.ndarray:
        return np.array([self.x, self.y, self.size, self.rotation])


@dataclass
class Pose:
    """The landmark model's answer for one region.

    landmarks: (33, 5) x, y, z in pixels, visibility, presence;
    world: (33, 3) metres, hip-centred, x right, y down, z away from the camera;
    presence: the probability that a person is in the region;
    auxiliary: (2, 2) pixels, the hip centre and scale point that set the next region.
    """

    landmarks: np.ndarray
    world: np.ndarray
    presence: float
    auxiliary: np.ndarray


def _sigmoid(x: np.ndarray) -> np.ndarray:
    return 1 / (1 + np.exp(-np.asarray(x, np.float64)))


def anchors() -> np.ndarray:
    """(2254, 2) anchor centres in [0, 1], as SsdAnchorsCalculator makes them for BlazePose.

    Five layers, strides 8, 16, 32, 32, 32; two anchors per cell on each layer (the
    aspect-ratio-1 anchor and the interpolated one); layers of equal stride are
    merged cell by cell. Anchor sizes are fixed at 1, so only the centres matter.
    """
    strides = [8, 16, 32, 32, 32]
    centres = []
    layer = 0
    while layer < len(strides):
        same = [s for s in strides[layer:] if s == strides[layer]]
        per_cell = 2 * len(same)
        cells = math.ceil(DETECTOR_SIZE / strides[layer])
        y, x = np.meshgrid(np.arange(cells), np.arange(cells), indexing="ij")
        grid = np.stack([(x + 0.5) / cells, (y + 0.5) / cells], axis=-1).reshape(-1, 1, 2)
        centres.append(np.repeat(grid, per_cell, axis=1).reshape(-1, 2))
        layer += len(same)
    return np.concatenate(centres).astype(np.float32)


def roi_transform(roi: Roi, size: int) -> np.ndarray:
    """(2, 3) affine from tensor pixels to image pixels for a rotated square region."""
    c, s = math.cos(roi.rotation), math.sin(roi.rotation)
    k = roi.size / size
    rotation = np.array([[c, -s], [s, c]]) * k
    offset = np.array([roi.x, roi.y]) - rotation @ np.array([size / 2, size / 2])
    return np.hstack([rotation, offset[:, None]])


def crop(image: np.ndarray, roi: Roi, size: int, border) -> np.ndarray:
    """(size, size, 3) float32 crop of an RGB uint8 image, as ImageToTensorCalculator makes it.

    The same float32 corners, perspective matrix and warp as MediaPipe's OpenCV converter:
    the network is sensitive to single grey levels (one level of noise moves landmarks by
    about half a pixel), and this route reproduces MediaPipe's crops to the grey level.
    """
    rect = cv2.RotatedRect((float(np.float32(roi.x)), float(np.float32(roi.y))),
                           (float(np.float32(roi.size)),) * 2, math.degrees(roi.rotation))
    corners = cv2.boxPoints(rect).astype(np.float32)
    target = np.array([[0, size], [0, 0], [size, 0], [size, size]], np.float32)
    matrix = cv2.getPerspectiveTransform(corners, target)
    return cv2.warpPerspective(image, matrix, (size, size), flags=cv2.INTER_LINEAR,
                               borderMode=border, borderValue=0).astype(np.float32)


def apply(transform: np.ndarray, points: np.ndarray) -> np.ndarray:
    return points @ transform[:, :2].T + transform[:, 2]


def roi_from_points(centre: np.ndarray, scale_point: np.ndarray) -> Roi:
    """The region MediaPipe builds from two alignment points (AlignmentPointsRectsCalculator
    with a 90 degree target angle, then RectTransformationCalculator: square, x1.25)."""
    dx, dy = scale_point - centre
    rotation = math.pi / 2 - math.atan2(-dy, dx)
    rotation -= 2 * math.pi * math.floor((rotation + math.pi) / (2 * math.pi))
    return Roi(float(centre[0]), float(centre[1]), 2 * math.hypot(dx, dy) * ROI_SCALE, rotation)


def weighted_nms(scores: np.ndarray, boxes: np.ndarray, keypoints: np.ndarray) -> list[Detection]:
    """MediaPipe's WEIGHTED non-maximum suppression: each kept box is the score-weighted
    mean of the boxes overlapping it by more than NMS_IOU (intersection over union)."""
    order = list(np.argsort(-scores, kind="stable"))
    kept = []
    while order:
        top = order[0]
        overlap = _iou(boxes[top], boxes[order])
        group = [i for i, o in zip(order, overlap) if o > NMS_IOU]
        order = [i for i, o in zip(order, overlap) if o <= NMS_IOU]
        weights = scores[group][:, None]
        box = (boxes[group] * weights).sum(0) / weights.sum()
        points = (keypoints[group] * weights[:, :, None]).sum(0) / weights.sum()
        kept.append(Detection(float(scores[top]), box, points))
    return kept


def _iou(box: np.ndarray, boxes: np.ndarray) -> np.ndarray:
    low = np.maximum(box[:2], boxes[:, :2])
    high = np.minimum(box[2:], boxes[:, 2:])
    inter = np.prod(np.clip(high - low, 0, None), axis=1)
    area = lambda b: np.prod(b[..., 2:] - b[..., :2], axis=-1)  # noqa: E731
    union = area(box) + area(boxes) - inter
    return np.where(union > 0, inter / np.where(union > 0, union, 1), 0.0)


def refine_on_heatmap(points: np.ndarray, heatmap: np.ndarray) -> np.ndarray:
    """RefineLandmarksFromHeatmapCalculator: each landmark (normalised to the crop) moves to
    the sigmoid-weighted centroid of a 9x9 window of its heatmap channel, where confident.

    points: (39, 2) in [0, 1]; heatmap: (64, 64, 39) logits. All landmarks at once: windows
    clipped at the heatmap's edges by masking.
    """
    rows, cols, count = heatmap.shape
    half = (HEATMAP_KERNEL - 1) // 2
    col = np.trunc(points[:, 0] * cols).astype(int)        # C++ truncation toward zero
    row = np.trunc(points[:, 1] * rows).astype(int)
    offsets = np.arange(-half, half + 1)
    r, c = row[:, None] + offsets, col[:, None] + offsets  # (39, 9) each
    values = heatmap[np.clip(r, 0, rows - 1)[:, :, None], np.clip(c, 0, cols - 1)[:, None, :],
                     np.arange(count)[:, None, None]]
    inside = ((r >= 0) & (r < rows))[:, :, None] & ((c >= 0) & (c < cols))[:, None, :]
    confidence = _sigmoid(values) * inside                 # (39, 9, 9): row, column
    total = confidence.sum(axis=(1, 2))
    confident = ((col >= 0) & (col < cols) & (row >= 0) & (row < rows)
                 & (confidence.max(axis=(1, 2)) >= 0.5) & (total > 0))
    refined = points.copy()
    with np.errstate(invalid="ignore", divide="ignore"):
        x = (confidence.sum(axis=1) * c).sum(axis=1) / cols / total
        y = (confidence.sum(axis=2) * r).sum(axis=1) / rows / total
    refined[confident] = np.column_stack([x, y])[confident]
    return refined


class RoiSmoother:
    """The one-euro filter MediaPipe always applies to the two auxiliary landmarks before
    they set the next region (pose_landmark_filtering.pbtxt: min cut-off 0.01 Hz, beta 10,
    derivative cut-off 1 Hz), with speeds relative to the body's size.

    The legacy Pose solution stamps frames 1/30 s apart whatever the video's rate, so the
    filter runs at 30 Hz here too: the regions, and so the landmarks, stay MediaPipe's.
    """

    FREQUENCY, MIN_CUTOFF, BETA, DERIVATIVE_CUTOFF = 30.0, 0.01, 10.0, 1.0

    def __init__(self):
        self.reset()

    def reset(self):
        self.raw = self.value = self.speed = None

    @classmethod
    def _alpha(cls, cutoff):
        tau = 1.0 / (2 * math.pi * cutoff)
        return 1.0 / (1.0 + tau * cls.FREQUENCY)

    def __call__(self, points: np.ndarray) -> np.ndarray:
        """points: (2, 2) auxiliary landmarks in pixels -> the filtered (2, 2)."""
        points = points.astype(np.float64)
        if self.raw is None:
            self.raw, self.value, self.speed = points, points, np.zeros_like(points)
            return points
        scale = 2 * np.linalg.norm(points[1] - points[0])
        speed = (points - self.raw) / scale * self.FREQUENCY
        a = self._alpha(self.DERIVATIVE_CUTOFF)
        self.speed = a * speed + (1 - a) * self.speed
        a = self._alpha(self.MIN_CUTOFF + self.BETA * np.abs(self.speed))
        self.value = a * points + (1 - a) * self.value
        self.raw = points
        return self.value


def _traced(name: str, outputs: list[str] | None, size: int, device: torch.device) -> torch.jit.ScriptModule:
    """Network `name` as a frozen TorchScript module on `device`, from the set-up cache where an
    earlier run traced it (measured: tracing both networks takes 0.65 s, loading them 0.05 s).

    The cache entry is named by everything the traced graph depends on: the converted graph,
    this executor's source, the outputs kept, Torch's version and the device."""
    key = hashlib.sha256(repr((weights.graph_stamp(name),
                               Path(network.__file__).read_bytes(), outputs, torch.__version__,
                               device.type, platform.machine())).encode()).hexdigest()[:16]
    module = weights.load_traced(name, key, device)
    if module is not None:
        return module
    # Channels-last weights: the input arrives as NHWC, and the convolutions then run without
    # reordering their operands (a few % of the landmark network on one thread, the same answers).
    net = network.TFLiteNet(weights.load_graph(name), outputs=outputs).eval().to(
        device, memory_format=torch.channels_last)
    with torch.inference_mode():
        module = torch.jit.freeze(torch.jit.trace(net, torch.zeros(1, size, size, 3, device=device),
                                                  check_trace=False))
    weights.save_traced(name, key, module)
    return module


class BlazePose:
    """The two networks (traced once for speed) and the steps between them.

    device: where the networks run (default: CUDA when there is a GPU, else the CPU); the
    tracker is sequential (each frame's region comes from the previous frame), so frames go
    one at a time either way, and the steps around the networks stay on the CPU.
    """

    def __init__(self, device: str | None = None):
        self.device = torch.device(device or ("cuda" if torch.cuda.is_available() else "cpu"))
        self.anchors = anchors()
        self.detector = _traced("pose_detection", None, DETECTOR_SIZE, self.device)
        # The segmentation head is the largest part of the landmark graph and unused here.
        self.landmarker = _traced("pose_landmark_full", ["Identity", "Identity_1", "Identity_3", "Identity_4"],
                                  LANDMARK_SIZE, self.device)
        detector_input = torch.zeros(1, DETECTOR_SIZE, DETECTOR_SIZE, 3, device=self.device)
        landmark_input = torch.zeros(1, LANDMARK_SIZE, LANDMARK_SIZE, 3, device=self.device)
        with torch.inference_mode():
            # The JIT optimises on its first calls: make them here, not on the user's first frames.
            for _ in range(2):
                self.detector(detector_input)
                self.landmarker(landmark_input)

    def _run(self, network, tensor: np.ndarray) -> list[np.ndarray]:
        with torch.inference_mode():
            outputs = network(torch.from_numpy(tensor)[None].to(self.device))
        return [t[0].cpu().numpy() for t in outputs]

    def detect(self, image: np.ndarray) -> list[Detection]:
        """All people the detector finds in an RGB image, best first."""
        height, width = image.shape[:2]
        frame = Roi(width / 2, height / 2, max(width, height), 0.0)     # letterboxed, aspect kept
        to_image = roi_transform(frame, DETECTOR_SIZE)
        tensor = crop(image, frame, DETECTOR_SIZE, cv2.BORDER_CONSTANT) / 127.5 - 1.0
        raw_boxes, raw_scores = self._run(self.detector, tensor)
        scores = _sigmoid(np.clip(raw_scores[:, 0], -100, 100))
        keep = scores >= MIN_DETECTION_SCORE
        if not keep.any():
            return []
        raw, centre = raw_boxes[keep], self.anchors[keep] * DETECTOR_SIZE
        box_centre = raw[:, :2] + centre
        half = raw[:, 2:4] / 2
        boxes = np.hstack([apply(to_image, box_centre - half), apply(to_image, box_centre + half)])
        keypoints = apply(to_image, raw[:, 4:12].reshape(-1, 4, 2) + centre[:, None, :])
        return weighted_nms(scores[keep], boxes, keypoints)

    def landmarks(self, image: np.ndarray, roi: Roi) -> Pose:
        """The landmark model on `roi` of an RGB image."""
        to_image = roi_transform(roi, LANDMARK_SIZE)
        tensor = crop(image, roi, LANDMARK_SIZE, cv2.BORDER_REPLICATE) / 255.0
        raw, presence, heatmap, world = self._run(self.landmarker, tensor)
        raw = raw.reshape(39, 5)
        points = refine_on_heatmap(raw[:, :2] / LANDMARK_SIZE, heatmap) * LANDMARK_SIZE
        xy = apply(to_image, points)
        z = raw[:, 2] * roi.size / LANDMARK_SIZE
        scores = _sigmoid(raw[:, 3:5])
        c, s = math.cos(roi.rotation), math.sin(roi.rotation)
        world = world.reshape(39, 3)[:N_LANDMARKS]
        world_xy = world[:, :2] @ np.array([[c, -s], [s, c]]).T
        return Pose(
            landmarks=np.column_stack([xy, z, scores])[:N_LANDMARKS].astype(np.float32),
            world=np.column_stack([world_xy, world[:, 2]]).astype(np.float32),
            presence=float(presence.reshape(-1)[0]),
            auxiliary=xy[33:35])

    @staticmethod
    def roi_from_detection(detection: Detection) -> Roi:
        return roi_from_points(detection.keypoints[0], detection.keypoints[1])
