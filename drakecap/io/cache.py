"""The cache folder: what the set-up step fetches, and what is computed once per machine and
kept between runs (networks traced for this machine's Torch, a model's muscle path lengths).
A cache that cannot be read or written costs the computation again, never an error."""

from __future__ import annotations

import hashlib
import os
from pathlib import Path
from typing import Callable

import numpy as np


def cache_dir() -> Path:
    """$DRAKECAP_CACHE, else $XDG_CACHE_HOME/drakecap, else ~/.cache/drakecap."""
    if os.environ.get("DRAKECAP_CACHE"):
        return Path(os.environ["DRAKECAP_CACHE"])
    base = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(base) / "drakecap"


def write_whole(path: Path, write: Callable[[Path], None]) -> None:
    """`write(partial)`, then the partial file renamed to `path`: a reader never sees half a file.
    The partial's name is this process's, so that two processes never write into one."""
    partial = path.with_suffix(f".{os.getpid()}.part")
    write(partial)
    partial.replace(path)


def kept_array(name: str, depends_on: list[bytes], compute: Callable[[], np.ndarray]) -> np.ndarray:
    """`compute()`, kept under `name` for as long as `depends_on` (every input it is a function
    of, the code that computes it included) stays the same."""
    key = hashlib.sha256(b"\0".join(depends_on)).hexdigest()[:32]
    path = cache_dir() / "computed" / f"{name}-{key}.npy"
    try:
        return np.load(path, allow_pickle=False)
    except (OSError, ValueError):
        pass
    value = np.asarray(compute())

    def save(partial: Path) -> None:
        with open(partial, "wb") as f:
            np.save(f, value, allow_pickle=False)

    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        write_whole(path, save)
    except OSError:
        pass
    return value
