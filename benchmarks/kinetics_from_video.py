"""Kinetics from video, through the whole chain, against the force plates: what a user's phone
clip of a lab trial would give, beside the same simulation of the mocap's own kinematics.

    python benchmarks/kinetics_from_video.py [--data ../shared/data]
        [--trials walking1 walkingTI2 walkingTO2 walkingTS2 squats1 STS1] [--conditions default "left 45"]

For each trial with plates and each condition of the synthetic family (benchmarks/synthetic_monocular.py:
the keypoints a phone would give, its noise and the network's 3D errors): `refine`, the virtual
markers put on the lab's heading and origin on the floor (never its floor's height), `ik
--static-on-floor` and `dynamics` over the windows `process` picks from the video (every squat or
rise; the walks, 1.3-1.4 s, hold no whole gait cycle: the trial less 0.05 s at each end, a whole
left stance and the right ones cut), no plates. The same windows are simulated from `ik` of the mocap markers.
Scored against the plates (plate 1 under the right foot, plate 2 under the left): vertical,
anteroposterior and mediolateral GRF MAE over each stance (%BW); the first and second peaks of
the knee adduction moment of each stance the window holds whole, against the plates' on the
mocap's kinematics (%BW*ht); per rise of sit-to-stand, the mean knee extension moment over
the rise against `id` with the plates on the mocap's kinematics (Nm); and the muscles: `muscles`
of each window's simulation, each main group's peak (% off) and its correlation over time
(rises: from the rise's start), against `muscles` of `id` with the plates on the mocap's
kinematics (the same solver: what the chain loses) and, where opensim is installed, OpenSim's
StaticOptimization of those kinematics and plates (De Groote muscles, as
benchmarks/muscles_vs_opensim.py sets it up). Then the means per route. `--attribution`: where
the loss enters; for the first condition, each of PIECES of the video's kinematics swapped for
the mocap's in turn (the video's model kept), simulated and scored the same way. `--feet-only`:
no dynamics; per trial and condition, the refinement's foot contacts against the plates' (each
heel strike's and toe-off's time error, ms) and the video's feet in stance against the mocap's
(heading and pitch of the calcaneus, deg), the inputs of the contact forces; seconds a trial.
A walk's window takes 20-40 s on one core: `--trials` and `--conditions` pick.
Paper's figures from video: walking vertical GRF 9.7 %BW, KAM first peak 0.36 %BW*ht, STS knee
extension moment 5.8 Nm.
"""

from __future__ import annotations

import importlib.util
import tempfile
import time
import zlib
from pathlib import Path

import numpy as np

from common import video_route_parser
from drakecap.activities import get_activity
from drakecap.config import load_config
from drakecap.constants import GRAVITY
from drakecap.errors import DrakecapError
from drakecap.filters import smooth_derivatives, true_runs
from drakecap.io.kinematics_file import read_kinematics, write_kinematics
from drakecap.io.layout import MOMENTS_FILE, ProcessFolder
from drakecap.io.moments_file import Kinetics
from drakecap.io.opensim_files import read_storage
from drakecap.kinetics import run_id
from drakecap.models.library import load_model
from drakecap.models.muscle_model import group_forces
from drakecap.models.plant import build_plant
from drakecap.muscles import run_muscles
from drakecap.refine import RefineResult
from drakecap.activities.measures import knee_adduction_moment, rising_phase, stance_peaks
from drakecap.simulation import run_dynamics
from dynamics_labvalidation import LAB_MASS, LAB_PLATES, Plates, _simulated_foot
from muscles_vs_opensim import CUTOFF_HZ, _correlation, _loads_xml, _opensim_so
from muscle_paths import _opensim_model
from synthetic_monocular import CONDITIONS, monocular_ik, reference_ik

ACTIVITY = {"walking": "walking", "squats": "squats", "STS": "sts"}
STANCE_N = 20.0                                           # a plate's foot is on it above this (N)
# What --attribution swaps, one piece at a time: the video's coordinates for the mocap's.
PIECES = {"floor height": ["pelvis_ty"],
          "pelvis path": ["pelvis_tx", "pelvis_ty", "pelvis_tz"],
          "pelvis rotations": ["pelvis_tilt", "pelvis_list", "pelvis_rotation"],
          "hips": [f"hip_{dof}_{side}" for dof in ("flexion", "adduction", "rotation") for side in "rl"],
          "knees": ["knee_angle_r", "knee_angle_l"],
          "ankles and subtalar": [f"{dof}_angle_{side}" for dof in ("ankle", "subtalar") for side in "rl"],
          "lumbar": ["lumbar_extension", "lumbar_bending", "lumbar_rotation"],
          "all": None}
TRIALS = ("walking1", "walkingTI2", "walkingTO2", "walkingTS2", "squats1", "STS1")


def main() -> int:
    parser = video_route_parser(__doc__, TRIALS, list(CONDITIONS))
    parser.add_argument("--attribution", action="store_true",
                        help="swap each piece of the video's kinematics for the mocap's (first condition)")
    parser.add_argument("--feet-only", action="store_true",
                        help="no dynamics: the contacts' timing and the feet's pose in stance against the mocap's")
    args = parser.parse_args()
    subject = args.data / "mocap" / "labvalidation_subject4"
    if not subject.is_dir():
        print(f"no lab-validation data at {subject}: nothing to benchmark")
        return 1
    scores = {}                                           # route -> list of per-window figures
    osim_model = args.data / "models/LaiUhlrich2022.osim" if importlib.util.find_spec("opensim") else None
    with tempfile.TemporaryDirectory(prefix="kinetics_from_video_") as work:
        work = Path(work)
        for trial in args.trials:
            activity = next(v for k, v in ACTIVITY.items() if trial.startswith(k))
            plates = Plates(subject / f"ID/{trial}_grf.mot", subject / f"ID/{trial}_external_forces.xml", LAB_PLATES)
            (work / trial).mkdir()
            reference = reference_ik(subject, trial, work / trial)
            mocap = work / trial / "mocap_ik"
            truth = Truth(plates, mocap, work / trial / "truth", osim_model)
            for condition in args.conditions:
                out = work / trial / condition.replace(" ", "_")
                out.mkdir(parents=True)
                seed = [0, zlib.crc32(trial.encode()), zlib.crc32(condition.encode())]
                monocular_ik(subject, trial, True, reference["height"], out, CONDITIONS[condition],
                             np.random.default_rng(seed))
                feet = foot_figures(plates, out, mocap)
                scores.setdefault(("feet", condition), []).append(feet)
                print(f"{trial:10s} {condition:10s} feet: " + ", ".join(f"{k} {v}" for k, v in feet.items()),
                      flush=True)
                if args.feet_only:
                    continue
                windows = ([[0.05, round(reference["ik"].solution.time[-1] - 0.05, 2)]] if activity == "walking"
                           else get_activity(activity).windows(ProcessFolder(out)))
                first = condition == args.conditions[0]
                routes = {"video": out / "ik" / "kinematics.mot"}
                if first:                                 # the mocap's windows: simulated once
                    routes["mocap"] = mocap / "kinematics.mot"
                if first and args.attribution:
                    routes.update({f"video, mocap's {piece}": swapped(out / "ik", mocap, names, out / "swaps" / piece)
                                   for piece, names in PIECES.items()})
                for k, window in enumerate(windows, 1):
                    for route, kinematics in routes.items():
                        model = mocap / "model" if route == "mocap" else out / "ik" / "model"
                        try:
                            figures = score(truth, kinematics, model, activity, out / route.replace(" ", "_") / str(k),
                                            window)
                        except DrakecapError as error:      # counted as not converged
                            figures = {"converged": False, "error": str(error).split(";")[0]}
                        scores.setdefault((route, activity), []).append(figures)
                        print(f"{trial:10s} {condition:10s} {route:28s} {window[0]:.2f}-{window[1]:.2f} s: "
                              + ", ".join(f"{name} {value}" for name, value in figures.items()
                                          if not name.startswith("muscles vs")), flush=True)
                        for name, groups in figures.items():
                            if name.startswith("muscles vs"):
                                print(f"  {name}, peak BW, its difference %, r: " + ", ".join(
                                    f"{group} {peak:.2f} {difference:+.0f} {r:.2f}"
                                    for group, (peak, difference, r) in groups.items()))
    print()
    for (route, activity), rows in scores.items():
        print(summary_line(route, activity, rows))
    for (route, activity), rows in scores.items():
        for line in muscle_summary(route, activity, rows):
            print(line)
    return 0


def muscle_summary(route: str, activity: str, rows: list[dict]) -> list[str]:
    """Per reference, each group's mean peak (BW), the mean and mean absolute difference of the
    peaks (%) and the median correlation over the route's windows."""
    lines = []
    for name in sorted({k for row in rows for k in row if k.startswith("muscles vs")}):
        groups = {}
        for row in rows:
            for group, figures in row.get(name, {}).items():
                groups.setdefault(group, []).append(figures)
        lines.append(f"{activity}, {name}, from the {route}'s kinematics; per group its peak (BW), peak "
                     "difference mean (mean abs) %, median r:")
        for group, values in groups.items():
            peak, difference, r = np.array(values, dtype=float).T
            lines.append(f"  {group:20s} {peak.mean():5.2f} BW {difference.mean():+5.0f} "
                         f"({np.abs(difference).mean():3.0f}) % r {np.nanmedian(r):.2f}")
    return lines


def summary_line(route: str, key: str, rows: list[dict]) -> str:
    """One route's means over its rows; `key`: the activity (the feet's rows: the condition)."""
    if route == "feet":
        def mean(name: str, signed: bool) -> str:
            values = [v for row in rows for v in row[name]]
            return (f"{np.mean(values):+.1f}" if signed else f"{np.mean(np.abs(values)):.1f}") if values else "-"
        return (f"{key}, feet: heel strike {mean('strike_ms', True)} ms (mean abs {mean('strike_ms', False)}), "
                f"toe-off {mean('toe_off_ms', True)} ms (mean abs {mean('toe_off_ms', False)}); in stance, "
                f"heading {mean('heading_deg', True)} deg (mean abs {mean('heading_deg', False)}), pitch "
                f"{mean('pitch_deg', True)} deg (mean abs {mean('pitch_deg', False)})")
    return f"{key}, from the {route}'s kinematics: " + summary(rows)


def foot_figures(plates: Plates, out: Path, mocap: Path) -> dict:
    """The refinement's contacts (out/refine) against the plates': each strike's and toe-off's
    time error (ms, + late), a foot in contact where its heel's or toe's probability is over
    one half, the plates' where over 20 N; and the video's feet (out/ik) in loaded stance (over
    30 % of the foot's peak) against the mocap's (its ik folder), the calcaneus's heading about
    the vertical and pitch (toe up +), per foot (deg)."""
    refined = RefineResult.load(out / "refine").refined
    fine = np.arange(refined.times[0], refined.times[-1], 0.001)
    loads = plates.feet(fine)
    figures = {"strike_ms": [], "toe_off_ms": [], "heading_deg": [], "pitch_deg": []}
    for j, side in enumerate("rl"):
        ours = np.maximum(refined.contact[:, 2 * j], refined.contact[:, 2 * j + 1]) > 0.5
        theirs = loads[side][0][:, 2] > STANCE_N
        for name, edge in (("strike_ms", 0), ("toe_off_ms", 1)):
            ours_s = [_edge_time(refined.times, run[edge]) for run in true_runs(ours) if 0 < run[edge] < len(ours)]
            for run in true_runs(theirs):
                if 0 < run[edge] < len(theirs) and ours_s:
                    nearest = min(ours_s, key=lambda t: abs(t - fine[run[edge]]))
                    if abs(nearest - fine[run[edge]]) < 0.2:            # the same event
                        figures[name].append(round(1000 * (nearest - fine[run[edge]])))
    time_s = refined.times
    poses = [_calcaneus_angles(folder, time_s) for folder in (out / "ik", mocap)]
    at_frames = plates.feet(time_s)
    for side in "rl":
        force = at_frames[side][0][:, 2]
        loaded = force > 0.3 * force.max() if force.max() > STANCE_N else np.zeros(len(time_s), bool)
        if loaded.any():
            for k, name in enumerate(("heading_deg", "pitch_deg")):
                difference = poses[0][side][loaded, k] - poses[1][side][loaded, k]
                figures[name].append(round(float(np.degrees(np.mean(difference))), 1))
    return figures


def _edge_time(time_s: np.ndarray, index: int) -> float:
    """The time of a run's edge at `index`: midway between the frames either side of it."""
    return 0.5 * (time_s[index - 1] + time_s[index])


def _calcaneus_angles(ik: Path, time_s: np.ndarray) -> dict:
    """Per foot, (T, 2): the calcaneus's heading about W's vertical and its pitch (rad) from the
    kinematics in `ik` (a folder of kinematics.mot and model) at `time_s`."""
    skeleton = load_model(str(ik / "model"))
    times, x = read_kinematics(ik / "kinematics.mot", skeleton)
    sp = build_plant(skeleton)
    context = sp.plant.CreateDefaultContext()
    angles = {side: np.empty((len(time_s), 2)) for side in "rl"}
    for k, t in enumerate(time_s):
        sp.plant.SetPositions(context, sp.q_from_coordinates([np.interp(t, times, c) for c in x.T]))
        for side in "rl":
            R_WF = sp.body_frame(f"calcn_{side}").CalcPoseInWorld(context).rotation().matrix()
            angles[side][k] = (np.arctan2(R_WF[1, 0], R_WF[0, 0]), np.arcsin(np.clip(R_WF[2, 0], -1.0, 1.0)))
    return angles


class Truth:
    """What the plates say of a trial: each foot's load, and, per window, `id` with the plates on
    the mocap's own kinematics (`mocap`: its ik folder; filtered once, at 6 Hz, as
    StaticOptimization is given it), its knee moments and its muscles; worked in `work`;
    `osim_model`: LaiUhlrich2022's .osim for OpenSim's StaticOptimization (None: not run)."""

    def __init__(self, plates: Plates, mocap: Path, work: Path, osim_model: Path | None):
        self.plates, self.mocap, self.work, self.osim_model = plates, mocap, work, osim_model
        self._muscles = {}
        self.skeleton = load_model(str(mocap / "model"))
        time_s, values = read_kinematics(mocap / "kinematics.mot", self.skeleton)
        work.mkdir(parents=True)
        write_kinematics(work / "filtered.mot", self.skeleton, time_s,
                         smooth_derivatives(time_s, values, CUTOFF_HZ)[0])
        _loads_xml(work / "loads.xml", plates.grf)
        if osim_model is not None:
            import opensim

            opensim.Logger.setLevelString("error")

    def knee_adduction(self, time_s: np.ndarray, side: str, stance_s) -> dict:
        """The KAM's peaks (%BW*ht) of one foot's stance that reaches into `stance_s` (s), from the
        plates on the mocap's kinematics."""
        sp = build_plant(self.skeleton)
        time_ik, x_ik = read_kinematics(self.mocap / "kinematics.mot", self.skeleton)
        x_ik, _, _ = smooth_derivatives(time_ik, x_ik, load_config("walking").dynamics.filter_hz)
        x = np.column_stack([np.interp(time_s, time_ik, column) for column in x_ik.T])
        force, cop, free = self.plates.feet(time_s)[side]
        return stance_peaks(knee_adduction_moment(sp, x, force, cop, free, side), force[:, 2], time_s,
                            tuple(stance_s))

    def _folder(self, window) -> Path:
        return self.work / f"{window[0]:.2f}-{window[1]:.2f}"

    def knee_moments(self, window):
        """`id` with the plates over `window` (s), once per window."""
        folder = self._folder(window) / "id"
        if not folder.is_dir():
            run_id(kinematics_path=self.work / "filtered.mot", model=str(self.mocap / "model"),
                   grf_path=self.plates.grf, external_forces_path=self.plates.loads, out_dir=folder,
                   cutoff_hz=None, start=window[0], end=window[1], quiet=True, bodies=self.plates.bodies)
        return Kinetics.load(folder / MOMENTS_FILE, self.skeleton)

    def muscles(self, window, activity: str) -> dict:
        """The main groups' forces over `window` (s), {reference: {'<group>_<side>': (time (K,) s,
        force (K,) N)}}: drakecap `muscles` of `id` with the plates ("plates"), and OpenSim's
        StaticOptimization of the same kinematics and plates ("SO") where `osim_model` was given;
        solved once per window."""
        key = tuple(window)
        if key not in self._muscles:
            folder = self._folder(window)
            self.knee_moments(window)
            ours = run_muscles(folder / "id", folder / "muscles", activity=activity, quiet=True)
            self._muscles[key] = {"plates": {k: (ours.time, v) for k, v in
                                             group_forces(ours.muscles, ours.forces).items()}}
            if self.osim_model is not None:
                (folder / "so").mkdir()
                model, state = _opensim_model(self.osim_model, self.skeleton)
                theirs, _ = _opensim_so(model, state, ours.report["actuated_coordinates"], self.work / "filtered.mot",
                                        self.work / "loads.xml", folder / "so", *window, de_groote=True)
                self._muscles[key]["SO"] = {k: (theirs.time, v) for k, v in
                                            group_forces(theirs.labels, theirs.values).items()}
        return self._muscles[key]


def swapped(video: Path, mocap: Path, names: list[str] | None, out: Path) -> Path:
    """The video's kinematics (its ik folder) with the coordinates `names` (None: all) taken from
    the mocap's (resampled onto the video's times), as out/kinematics.mot in the video model's terms."""
    skeleton = load_model(str(video / "model"))
    time_s, x = read_kinematics(video / "kinematics.mot", skeleton)
    mocap_skeleton = load_model(str(mocap / "model"))
    time_m, x_m = read_kinematics(mocap / "kinematics.mot", mocap_skeleton)
    theirs = [c.name for c in mocap_skeleton.coordinates]
    for i, coordinate in enumerate(skeleton.coordinates):
        if names is None or coordinate.name in names:
            x[:, i] = np.interp(time_s, time_m, x_m[:, theirs.index(coordinate.name)])
    out.mkdir(parents=True)
    write_kinematics(out / "kinematics.mot", skeleton, time_s, x)
    return out / "kinematics.mot"


def score(truth: Truth, kinematics: Path, model: Path, activity: str, out: Path, window) -> dict:
    """`dynamics` of `kinematics` (on `model`) over `window`, no plates; its figures against `truth`."""
    began = time.perf_counter()
    report = run_dynamics(kinematics_path=kinematics, model=str(model), activity=activity,
                          out_dir=out / "dynamics", start=window[0], end=window[1], quiet=True).report
    figures = {"converged": report["solver"]["converged"], "wall_s": round(time.perf_counter() - began)}
    grf = read_storage(out / "dynamics" / "grf.mot")
    weight = LAB_MASS * GRAVITY
    for side, (plate_W, _, _) in truth.plates.feet(grf.time).items():
        stance = plate_W[:, 2] > STANCE_N
        if stance.sum() >= 3:
            mae = 100 * np.mean(np.abs(_simulated_foot(grf, side, grf.time)[0] - plate_W)[stance], axis=0) / weight
            figures[f"vGRF_{side}"], figures[f"apGRF_{side}"], figures[f"mlGRF_{side}"] = (
                round(float(mae[2]), 1), round(float(mae[0]), 1), round(float(mae[1]), 1))
    if activity == "walking":
        plate_time = read_storage(truth.plates.grf).time
        for side in "rl":
            simulated = report["outcomes"]["knee_adduction_moment_pct_bw_ht"][side]
            if not simulated["whole_stance"]:
                continue
            measured = truth.knee_adduction(plate_time, side, simulated["stance_s"])
            if measured["whole_stance"]:
                for peak in ("first_peak", "second_peak"):
                    figures[f"KAM_{peak.split('_')[0]}_{side}"] = round(simulated[peak] - measured[peak], 2)
    if activity == "sts":
        reference = truth.knee_moments(window)
        pelvis = read_storage(out / "dynamics" / "kinematics_sim.mot")
        rise = rising_phase(np.gradient(np.interp(reference.time, pelvis.time, pelvis.column("pelvis_ty")),
                                        reference.time))
        for side in "rl":
            measured = float(-reference.column(f"knee_angle_{side}")[rise].mean())
            figures[f"KEM_{side}"] = round(report["outcomes"]["knee_extension_moment_mean_Nm"][side] - measured, 1)
    # Before seat-off the chair, on no plate, carries the body: the plates' muscles hold from the rise on.
    span_s = (reference.time[rise][0], reference.time[rise][-1]) if activity == "sts" else window
    try:
        muscles = run_muscles(out / "dynamics", out / "muscles", activity=activity, quiet=True)
    except DrakecapError as error:
        figures["muscles_error"] = str(error)
        return figures
    simulated = group_forces(muscles.muscles, muscles.forces)
    for name, groups in truth.muscles(window, activity).items():
        figures[f"muscles vs {name}"] = {group: muscle_figures(muscles.time, simulated[group], *theirs, span_s)
                                         for group, theirs in groups.items() if group in simulated}
    return figures


def muscle_figures(time_s: np.ndarray, force: np.ndarray, time_ref: np.ndarray, force_ref: np.ndarray,
                   span_s) -> tuple:
    """A group's force (K,) N at `time_s` against a reference's (at `time_ref`) over `span_s`
    (s, as far as both reach): the reference's peak (BW), the difference of the peaks (% of the
    reference's) and the correlation over time."""
    span = ((time_s >= max(time_ref[0], span_s[0]) - 1e-9) & (time_s <= min(time_ref[-1], span_s[1]) + 1e-9))
    ours, theirs = force[span], np.interp(time_s[span], time_ref, force_ref)
    return (round(theirs.max() / (LAB_MASS * GRAVITY), 2),
            round(100 * (ours.max() - theirs.max()) / max(theirs.max(), 1e-9)), round(_correlation(ours, theirs), 2))


def summary(rows: list[dict]) -> str:
    """The means over the windows: GRF MAE per direction, the KAM peaks' and the rise's knee
    extension moments' mean absolute errors, and how many windows converged."""
    def mean_abs(prefix: str) -> str:
        values = [abs(v) for row in rows for k, v in row.items() if k.startswith(prefix)]
        return f"{np.mean(values):.2f} (n={len(values)}, largest {np.max(values):.2f})" if values else "-"

    converged = sum(bool(row["converged"]) for row in rows)
    return (f"vertical GRF MAE {mean_abs('vGRF')} %BW, anteroposterior {mean_abs('apGRF')}, mediolateral "
            f"{mean_abs('mlGRF')}; KAM first peak {mean_abs('KAM_first')} %BW*ht, second {mean_abs('KAM_second')}; "
            f"STS knee extension moment {mean_abs('KEM')} Nm; {converged} of {len(rows)} windows converged")


if __name__ == "__main__":
    raise SystemExit(main())
