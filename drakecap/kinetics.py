"""The kinetics stage, from measured force plates: inverse dynamics (`drakecap id`).

Input: kinematics (.mot), a model (`drakecap ik`'s OUT/model or a shipped
one), force-plate data (.mot/.sto) and the ExternalLoads .xml naming its
columns. Output: `joint_moments.sto` (every coordinate: Nm or N, and in
%BW*ht) and `id_report.json`.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
from tqdm import tqdm

from drakecap.errors import DrakecapError
from drakecap.filters import smooth_derivatives
from drakecap.io.external_loads import ExternalLoad, read_external_loads
from drakecap.io.kinematics_file import read_kinematics
from drakecap.io.layout import ID_REPORT, MOMENTS_FILE
from drakecap.io.moments_file import Kinetics
from drakecap.io.opensim_files import read_storage
from drakecap.io.outputs import check_output_folder, staged_output, write_json
from drakecap.models.library import load_model
from drakecap.models.plant import build_plant
from drakecap.solvers.inverse_dynamics import generalized_forces

PELVIS_RESIDUALS = ("pelvis_tilt", "pelvis_list", "pelvis_rotation",
                    "pelvis_tx", "pelvis_ty", "pelvis_tz")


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
        write_json(staging / ID_REPORT, report)
    return kinetics
