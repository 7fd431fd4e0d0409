"""Reading the stages' .npz files: one error line for a file that is not the one expected."""

from __future__ import annotations

import contextlib
from pathlib import Path

import numpy as np

from drakecap.errors import DrakecapError


@contextlib.contextmanager
def read_npz(path, expected_format: str, what: str):
    """Yields the arrays of `path` if its `format` entry is `expected_format`; a missing
    file, another file or a missing entry is one DrakecapError naming `what`."""
    path = Path(path)
    if not path.is_file():
        raise DrakecapError(f"{path}: no such file")
    try:
        with np.load(path, allow_pickle=False) as data:
            if str(data["format"]) != expected_format:
                raise DrakecapError(f"{path}: format {data['format']}, expected {expected_format}")
            yield data
    except (OSError, KeyError, ValueError, EOFError):
        raise DrakecapError(f"{path}: not {what}") from None
