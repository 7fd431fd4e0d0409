"""Filters and derivatives of sampled signals, and the stretches of a mask, that several
stages share."""

from __future__ import annotations

import numpy as np
from scipy.interpolate import make_interp_spline
from scipy.signal import butter, filtfilt

from drakecap.errors import DrakecapError


def smooth_derivatives(time_s: np.ndarray, values: np.ndarray, cutoff_hz: float | None):
    """Zero-phase 4th-order Butterworth low-pass (skipped when cutoff_hz is
    None), then a quintic interpolating spline for the derivatives.
    -> (values, speeds, accelerations), each (T, N)."""
    if len(time_s) < 8:
        raise DrakecapError(f"{len(time_s)} frames are too few for inverse dynamics (8 at least)")
    rate = 1.0 / np.median(np.diff(time_s))
    if cutoff_hz is not None:
        if not 0 < cutoff_hz < rate / 2:
            raise DrakecapError(f"filter cutoff {cutoff_hz:g} Hz must be between 0 and "
                                f"{rate / 2:g} Hz (half the frame rate)")
        b, a = butter(4, cutoff_hz / (rate / 2))
        values = filtfilt(b, a, values, axis=0)
    spline = make_interp_spline(time_s, values, k=5)
    return spline(time_s), spline(time_s, 1), spline(time_s, 2)


def low_pass(values: np.ndarray, cutoff_hz: float, rate: float) -> np.ndarray:
    """Zero-phase 2nd-order Butterworth along the frames (axis 0) of `values` sampled at `rate`
    (Hz), where the clip allows (more than 15 frames, the cut-off under half the rate); else
    `values` as they are."""
    if not cutoff_hz or len(values) <= 15 or cutoff_hz >= rate / 2:
        return values
    b, a = butter(2, cutoff_hz / (rate / 2))
    return np.ascontiguousarray(filtfilt(b, a, values, axis=0))


def true_runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """[start, end) of each stretch of True in `mask` (T,), in order."""
    edges = np.diff(np.concatenate([[0], np.asarray(mask, dtype=int), [0]]))
    return list(zip(np.flatnonzero(edges == 1).tolist(), np.flatnonzero(edges == -1).tolist()))
