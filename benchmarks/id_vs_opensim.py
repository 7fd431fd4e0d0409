"""`drakecap id` against OpenSim 4.6's InverseDynamicsTool: same model,
kinematics and force plates (OpenCap lab-validation subject 4).

    python benchmarks/id_vs_opensim.py [--data ../shared/data] [--trials walking1 squats1 STS1]

Both run on AddBiomechanics' scaled LaiUhlrich2022 (`Models/optimized_scale_and_markers.osim`,
converted by `drakecap convert-osim` for drakecap) with its reference IK, low-pass filtered once at 6 Hz
and given to both unfiltered, and the plates applied as the data README says (plate 1 on calcn_r, plate 2
on calcn_l). Prints the moment MAE per coordinate (Nm), the largest pelvis residuals of each, and the
speed of each.
"""

from __future__ import annotations

import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from common import lab_validation_arguments
from drakecap.io.opensim_files import TimeSeries, read_storage, write_storage
from drakecap.filters import smooth_derivatives
from drakecap.io.kinematics_file import read_kinematics, rotational_names
from drakecap.kinetics import run_id
from drakecap.models.osim import convert_osim

JOINTS = ["hip_flexion_r", "hip_adduction_r", "hip_rotation_r", "knee_angle_r", "ankle_angle_r",
          "subtalar_angle_r", "hip_flexion_l", "hip_adduction_l", "hip_rotation_l", "knee_angle_l",
          "ankle_angle_l", "subtalar_angle_l", "lumbar_extension", "lumbar_bending", "lumbar_rotation"]
PLATES = {"ForcePlate1": "calcn_r", "ForcePlate2": "calcn_l", "ForcePlate3": "calcn_l"}
CUTOFF_HZ = 6.0


def _external_loads_xml(path: Path, grf: Path, plates: int) -> None:
    forces = "".join(
        f"""<ExternalForce name="ForcePlate{i}"><applied_to_body>{PLATES[f'ForcePlate{i}']}</applied_to_body>
<force_expressed_in_body>ground</force_expressed_in_body><point_expressed_in_body>ground</point_expressed_in_body>
<force_identifier>ground_force_{i}_v</force_identifier><point_identifier>ground_force_{i}_p</point_identifier>
<torque_identifier>ground_force_{i}_m</torque_identifier></ExternalForce>""" for i in range(1, plates + 1))
    path.write_text(f"""<?xml version="1.0"?><OpenSimDocument Version="40000"><ExternalLoads name="plates">
<objects>{forces}</objects><datafile>{grf}</datafile></ExternalLoads></OpenSimDocument>""")


def _opensim_id(osim_model: Path, kinematics: Path, loads: Path, work: Path, trial: str, t0, t1):
    import opensim as osim

    osim.Logger.setLevelString("error")
    model = osim.Model(str(osim_model))     # the tool keeps a reference: keep it alive
    tool = osim.InverseDynamicsTool()
    tool.setModel(model)
    tool.setCoordinatesFileName(str(kinematics))
    tool.setExternalLoadsFileName(str(loads))
    tool.setLowpassCutoffFrequency(-1)
    tool.setStartTime(t0)
    tool.setEndTime(t1)
    excluded = osim.ArrayStr()
    excluded.append("Muscles")
    tool.setExcludedForces(excluded)
    tool.setResultsDir(str(work))
    tool.setOutputGenForceFileName(f"opensim_{trial}_id.sto")
    start = time.perf_counter()
    tool.run()
    wall = time.perf_counter() - start
    return read_storage(work / f"opensim_{trial}_id.sto"), wall


def main() -> int:
    args, subject = lab_validation_arguments(__doc__.splitlines()[0], opensim=True)
    if subject is None:
        return 1
    work = Path(tempfile.mkdtemp(prefix="id_bench_"))
    osim_model = subject / "Models/optimized_scale_and_markers.osim"
    skeleton = convert_osim(osim_model)
    skeleton.save(work / "model")
    for trial in args.trials:
        time_s, values = read_kinematics(subject / f"IK/{trial}_ik.mot", skeleton)
        filtered, _, _ = smooth_derivatives(time_s, values, CUTOFF_HZ)
        kinematics = work / f"{trial}_filtered.mot"
        write_storage(kinematics, TimeSeries(time_s, [c.name for c in skeleton.coordinates],
                                             filtered, name="Coordinates"),
                      rotational=rotational_names(skeleton), in_degrees=True)
        grf = subject / f"ID/{trial}_grf.mot"
        plates = sum(f"ground_force_{i}_vx" in read_storage(grf).labels for i in (1, 2, 3))
        loads = work / f"{trial}_loads.xml"
        _external_loads_xml(loads, grf, plates)
        # Both skip the first and last 5 frames, where spline end conditions differ.
        t0, t1 = time_s[5], time_s[-6]
        start = time.perf_counter()
        ours = run_id(kinematics_path=kinematics, model=str(work / "model"), grf_path=grf,
                      external_forces_path=loads, out_dir=work / trial, cutoff_hz=None,
                      start=t0, end=t1, quiet=True)
        our_wall = time.perf_counter() - start
        theirs, their_wall = _opensim_id(osim_model, kinematics, loads, work, trial, t0, t1)
        print(f"\n== {trial}: {len(ours.time)} frames; drakecap {our_wall:.2f} s, opensim "
              f"{their_wall:.2f} s (ratio {their_wall / our_wall:.1f}x)")
        print(f"{'coordinate':20s} {'MAE':>8s} {'peak |opensim|':>15s}")
        worst = 0.0
        for name in JOINTS:
            reference = np.interp(ours.time, theirs.time, theirs.column(f"{name}_moment"))
            mae = float(np.mean(np.abs(ours.column(name) - reference)))
            worst = max(worst, mae) if not name.startswith("lumbar") else worst
            print(f"{name:20s} {mae:6.2f} Nm {np.abs(reference).max():11.1f} Nm")
        for name in ("pelvis_tx", "pelvis_ty", "pelvis_tz"):
            reference = np.interp(ours.time, theirs.time, theirs.column(f"{name}_force"))
            print(f"{name + ' residual':20s} max drakecap {np.abs(ours.column(name)).max():6.1f} N, "
                  f"opensim {np.abs(reference).max():6.1f} N")
        print(f"largest hip/knee/ankle moment MAE: {worst:.2f} Nm (target < 2 Nm)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
