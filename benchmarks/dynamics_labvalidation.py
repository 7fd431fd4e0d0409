"""`drakecap dynamics` without force plates against the plates and `drakecap id`
on the OpenCap lab-validation subject: one gait cycle (walking1), every rise
of STS1 (from the seated low point up, as `drakecap process` picks them),
one squat (squats1).

    python benchmarks/dynamics_labvalidation.py [--data ../shared/data] [--trials walking1 squats1 STS1]

Each trial: `drakecap ik` (static1 scaling), then `dynamics` on the window below, then `id` with the
plates (plate 1 on calcn_r, plate 2 on calcn_l) on the same kinematics and model. Prints, per trial:
GRF MAE over stance in %BW (vertical, anteroposterior, mediolateral), joint moment MAE against `id`
(Nm), the first-peak knee adduction moment error (%BW*ht, walking; with the error that the
kinematics' own centre-of-mass acceleration would give, the floor for tracking them), the
rising-phase knee extension moment error (Nm, sit-to-stand; per rise, then their MAE), wall time
and iterations.
"""

from __future__ import annotations

import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from common import lab_validation_arguments
from drakecap.config import load_config
from drakecap.io.opensim_files import read_storage
from drakecap.kinematics import read_kinematics, run_ik
from drakecap.kinetics import GRAVITY, run_id, smooth_derivatives
from drakecap.models.library import load_model
from drakecap.models.plant import R_WG_matrix, build_plant
from drakecap.pipeline import repetitions
from drakecap.simulation import knee_adduction_moment, rising_phase, run_dynamics, stance_peaks

ACTIVITY = {"walking1": "walking", "STS1": "sts", "squats1": "squats"}
WINDOWS = {"walking1": (0.05, 1.25), "squats1": (0.5, 2.5)}     # STS1: every rise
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
        activity = ACTIVITY[trial]
        out = work / trial
        run_ik(markers_path=subject / f"MarkerData/{trial}.trc",
               static_path=subject / "MarkerData/static1.trc", mass=60.0, out_dir=out, quiet=True)
        if trial in WINDOWS:
            _window(subject, trial, activity, out, *WINDOWS[trial])
            continue
        # Every rise, as `drakecap process` picks them: from the seated low point up.
        skeleton = load_model(str(out / "model"))
        time_s, x = read_kinematics(out / "kinematics.mot", skeleton)
        pelvis = x[:, [c.name for c in skeleton.coordinates].index("pelvis_ty")]
        errors = []
        for k, (start, end) in enumerate(repetitions(time_s, pelvis, rise_only=True), 1):
            errors += _window(subject, trial, activity, out / f"rise_{k}", start, end, out)
        if errors:
            print(f"\n== {trial}: knee extension moment over the rise, {len(errors) // 2} rises, both "
                  f"legs: MAE {np.mean(np.abs(errors)):.1f} Nm, largest {np.max(np.abs(errors)):.1f} Nm "
                  f"(target < 11; OpenCap Monocular 5.8)")
    return 0


def _window(subject: Path, trial: str, activity: str, out: Path, start: float, end: float,
            ik: Path | None = None) -> list[float]:
    """`dynamics` and `id` on one window, with the figures printed; -> the
    knee extension moment errors (Nm, r and l) for sit-to-stand."""
    ik = ik or out
    began = time.perf_counter()
    report = run_dynamics(kinematics_path=ik / "kinematics.mot", model=str(ik / "model"),
                          activity=activity, out_dir=out / "dynamics", start=start, end=end,
                          quiet=True)
    wall = time.perf_counter() - began
    grf_path = subject / f"ID/{trial}_grf.mot"
    plates = out / f"{trial}_loads.xml"
    plates.write_text((subject / f"ID/{trial}_external_forces.xml").read_text())
    reference = run_id(kinematics_path=ik / "kinematics.mot", model=str(ik / "model"),
                       grf_path=grf_path, external_forces_path=plates, out_dir=out / "id",
                       start=start, end=end, quiet=True,
                       bodies={"ForcePlate1": "calcn_r", "ForcePlate2": "calcn_l",
                               "ForcePlate3": "calcn_l"})
    sim_grf = read_storage(out / "dynamics/grf.mot")
    sim_moments = read_storage(out / "dynamics/joint_moments.sto")
    grf = read_storage(grf_path)
    skeleton = load_model(str(ik / "model"))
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
        _knee_adduction(skeleton, ik, grf, reference.time, report)
    errors = []
    if activity == "sts":
        speed = np.gradient(np.interp(reference.time, t, read_storage(out / "dynamics/kinematics_sim.mot")
                                      .column("pelvis_ty")), reference.time)
        rise = rising_phase(speed)
        for side in "rl":
            measured = float(-reference.column(f"knee_angle_{side}")[rise].mean())
            simulated = report["outcomes"]["knee_extension_moment_mean_Nm"][side]
            errors.append(simulated - measured)
            print(f"knee extension moment over the rise {side}: simulated {simulated:.1f} Nm, "
                  f"from plates {measured:.1f} Nm, error {simulated - measured:+.1f} (target < 11)")
    return errors


def _knee_adduction(skeleton, ik: Path, grf, time_s: np.ndarray, report: dict) -> None:
    """First-peak KAM errors; and the floor that the kinematics set: the KAM
    with each plate's force replaced by what the kinematics' centre of mass
    asks of that foot, m (g + a) less the other plate's force, at the plate's
    centre of pressure. A tracking simulation can only find the force the
    kinematics carry."""
    sp = build_plant(skeleton)
    time_ik, x_ik = read_kinematics(ik / "kinematics.mot", skeleton)
    config = load_config("walking").dynamics
    x_ik, _, _ = smooth_derivatives(time_ik, x_ik, config.filter_hz)
    x = np.column_stack([np.interp(time_s, time_ik, column) for column in x_ik.T])
    context = sp.plant.CreateDefaultContext()
    p_Wcom = []
    for values in x:
        sp.plant.SetPositions(context, sp.q_from_coordinates(values))
        p_Wcom.append(sp.plant.CalcCenterOfMassPositionInWorld(context))
    step = np.median(np.diff(time_s))
    a_Wcom = np.gradient(np.gradient(np.array(p_Wcom), step, axis=0), step, axis=0)
    needed = skeleton.mass * (a_Wcom + [0.0, 0.0, GRAVITY])
    for side, number in PLATES.items():
        force, cop, free = _plate(grf, number, time_s)
        other, _, _ = _plate(grf, PLATES["l" if side == "r" else "r"], time_s)
        measured = stance_peaks(knee_adduction_moment(sp, x, force, cop, free, side), force[:, 2])
        floor = stance_peaks(knee_adduction_moment(sp, x, needed - other, cop, free, side), force[:, 2])
        simulated = report["outcomes"]["knee_adduction_moment_pct_bw_ht"][side]["first_peak"]
        if measured["first_peak"] is not None and simulated is not None:
            print(f"KAM first peak {side}: simulated {simulated:.2f}, from plates "
                  f"{measured['first_peak']:.2f} %BW*ht, error {simulated - measured['first_peak']:+.2f} "
                  f"(target |error| < 0.5); from the kinematics' own m (g + a): error "
                  f"{floor['first_peak'] - measured['first_peak']:+.2f}")


if __name__ == "__main__":
    sys.exit(main())
