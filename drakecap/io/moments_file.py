"""Joint moments files: generalized forces over time as OpenSim's .sto, in Nm and N and
normalised to body weight and height."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from drakecap.constants import GRAVITY
from drakecap.errors import DrakecapError
from drakecap.io.opensim_files import TimeSeries, read_storage, write_storage
from drakecap.models.skeleton import Skeleton


@dataclass
class Kinetics:
    """Generalized forces: time (T,), forces (T, N) in skeleton order (Nm, N)."""

    skeleton: Skeleton
    time: np.ndarray
    forces: np.ndarray

    def labels(self) -> list[str]:
        return _labels(self.skeleton)

    @classmethod
    def load(cls, path: str | Path, skeleton: Skeleton) -> "Kinetics":
        """A joint moments file of `skeleton`'s coordinates (as `save` writes it)."""
        series = read_storage(path)
        missing = [label for label in _labels(skeleton) if label not in series.labels]
        if missing:
            raise DrakecapError(f"{path}: no {missing[0]} column (and {len(missing) - 1} more): not this "
                                f"model's joint moments")
        return cls(skeleton, series.time, np.column_stack([series.column(label) for label in _labels(skeleton)]))

    def normalised(self, height: float) -> np.ndarray:
        """Forces in %BW*ht (moments) and %BW (forces)."""
        weight = self.skeleton.mass * GRAVITY
        scale = np.array([100.0 / (weight * height) if c.kind == "rotational" else 100.0 / weight
                          for c in self.skeleton.coordinates])
        return self.forces * scale

    def save(self, path: str | Path, height: float) -> None:
        labels = self.labels()
        values = np.hstack([self.forces, self.normalised(height)])
        series = TimeSeries(self.time, labels + [f"{label}_pct_bw_ht" if label.endswith("moment")
                                                 else f"{label}_pct_bw" for label in labels],
                            values, name="Inverse Dynamics Generalized Forces")
        write_storage(path, series)

    def column(self, coordinate: str) -> np.ndarray:
        return self.forces[:, [c.name for c in self.skeleton.coordinates].index(coordinate)]


def _labels(skeleton: Skeleton) -> list[str]:
    return [f"{c.name}_{'moment' if c.kind == 'rotational' else 'force'}" for c in skeleton.coordinates]
