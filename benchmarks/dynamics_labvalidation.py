"""`drakecap dynamics` without force plates against the plates and `drakecap id`
on the OpenCap lab-validation subject: one gait cycle (walking1), one rise
(STS1), one squat (squats1).

    python benchmarks/dynamics_labvalidation.py [--data ../shared/data] [--trials walking1 squats1 STS1]

Each trial: `drakecap ik` (static1 scaling), then `dynamics` on the window below, then `id` with the
plates (plate 1 on calcn_r, plate 2 on calcn_l) on the same kinematics and model. Prints, per trial:
GRF MAE over stance in %BW (vertical, anteroposterior, mediolateral), joint moment MAE against `id`
(Nm), the first-peak knee adduction moment error (%BW*ht, walking), the rising-phase knee extension
moment error (Nm, sit-to-stand), wall time and iterations.
"""

from __future__ import annotations

import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from common import lab_validation_arguments
from drakecap.io.opensim_files import read_storage
from drakecap.kinematics import read_kinematics, run_ik
from drakecap.kinetics import GRAVITY, run_id
from drakecap.models.library import load_model
from drakecap.models.plant import R_WG_matrix, build_plant
from drakecap.simulation import knee_adduction_moment, rising_phase, run_dynamics, stance_peaks

WINDOWS = {"walking1": ("walking", 0.05, 1.25), "STS1": ("sts", 0.9, 1.8),
           "squats1": ("squats", 0.5, 2.5)}
PLATES = {"r": 1, "l": 2}
JOINTS = ["hip_flexion", "hip_adduction", "knee_angle", "ankle_angle"]


def _plate(grf, number, time_s):
    """One plate's force, centre of pressure (both W) and free moment at time_s."""
    def columns(prefix):
        return np.column_stack([np.interp(time_s, grf.time, np.nan_to_num(grf.column(prefix + a)))
                                for a in "xyz"])
    force = columns(f"ground_force_{number}_v") @ R_WG_matrix.T
    cop = columns(f"ground_force_{number}_p") @ R_WG_matrix.T
    free = (columns(f"ground_force_{number}_m") @ R_WG_matrix.T)[:, 2]
    return force, cop, free


def main() -> int:
    args, subject = lab_validation_arguments(__doc__.splitlines()[0])
    if subject is None:
        return 1
    work = Path(tempfile.mkdtemp(prefix="dynamics_bench_"))
    for trial in args.trials:
        activity, start, end = WINDOWS[trial]
        out = work / trial
        run_ik(markers_path=subject / f"MarkerData/{trial}.trc",
               static_path=subject / "MarkerData/static1.trc", mass=60.0, out_dir=out, quiet=True)
        began = time.perf_counter()
        report = run_dynamics(kinematics_path=out / "kinematics.mot", model=str(out / "model"),
                              activity=activity, out_dir=out / "dynamics", start=start, end=end,
                              quiet=True)
        wall = time.perf_counter() - began
        grf_path = subject / f"ID/{trial}_grf.mot"
        plates = work / f"{trial}_loads.xml"
        plates.write_text((subject / f"ID/{trial}_external_forces.xml").read_text())
        reference = run_id(kinematics_path=out / "kinematics.mot", model=str(out / "model"),
                           grf_path=grf_path, external_forces_path=plates, out_dir=out / "id",
                           start=start, end=end, quiet=True,
                           bodies={"ForcePlate1": "calcn_r", "ForcePlate2": "calcn_l",
                                   "ForcePlate3": "calcn_l"})
        sim_grf = read_storage(out / "dynamics/grf.mot")
        sim_moments = read_storage(out / "dynamics/joint_moments.sto")
        grf = read_storage(grf_path)
        skeleton = load_model(str(out / "model"))
        weight = skeleton.mass * GRAVITY
        print(f"\n== {trial} ({activity}, {start:g}-{end:g} s): {report['solver']['iterations']} "
              f"iterations, {wall:.0f} s, converged {report['solver']['converged']}")
        t = sim_grf.time
        for side, number in PLATES.items():
            plate_G = np.column_stack([np.interp(t, grf.time, np.nan_to_num(grf.column(f"ground_force_{number}_v{a}")))
                                       for a in "xyz"])
            ours_G = np.column_stack([sim_grf.column(f"ground_force_{side}_v{a}") for a in "xyz"])
            stance = plate_G[:, 1] > 20.0
            if stance.sum() < 3:
                continue
            mae = 100 * np.mean(np.abs(ours_G - plate_G)[stance], axis=0) / weight
            print(f"GRF {side}: MAE over stance vertical {mae[1]:.1f} %BW, anteroposterior "
                  f"{mae[0]:.1f} %BW, mediolateral {mae[2]:.1f} %BW")
        moment_errors = []
        for joint in JOINTS:
            for side in "rl":
                name = f"{joint}_{side}_moment"
                ours = sim_moments.column(name)
                theirs = np.interp(t, reference.time, reference.column(f"{joint}_{side}"))
                moment_errors.append((np.mean(np.abs(ours - theirs)), name))
        print("joint moment MAE vs id: " + ", ".join(f"{n} {e:.1f} Nm" for e, n in moment_errors))
        if activity == "walking":
            sp = build_plant(skeleton)
            time_ik, x_ik = read_kinematics(out / "kinematics.mot", skeleton)
            x = np.column_stack([np.interp(reference.time, time_ik, column) for column in x_ik.T])
            for side, number in PLATES.items():
                force, cop, free = _plate(grf, number, reference.time)
                kam = knee_adduction_moment(sp, x, force, cop, free, side)
                measured = stance_peaks(kam, force[:, 2])["first_peak"]
                simulated = report["outcomes"]["knee_adduction_moment_pct_bw_ht"][side]["first_peak"]
                if measured is not None and simulated is not None:
                    print(f"KAM first peak {side}: simulated {simulated:.2f}, from plates {measured:.2f} "
                          f"%BW*ht, error {simulated - measured:+.2f} (target |error| < 0.5)")
        if activity == "sts":
            speed = np.gradient(np.interp(reference.time, t, read_storage(out / "dynamics/kinematics_sim.mot")
                                          .column("pelvis_ty")), reference.time)
            rise = rising_phase(speed)
            for side in "rl":
                measured = float(-reference.column(f"knee_angle_{side}")[rise].mean())
                simulated = report["outcomes"]["knee_extension_moment_mean_Nm"][side]
                print(f"knee extension moment over the rise {side}: simulated {simulated:.1f} Nm, "
                      f"from plates {measured:.1f} Nm, error {simulated - measured:+.1f} (target < 11)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
