"""Filters and derivatives of sampled signals, and the stretches of a mask, that several
stages share.

The zero-phase Butterworth filter is SciPy's (`scipy.signal.butter` and `filtfilt` with their
defaults), written out here: importing scipy.signal takes 0.4-0.7 s (it imports scipy.stats),
as long as the rest of a command's start-up before its first frame. tests/test_filters.py
holds it to SciPy's to round-off.
"""

from __future__ import annotations

import numpy as np
from scipy.linalg.lapack import dtbtrs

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
        values = zero_phase_low_pass(values, 4, cutoff_hz / (rate / 2))
    # Imported here: scipy.interpolate costs 0.3 s, and the stages that only low-pass (refine)
    # never need it.
    from scipy.interpolate import make_interp_spline

    spline = make_interp_spline(time_s, values, k=5)
    return spline(time_s), spline(time_s, 1), spline(time_s, 2)


def low_pass(values: np.ndarray, cutoff_hz: float, rate: float) -> np.ndarray:
    """Zero-phase 2nd-order Butterworth along the frames (axis 0) of `values` sampled at `rate`
    (Hz), where the clip allows (more than 15 frames, the cut-off under half the rate); else
    `values` as they are."""
    if not cutoff_hz or len(values) <= 15 or cutoff_hz >= rate / 2:
        return values
    return zero_phase_low_pass(values, 2, cutoff_hz / (rate / 2))


def butterworth(order: int, cutoff: float) -> tuple[np.ndarray, np.ndarray]:
    """The digital low-pass Butterworth filter's (b, a), as scipy.signal.butter(order, cutoff):
    cutoff a fraction of the Nyquist rate; the analogue prototype's poles, prewarped, through
    the bilinear transform (sampling rate 2), its zeros all at z = -1, unit gain at rest."""
    warped = 4.0 * np.tan(np.pi * cutoff / 2.0)
    poles = -warped * np.exp(1j * np.pi * np.arange(-order + 1, order, 2) / (2 * order))
    a = np.real(np.poly((4.0 + poles) / (4.0 - poles)))
    b = np.real(np.poly(-np.ones(order)))
    return b * a.sum() / b.sum(), a


def zero_phase_low_pass(values: np.ndarray, order: int, cutoff: float) -> np.ndarray:
    """scipy.signal.filtfilt(*butterworth(order, cutoff), values, axis=0): forward and backward
    along the frames (axis 0), the ends extended by odd reflection over 3 (order + 1) frames and
    the filter's state started at rest on the first value of each pass."""
    b, a = butterworth(order, cutoff)
    edge = 3 * (order + 1)
    values = np.asarray(values, dtype=float)
    if len(values) <= edge:
        raise DrakecapError(f"{len(values)} frames are too few for a Butterworth filter of order {order} "
                            f"({edge + 1} at least)")
    flat = values.reshape(len(values), -1)
    extended = np.concatenate([2 * flat[0] - flat[edge:0:-1], flat, 2 * flat[-1] - flat[-2:-edge - 2:-1]])
    # The state at rest for a unit input, as scipy.signal.lfilter_zi.
    companion = np.zeros((order, order))
    companion[0] = -a[1:]
    companion[1:, :-1] = np.eye(order - 1)
    rest = np.linalg.solve(np.eye(order) - companion.T, b[1:] - a[1:] * b[0])
    forward = _recursive_filter(b, a, extended, rest)
    backward = _recursive_filter(b, a, forward[::-1], rest)[::-1]
    return np.ascontiguousarray(backward[edge:-edge].reshape(values.shape))


def _recursive_filter(b, a, x: np.ndarray, rest: np.ndarray) -> np.ndarray:
    """scipy.signal.lfilter(b, a, x, axis=0, zi=rest * x[0]) (a[0] = 1), x (T, C): the recursion
    a * y = b * x, with the initial state added to the first outputs, is a banded lower
    triangular system, solved by LAPACK (a loop over the frames in NumPy took 10-60x as long)."""
    order = len(a) - 1
    driven = b[0] * x
    for k in range(1, order + 1):
        driven[k:] += b[k] * x[:-k]
    driven[:order] += rest[:, None] * x[0]
    bands = np.repeat(a[:, None], len(x), axis=1)
    y, info = dtbtrs(bands, driven, uplo="L", diag="U")
    if info:
        raise np.linalg.LinAlgError(f"the filter's recursion failed (LAPACK info {info})")
    return y


def true_runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """[start, end) of each stretch of True in `mask` (T,), in order."""
    edges = np.diff(np.concatenate([[0], np.asarray(mask, dtype=int), [0]]))
    return list(zip(np.flatnonzero(edges == 1).tolist(), np.flatnonzero(edges == -1).tolist()))
