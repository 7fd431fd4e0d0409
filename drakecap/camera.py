"""Camera intrinsics: from a calibration file, a table of phone models, or a field-of-view default.

The order is the order of trust: a calibration of this very camera, then the
maker's published focal length for the phone model, then a typical phone lens.
Pixel coordinates: x right, y down, origin at the top-left pixel's corner as
OpenCV has it; distortion in OpenCV's (k1, k2, p1, p2, k3).
"""

from __future__ import annotations

import json
import math
import tomllib
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path

import cv2
import numpy as np
import yaml

from drakecap.errors import DrakecapError
from drakecap.io.xml_files import parse_xml

# A 35 mm-equivalent focal length refers to the 43.27 mm diagonal of a 36x24 mm frame;
# phone sensors are 4:3, whose long side is then 0.8 x 43.27 mm. Video keeps the
# sensor's full width (16:9 crops it top and bottom), so the long side of a video
# frame spans the same angle as the long side of a photo.
EQUIVALENT_LONG_SIDE_MM = 0.8 * math.hypot(36.0, 24.0)
DEFAULT_FOCAL_35MM = 26.0      # the main camera of most iPhones since 2018 (phones.yaml)


@dataclass
class Camera:
    """Intrinsics of the camera a video was taken with.

    K: (3, 3) pixels; distortion: (5,) OpenCV's k1, k2, p1, p2, k3;
    width, height: the image the intrinsics are for (rotation applied, as the frames).
    R_CW, p_CW: the world's orientation and origin in the camera frame, where the
    file gave them (extrinsics are not needed by the monocular pipeline).
    """

    width: int
    height: int
    K: np.ndarray
    distortion: np.ndarray = field(default_factory=lambda: np.zeros(5))
    source: str = ""
    R_CW: np.ndarray | None = None
    p_CW: np.ndarray | None = None

    def save(self, path):
        data = {
            "width": self.width, "height": self.height,
            "fx": float(self.K[0, 0]), "fy": float(self.K[1, 1]),
            "cx": float(self.K[0, 2]), "cy": float(self.K[1, 2]),
            "distortion": [float(v) for v in self.distortion],
            "source": self.source,
        }
        if self.R_CW is not None:
            data["R_CW"] = np.asarray(self.R_CW).tolist()
            data["p_CW"] = np.asarray(self.p_CW).tolist()
        header = ("# Camera intrinsics in pixels (x right, y down); distortion is OpenCV's\n"
                  "# k1, k2, p1, p2, k3. R_CW, p_CW (if present): world -> camera, metres.\n")
        Path(path).write_text(header + yaml.safe_dump(data, sort_keys=False))

    @classmethod
    def load(cls, path) -> "Camera":
        """Reads camera.yaml as written by save()."""
        try:
            data = yaml.safe_load(Path(path).read_text())
            K = np.array([[data["fx"], 0, data["cx"]], [0, data["fy"], data["cy"]], [0, 0, 1]], float)
            return cls(int(data["width"]), int(data["height"]), K,
                       np.array(data.get("distortion", [0] * 5), float), data.get("source", ""),
                       None if "R_CW" not in data else np.array(data["R_CW"], float),
                       None if "p_CW" not in data else np.array(data["p_CW"], float))
        except (OSError, KeyError, TypeError, yaml.YAMLError) as error:
            raise DrakecapError(f"{path}: not a drakecap camera file ({error})") from None

    def scaled_to(self, width: int, height: int) -> "Camera":
        """The same camera for frames of another size; a rotated (portrait/landscape) file
        is turned to match."""
        camera = self
        if (width > height) != (self.width > self.height) and self.width != self.height:
            camera = self._transposed()
        sx, sy = width / camera.width, height / camera.height
        K = camera.K.copy()
        source = camera.source
        if max(abs(sx - 1), abs(sy - 1)) < 0.02:
            # A few pixels off (Qualisys' sensor windows, codecs' multiples of 16): a crop, not a zoom.
            if (sx, sy) != (1, 1):
                source += f" (for {camera.width}x{camera.height}; the video's {width}x{height} taken as a crop)"
        elif abs(sx - sy) > 0.02:
            raise DrakecapError(f"the camera is {camera.width}x{camera.height}, the video "
                                f"{width}x{height}: not the same aspect ratio")
        else:
            K[0] *= sx
            K[1] *= sy
            source += f" (scaled from {camera.width}x{camera.height})"
        return Camera(width, height, K, camera.distortion.copy(), source, camera.R_CW, camera.p_CW)

    def _transposed(self) -> "Camera":
        """The same lens with the frames turned 90 degrees (a phone held the other way)."""
        fx, fy, cx, cy = self.K[0, 0], self.K[1, 1], self.K[0, 2], self.K[1, 2]
        K = np.array([[fy, 0, self.height - cy], [0, fx, cx], [0, 0, 1.0]])
        k1, k2, p1, p2, k3 = self.distortion
        return Camera(self.height, self.width, K, np.array([k1, k2, -p2, p1, k3]),
                      self.source + " (turned 90 degrees)")


def camera_for_video(width: int, height: int, calibration=None, device: str | None = None,
                     name: str | None = None) -> Camera:
    """The best intrinsics available for a width x height video, in the order of trust."""
    if calibration is not None:
        return read_calibration(calibration, name).scaled_to(width, height)
    if device is not None:
        return from_phone_model(device, width, height)
    return from_focal_35mm(DEFAULT_FOCAL_35MM, width, height,
                           f"default: a {DEFAULT_FOCAL_35MM:g} mm-equivalent phone lens "
                           f"({math.degrees(_long_side_fov(DEFAULT_FOCAL_35MM)):.0f} deg across the long side)")


def _long_side_fov(focal_35mm: float) -> float:
    return 2 * math.atan(EQUIVALENT_LONG_SIDE_MM / 2 / focal_35mm)


def from_focal_35mm(focal_35mm: float, width: int, height: int, source: str) -> Camera:
    f = focal_35mm / EQUIVALENT_LONG_SIDE_MM * max(width, height)
    K = np.array([[f, 0, width / 2], [0, f, height / 2], [0, 0, 1.0]])
    return Camera(width, height, K, np.zeros(5), source)


def phone_models() -> dict:
    """The shipped table: model identifier -> {name, focal_35mm, source}."""
    text = resources.files("drakecap.data").joinpath("phones.yaml").read_text()
    return yaml.safe_load(text)["models"]


def from_phone_model(device: str, width: int, height: int) -> Camera:
    models = phone_models()
    key = next((k for k, v in models.items()
                if device.lower() in (k.lower(), v["name"].lower())), None)
    if key is None:
        raise DrakecapError(f"unknown device {device!r}; known: "
                            + ", ".join(f"{k} ({v['name']})" for k, v in models.items()))
    model = models[key]
    return from_focal_35mm(model["focal_35mm"], width, height,
                           f"{model['name']} ({key}): main camera {model['focal_35mm']} mm "
                           f"equivalent, {model['source']}")


def read_calibration(path, name: str | None = None) -> Camera:
    """A calibration file: OpenCV YAML/XML/JSON, Pose2Sim/Sports2D TOML or Qualisys .qca.

    Files with several cameras need `name` (Pose2Sim names, Qualisys serials); the
    video's file name is a good default, which the keypoint stage passes.
    """
    path = Path(path)
    if not path.is_file():
        raise DrakecapError(f"{path}: no such calibration file")
    text = path.read_text(errors="replace")
    suffixes = "".join(path.suffixes).lower()
    try:
        if suffixes.endswith(".toml"):
            return _from_toml(tomllib.loads(text), name, path)
        if ".qca" in suffixes or "<calibration" in text[:500]:
            return _from_qca(parse_xml(path), name, path)
        if suffixes.endswith(".json"):
            return _from_mapping(json.loads(text), path)
        if text.lstrip().startswith(("%YAML", "<?xml", "<opencv_storage")):
            return _from_opencv_storage(path)
        data = yaml.safe_load(text)
        if not isinstance(data, dict):
            raise ValueError("no 3x3 camera matrix (camera_matrix or K)")
        return _from_mapping(data, path)
    except (KeyError, ValueError, TypeError, IndexError, tomllib.TOMLDecodeError,
            json.JSONDecodeError, yaml.YAMLError, cv2.error, SystemError) as error:
        raise DrakecapError(f"{path}: not a calibration drakecap can read ({_reason(error)})") from None


def calibration_names(path) -> list[str]:
    """The names of the cameras a calibration file holds, in its order (one unnamed camera: [""])."""
    path = Path(path)
    if not path.is_file():
        raise DrakecapError(f"{path}: no such calibration file")
    suffixes = "".join(path.suffixes).lower()
    text = path.read_text(errors="replace")
    try:
        if suffixes.endswith(".toml"):
            return list(_toml_cameras(tomllib.loads(text)))
        if ".qca" in suffixes or "<calibration" in text[:500]:
            return [c.get("serial") for c in parse_xml(path).iter("camera")]
    except (tomllib.TOMLDecodeError, ValueError) as error:
        raise DrakecapError(f"{path}: not a calibration drakecap can read ({_reason(error)})") from None
    return [""]


def match_cameras(path, videos) -> tuple[list[str], str]:
    """Each video's camera in a calibration of several: by name where every video's file name
    names a camera of its own (as `_pick` matches them), else by order. -> the names, and how."""
    names = calibration_names(path)
    if len(names) < len(videos):
        raise DrakecapError(f"{path} holds {len(names)} camera{'s' * (len(names) != 1)} "
                            f"({', '.join(n for n in names if n) or 'unnamed'}) for {len(videos)} videos: "
                            "a camera is missing")
    by_name = [next((n for n in names if n and (n.lower() == Path(v).stem.lower()
                                                 or n.lower() in Path(v).stem.lower())), None) for v in videos]
    if None not in by_name and len(set(by_name)) == len(by_name):
        return by_name, "by name"
    return names[:len(videos)], "by order (" + ", ".join(f"{Path(v).name}: {n}" for v, n in zip(videos, names)) + ")"


def _reason(error: Exception) -> str:
    """One line of a parser's complaint: YAML's and OpenCV's run over several lines."""
    if isinstance(error, yaml.MarkedYAMLError) and error.problem_mark is not None:
        return f"{error.problem} at line {error.problem_mark.line + 1}"
    if isinstance(error, KeyError):
        return f"no {error.args[0]}"
    lines = [line.strip() for line in str(error).splitlines() if line.strip()]
    return lines[-1] if lines else type(error).__name__


def _pick(cameras: dict, name: str | None, path: Path):
    if len(cameras) == 1:
        return next(iter(cameras.items()))
    if name is not None:
        for key in cameras:
            if key.lower() == name.lower() or key.lower() in name.lower():
                return key, cameras[key]
    raise DrakecapError(f"{path} holds cameras {', '.join(cameras)}, and {name!r} names none of them: name the "
                        f"video after its camera (e.g. {next(iter(cameras))}.mp4), or give drakecap keypoints "
                        f"--camera-name")


def _toml_cameras(data: dict) -> dict:
    return {v.get("name", k): v for k, v in data.items() if isinstance(v, dict) and "matrix" in v}


def _from_toml(data: dict, name: str | None, path: Path) -> Camera:
    cameras = _toml_cameras(data)
    key, cam = _pick(cameras, name, path)
    width, height = (int(v) for v in cam["size"])
    distortion = np.zeros(5)
    distortion[:len(cam.get("distortions", []))] = cam.get("distortions", [])
    R_CW = cv2.Rodrigues(np.array(cam["rotation"], float))[0] if "rotation" in cam else None
    p_CW = np.array(cam["translation"], float) if "translation" in cam else None
    return Camera(width, height, np.array(cam["matrix"], float), distortion,
                  f"calibration {path.name} [{key}]", R_CW, p_CW)


def _from_qca(root, name: str | None, path: Path) -> Camera:
    """Qualisys stores intrinsics in 1/64 pixel of the sensor, with the video's field of view
    as a window of the sensor (fov_video), and each camera's pose in the world in mm."""
    cameras = {c.get("serial"): c for c in root.iter("camera")}
    key, cam = _pick(cameras, name, path)
    fov = cam.find("fov_video")
    left, top = float(fov.get("left")), float(fov.get("top"))
    width = int(float(fov.get("right")) - left + 1)
    height = int(float(fov.get("bottom")) - top + 1)
    i = cam.find("intrinsic")
    get = lambda k: float(i.get(k))  # noqa: E731
    K = np.array([[get("focalLengthU") / 64, get("skew"), get("centerPointU") / 64 - left],
                  [0, get("focalLengthV") / 64, get("centerPointV") / 64 - top],
                  [0, 0, 1.0]])
    distortion = np.array([get("radialDistortion1"), get("radialDistortion2"),
                           get("tangentalDistortion1"), get("tangentalDistortion2"),
                           get("radialDistortion3")])
    # The transform is the camera's position in the world (mm) and a rotation whose rows are
    # the world axes in a camera frame that looks along -z with y up; OpenCV's camera looks
    # along +z with y down: a half turn about x (as Pose2Sim reads these files).
    t = cam.find("transform")
    M = np.array([[float(t.get(f"r{r}{c}")) for c in (1, 2, 3)] for r in (1, 2, 3)])
    p_WC = np.array([float(t.get(k)) for k in ("x", "y", "z")]) / 1000.0
    R_CW = np.diag([1.0, -1.0, -1.0]) @ M
    return Camera(width, height, K, distortion, f"calibration {path.name} [{key}]",
                  R_CW, -R_CW @ p_WC)


def _from_mapping(data: dict, path: Path) -> Camera:
    matrix = data.get("camera_matrix", data.get("K"))
    if matrix is None or np.size(matrix) != 9:
        raise ValueError("no 3x3 camera matrix (camera_matrix or K)")
    K = np.array(matrix, float).reshape(3, 3)
    dist = np.array(data.get("distortion_coefficients", data.get("dist", [0] * 5)), float).ravel()
    distortion = np.zeros(5)
    distortion[:min(5, dist.size)] = dist[:5]
    width = int(data.get("image_width", data.get("width", round(2 * K[0, 2]))))
    height = int(data.get("image_height", data.get("height", round(2 * K[1, 2]))))
    return Camera(width, height, K, distortion, f"calibration {path.name}")


def _from_opencv_storage(path: Path) -> Camera:
    storage = cv2.FileStorage(str(path), cv2.FILE_STORAGE_READ)
    if not storage.isOpened():
        raise ValueError("not an OpenCV YAML/XML file")
    data = {}
    for key in ("camera_matrix", "K", "distortion_coefficients", "dist"):
        node = storage.getNode(key)
        if not node.empty():
            data[key] = node.mat()
    for key in ("image_width", "image_height"):
        node = storage.getNode(key)
        if not node.empty():
            data[key] = node.real()
    storage.release()
    if "camera_matrix" not in data and "K" not in data:
        raise KeyError("camera_matrix")
    return _from_mapping(data, path)
