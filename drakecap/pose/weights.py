"""The set-up step: BlazePose's two TFLite files, fetched once and cached as Torch graphs.

The graphs traced for this machine's Torch are cached too, on first use (traced_folder).

The weights (Apache-2.0) ship inside the PyPI wheel mediapipe==0.10.21. We fetch
that wheel with `pip download --no-deps` (drakecap/io/pypi.py), take the two files
out, check their sha256, convert them with tflite_file.read_tflite and cache the
result, so that nothing is downloaded at run time and mediapipe is never imported.
"""

from __future__ import annotations

import dataclasses
import sys
from pathlib import Path

import torch

from drakecap.io.cache import cache_dir, write_whole
from drakecap.io.pypi import fetch

WHEEL = "mediapipe==0.10.21"
MODELS = {
    "pose_detection": ("mediapipe/modules/pose_detection/pose_detection.tflite",
                       "9ba9dd3d42efaaba86b4ff0122b06f29c4122e756b329d89dca1e297fd8f866c"),
    "pose_landmark_full": ("mediapipe/modules/pose_landmark/pose_landmark_full.tflite",
                           "e9a5c5cb17f736fafd4c2ec1da3b3d331d6edbe8a0d32395855aeb2cdfd64b9f"),
}


def tflite_path(name: str) -> Path:
    return cache_dir() / "blazepose" / Path(MODELS[name][0]).name


def _converted_path(name: str) -> Path:
    return cache_dir() / "blazepose" / f"{name}.pt"


def traced_folder() -> Path:
    """Where the networks, traced and frozen for this machine's Torch, are kept between runs."""
    return cache_dir() / "blazepose" / "traced"


def load_traced(name: str, key: str, device) -> torch.jit.ScriptModule | None:
    """Network `name` as traced under `key` (what the trace depends on), or None where it is
    not cached or its entry cannot be read (an interrupted write: traced again)."""
    path = traced_folder() / f"{name}-{key}.pt"
    if not path.exists():
        return None
    try:
        return torch.jit.load(path, map_location=device)
    except (RuntimeError, OSError):
        return None


def save_traced(name: str, key: str, module: torch.jit.ScriptModule) -> None:
    """Keeps `module` as network `name`'s only cached trace; a read-only cache keeps nothing."""
    path = traced_folder() / f"{name}-{key}.pt"
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        for stale in path.parent.glob(f"{name}-*.pt"):
            stale.unlink()
        write_whole(path, lambda partial: torch.jit.save(module, str(partial)))
    except OSError:
        pass


def graph_stamp(name: str) -> str:
    """Changes whenever the set-up step writes `name`'s converted graph again (set up here first
    where it has not been)."""
    _set_up_once()
    stat = _converted_path(name).stat()
    return f"{stat.st_size}-{stat.st_mtime_ns}"


def is_set_up() -> bool:
    return all(_converted_path(name).exists() for name in MODELS)


def setup(wheel: Path | None = None, log=print) -> Path:
    """Caches the converted networks; `wheel` is a local mediapipe wheel for offline machines."""
    folder = cache_dir() / "blazepose"
    # A wheel given is always read (and checked), cache or not.
    if wheel is not None or not all(tflite_path(name).exists() for name in MODELS):
        fetch(WHEEL, {str(tflite_path(name)): MODELS[name] for name in MODELS},
              "the BlazePose weights (36 MB)", wheel, log)
    # Imported here: the TFLite reader (and its flatbuffers package) is the set-up step's alone,
    # 0.05 s that every run would pay before its first frame.
    from drakecap.pose.tflite_file import read_tflite

    for name in MODELS:
        graph = dataclasses.asdict(read_tflite(tflite_path(name)))
        graph["constants"] = {k: torch.from_numpy(v.copy()) for k, v in graph["constants"].items()}
        write_whole(_converted_path(name), lambda partial: torch.save(graph, partial))
    log(f"BlazePose networks cached in {folder}")
    return folder


def _set_up_once() -> None:
    if not is_set_up():
        setup(log=lambda message: print(message, file=sys.stderr))


def load_graph(name: str) -> dict:
    """The converted graph of `name`; runs the set-up step on first use."""
    _set_up_once()
    return torch.load(_converted_path(name), weights_only=True)
