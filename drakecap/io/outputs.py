"""Output folders that never hold half-written results.

Each stage writes into a hidden staging folder inside OUT/ and, only once
everything is written, moves its files into OUT/ (replacing older ones);
on failure or Ctrl-C the staging folder is removed and OUT/ is unchanged.
"""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import tempfile
from pathlib import Path

from drakecap.errors import DrakecapError


def check_output_folder(out_dir: str | Path) -> None:
    """Refuses, before any work, an output folder that could not be written: a file of
    that name, or a place where no folder can be made."""
    if not str(out_dir).strip():
        # Path("") is the current folder: an empty -o (an unset shell variable, say) must not
        # spread results over wherever the command was run.
        raise DrakecapError("the output folder's name is empty; give a folder for the results")
    out_dir = Path(out_dir)
    if out_dir.exists() and not out_dir.is_dir():
        raise DrakecapError(f"{out_dir}: is a file, not a folder; give a folder for the results")
    _check_writable(out_dir)


def check_output_file(path: str | Path) -> None:
    """Refuses, before any work, an output file that could not be written: a folder of
    that name, a missing or unwritable parent folder."""
    if not str(path).strip():
        raise DrakecapError("the output file's name is empty; give a file name")
    path = Path(path)
    if path.is_dir():
        raise DrakecapError(f"{path}: is a folder; give a file name")
    if not path.parent.is_dir():
        raise DrakecapError(f"{path.parent}: no such folder")
    _check_writable(path.parent)


def _check_writable(path: Path) -> None:
    existing = path
    while not existing.exists():
        existing = existing.parent
    if not existing.is_dir():
        raise DrakecapError(f"{path}: {existing} is a file, so no folder can be made there")
    try:                        # a real write: permissions alone miss read-only mounts
        with tempfile.TemporaryFile(dir=existing):
            pass
    except OSError as error:
        raise DrakecapError(f"{path}: cannot write in {existing} ({error.strerror})") from None


@contextlib.contextmanager
def staged_output(out_dir: str | Path):
    """Yields a staging folder whose contents land in `out_dir` on success."""
    out_dir = Path(out_dir)
    created = not out_dir.exists()
    out_dir.mkdir(parents=True, exist_ok=True)
    staging = Path(tempfile.mkdtemp(prefix=".staging-", dir=out_dir))
    try:
        yield staging
    except BaseException:
        shutil.rmtree(staging, ignore_errors=True)
        if created and not any(out_dir.iterdir()):
            out_dir.rmdir()
        raise
    for entry in sorted(staging.iterdir()):
        target = out_dir / entry.name
        if target.is_dir() and not target.is_symlink():
            shutil.rmtree(target)
        os.replace(entry, target)
    staging.rmdir()


def write_text(path: str | Path, text: str) -> Path:
    """Writes `text` to `path` whole or not at all: a process killed while writing leaves at
    most PATH.part (which a batch's clean-up removes), never a truncated PATH that a re-run
    would read, such as a stage's stamp."""
    path = Path(path)
    partial = path.with_name(path.name + ".part")
    try:
        partial.write_text(text)
        partial.replace(path)
    finally:
        partial.unlink(missing_ok=True)
    return path


def write_json(path: str | Path, data: dict) -> None:
    write_text(path, json.dumps(data, indent=2, allow_nan=False, default=_plain) + "\n")


def _plain(value):
    """numpy scalars and arrays -> JSON values."""
    if hasattr(value, "tolist"):
        return value.tolist()
    raise TypeError(f"{type(value).__name__} is not JSON serialisable")


LOCK_FILE = ".drakecap.lock"


@contextlib.contextmanager
def folder_lock(out_dir: str | Path):
    """Holds OUT/.drakecap.lock for one process: a second `process` into the same folder
    would redo and overwrite the stages the first is writing. An advisory lock (flock), so
    it goes with the process that held it, however that process ends."""
    import fcntl

    path = Path(out_dir) / LOCK_FILE
    handle = open(path, "a+")
    try:
        fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        handle.seek(0)
        holder = handle.read().strip()
        handle.close()
        raise DrakecapError(f"{out_dir}: another drakecap process ({holder or 'pid unknown'}) is writing "
                            f"there; wait for it to finish or give another folder") from None
    try:
        handle.seek(0)
        handle.truncate()
        handle.write(f"pid {os.getpid()}")
        handle.flush()
        yield
    finally:
        path.unlink(missing_ok=True)
        handle.close()

