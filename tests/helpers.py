"""Helpers for the tests: shared-data paths and synthetic marker data."""

from pathlib import Path

import numpy as np
import pytest

from drakecap.io.opensim_files import MarkerData

SHARED = Path(__file__).resolve().parents[1] / ".." / "shared" / "data"
MODELS = SHARED / "models"
SUBJECT4 = SHARED / "mocap" / "labvalidation_subject4"


def needs_shared(*parts) -> Path:
    """The shared path, or a skip saying what is missing."""
    path = SHARED.joinpath(*parts)
    if not path.exists():
        pytest.skip(f"shared data not found: {path} (tests that read ../shared need it)")
    return path


def synthetic_motion(skeleton, frames: int, seed: int = 0) -> np.ndarray:
    """(frames, N) smooth coordinates inside the joint limits: each free
    coordinate a sinusoid, the body turned 2 rad and standing 0.9 m high."""
    rng = np.random.default_rng(seed)
    names = [c.name for c in skeleton.coordinates]
    t = np.linspace(0.0, 1.0, frames)
    motion = np.tile([c.default for c in skeleton.coordinates], (frames, 1))
    for i, c in enumerate(skeleton.coordinates):
        if c.locked_for_ik:
            continue
        low, high = max(c.range[0], -0.6), min(c.range[1], 0.9)
        phase, speed = rng.uniform(0, 2 * np.pi), rng.uniform(0.5, 1.5)
        motion[:, i] = 0.5 * (low + high) + (high - low) / 3 * np.sin(2 * np.pi * speed * t + phase)
    motion[:, names.index("pelvis_rotation")] += 2.0
    motion[:, names.index("pelvis_ty")] = 0.9
    motion[:, names.index("pelvis_tx")] = np.linspace(0.0, 1.0, frames)
    return motion


def synthetic_markers(sp, motion, rate=100.0, noise=0.0, seed=0) -> MarkerData:
    """Model markers by forward kinematics, in G, with Gaussian noise (m)."""
    p_GM = sp.marker_positions(motion)
    p_GM += np.random.default_rng(seed).normal(0.0, noise, p_GM.shape)
    time = np.arange(len(motion)) / rate
    return MarkerData(time=time, names=[m.name for m in sp.skeleton.markers], p_GM=p_GM, rate=rate)


def needs_blazepose():
    """Skips unless the BlazePose weights are set up (`drakecap setup`, which .ci/run runs)."""
    from drakecap.pose.weights import cache_dir, is_set_up

    if not is_set_up():
        pytest.skip(f"BlazePose weights not in {cache_dir()}: run `drakecap setup`")
