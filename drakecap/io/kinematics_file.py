"""Kinematics files: coordinates over time as OpenSim's .mot (degrees, OpenSim's names),
read into and written from the model's coordinate order in radians and metres."""

from __future__ import annotations

import numpy as np

from drakecap.errors import DrakecapError
from drakecap.io.opensim_files import TimeSeries, read_storage, write_storage
from drakecap.models.skeleton import Skeleton


def rotational_names(skeleton: Skeleton) -> set[str]:
    return {c.name for c in skeleton.coordinates if c.kind == "rotational"}


def write_kinematics(path, skeleton: Skeleton, time_s: np.ndarray, coordinates: np.ndarray) -> None:
    """(T, N) coordinates (rad, m) -> .mot in degrees, OpenSim's layout."""
    series = TimeSeries(time=time_s, labels=[c.name for c in skeleton.coordinates],
                        values=coordinates, name="Coordinates")
    write_storage(path, series, rotational=rotational_names(skeleton), in_degrees=True)


def read_kinematics(path, skeleton: Skeleton) -> tuple[np.ndarray, np.ndarray]:
    """.mot -> time (T,), coordinates (T, N) in skeleton order (rad, m);
    coordinates the file lacks take their default value."""
    series = read_storage(path, rotational=rotational_names(skeleton))
    coordinates = np.tile([c.default for c in skeleton.coordinates], (len(series.time), 1))
    found = 0
    for i, c in enumerate(skeleton.coordinates):
        if c.name in series.labels:
            coordinates[:, i] = series.column(c.name)
            found += 1
    if found == 0:
        raise DrakecapError(f"{path}: none of the model's coordinates are in the file")
    return series.time, coordinates


def check_ranges(skeleton: Skeleton, time_s: np.ndarray, values: np.ndarray, slack_deg: float = 1.0,
                 slack_m: float = 0.01) -> None:
    """The kinematics (T, N) must stay inside the model's ranges (give or take the slack):
    outside them its joint functions and muscle paths are not defined."""
    for i, coordinate in enumerate(skeleton.coordinates):
        low, high = coordinate.range
        slack = np.deg2rad(slack_deg) if coordinate.kind == "rotational" else slack_m
        outside = np.flatnonzero((values[:, i] < low - slack) | (values[:, i] > high + slack))
        if len(outside):
            k = outside[0]
            unit, scale = ("deg", np.rad2deg(1.0)) if coordinate.kind == "rotational" else ("m", 1.0)
            raise DrakecapError(
                f"{coordinate.name} is {values[k, i] * scale:.1f} {unit} at {time_s[k]:.2f} s, outside "
                f"the model's range {low * scale:.1f} to {high * scale:.1f} {unit}")
