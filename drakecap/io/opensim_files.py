"""OpenSim's text formats: marker trajectories (.trc) and time series (.mot, .sto).

Data are kept in the file's own frame, OpenSim's ground G (Y up); converting to
Drake's Z-up world is the plant's business. Readers return SI units: metres,
and radians for rotational columns of a .mot/.sto written in degrees.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from drakecap.errors import DrakecapError
from drakecap.io.outputs import write_text

# OpenSim's ground G from Drake's world W (x forward, y left, z up): G is x forward, y up,
# z right. p_G = R_GW p_W; the plant's R_WG (models/plant.py) is its transpose.
R_GW = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])

ROUNDING_S = 6e-4            # s: a time column written to the millisecond, and a little more
_LENGTH_UNITS = {"m": 1.0, "mm": 1e-3, "cm": 1e-2, "dm": 1e-1, "in": 0.0254, "ft": 0.3048}


@dataclass
class MarkerData:
    """Marker trajectories.

    time: (T,) float64, s.  p_GM: (T, M, 3) float64, m, in OpenSim's ground G;
    NaN where a marker is missing.  rate: frames per second.
    """

    time: np.ndarray
    names: list[str]
    p_GM: np.ndarray
    rate: float

    def __post_init__(self):
        if self.p_GM.shape != (len(self.time), len(self.names), 3):
            raise DrakecapError(
                f"marker array has shape {self.p_GM.shape}, expected "
                f"({len(self.time)}, {len(self.names)}, 3)")

    def index(self, name: str) -> int:
        return self.names.index(name)

    def select(self, frames: slice | np.ndarray) -> "MarkerData":
        return MarkerData(self.time[frames], list(self.names), self.p_GM[frames], self.rate)


@dataclass
class TimeSeries:
    """A .mot/.sto table: time (T,) s, values (T, C) in SI units.

    `header` keeps the free-form header lines other than the ones we write.
    """

    time: np.ndarray
    labels: list[str]
    values: np.ndarray
    name: str = ""
    header: dict[str, str] = field(default_factory=dict)

    def column(self, label: str) -> np.ndarray:
        try:
            return self.values[:, self.labels.index(label)]
        except ValueError:
            raise DrakecapError(f"no column {label!r} in {self.name or 'the table'}") from None


def read_trc(path: str | Path) -> MarkerData:
    """Reads a .trc file into metres, whatever its `Units` field says."""
    lines = _read_lines(path)
    if len(lines) < 5 or not lines[0].startswith("PathFileType"):
        raise DrakecapError(f"{path}: not a .trc file (no PathFileType header)")
    keys = lines[1].rstrip("\r\n").split("\t")
    values = lines[2].rstrip("\r\n").split("\t")
    header = {k.strip(): v.strip() for k, v in zip(keys, values)}
    units = header.get("Units", "").lower()
    if units not in _LENGTH_UNITS:
        raise DrakecapError(f"{path}: unknown marker units {header.get('Units')!r} "
                            f"(expected one of {', '.join(_LENGTH_UNITS)})")
    try:
        rate = float(header["DataRate"])
        num_markers = int(header["NumMarkers"])
    except (KeyError, ValueError):
        raise DrakecapError(f"{path}: malformed .trc header (DataRate, NumMarkers)") from None
    names = [n.strip() for n in lines[3].rstrip("\r\n").split("\t")[2:] if n.strip()]
    if len(names) != num_markers:
        raise DrakecapError(f"{path}: header says {num_markers} markers, "
                            f"column line names {len(names)}")
    rows = [line for line in lines[5:] if line.strip()]
    width = 2 + 3 * num_markers
    table = np.full((len(rows), width), np.nan)
    for i, line in enumerate(rows):
        fields = line.rstrip("\r\n").split("\t")[:width]
        try:
            table[i, :len(fields)] = [float(f) if f.strip() else math.nan for f in fields]
        except ValueError:
            raise DrakecapError(f"{path}: non-numeric value in data row {i + 1}") from None
    if len(rows) == 0:
        raise DrakecapError(f"{path}: no data rows")
    declared = header.get("NumFrames", "")
    if declared.isdigit() and int(declared) > len(rows):
        raise DrakecapError(f"{path}: the header says {declared} frames, the file holds {len(rows)}: "
                            f"it looks cut short")
    p_GM = table[:, 2:].reshape(len(rows), num_markers, 3) * _LENGTH_UNITS[units]
    return MarkerData(time=recorded_times(table[:, 1], rate), names=names, p_GM=p_GM, rate=rate)


def recorded_times(time_s: np.ndarray, rate: float | None = None) -> np.ndarray:
    """The even grid (at `rate`, if given) that a time column was recorded on,
    where it differs from one only by rounding (OpenSim's example walk at
    60 Hz: 0.017, 0.033, 0.05 s); else the column as it is. Derivatives
    taken against the rounded times jitter: 0.3 ms on 16.7 ms frames put
    +-450 N of fore-aft residual on a 1.1 m/s pelvis in inverse dynamics."""
    if len(time_s) < 3:
        return time_s
    k = np.arange(len(time_s))
    step = 1.0 / rate if rate else np.polyfit(k, time_s, 1)[0]
    grid = np.mean(time_s - k * step) + k * step
    return grid if np.abs(time_s - grid).max() <= min(ROUNDING_S, 0.2 * step) else time_s


def write_trc(path: str | Path, markers: MarkerData, units: str = "m") -> None:
    """Writes a .trc file (OpenSim 4 layout); NaN markers become empty fields."""
    scale = 1.0 / _LENGTH_UNITS[units]
    num_frames, num_markers = len(markers.time), len(markers.names)
    lines = [
        f"PathFileType\t4\t(X/Y/Z)\t{Path(path).name}",
        "DataRate\tCameraRate\tNumFrames\tNumMarkers\tUnits\tOrigDataRate\t"
        "OrigDataStartFrame\tOrigNumFrames",
        f"{markers.rate:g}\t{markers.rate:g}\t{num_frames}\t{num_markers}\t{units}\t"
        f"{markers.rate:g}\t1\t{num_frames}",
        "Frame#\tTime\t" + "\t\t\t".join(markers.names) + "\t\t",
        "\t\t" + "\t".join(f"{axis}{i + 1}" for i in range(num_markers) for axis in "XYZ"),
        "",
    ]
    flat = markers.p_GM.reshape(num_frames, -1) * scale
    for k in range(num_frames):
        cells = ["" if math.isnan(v) else f"{v:.6f}" for v in flat[k]]
        lines.append(f"{k + 1}\t{markers.time[k]:.6f}\t" + "\t".join(cells))
    write_text(path, "\n".join(lines) + "\n")


def read_storage(path: str | Path, rotational: set[str] | None = None) -> TimeSeries:
    """Reads a .mot or .sto file.

    With `inDegrees=yes`, the columns named in `rotational` are converted to
    radians; pass the model's rotational coordinate names for kinematics.
    """
    lines = _read_lines(path)
    try:
        end = next(i for i, line in enumerate(lines) if line.strip().lower() == "endheader")
    except StopIteration:
        raise DrakecapError(f"{path}: not a .mot/.sto file (no 'endheader' line)") from None
    header, name = {}, ""
    for line in lines[:end]:
        if "=" in line:
            key, value = line.split("=", 1)
            header[key.strip()] = value.strip()
        elif line.strip() and not name:
            name = line.strip()
    if end + 1 >= len(lines):
        raise DrakecapError(f"{path}: no column labels after 'endheader'")
    labels = lines[end + 1].split()
    try:
        values = np.array([[float(v) for v in line.split()]
                           for line in lines[end + 2:] if line.strip()], dtype=float)
    except ValueError:
        raise DrakecapError(f"{path}: non-numeric value in the data") from None
    if values.ndim != 2 or values.shape[0] == 0 or values.shape[1] != len(labels):
        raise DrakecapError(f"{path}: rows do not match the {len(labels)} column labels")
    if labels[0].lower() != "time":
        raise DrakecapError(f"{path}: first column is {labels[0]!r}, expected 'time'")
    data = values[:, 1:].copy()
    in_degrees = header.get("inDegrees", "no").lower() == "yes"
    if in_degrees and rotational:
        for j, label in enumerate(labels[1:]):
            if label in rotational:
                data[:, j] = np.deg2rad(data[:, j])
    header.pop("inDegrees", None)
    for key in ("nRows", "nColumns", "version", "DataType"):
        header.pop(key, None)
    return TimeSeries(time=recorded_times(values[:, 0]), labels=labels[1:], values=data, name=name,
                      header=header)


def write_storage(path: str | Path, series: TimeSeries,
                  rotational: set[str] | None = None, in_degrees: bool = False) -> None:
    """Writes a .mot/.sto file; with `in_degrees`, the `rotational` columns
    are converted from radians to degrees, as OpenSim expects of a .mot."""
    data = series.values.copy()
    if in_degrees and rotational:
        for j, label in enumerate(series.labels):
            if label in rotational:
                data[:, j] = np.rad2deg(data[:, j])
    lines = [series.name or Path(path).stem, "version=1",
             f"nRows={len(series.time)}", f"nColumns={len(series.labels) + 1}",
             f"inDegrees={'yes' if in_degrees else 'no'}"]
    lines += [f"{key}={value}" for key, value in series.header.items()]
    lines += ["endheader", "\t".join(["time", *series.labels])]
    for t, row in zip(series.time, data):
        lines.append("\t".join([f"{t:.6f}", *(f"{v:.8g}" for v in row)]))
    write_text(path, "\n".join(lines) + "\n")


def _read_lines(path: str | Path) -> list[str]:
    path = Path(path)
    if not path.is_file():
        raise DrakecapError(f"no such file: {path}")
    try:
        return path.read_text(errors="strict").splitlines()
    except UnicodeDecodeError:
        raise DrakecapError(f"{path}: not a text file") from None
