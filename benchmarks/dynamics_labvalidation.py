"""`drakecap dynamics` without force plates against the plates and `drakecap id`
on the OpenCap lab-validation subject: one gait cycle (walking1), every rise
of STS1 (from the seated low point up, as `drakecap process` picks them),
one squat (squats1); on the OpenSim gait example (gait2354, a treadmill
gait cycle with a whole stance of each foot; see gait2354.py); and on
opensim-core's C3D test walk (walking2, overground, a stance of each foot on
a plate; see walking2.py).

    python benchmarks/dynamics_labvalidation.py [--data ../shared/data] [--trials walking1 squats1 STS1 gait2354 walking2]

Each trial: `drakecap ik` (static trial scaling), then `dynamics` on the window below, then `id`
with the plates (lab-validation: plate 1 on calcn_r, plate 2 on calcn_l) on the same kinematics and
model. Prints, per trial: GRF MAE over stance in %BW (vertical, anteroposterior, mediolateral),
joint moment MAE against `id` (Nm), the first-peak knee adduction moment error (%BW*ht, walking,
for stances that the window holds whole; with the error that the kinematics' own centre-of-mass
acceleration would give, the floor for tracking them), the rising-phase knee extension moment
error (Nm, sit-to-stand; per rise, then their MAE), wall time and iterations.
"""

from __future__ import annotations

import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from common import lab_validation_arguments
from drakecap.config import load_config
from drakecap.io.external_loads import read_external_loads
from drakecap.io.opensim_files import read_storage
from drakecap.io.kinematics_file import read_kinematics
from drakecap.kinematics import run_ik
from drakecap.constants import GRAVITY
from drakecap.filters import smooth_derivatives
from drakecap.kinetics import run_id
from drakecap.models.library import load_model
from drakecap.models.plant import R_WG_matrix, build_plant
from drakecap.activities.base import repetitions
from drakecap.activities.measures import knee_adduction_moment, rising_phase, stance_peaks
from drakecap.simulation import run_dynamics
import gait2354
import walking2

ACTIVITY = {"walking1": "walking", "STS1": "sts", "squats1": "squats", "gait2354": "walking",
            "walking2": "walking"}
# gait2354: right heel strike 0.62 s to left toe-off 2.02 s; walking2: left heel strike 2.25 s to
# right toe-off 3.25 s (the markers end at 3.34); both stances whole in each.
WINDOWS = {"walking1": (0.05, 1.25), "squats1": (0.5, 2.5), "gait2354": (0.55, 2.1),
           "walking2": (2.15, 3.25)}  # STS1: every rise
PREPARED = {"gait2354": gait2354, "walking2": walking2}   # trials made from other data sets
LAB_PLATES = {"ForcePlate1": "calcn_r", "ForcePlate2": "calcn_l", "ForcePlate3": "calcn_l"}
JOINTS = ["hip_flexion", "hip_adduction", "knee_angle", "ankle_angle"]
LAB_MASS = 60.0


@dataclass
class Plates:
    """A trial's force plates: the .mot, its ExternalLoads .xml, and the
    bodies that override the .xml's (None: the .xml's are right)."""

    grf: Path
    loads: Path
    bodies: dict[str, str] | None

    def feet(self, time_s: np.ndarray) -> dict[str, tuple[np.ndarray, np.ndarray, np.ndarray]]:
        """Per foot ("r", "l"): force (K, 3) and centre of pressure (K, 3) in
        W, free moment about the vertical (K,), the foot's plates summed."""
        grf = read_storage(self.grf)
        loads = read_external_loads(self.loads, grf, self.bodies)
        feet = {}
        for side in "rl":
            mine = [load for load in loads if load.body == f"calcn_{side}"]
            force, moment = np.zeros((len(time_s), 3)), np.zeros((len(time_s), 3))
            for load in mine:
                f = np.column_stack([np.interp(time_s, load.time, np.nan_to_num(c)) for c in load.force.T])
                p = np.column_stack([np.interp(time_s, load.time, np.nan_to_num(c)) for c in load.p_GP.T])
                m = np.column_stack([np.interp(time_s, load.time, np.nan_to_num(c)) for c in load.torque.T])
                force += f @ R_WG_matrix.T
                moment += np.cross(p @ R_WG_matrix.T, f @ R_WG_matrix.T) + m @ R_WG_matrix.T
            # The wrench about the origin, back to a point on the floor and a vertical free moment.
            fz = np.where(np.abs(force[:, 2]) > 1e-6, force[:, 2], np.inf)
            cop = np.column_stack([-moment[:, 1] / fz, moment[:, 0] / fz, np.zeros(len(time_s))])
            free = moment[:, 2] - (cop[:, 0] * force[:, 1] - cop[:, 1] * force[:, 0])
            feet[side] = (force, cop, free)
        return feet


def main() -> int:
    args, subject = lab_validation_arguments(__doc__.splitlines()[0], other_trials=tuple(PREPARED))
    if subject is None:
        return 1
    work = Path(tempfile.mkdtemp(prefix="dynamics_bench_"))
    for trial in args.trials:
        activity = ACTIVITY[trial]
        out = work / trial
        if trial in PREPARED:
            prepared = PREPARED[trial].prepare(args.data, work / f"{trial}_data")
            if prepared is None:
                print(f"\n== {trial}: no data at {args.data / PREPARED[trial].FOLDER}, skipped")
                continue
            print(f"\n== {trial}: {prepared.summary()}")
            run_ik(markers_path=prepared.markers, static_path=prepared.static, mass=prepared.mass,
                   model=str(prepared.model), out_dir=out, quiet=True)
            plates = Plates(prepared.grf, prepared.loads, None)
        else:
            run_ik(markers_path=subject / f"MarkerData/{trial}.trc",
                   static_path=subject / "MarkerData/static1.trc", mass=LAB_MASS, out_dir=out, quiet=True)
            plates = Plates(subject / f"ID/{trial}_grf.mot", subject / f"ID/{trial}_external_forces.xml",
                            LAB_PLATES)
        if trial in WINDOWS:
            _window(plates, trial, activity, out, *WINDOWS[trial])
            continue
        # Every rise, as `drakecap process` picks them: from the seated low point up.
        skeleton = load_model(str(out / "model"))
        time_s, x = read_kinematics(out / "kinematics.mot", skeleton)
        pelvis = x[:, [c.name for c in skeleton.coordinates].index("pelvis_ty")]
        errors = []
        for k, (start, end) in enumerate(repetitions(time_s, pelvis, rise_only=True), 1):
            errors += _window(plates, trial, activity, out / f"rise_{k}", start, end, out)
        if errors:
            print(f"\n== {trial}: knee extension moment over the rise, {len(errors) // 2} rises, both "
                  f"legs: MAE {np.mean(np.abs(errors)):.1f} Nm, largest {np.max(np.abs(errors)):.1f} Nm "
                  f"(target < 11; OpenCap Monocular 5.8)")
    return 0


def _window(plates: Plates, trial: str, activity: str, out: Path, start: float, end: float,
            ik: Path | None = None) -> list[float]:
    """`dynamics` and `id` on one window, with the figures printed; -> the
    knee extension moment errors (Nm, r and l) for sit-to-stand."""
    ik = ik or out
    began = time.perf_counter()
    report = run_dynamics(kinematics_path=ik / "kinematics.mot", model=str(ik / "model"),
                          activity=activity, out_dir=out / "dynamics", start=start, end=end,
                          quiet=True).report
    wall = time.perf_counter() - began
    reference = run_id(kinematics_path=ik / "kinematics.mot", model=str(ik / "model"),
                       grf_path=plates.grf, external_forces_path=plates.loads, out_dir=out / "id",
                       start=start, end=end, quiet=True, bodies=plates.bodies)
    sim_grf = read_storage(out / "dynamics/grf.mot")
    sim_moments = read_storage(out / "dynamics/joint_moments.sto")
    skeleton = load_model(str(ik / "model"))
    weight = skeleton.mass * GRAVITY
    print(f"\n== {trial} ({activity}, {start:g}-{end:g} s): {report['solver']['iterations']} "
          f"iterations, {wall:.0f} s, converged {report['solver']['converged']}")
    t = sim_grf.time
    for side, (plate_W, _, _) in plates.feet(t).items():
        ours_W = _simulated_foot(sim_grf, side, t)[0]
        stance = plate_W[:, 2] > 20.0
        if stance.sum() < 3:
            continue
        mae = 100 * np.mean(np.abs(ours_W - plate_W)[stance], axis=0) / weight
        print(f"GRF {side}: MAE over stance vertical {mae[2]:.1f} %BW, anteroposterior "
              f"{mae[0]:.1f} %BW, mediolateral {mae[1]:.1f} %BW")
    moment_errors = []
    for joint in JOINTS:
        for side in "rl":
            name = f"{joint}_{side}_moment"
            ours = sim_moments.column(name)
            theirs = np.interp(t, reference.time, reference.column(f"{joint}_{side}"))
            moment_errors.append((np.mean(np.abs(ours - theirs)), name))
    print("joint moment MAE vs id: " + ", ".join(f"{n} {e:.1f} Nm" for e, n in moment_errors))
    if activity == "walking":
        _knee_adduction(skeleton, ik, plates, reference, report, sim_grf)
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


def _simulated_foot(sim_grf, side: str, time_s: np.ndarray):
    """One foot's simulated force and centre of pressure (K, 3) in W, and free moment (K,), on time_s."""
    column = lambda name: np.interp(time_s, sim_grf.time, sim_grf.column(name))  # noqa: E731
    force, cop, torque = (np.column_stack([column(f"ground_{kind}_{side}_{a}") for a in axes]) @ R_WG_matrix.T
                          for kind, axes in (("force", ("vx", "vy", "vz")), ("force", ("px", "py", "pz")),
                                             ("torque", ("x", "y", "z"))))
    return force, cop, torque[:, 2]


def _knee_adduction(skeleton, ik: Path, plates: Plates, reference, report: dict, sim_grf) -> None:
    """First-peak KAM errors, for stances the window holds whole; and the
    floor that the kinematics set: the KAM with each plate's force replaced
    by what the kinematics' centre of mass asks of that foot, m (g + a) less
    the other foot's plate force, at the plate's centre of pressure. A
    tracking simulation can only find the force the kinematics carry. Also
    where the error comes from: the simulated force at the plate's centre of
    pressure, and the plate's force at the simulated centre of pressure.
    And what the data leave unbalanced in the frontal plane: the pelvis list
    residual that `id` with the plates needs over the stance's first half,
    which a simulation without residuals has to put elsewhere (the knee's
    frontal moment among them)."""
    time_s = reference.time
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
    feet = plates.feet(time_s)
    for side, (force, cop, free) in feet.items():
        other = feet["l" if side == "r" else "r"][0]
        sim_force, sim_cop, sim_free = _simulated_foot(sim_grf, side, time_s)
        measured = stance_peaks(knee_adduction_moment(sp, x, force, cop, free, side), force[:, 2], time_s)
        floor = stance_peaks(knee_adduction_moment(sp, x, needed - other, cop, free, side), force[:, 2],
                             time_s)
        force_only = stance_peaks(knee_adduction_moment(sp, x, sim_force, cop, free, side), force[:, 2], time_s)
        cop_only = stance_peaks(knee_adduction_moment(sp, x, force, sim_cop, sim_free, side), force[:, 2], time_s)
        simulated = report["outcomes"]["knee_adduction_moment_pct_bw_ht"][side]
        if measured["first_peak"] is None or simulated["first_peak"] is None:
            continue
        if not (measured["whole_stance"] and simulated["whole_stance"]):
            print(f"KAM {side}: the window cuts this foot's stance ({measured['stance_s'][0]:.2f}-"
                  f"{measured['stance_s'][1]:.2f} s on the plate): no first peak to score")
            continue
        error = simulated["first_peak"] - measured["first_peak"]
        print(f"KAM first peak {side} (stance {measured['stance_s'][0]:.2f}-{measured['stance_s'][1]:.2f} s): "
              f"simulated {simulated['first_peak']:.2f}, from plates {measured['first_peak']:.2f} %BW*ht, "
              f"error {error:+.2f} (target |error| < 0.5); from the kinematics' own m (g + a): error "
              f"{floor['first_peak'] - measured['first_peak']:+.2f}; the simulated force at the plate's centre "
              f"of pressure: {force_only['first_peak'] - measured['first_peak']:+.2f}, the plate's force at the "
              f"simulated one: {cop_only['first_peak'] - measured['first_peak']:+.2f}")
        first_half = (time_s >= measured["stance_s"][0]) & (time_s <= np.mean(measured["stance_s"]))
        unbalanced = float(reference.column("pelvis_list")[first_half].mean())
        print(f"  id with the plates: pelvis list residual {unbalanced:+.1f} Nm over the stance's first half, "
              f"{100 * unbalanced / (skeleton.mass * GRAVITY * skeleton.height):+.2f} %BW*ht")


if __name__ == "__main__":
    sys.exit(main())
