"""How many threads the Torch and OpenCV stages use.

A laptop's two cores are rarely both free, and a batch of videos never leaves them
free: Torch's default of one intra-op thread per core then spends its time waiting for
the busiest core (measured by benchmarks/threads.py; figures in docs/validation.md).
One thread per stage is the default; `--threads N` or DRAKECAP_THREADS=N choose
another count. The command line sets NumPy's BLAS (IK, the simulation) to the same count
before it loads (`environment`), as `batch` does for each video's process.
"""

from __future__ import annotations

import os

from drakecap.errors import DrakecapError

ENV = "DRAKECAP_THREADS"
DEFAULT = 1
MAX = 256


def resolve(threads: int | None = None) -> int:
    """The thread count: `threads` if given, else $DRAKECAP_THREADS, else DEFAULT."""
    if threads is None:
        text = os.environ.get(ENV, "").strip()
        if not text:
            return DEFAULT
        try:
            threads = int(text)
        except ValueError:
            raise DrakecapError(f"{ENV}={text!r}: give a whole number of threads") from None
    if not 1 <= threads <= MAX:
        raise DrakecapError(f"{threads} threads: give 1-{MAX}")
    return threads


def environment(threads: int) -> dict[str, str]:
    """The variables that size the thread pools of a process not started yet (or of libraries
    it has not loaded yet): OpenMP's, the BLAS libraries', OpenCV's FFmpeg decoder's (read when
    a capture opens), and drakecap's own."""
    return {ENV: str(threads), "OMP_NUM_THREADS": str(threads), "OPENBLAS_NUM_THREADS": str(threads),
            "MKL_NUM_THREADS": str(threads), "OPENCV_FFMPEG_CAPTURE_OPTIONS": f"threads;{threads}"}


def set_threads(threads: int | None = None) -> int:
    """Sets Torch's intra-op threads, OpenCV's threads and its FFmpeg decoder's, and (for
    libraries not loaded yet) the OpenMP/BLAS variables; -> the count used."""
    threads = resolve(threads)
    os.environ.update(environment(threads))
    import cv2
    import torch

    torch.set_num_threads(threads)
    # The inter-op pool can be sized only before its first use; where it has run, it stays.
    try:
        torch.set_num_interop_threads(threads)
    except RuntimeError:
        pass
    cv2.setNumThreads(threads)
    return threads
