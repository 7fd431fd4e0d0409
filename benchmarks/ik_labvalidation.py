"""Scaling and marker IK on the OpenCap lab-validation subject, against the
reference IK and, where `opensim` is installed, OpenSim's own Scale and IK
tools with the same model, markers and weights (same run, same machine).

    python benchmarks/ik_labvalidation.py [--data ../shared/data] [--trials walking1 squats1 STS1]

Prints per trial: marker RMS (mean, max), frames per second, and the mean
absolute difference per coordinate against the reference `IK/*_ik.mot` and
against OpenSim's IK; then the speed ratio.
"""

from __future__ import annotations

import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from common import lab_validation_arguments
from opensim_ik import MASS, run_opensim
from drakecap.io.opensim_files import read_storage
from drakecap.kinematics import run_ik
from drakecap.models.library import load_model

COORDINATES = ["pelvis_tilt", "pelvis_list", "pelvis_rotation", "pelvis_tx", "pelvis_ty",
               "pelvis_tz", "hip_flexion_r", "hip_adduction_r", "hip_rotation_r", "knee_angle_r",
               "ankle_angle_r", "subtalar_angle_r", "hip_flexion_l", "hip_adduction_l",
               "hip_rotation_l", "knee_angle_l", "ankle_angle_l", "subtalar_angle_l",
               "lumbar_extension", "lumbar_bending", "lumbar_rotation"]
TRANSLATIONS = {"pelvis_tx", "pelvis_ty", "pelvis_tz"}
LOWER_LIMB_AND_PELVIS = [c for c in COORDINATES if not c.startswith("lumbar")
                         and c not in TRANSLATIONS]


def _table(path, rotational):
    series = read_storage(path, rotational=rotational)
    return series.time, {label: series.column(label) for label in series.labels}


def _mae(ours_t, ours, ref_t, ref, name):
    """Mean |ours - ref| on the reference's time grid; deg or cm."""
    a = np.interp(ref_t, ours_t, ours[name])
    factor = 100.0 if name in TRANSLATIONS else np.rad2deg(1.0)
    return float(np.mean(np.abs(a - ref[name]))) * factor


def main() -> int:
    args, subject = lab_validation_arguments(__doc__.splitlines()[0])
    if subject is None:
        return 1
    rotational = {c.name for c in load_model().coordinates if c.kind == "rotational"}
    work = Path(tempfile.mkdtemp(prefix="ik_bench_"))
    for trial in args.trials:
        out = work / trial
        start = time.perf_counter()
        result = run_ik(markers_path=subject / f"MarkerData/{trial}.trc",
                        static_path=subject / "MarkerData/static1.trc", mass=MASS,
                        out_dir=out, quiet=True)
        total = time.perf_counter() - start
        report = result.report
        ours_t, ours = _table(out / "kinematics.mot", rotational)
        ref_t, ref = _table(subject / f"IK/{trial}_ik.mot", rotational)
        print(f"\n== {trial}: {report['frames']} frames")
        print(f"drakecap: marker RMS mean {100 * report['marker_rms_m']['mean']:.2f} cm, "
              f"max {100 * report['marker_rms_m']['max']:.2f} cm; IK {report['frames_per_second']:.0f} "
              f"frames/s ({total:.1f} s with scaling and I/O)")
        peer = run_opensim(args.data, trial, work)
        if peer is not None:
            motion, wall, frames, errors_file = peer
            errors = read_storage(errors_file).column("marker_error_RMS")
            os_t, os_ = _table(motion, rotational)
            os_fps = frames / wall
            print(f"opensim : marker RMS mean {100 * errors.mean():.2f} cm, max {100 * errors.max():.2f} cm; "
                  f"IK {os_fps:.0f} frames/s; speed ratio drakecap/opensim "
                  f"{report['frames_per_second'] / os_fps:.1f}x")
        else:
            print("opensim : not installed (pip install opensim==4.6) - no peer figures")
        print(f"{'coordinate':20s} {'vs reference':>13s} {'vs opensim':>11s} {'opensim vs ref':>15s}")
        for name in COORDINATES:
            unit = "cm" if name in TRANSLATIONS else "deg"
            line = f"{name:20s} {_mae(ours_t, ours, ref_t, ref, name):9.2f} {unit:3s}"
            if peer is not None:
                line += (f" {_mae(ours_t, ours, os_t, os_, name):7.2f} {unit:3s}"
                         f" {_mae(os_t, os_, ref_t, ref, name):11.2f} {unit:3s}")
            print(line)
        if peer is not None:
            worst = max(LOWER_LIMB_AND_PELVIS, key=lambda n: _mae(ours_t, ours, os_t, os_, n))
            print(f"largest lower-limb/pelvis MAE vs opensim: {worst} "
                  f"{_mae(ours_t, ours, os_t, os_, worst):.2f} deg")
    return 0


if __name__ == "__main__":
    sys.exit(main())
