"""Keypoints seen by several calibrated cameras -> 3D points in the calibration's world.

Per keypoint and frame: the confidence-weighted linear (DLT) solution over the views that see
it; where a view is far off it (a keypoint put on the wrong limb, or on someone else, in one
view) and three or more views remain, the view without which the others agree is dropped and
the point solved again. Frames: p_C = R_CW p_W + p_CW per camera (OpenCV's camera axes); pixels
are undistorted before they arrive. Shapes: V views, T frames, K keypoints.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np

# A view's keypoint takes part where its confidence is above this (BlazePose's visibility of a
# limb it guesses behind the body is 0.1-0.4, of one it sees 0.8-1.0).
MIN_CONFIDENCE = 0.5
# A point whose largest reprojection error is above this is checked for an outlier view; the
# view is dropped where the others then agree within it (a real video's keypoints scatter 2-5 px
# about one another across views; one on the wrong limb is tens of pixels off).
OUTLIER_PX = 12.0

@dataclass
class Triangulation:
    """points (T, K, 3) m in W, NaN where fewer than two views agree; used (V, T, K) bool: the
    views each point was solved from; error_px (V, T, K): each view's reprojection error of the
    point (NaN where the point is NaN or the view did not see it)."""

    points: np.ndarray
    used: np.ndarray
    error_px: np.ndarray

    @property
    def views(self) -> np.ndarray:
        """(T, K) how many views each point was solved from."""
        return self.used.sum(0)


def triangulate(uv: np.ndarray, confidence: np.ndarray, K: np.ndarray, R_CW: np.ndarray,
                p_CW: np.ndarray) -> Triangulation:
    """uv (V, T, K, 2) undistorted pixels, confidence (V, T, K) in [0, 1], K (V, 3, 3),
    R_CW (V, 3, 3), p_CW (V, 3) m -> Triangulation."""
    V = len(uv)
    P, f, x, used, weight = _views(uv, confidence, K, R_CW, p_CW)
    unresolved = np.zeros(used.shape[1:], bool)
    while True:
        points = _solve(x, weight, P)
        error = np.where(used, _errors(points, x, P, f), np.nan)
        n = used.sum(0)
        check = (n >= 3) & (np.nanmax(np.where(used, error, -1.0), axis=0) > OUTLIER_PX) & ~unresolved
        if not check.any():
            break
        # Without each view in turn: how far the others are from their own point.
        rest = np.full((V,) + check.shape, np.inf)
        for v in range(V):
            alone = weight.copy()
            alone[v] = 0.0
            others = np.where(used & (np.arange(V) != v)[:, None, None], _errors(_solve(x, alone, P), x, P, f), -1.0)
            rest[v] = np.where(used[v], np.nan_to_num(others, nan=np.inf).max(0), np.inf)
        drop = np.argmin(rest, axis=0)
        agree = check & (np.take_along_axis(rest, drop[None], 0)[0] <= OUTLIER_PX)
        unresolved |= check & ~agree
        t, k = np.nonzero(agree)
        used[drop[t, k], t, k] = False
        weight[drop[t, k], t, k] = 0.0
    points[n < 2] = np.nan
    used[:, n < 2] = False
    error[:, n < 2] = np.nan
    return Triangulation(points, used, error)


def view_agreement(uv: np.ndarray, confidence: np.ndarray, K: np.ndarray, R_CW: np.ndarray,
                   p_CW: np.ndarray) -> list[dict | None]:
    """How well each view agrees with the others (arguments as `triangulate`'s): its keypoints
    against the projection of the points that two other views triangulate, over the keypoints
    all three see, for the pair of others it agrees with best: the median distance (px), the
    mean offset (x, y) px and how many points. A view whose calibration or clock is off sits far
    from every pair, most often by a steady offset; a view that agrees with some pair is not the
    one at fault (the pairs with the faulty view are off for everyone). With three views each has
    one pair, so a fault shows in all three. A few pixels is BlazePose's own scatter. None for a
    view with fewer than two others, or none that see its keypoints."""
    V = len(uv)
    P, f, x, seen, weight = _views(uv, confidence, K, R_CW, p_CW)
    agreement = []
    for v in range(V):
        best = None
        for a, b in itertools.combinations([w for w in range(V) if w != v], 2):
            here = seen[v] & seen[a] & seen[b]
            if not here.any():
                continue
            pair = np.zeros_like(weight)
            pair[[a, b]] = weight[[a, b]]
            p_C = _solve(x, pair, P) @ R_CW[v].T + p_CW[v]
            with np.errstate(divide="ignore", invalid="ignore"):
                offset = ((x[v] - p_C[..., :2] / p_C[..., 2:]) * f[v, 0, 0])[here]  # keypoint - projection
            offset = offset[np.isfinite(offset).all(-1)]
            median = float(np.median(np.linalg.norm(offset, axis=-1))) if len(offset) else np.inf
            if best is None or median < best[0]:
                best = (median, offset)
        agreement.append(None if best is None or not np.isfinite(best[0]) else {
            "median_px": round(best[0], 1), "offset_px": np.round(best[1].mean(0), 1).tolist(),
            "points": int(len(best[1]))})
    return agreement


def _views(uv, confidence, K, R_CW, p_CW):
    """The views' projection matrices P (V, 3, 4), focal lengths f (V, 1, 1, 2), normalised image
    coordinates x (V, T, K, 2) (a pixel's error the same size in every view's rows), which
    keypoints take part (V, T, K) and their weights."""
    P = np.concatenate([R_CW, p_CW[:, :, None]], axis=2)
    f = np.stack([K[:, 0, 0], K[:, 1, 1]], -1)[:, None, None]
    x = (uv - K[:, :2, 2][:, None, None]) / f
    seen = (confidence > MIN_CONFIDENCE) & np.isfinite(x).all(-1)
    return P, f, x, seen, np.where(seen, confidence, 0.0)


def _solve(x: np.ndarray, weight: np.ndarray, P: np.ndarray) -> np.ndarray:
    """(T, K, 3): per point, the weighted DLT solution (least squares of the homogeneous
    rows x P[2] - P[axis], one pair per view)."""
    rows = np.stack([x[..., 0, None] * P[:, None, None, 2] - P[:, None, None, 0],
                     x[..., 1, None] * P[:, None, None, 2] - P[:, None, None, 1]], 3)   # (V, T, K, 2, 4)
    rows = np.nan_to_num(rows) * weight[..., None, None]
    A = np.moveaxis(rows, 0, 2).reshape(rows.shape[1], rows.shape[2], -1, 4)           # (T, K, 2V, 4)
    # The homogeneous point is the eigenvector of A^T A with the least eigenvalue.
    _, vectors = np.linalg.eigh(np.swapaxes(A, -1, -2) @ A)
    X = vectors[..., 0]
    w = X[..., 3]
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(np.abs(w[..., None]) > 1e-12, X[..., :3] / w[..., None], np.nan)


def _errors(points: np.ndarray, x: np.ndarray, P: np.ndarray, f: np.ndarray) -> np.ndarray:
    """(V, T, K) pixels between each view's keypoint and the point's projection into it."""
    p_C = np.einsum("vij,tkj->vtki", P[:, :, :3], points) + P[:, None, None, :, 3]
    with np.errstate(divide="ignore", invalid="ignore"):
        projected = p_C[..., :2] / p_C[..., 2:]
    return np.linalg.norm((projected - x) * f, axis=-1)
