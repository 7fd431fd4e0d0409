"""The kinetics stage, from measured force plates: inverse dynamics (`drakecap id`).

Input: kinematics (.mot), a model (`drakecap ik`'s OUT/model or a shipped
one), force-plate data (.mot/.sto) and the ExternalLoads .xml naming its
columns. Output: `joint_moments.sto` (every coordinate: Nm or N, and in
%BW*ht) and `id_report.json`.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.interpolate import make_interp_spline
from scipy.signal import butter, filtfilt
from tqdm import tqdm

from drakecap.constants import GRAVITY
from drakecap.errors import DrakecapError
from drakecap.io.external_loads import ExternalLoad, read_external_loads
from drakecap.io.opensim_files import TimeSeries, read_storage, write_storage
from drakecap.io.outputs import check_output_folder, staged_output, write_json
from drakecap.kinematics import read_kinematics
from drakecap.models.library import load_model
from drakecap.models.plant import build_plant
from drakecap.models.skeleton import Skeleton
from drakecap.solvers.inverse_dynamics import generalized_forces

MOMENTS_FILE = "joint_moments.sto"
ID_REPORT_FILE = "id_report.json"
PELVIS_RESIDUALS = ("pelvis_tilt", "pelvis_list", "pelvis_rotation",
                    "pelvis_tx", "pelvis_ty", "pelvis_tz")


@dataclass
class Kinetics:
    """Generalized forces: time (T,), forces (T, N) in skeleton order (Nm, N)."""

    skeleton: Skeleton
    time: np.ndarray
    forces: np.ndarray

    def labels(self) -> list[str]:
        return [f"{c.name}_{'moment' if c.kind == 'rotational' else 'force'}"
                for c in self.skeleton.coordinates]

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


def resample_loads(loads: list[ExternalLoad], time_s: np.ndarray) -> list[ExternalLoad]:
    """Loads interpolated at the kinematics' frame times (NaN gaps as zero)."""
    def at(array):
        array = np.nan_to_num(array)
        return np.column_stack([np.interp(time_s, load.time, array[:, i]) for i in range(3)])

    resampled = []
    for load in loads:
        if time_s[0] < load.time[0] - 1e-9 or time_s[-1] > load.time[-1] + 1e-9:
            raise DrakecapError(f"the force data ({load.time[0]:g}-{load.time[-1]:g} s) do not "
                                f"cover the kinematics ({time_s[0]:g}-{time_s[-1]:g} s)")
        resampled.append(ExternalLoad(load.name, load.body, time_s, at(load.force),
                                      at(load.p_GP), at(load.torque)))
    return resampled


def run_id(*, kinematics_path: str | Path, model: str, grf_path: str | Path,
           external_forces_path: str | Path, out_dir: str | Path,
           cutoff_hz: float | None = 6.0, start: float | None = None, end: float | None = None,
           bodies: dict[str, str] | None = None, quiet: bool = False) -> Kinetics:
    """Inverse dynamics with measured loads; writes joint_moments.sto."""
    check_output_folder(out_dir)
    skeleton = load_model(model)
    sp = build_plant(skeleton)
    for name in (bodies or {}).values():
        if not sp.plant.HasBodyNamed(name):
            raise DrakecapError(f"the model has no body named {name!r}")
    time_s, values = read_kinematics(kinematics_path, skeleton)
    grf = read_storage(grf_path)
    loads = read_external_loads(external_forces_path, grf, bodies)
    for load in loads:
        if not sp.plant.HasBodyNamed(load.body):
            raise DrakecapError(f"{external_forces_path}: {load.name} is applied to "
                                f"{load.body!r}, which the model lacks")
    values, speeds, accelerations = smooth_derivatives(time_s, values, cutoff_hz)
    window = (time_s >= (start if start is not None else -np.inf) - 1e-9) & \
             (time_s <= (end if end is not None else np.inf) + 1e-9)
    if window.sum() < 2:
        raise DrakecapError("the --start/--end window holds fewer than two frames")
    time_s = time_s[window]
    loads = resample_loads(loads, time_s)
    begin = time.perf_counter()
    with tqdm(total=len(time_s), desc="ID", unit="frame", disable=quiet) as bar:
        forces = generalized_forces(sp, values[window], speeds[window], accelerations[window],
                                    loads, progress=bar.update)
    kinetics = Kinetics(skeleton, time_s, forces)
    report = {
        "inputs": {"kinematics": str(kinematics_path), "model": str(model), "grf": str(grf_path),
                   "external_forces": str(external_forces_path), "cutoff_hz": cutoff_hz,
                   "loads": {load.name: load.body for load in loads}},
        "frames": int(len(time_s)),
        "wall_time_s": time.perf_counter() - begin,
        "mass_kg": skeleton.mass,
        "height_m": skeleton.height,
        "pelvis_residuals_max": {name: float(np.abs(kinetics.column(name)).max())
                                 for name in PELVIS_RESIDUALS if name in sp.coordinate_names},
    }
    with staged_output(out_dir) as staging:
        kinetics.save(staging / MOMENTS_FILE, skeleton.height)
        write_json(staging / ID_REPORT_FILE, report)
    return kinetics
