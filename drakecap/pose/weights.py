"""The set-up step: BlazePose's two TFLite files, fetched once and cached as Torch graphs.

The weights (Apache-2.0) ship inside the PyPI wheel mediapipe==0.10.21. We fetch
that wheel with `pip download --no-deps`, take the two files out, check their
sha256, convert them with tflite_file.read_tflite and cache the result, so that
nothing is downloaded at run time and mediapipe is never imported.
"""

from __future__ import annotations

import dataclasses
import hashlib
import os
import subprocess
import sys
import tempfile
import zipfile
from pathlib import Path

import torch

from drakecap.errors import DrakecapError
from drakecap.pose.tflite_file import read_tflite

WHEEL = "mediapipe==0.10.21"
MODELS = {
    "pose_detection": ("mediapipe/modules/pose_detection/pose_detection.tflite",
                       "9ba9dd3d42efaaba86b4ff0122b06f29c4122e756b329d89dca1e297fd8f866c"),
    "pose_landmark_full": ("mediapipe/modules/pose_landmark/pose_landmark_full.tflite",
                           "e9a5c5cb17f736fafd4c2ec1da3b3d331d6edbe8a0d32395855aeb2cdfd64b9f"),
}


def cache_dir() -> Path:
    """$DRAKECAP_CACHE, else $XDG_CACHE_HOME/drakecap, else ~/.cache/drakecap."""
    if os.environ.get("DRAKECAP_CACHE"):
        return Path(os.environ["DRAKECAP_CACHE"])
    base = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(base) / "drakecap"


def tflite_path(name: str) -> Path:
    return cache_dir() / "blazepose" / Path(MODELS[name][0]).name


def _converted_path(name: str) -> Path:
    return cache_dir() / "blazepose" / f"{name}.pt"


def is_set_up() -> bool:
    return all(_converted_path(name).exists() for name in MODELS)


def setup(wheel: Path | None = None, log=print) -> Path:
    """Caches the converted networks; `wheel` is a local mediapipe wheel for offline machines."""
    folder = cache_dir() / "blazepose"
    folder.mkdir(parents=True, exist_ok=True)
    if not all(tflite_path(name).exists() for name in MODELS):
        with tempfile.TemporaryDirectory() as tmp:
            if wheel is None:
                log(f"downloading {WHEEL} from PyPI (36 MB, once) for the BlazePose weights")
                wheel = _download_wheel(Path(tmp))
            _extract(Path(wheel), folder)
    _check_sha256()
    for name in MODELS:
        graph = dataclasses.asdict(read_tflite(tflite_path(name)))
        graph["constants"] = {k: torch.from_numpy(v.copy()) for k, v in graph["constants"].items()}
        partial = _converted_path(name).with_suffix(".part")
        torch.save(graph, partial)
        partial.replace(_converted_path(name))
    log(f"BlazePose networks cached in {folder}")
    return folder


def load_graph(name: str) -> dict:
    """The converted graph of `name`; runs the set-up step on first use."""
    if not _converted_path(name).exists():
        setup(log=lambda message: print(message, file=sys.stderr))
    return torch.load(_converted_path(name), weights_only=True)


def _download_wheel(folder: Path) -> Path:
    command = [sys.executable, "-m", "pip", "download", "--no-deps", "--only-binary=:all:",
               "--quiet", "-d", str(folder), WHEEL]
    result = subprocess.run(command, capture_output=True, text=True)
    wheels = list(folder.glob("mediapipe-*.whl"))
    if result.returncode != 0 or not wheels:
        raise DrakecapError(
            f"could not download {WHEEL} from PyPI for the BlazePose weights "
            f"({result.stderr.strip().splitlines()[-1] if result.stderr.strip() else 'no wheel'}). "
            f"Run `drakecap setup` on a machine that is online, or `drakecap setup --wheel FILE` "
            f"with a wheel fetched by `pip download --no-deps {WHEEL}`")
    return wheels[0]


def _extract(wheel: Path, folder: Path):
    try:
        with zipfile.ZipFile(wheel) as archive:
            for name, (member, _) in MODELS.items():
                partial = tflite_path(name).with_suffix(".part")
                partial.write_bytes(archive.read(member))
                partial.replace(tflite_path(name))
    except (zipfile.BadZipFile, KeyError, FileNotFoundError) as error:
        raise DrakecapError(f"{wheel}: not a {WHEEL} wheel ({error})") from None


def _check_sha256():
    """Both files must be the wheel's; otherwise both go, so that a re-run starts clean."""
    for name, (_, expected) in MODELS.items():
        digest = hashlib.sha256(tflite_path(name).read_bytes()).hexdigest()
        if digest != expected:
            for other in MODELS:
                tflite_path(other).unlink(missing_ok=True)
            raise DrakecapError(f"{tflite_path(name).name}: sha256 {digest} is not the {WHEEL} "
                                f"file's {expected}; removed it, run `drakecap setup` again")
