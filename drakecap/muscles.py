"""The muscles stage (`drakecap muscles`): muscle activations and forces from kinematics and
joint moments.

Input: a `drakecap dynamics` folder (its simulated kinematics and joint moments) or a
`drakecap id` folder (the kinematics it was given and its moments from force plates), and the
model they used (with muscles: `drakecap ik`'s OUT/model of the shipped LaiUhlrich2022).
Output: `activations.sto`, `muscle_forces.sto` (N along the tendon), `reserves.sto` (Nm) and
`muscles_report.json` (reserves' share per coordinate, the main groups' peak forces in body
weights, flags).
"""

from __future__ import annotations

import dataclasses
import json
import time
from pathlib import Path

import numpy as np
from tqdm import tqdm

from drakecap.config import SETTINGS_FILE, load_config, write_settings
from drakecap.constants import GRAVITY
from drakecap.errors import DrakecapError
from drakecap.filters import smooth_derivatives
from drakecap.io.kinematics_file import check_ranges, read_kinematics
from drakecap.io.layout import (ACTIVATIONS_FILE, DYNAMICS_REPORT, FORCES_FILE, ID_REPORT, MOMENTS_FILE,
                                MUSCLES_REPORT, RESERVES_FILE, SIMULATED_KINEMATICS_FILE)
from drakecap.io.moments_file import Kinetics
from drakecap.io.opensim_files import TimeSeries, read_storage, write_storage
from drakecap.io.outputs import check_output_folder, staged_output, write_json
from drakecap.models.library import load_model
from drakecap.models.muscle_model import (MAX_FIBER_LENGTH, MIN_FIBER_LENGTH, fiber_state, group_forces,
                                          tendon_stretch)
from drakecap.models.muscle_paths import MusclePaths
from drakecap.models.plant import build_plant
from drakecap.models.skeleton import Skeleton
from drakecap.solvers.muscle_redundancy import RedundancyGoals, RedundancyProblem, solve_redundancy

# A coordinate is muscle-actuated where some muscle's moment arm about it exceeds this (m);
# the pelvis' six are the body's, not a joint's.
_ACTUATED_ARM = 1e-3
_ID_CUTOFF_HZ = 6.0
_RANGE_SLACK_DEG, _RANGE_SLACK_M = 30.0, 0.1
# Compliant tendons: solved again until no tendon's stretch moves by more than this (m).
_TENDON_TOLERANCE_M, _TENDON_ITERATIONS, _TENDON_RELAXATION = 1e-4, 20, 0.5
_STRETCH_CUTOFF_HZ = 6.0


@dataclasses.dataclass
class MusclesResult:
    """The stage's output: time (K,) s; activations and forces (K, M) (N along the tendon),
    muscles in `muscles` order; reserves (K, C) Nm on the `coordinates`; the report
    (muscles_report.json)."""

    time: np.ndarray
    muscles: list[str]
    activations: np.ndarray
    forces: np.ndarray
    coordinates: list[str]
    reserves: np.ndarray
    report: dict

    def save(self, out_dir) -> None:
        out_dir = Path(out_dir)
        write_storage(out_dir / ACTIVATIONS_FILE, TimeSeries(self.time, self.muscles, self.activations,
                                                             name="Activations"))
        write_storage(out_dir / FORCES_FILE, TimeSeries(self.time, self.muscles, self.forces,
                                                        name="Muscle forces (N)"))
        write_storage(out_dir / RESERVES_FILE, TimeSeries(self.time, [f"{c}_reserve" for c in self.coordinates],
                                                          self.reserves, name="Reserve actuators (Nm)"))
        write_json(out_dir / MUSCLES_REPORT, self.report)

    @classmethod
    def load(cls, out_dir) -> "MusclesResult":
        out_dir = Path(out_dir)
        if not (out_dir / MUSCLES_REPORT).is_file():
            raise DrakecapError(f"{out_dir}: no {MUSCLES_REPORT} (drakecap muscles writes one)")
        activations, forces = read_storage(out_dir / ACTIVATIONS_FILE), read_storage(out_dir / FORCES_FILE)
        reserves = read_storage(out_dir / RESERVES_FILE)
        return cls(activations.time, activations.labels, activations.values, forces.values,
                   [label.removesuffix("_reserve") for label in reserves.labels], reserves.values,
                   json.loads((out_dir / MUSCLES_REPORT).read_text()))


@dataclasses.dataclass
class MuscleInputs:
    """What a dynamics or id folder gives the muscles: the model (and where it came from), the
    moments' times (T,) s, the coordinates and speeds there (T, N), the moments, and how far
    past its range each coordinate went (N,) rad or m (0: inside), before a simulation's were
    brought back to the range."""

    skeleton: Skeleton
    model: str
    time: np.ndarray
    coordinates: np.ndarray
    speeds: np.ndarray
    moments: Kinetics
    beyond_range: np.ndarray


def muscle_inputs(folder: str | Path, model: str | None = None) -> MuscleInputs:
    """The inputs of a dynamics or id folder (with another `model` if given), the kinematics
    resampled onto the moments' times."""
    folder = Path(folder)
    simulated = (folder / DYNAMICS_REPORT).is_file()
    if simulated:
        report = json.loads((folder / DYNAMICS_REPORT).read_text())
        kinematics, cutoff = folder / SIMULATED_KINEMATICS_FILE, None
    elif (folder / ID_REPORT).is_file():
        report = json.loads((folder / ID_REPORT).read_text())
        kinematics = Path(report["inputs"]["kinematics"])
        cutoff = report["inputs"].get("cutoff_hz", _ID_CUTOFF_HZ)
    else:
        raise DrakecapError(f"{folder}: neither a drakecap dynamics nor a drakecap id folder "
                            "(no dynamics_report.json or id_report.json)")
    if not (folder / MOMENTS_FILE).is_file():
        raise DrakecapError(f"{folder}: no {MOMENTS_FILE}")
    if not kinematics.is_file():
        raise DrakecapError(f"{kinematics}: no such file (the kinematics {folder} was computed from)")
    model = model or report["inputs"]["model"]
    skeleton = load_model(model)
    if not skeleton.muscles:
        raise DrakecapError(f"the model {model} has no muscles")
    time_s, values = read_kinematics(kinematics, skeleton)
    moments = Kinetics.load(folder / MOMENTS_FILE, skeleton)
    slack = 0.5 * float(np.median(np.diff(time_s)))
    if moments.time[0] < time_s[0] - slack or moments.time[-1] > time_s[-1] + slack or len(moments.time) < 2:
        raise DrakecapError(f"{folder / MOMENTS_FILE} ({moments.time[0]:g}-{moments.time[-1]:g} s) does not "
                            f"match its kinematics {kinematics} ({time_s[0]:g}-{time_s[-1]:g} s)")
    low, high = np.array([c.range for c in skeleton.coordinates]).T
    beyond = np.maximum(np.maximum(low - values, values - high).max(axis=0), 0.0)
    if simulated:
        # The simulation has no joint limits: a knee a degree past straight, or toes that
        # unload by bending up 30-55 deg past their range (their tracking is nearly free),
        # are its own motion in its own units. The paths are taken at the range's edge there,
        # and the report says how far past it went.
        values = np.clip(values, low, high)
    else:
        # Measured kinematics a little past a range are reported, not refused; far outside,
        # the file is not this model's motion (degrees read as radians, say).
        check_ranges(skeleton, time_s, values, slack_deg=_RANGE_SLACK_DEG, slack_m=_RANGE_SLACK_M)
    values, speeds, _ = smooth_derivatives(time_s, values, cutoff)
    resample = lambda x: np.column_stack([np.interp(moments.time, time_s, x[:, i])  # noqa: E731
                                          for i in range(x.shape[1])])
    return MuscleInputs(skeleton, str(model), moments.time, resample(values), resample(speeds), moments, beyond)


def run_muscles(folder: str | Path, out_dir: str | Path, *, model: str | None = None,
                config_path: str | Path | None = None, activity: str = "other",
                quiet: bool = False) -> MusclesResult:
    """Solves for the muscles of a dynamics or id folder's motion; writes OUT and returns it."""
    check_output_folder(out_dir)
    config = load_config(str(config_path) if config_path else activity).muscles
    begin = time.perf_counter()
    inputs = muscle_inputs(folder, model)
    skeleton, time_s, coordinates, speeds, moments = (inputs.skeleton, inputs.time, inputs.coordinates,
                                                      inputs.speeds, inputs.moments)
    sp = build_plant(skeleton)
    paths = MusclePaths(sp)
    muscle_names = [m.name for m in paths.muscles]
    compliant = _compliant_columns(muscle_names, config.compliant_tendons)
    with tqdm(total=len(time_s), desc="muscle paths", unit="frame", disable=quiet) as bar:
        state = paths.evaluate(coordinates, progress=bar.update)
    path_speeds = state.lengthening_speeds(speeds)
    names = sp.coordinate_names
    reach = np.abs(state.moment_arms).max(axis=(0, 1))
    actuated = [i for i, n in enumerate(names) if reach[i] > _ACTUATED_ARM and not n.startswith("pelvis_")]
    if not quiet:
        print(f"muscles: {len(paths.muscles)} muscles, {len(actuated)} coordinates, {len(time_s)} knots"
              + (f", {len(compliant)} compliant tendons" if compliant else ""))
    # A compliant tendon's stretch depends on the force it carries: solved again, from the last
    # solution, with the stretch moved half way to the one that solution's forces give, until it
    # settles (tendon and fibre in equilibrium; each fibre's speed from its length over the
    # knots). Moved all the way, a stance's plantarflexors swing between iterations.
    stretch, solution = np.zeros_like(state.lengths), None
    tendons = {"compliant": [muscle_names[j] for j in compliant], "iterations": 0, "converged": True}
    with tqdm(desc="muscles", unit="QP", disable=quiet) as bar:
        for iteration in range(1, _TENDON_ITERATIONS + 1):
            fibers = fiber_state(paths.muscles, state.lengths, path_speeds, stretch,
                                 _stretch_rate(time_s, stretch, compliant))
            if not config.passive_forces:
                fibers.passive[:] = 0.0
            problem = RedundancyProblem(
                time_s, state.moment_arms[:, :, actuated], fibers.active, fibers.passive,
                moments.forces[:, actuated], RedundancyGoals(**vars(config.weights)),
                min_activation=config.min_activation, reserve_optimal=config.reserve_optimal_Nm,
                activation_s=config.activation_s, deactivation_s=config.deactivation_s,
                dynamics=config.activation_dynamics)
            solution = solve_redundancy(problem, progress=bar.update, warm=solution)
            if not compliant:
                break
            settled = np.zeros_like(stretch)
            settled[:, compliant] = tendon_stretch([paths.muscles[j] for j in compliant], solution.forces[:, compliant])
            change = float(np.abs(settled - stretch).max())
            stretch = stretch + _TENDON_RELAXATION * (settled - stretch)
            tendons.update(iterations=iteration, last_change_mm=1e3 * change,
                           converged=change < _TENDON_TOLERANCE_M)
            if tendons["converged"]:
                break
    if compliant:
        tendons["peak_stretch_mm"] = {muscle_names[j]: float(1e3 * stretch[:, j].max()) for j in compliant}
    actuated_names = [names[i] for i in actuated]
    report = _report(skeleton, folder, inputs, moments.forces[:, actuated], actuated_names,
                     muscle_names, fibers, solution, config)
    report["tendons"] = tendons
    report["wall_time_s"] = time.perf_counter() - begin
    result = MusclesResult(time_s, muscle_names, solution.activations, solution.forces, actuated_names,
                           solution.reserves, report)
    with staged_output(out_dir) as staging:
        result.save(staging)
        write_settings(staging / SETTINGS_FILE, "muscles", config)
    return result


def _stretch_rate(time_s: np.ndarray, stretch: np.ndarray, compliant: list[int]) -> np.ndarray:
    """(K, M) m/s: the tendons' stretching speed, from their stretch low-passed as the
    kinematics are (knot to knot, a stretch's differences swing the fibres' speeds, and with
    them the forces, between iterations)."""
    rate = np.zeros_like(stretch)
    if compliant and len(time_s) >= 8:
        # Knots sparser than twice the cut-off have nothing above it to take off.
        nyquist = 0.5 / float(np.median(np.diff(time_s)))
        cutoff = _STRETCH_CUTOFF_HZ if _STRETCH_CUTOFF_HZ < 0.9 * nyquist else None
        rate[:, compliant] = smooth_derivatives(time_s, stretch[:, compliant], cutoff)[1]
    return rate


def _compliant_columns(muscle_names: list[str], compliant: list[str]) -> list[int]:
    """The columns of the muscles named (without their side) in `compliant_tendons`."""
    bases = {name.rsplit("_", 1)[0] for name in muscle_names}
    unknown = [name for name in compliant if name not in bases]
    if unknown:
        raise DrakecapError(f"compliant_tendons: no muscle {unknown[0]!r} in the model "
                            f"(its muscles, without the side: {', '.join(sorted(bases))})")
    return [j for j, name in enumerate(muscle_names) if name.rsplit("_", 1)[0] in compliant]


def _report(skeleton, folder, inputs: MuscleInputs, moments, actuated, muscle_names, fibers, solution,
            config) -> dict:
    model, time_s = inputs.model, inputs.time
    weight = skeleton.mass * GRAVITY
    peak_moment = np.abs(moments).max(axis=0)
    peak_reserve = np.abs(solution.reserves).max(axis=0)
    share = peak_reserve / np.maximum(peak_moment, 1e-9)
    outside = (fibers.length < MIN_FIBER_LENGTH) | (fibers.length > MAX_FIBER_LENGTH)
    flags = [{"flag": "reserves", "coordinate": name, "peak_reserve_Nm": float(peak_reserve[c]),
              "peak_moment_Nm": float(peak_moment[c]), "share": float(share[c])}
             for c, name in enumerate(actuated) if share[c] > config.reserve_flag and peak_reserve[c] > 1.0]
    beyond = inputs.beyond_range
    flags += [{"flag": "coordinate outside the model's range", "coordinate": c.name,
               "beyond": float(np.degrees(beyond[i]) if c.kind == "rotational" else beyond[i]),
               "unit": "deg" if c.kind == "rotational" else "m"}
              for i, c in enumerate(skeleton.coordinates) if beyond[i] > 0]
    flags += [{"flag": "fibre length outside the muscle model's range", "muscle": name,
               "frames": float(outside[:, j].mean()), "range": [MIN_FIBER_LENGTH, MAX_FIBER_LENGTH]}
              for j, name in enumerate(muscle_names) if outside[:, j].any()]
    groups = group_forces(muscle_names, solution.forces)
    return {
        "inputs": {"folder": str(folder), "model": model},
        "knots": int(len(time_s)), "window_s": [float(time_s[0]), float(time_s[-1])],
        "muscles": len(muscle_names), "actuated_coordinates": actuated,
        "solver": {"qps": solution.qps, "converged": solution.converged, "wall_time_s": solution.wall_time_s},
        "reserves": {name: {"peak_Nm": float(peak_reserve[c]), "peak_moment_Nm": float(peak_moment[c]),
                            "share_of_peak_moment": float(share[c])} for c, name in enumerate(actuated)},
        "reserve_flag": config.reserve_flag,
        "reserves_share": float(np.abs(solution.reserves).sum() / max(np.abs(moments).sum(), 1e-9)),
        "peak_forces_bw": {name: float(force.max() / weight) for name, force in groups.items()},
        "mean_activation": {name: float(solution.activations[:, j].mean()) for j, name in enumerate(muscle_names)},
        "fiber_length_range": {name: [float(fibers.length[:, j].min()), float(fibers.length[:, j].max())]
                               for j, name in enumerate(muscle_names)},
        "flags": flags,
    }
