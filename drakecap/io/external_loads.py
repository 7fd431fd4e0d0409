"""OpenSim external loads: an ExternalLoads .xml naming the columns of a
ground-reaction .mot/.sto, and the per-body loads they describe.

Only loads expressed in ground (what force plates give) are supported.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from drakecap.errors import DrakecapError
from drakecap.io.opensim_files import TimeSeries
from drakecap.io.xml_files import parse_xml


@dataclass
class ExternalLoad:
    """One load on `body`, sampled at `time` (T,), in OpenSim's ground G:
    force (T, 3) N applied at point p_GP (T, 3) m, plus a free torque (T, 3) Nm."""

    name: str
    body: str
    time: np.ndarray
    force: np.ndarray
    p_GP: np.ndarray
    torque: np.ndarray


def read_external_loads(xml_path: str | Path, grf: TimeSeries,
                        bodies: dict[str, str] | None = None) -> list[ExternalLoad]:
    """Reads the ExternalLoads file and takes its columns from `grf`.

    `bodies` overrides `applied_to_body` by load name (for files that put
    every plate on one foot).
    """
    path = Path(xml_path)
    root = parse_xml(path)
    loads = []
    for element in root.iter("ExternalForce"):
        name = element.get("name")
        for key in ("force_expressed_in_body", "point_expressed_in_body"):
            frame = (element.findtext(key) or "ground").strip()
            if frame != "ground":
                raise DrakecapError(f"{path}: {name}: only loads expressed in ground are "
                                    f"supported ({key} is {frame!r})")
        body = (bodies or {}).get(name, element.findtext("applied_to_body").strip())

        loads.append(ExternalLoad(name=name, body=body, time=grf.time,
                                  force=_columns(element, "force_identifier", grf, path),
                                  p_GP=_columns(element, "point_identifier", grf, path),
                                  torque=_columns(element, "torque_identifier", grf, path,
                                                  required=False)))
    if not loads:
        raise DrakecapError(f"{path}: no <ExternalForce> in the file")
    return loads


def _columns(element, identifier_key: str, grf: TimeSeries, path: Path,
             required: bool = True) -> np.ndarray:
    """The (T, 3) columns `<identifier>x/y/z` that the load's element names."""
    identifier = (element.findtext(identifier_key) or "").strip()
    if not identifier:
        if required:
            raise DrakecapError(f"{path}: {element.get('name')} has no {identifier_key}")
        return np.zeros((len(grf.time), 3))
    return np.column_stack([grf.column(identifier + axis) for axis in "xyz"])
