"""Several videos' keypoints on one clock: offsets given or estimated, the overlap, one rate.

A video's offset is how much later in it the same moment comes than in the first video, in
seconds: an offset of 0.2 s means its frame at 0.2 s shows what the first video shows at
0 s. Videos of the same length and frame rate, with no offsets, are taken as synchronised.
The estimate (the approach Pose2Sim documents)
cross-correlates the keypoints' vertical speeds in the image (unsigned, low-pass filtered, each
keypoint a channel of its own), which a person's steps, squats, rises and balance make alike in
every view of an upright camera (the keypoints' sides put back first, as the refinement does:
a stretch where the detector named each limb after the other side swaps the channels). All
views are then resampled onto the slowest one's frames within their overlap.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from drakecap.errors import DrakecapError
from drakecap.io.keypoints_file import LANDMARK_NAMES as N
from drakecap.io.keypoints_file import Keypoints

MIN_OVERLAP_FRAMES = 10
# The estimate searches offsets up to this share of the shorter clip: beyond it too little of
# the motion overlaps for a correlation to mean anything.
MAX_LAG_SHARE = 0.5
# Correlations within this share of the best count as equally good (see _best_lag).
SAME_PEAK = 0.05
# The speeds are compared below this (Hz): the landmarks' frame-to-frame jitter would
# otherwise correlate with nothing and drown a short clip's motion.
SPEED_FILTER_HZ = 6.0
# The landmarks whose vertical speed is compared: the trunk and legs (hands wave on their own).
MOVING = [N.index(f"{side}_{part}") for side in ("left", "right")
          for part in ("shoulder", "hip", "knee", "ankle", "heel")]


@dataclass
class Synchronised:
    """The views on the first video's clock: keypoints (V, each on the same times), offsets_s (V,)
    as defined above, how ("equal length and rate", "given", "estimated") and, where estimated,
    each offset's correlation (V,)."""

    keypoints: list
    offsets_s: list
    how: str
    correlation: list | None = None


def parse_offsets(values: list[str], count: int) -> list[str]:
    """--offsets as given: one per video, frames (an integer) or seconds (a number ending in s)."""
    if len(values) != count:
        raise DrakecapError(f"--offsets gives {len(values)} values for {count} videos: give one per video")
    for value in values:
        try:
            float(value[:-1] if value.endswith("s") else value)
        except ValueError:
            raise DrakecapError(f"--offsets {value!r}: give frames (12) or seconds (0.2s)") from None
    return list(values)


def offset_seconds(offset: str, rate: float) -> float:
    """An offset as parse_offsets checks it (frames, or seconds ending in s), in seconds."""
    return float(offset[:-1]) if offset.endswith("s") else float(offset) / rate


def check_same_clock(frames: list[int], rates: list[float], names: list[str] | None = None) -> None:
    """Videos without offsets must be of one length and frame rate (within 1 %)."""
    if len(set(frames)) > 1 or max(rates) - min(rates) > 0.01 * max(rates):
        labels = [f"{name}: " for name in names] if names else [""] * len(frames)
        raise DrakecapError("the videos differ in length or frame rate ("
                            + ", ".join(f"{label}{n} frames at {r:.2f} fps" for label, n, r in zip(labels, frames, rates))
                            + "): give --offsets, or --sync auto to estimate them")


def synchronise(views: list[Keypoints], offsets: list[str] | None = None, auto: bool = False) -> Synchronised:
    """The views (each a video's keypoints) on one clock and at one rate; `offsets` as
    parse_offsets checks them, or `auto` to estimate them."""
    rates = [_rate(k) for k in views]
    if offsets is not None:
        offsets_s = [offset_seconds(o, rate) for o, rate in zip(offsets, rates)]
        offsets_s = [o - offsets_s[0] for o in offsets_s]
        how, correlation = "given", None
    elif auto:
        offsets_s, correlation = estimate_offsets(views)
        how = "estimated from the keypoints' vertical speeds"
    else:
        check_same_clock([len(k.times) for k in views], rates)
        offsets_s, how, correlation = [0.0] * len(views), "equal length and frame rate", None
    starts = [k.times[0] - o for k, o in zip(views, offsets_s)]
    ends = [k.times[-1] - o for k, o in zip(views, offsets_s)]
    slowest = int(np.argmin(rates))
    grid = views[slowest].times - offsets_s[slowest]
    half_frame = 0.5 / max(rates)
    grid = grid[(grid >= max(starts) - half_frame) & (grid <= min(ends) + half_frame)]
    if len(grid) < MIN_OVERLAP_FRAMES:
        raise DrakecapError(f"the videos overlap in {len(grid)} frames with these offsets "
                            f"({', '.join(f'{o:+.2f} s' for o in offsets_s)}): at least {MIN_OVERLAP_FRAMES} "
                            "are needed; check that they film the same take")
    resampled = [_resample(k, grid + o, grid) for k, o in zip(views, offsets_s)]
    return Synchronised(resampled, [round(o, 4) for o in offsets_s], how, correlation)


def estimate_offsets(views: list[Keypoints]) -> tuple[list[float], list[float]]:
    """Each view's offset (s) against the first, and the correlation it reached (1 for the first)."""
    rate = min(_rate(k) for k in views)
    signals = [_vertical_speeds(k, rate) for k in views]
    offsets, correlations = [0.0], [1.0]
    for keypoints, signal in zip(views[1:], signals[1:]):
        lag, r = _best_lag(signals[0], signal, int(MAX_LAG_SHARE * min(signals[0].shape[1], signal.shape[1])))
        # The signals start at each clip's first frame.
        offsets.append(lag / rate + float(keypoints.times[0] - views[0].times[0]))
        correlations.append(round(r, 3))
    return offsets, correlations


def _vertical_speeds(keypoints: Keypoints, rate: float) -> np.ndarray:
    """(len(MOVING), n): each of MOVING's vertical image speed, unsigned, on a grid at `rate` from
    the clip's first frame, its positions low-pass filtered at SPEED_FILTER_HZ, in body heights
    (the landmarks' box) per second; its mean over the clip where no person was seen."""
    from drakecap.filters import low_pass

    grid = keypoints.times[0] + np.arange(int((keypoints.times[-1] - keypoints.times[0]) * rate) + 1) / rate
    y = keypoints.pixels[:, MOVING, 1].astype(float)
    seen = keypoints.usable[:, None] & np.isfinite(y)
    size = np.nanmedian(keypoints.box[keypoints.usable, 3] - keypoints.box[keypoints.usable, 1]) \
        if keypoints.usable.any() else 1.0
    near_seen = np.interp(grid, keypoints.times, keypoints.usable.astype(float)) > 0.5
    speeds = []
    for j in range(len(MOVING)):
        ok = seen[:, j]
        if ok.sum() < 2:
            speeds.append(np.zeros(len(grid)))
            continue
        position = low_pass(np.interp(grid, keypoints.times[ok], y[ok, j]), SPEED_FILTER_HZ, rate)
        speed = np.abs(np.gradient(position)) * rate / max(size, 1.0)
        speeds.append(np.where(near_seen, speed, speed[near_seen].mean() if near_seen.any() else 0.0))
    return np.array(speeds)


def _best_lag(a: np.ndarray, b: np.ndarray, max_lag: int) -> tuple[int, float]:
    """The lag L (samples) with b[:, i + L] most like a[:, i] (channels (C, n) each), and the
    correlation there: the channels' products over the overlap, over the whole signals' norms
    (each channel less its mean over its whole signal), so that a lag whose overlap is short
    cannot score well on a few samples. Of lags that correlate about as well as the best
    (within a share SAME_PEAK of it), the smallest, since a periodic motion (steps, repeated squats)
    correlates at every period, and videos of one take start close together."""
    a = a - a.mean(1, keepdims=True)
    b = b - b.mean(1, keepdims=True)
    norm = np.sqrt((a * a).sum() * (b * b).sum())
    lags, values = [], []
    for lag in range(-max_lag, max_lag + 1):
        i0, i1 = max(0, -lag), min(a.shape[1], b.shape[1] - lag)
        if i1 - i0 < MIN_OVERLAP_FRAMES:
            continue
        lags.append(lag)
        values.append(float((a[:, i0:i1] * b[:, i0 + lag:i1 + lag]).sum() / norm) if norm > 0 else 0.0)
    if not lags:
        return 0, 0.0
    lags, values = np.array(lags), np.array(values)
    near = np.flatnonzero(values >= (1 - SAME_PEAK) * values.max())
    # Peaks only: a lag next to the best correlates nearly as well without being another period.
    peaks = [i for i in near if (i == 0 or values[i] >= values[i - 1]) and (i == len(values) - 1
                                                                          or values[i] >= values[i + 1])]
    chosen = min(peaks, key=lambda i: abs(lags[i]))
    return int(lags[chosen]), float(values[chosen])


def _rate(keypoints: Keypoints) -> float:
    return 1.0 / float(np.median(np.diff(keypoints.times))) if len(keypoints.times) > 1 else 30.0


def _resample(keypoints: Keypoints, at: np.ndarray, times: np.ndarray) -> Keypoints:
    """keypoints at its own times `at`, given the common `times`: landmarks interpolated
    between the frames either side, usable where both are."""
    source = keypoints.times
    after = np.searchsorted(source, at).clip(1, len(source) - 1)
    before = after - 1
    share = np.clip((at - source[before]) / np.maximum(source[after] - source[before], 1e-9), 0.0, 1.0)
    # Within a thousandth of a frame of one: that frame alone (same-rate videos stay exact).
    share = np.where(share < 1e-3, 0.0, np.where(share > 1 - 1e-3, 1.0, share))

    def mix(values):
        w = share.reshape((-1,) + (1,) * (values.ndim - 1))
        lower, upper = values[before].astype(float), values[after].astype(float)
        return np.where(w == 0, lower, np.where(w == 1, upper, (1 - w) * lower + w * upper))

    usable = np.where(share == 0, keypoints.usable[before], np.where(
        share == 1, keypoints.usable[after], keypoints.usable[before] & keypoints.usable[after]))
    nearest = np.where(share < 0.5, before, after)
    return dataclasses.replace(keypoints, times=times.copy(), frame_index=keypoints.frame_index[nearest],
                               pixels=mix(keypoints.pixels), world=mix(keypoints.world), box=mix(keypoints.box),
                               presence=mix(keypoints.presence), usable=usable,
                               reason=keypoints.reason[nearest])
