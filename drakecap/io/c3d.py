"""C3D input (markers and force plates) through ezc3d.

C3D labs are usually Z up; data come back in OpenSim's ground G (Y up), as
.trc data do: p_G = R_GL p_L with R_GL = Rx(-90 deg) for a Z-up lab L.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from drakecap.errors import DrakecapError
from drakecap.io.opensim_files import MarkerData

_TO_METRES = {"m": 1.0, "mm": 1e-3, "cm": 1e-2}
# Lab Z up -> OpenSim Y up: x stays, y_G = z_L, z_G = -y_L.
R_GL_Z_UP = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])


@dataclass
class ForcePlate:
    """One plate at the analog rate, in G: force (T, 3) N, centre of
    pressure p_GC (T, 3) m, free moment about the vertical (T, 3) Nm."""

    time: np.ndarray
    force: np.ndarray
    p_GC: np.ndarray
    free_moment: np.ndarray
    rate: float


def read_c3d(path: str | Path, vertical: str = "z") -> tuple[MarkerData, list[ForcePlate]]:
    """Markers (m, G) and force plates of a C3D file; `vertical` is the
    lab's up axis ("z" or "y")."""
    import ezc3d

    path = Path(path)
    if not path.is_file():
        raise DrakecapError(f"no such file: {path}")
    try:
        c3d = ezc3d.c3d(str(path), extract_forceplat_data=True)
    except Exception as error:        # ezc3d raises bare RuntimeErrors
        raise DrakecapError(f"{path}: not a readable C3D file ({error})") from None
    R_GL = R_GL_Z_UP if vertical == "z" else np.eye(3)
    points = c3d["parameters"]["POINT"]
    units = points["UNITS"]["value"][0].strip().lower() if points["UNITS"]["value"] else "mm"
    if units not in _TO_METRES:
        raise DrakecapError(f"{path}: unknown point units {units!r}")
    rate = float(points["RATE"]["value"][0])
    names = [label.strip() for label in points["LABELS"]["value"]]
    p_LM = c3d["data"]["points"][:3].transpose(2, 1, 0) * _TO_METRES[units]   # (T, M, 3)
    first = c3d["header"]["points"]["first_frame"]
    time = (first + np.arange(p_LM.shape[0])) / rate
    markers = MarkerData(time=time, names=names, p_GM=p_LM @ R_GL.T, rate=rate)
    plates = []
    analog_rate = float(c3d["parameters"]["ANALOG"]["RATE"]["value"][0])
    for platform in c3d["data"]["platform"]:
        length = _TO_METRES.get(platform["unit_position"].strip().lower(), 1e-3)
        moment = 1e-3 if platform["unit_moment"].strip().lower() == "nmm" else 1.0
        force = platform["force"].T
        plates.append(ForcePlate(
            time=first / rate + np.arange(force.shape[0]) / analog_rate,
            force=force @ R_GL.T,
            p_GC=(platform["center_of_pressure"].T * length) @ R_GL.T,
            free_moment=(platform["Tz"].T * moment) @ R_GL.T,
            rate=analog_rate))
    return markers, plates
