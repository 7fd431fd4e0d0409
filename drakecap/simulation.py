"""The kinetics stage without force plates (`drakecap dynamics`): a tracking
simulation with compliant foot contact.

Input: kinematics (.mot), the scaled model (with its contact spheres), an
activity's settings. Output: `grf.mot` (per foot, OpenSim's layout),
`joint_moments.sto`, `kinematics_sim.mot` and `dynamics_report.json` with
the solver's figures and the activity's outcomes (drakecap.activities: knee
adduction moment peaks for walking, the knee extension moment while rising for
sit-to-stand, the landing and the jump for jumps).
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
from scipy.interpolate import make_interp_spline
from tqdm import tqdm

from drakecap.activities import get_activity
from drakecap.activities.base import Simulated
from drakecap.config import SETTINGS_FILE, load_config, write_settings
from drakecap.errors import DrakecapError
from drakecap.filters import smooth_derivatives
from drakecap.io.kinematics_file import check_ranges, read_kinematics, write_kinematics
from drakecap.io.layout import DYNAMICS_REPORT, GRF_FILE, MOMENTS_FILE, SIMULATED_KINEMATICS_FILE
from drakecap.io.moments_file import Kinetics
from drakecap.io.opensim_files import TimeSeries, read_storage, write_storage
from drakecap.io.outputs import check_output_folder, staged_output, write_json
from drakecap.models.library import load_model
from drakecap.models.plant import R_WG_matrix, build_plant
from drakecap.models.skeleton import Skeleton
from drakecap.solvers.dynamics import (
    DynamicsSolution, SolverOptions, TrackingProblem, TrackingWeights, lift_toes, settle_on_floor,
    solve)

FLOOR_REACH = 0.1            # m: how far the reference may be moved onto the floor


@dataclasses.dataclass
class DynamicsResult:
    """The stage's output: the ground reactions (grf.mot's columns), the joint moments, the
    simulated motion (time (T,), coordinates (T, N) in the model's order, rad and m) and
    the report (dynamics_report.json)."""

    skeleton: Skeleton
    grf: TimeSeries
    kinetics: Kinetics
    time: np.ndarray
    coordinates: np.ndarray
    report: dict

    def save(self, out_dir) -> None:
        out_dir = Path(out_dir)
        write_storage(out_dir / GRF_FILE, self.grf)
        self.kinetics.save(out_dir / MOMENTS_FILE, self.skeleton.height)
        write_kinematics(out_dir / SIMULATED_KINEMATICS_FILE, self.skeleton, self.time, self.coordinates)
        write_json(out_dir / DYNAMICS_REPORT, self.report)

    @classmethod
    def load(cls, out_dir, skeleton: Skeleton) -> "DynamicsResult":
        """A dynamics folder of `skeleton` (the model it was simulated with)."""
        out_dir = Path(out_dir)
        if not (out_dir / GRF_FILE).is_file():
            raise DrakecapError(f"{out_dir}: no {GRF_FILE} (a converged drakecap dynamics writes one)")
        time_s, coordinates = read_kinematics(out_dir / SIMULATED_KINEMATICS_FILE, skeleton)
        return cls(skeleton, read_storage(out_dir / GRF_FILE), Kinetics.load(out_dir / MOMENTS_FILE, skeleton),
                   time_s, coordinates, json.loads((out_dir / DYNAMICS_REPORT).read_text()))


def run_dynamics(*, kinematics_path: str | Path, model: str, activity: str, out_dir: str | Path,
                 config_path: str | Path | None = None, start: float | None = None,
                 end: float | None = None, solver: str = "gauss-newton", quiet: bool = False) -> DynamicsResult:
    """Solves the tracking problem on [start, end] and writes its results; returns them.

    `activity` picks the outcomes reported and, unless `config_path` gives
    another settings file, the shipped settings."""
    get_activity(activity)
    check_output_folder(out_dir)
    config = load_config(str(config_path) if config_path else activity).dynamics
    skeleton = load_model(model)
    if not skeleton.contact.spheres:
        raise DrakecapError(f"the model {model!r} has no contact spheres (convert-osim --contact)")
    sp = build_plant(skeleton)
    time_s, values = read_kinematics(kinematics_path, skeleton)
    start = time_s[0] if start is None else start
    end = time_s[-1] if end is None else end
    if not start < end:
        raise DrakecapError(f"the window {_seconds(start)}-{_seconds(end)} s ends before it starts")
    # Within a quarter frame of the kinematics' ends is at them: a window from 0 s starts at
    # the first frame even where its time, read back from a file, is 6e-9 s.
    slack = 0.25 * float(np.median(np.diff(time_s)))
    if not time_s[0] - slack <= start < end <= time_s[-1] + slack:
        raise DrakecapError(f"the window {_seconds(start)}-{_seconds(end)} s is not inside the kinematics "
                            f"({_seconds(time_s[0])}-{_seconds(time_s[-1])} s)")
    start, end = max(start, float(time_s[0])), min(end, float(time_s[-1]))
    filtered, _, _ = smooth_derivatives(time_s, values, config.filter_hz)
    # Simulate a little past the window where the trial allows: the free
    # first and last states carry transients that would land in the results.
    first = max(time_s[0], start - config.padding_s)
    last = min(time_s[-1], end + config.padding_s)
    knots = np.linspace(first, last, max(3, int(round((last - first) * config.knots_per_second)) + 1))
    simulated = (time_s >= first - 1e-9) & (time_s <= last + 1e-9)
    check_ranges(skeleton, time_s[simulated], values[simulated])
    # The low-pass rings where the IK sat on a joint limit (a straight knee):
    # such overshoot is the filter's, not the subject's, so it is cut off.
    x_ref = np.clip(make_interp_spline(time_s, filtered, k=5)(knots),
                    *np.array([c.range for c in skeleton.coordinates]).T)
    _check_on_floor(sp, knots, x_ref)
    x_ref = lift_toes(sp, x_ref)
    # The lifted mtp angles come from a per-frame search: low-pass them like
    # the rest, or their steps would ask for huge toe accelerations.
    x_ref, xd_ref, xdd_ref = smooth_derivatives(knots, x_ref, config.filter_hz)
    # Lowered onto the floor with the toes lifted, which the lowering may
    # push back in: lift them once more.
    contact = dataclasses.replace(skeleton.contact,
                                  stiffness=skeleton.contact.stiffness * config.contact_stiffness_factor)
    x_ref, floor_offset = settle_on_floor(sp, contact, knots, x_ref, xd_ref,
                                          search_m=FLOOR_REACH)
    x_ref, xd_ref, xdd_ref = smooth_derivatives(knots, lift_toes(sp, x_ref), config.filter_hz)
    weights = TrackingWeights(**vars(config.weights), coordinate_factors=config.coordinate_factors)
    problem = TrackingProblem(sp, knots, x_ref, xd_ref, xdd_ref, contact, weights)
    with tqdm(total=config.max_iterations, desc="dynamics", unit="it", disable=quiet) as bar:
        def progress(iteration, violation):
            bar.update(1)
            bar.set_postfix(violation=f"{violation:.1e}")
        solution = solve(problem, SolverOptions(solver=solver, max_iterations=config.max_iterations,
                                                progress=progress))
        if solution.converged:          # done: the bar ends full, not at the iterations it took
            bar.total = bar.n
            bar.refresh()
    padded = (problem, solution)
    problem, solution = _crop(problem, solution, start, end)
    report = _report(problem, solution, activity, kinematics_path, model, padded)
    report["reference_vertical_shift_m"] = floor_offset
    if not solution.converged:
        out = Path(out_dir)
        out.mkdir(parents=True, exist_ok=True)
        write_json(out / DYNAMICS_REPORT, report)
        raise DrakecapError(f"the tracking problem did not converge in {config.max_iterations} "
                            f"iterations (constraint violation "
                            f"{solution.history[-1]['violation']:.1e}); no results written, "
                            f"see {out / DYNAMICS_REPORT}")
    result = DynamicsResult(skeleton, ground_reactions(solution, [s.body for s in skeleton.contact.spheres]),
                            _kinetics(problem, solution), solution.time, solution.x, report)
    with staged_output(out_dir) as staging:
        result.save(staging)
        write_settings(staging / SETTINGS_FILE, "dynamics", config)
    return result


def _seconds(t: float) -> str:
    """A time for a message, to the millisecond (a time a hair below zero reads 0.000)."""
    return f"{round(float(t), 3) + 0.0:.3f}"


def _crop(problem: TrackingProblem, solution: DynamicsSolution, start: float, end: float):
    """The problem's reference and the solution on the knots inside [start, end]."""
    inside = (problem.time >= start - 1e-9) & (problem.time <= end + 1e-9)
    problem = dataclasses.replace(problem, time=problem.time[inside], x_ref=problem.x_ref[inside],
                                  xd_ref=problem.xd_ref[inside], xdd_ref=problem.xdd_ref[inside])
    solution = dataclasses.replace(
        solution, time=solution.time[inside], x=solution.x[inside], xd=solution.xd[inside],
        xdd=solution.xdd[inside], u=solution.u[inside], f_W=solution.f_W[inside],
        p_WC=solution.p_WC[inside], residual=solution.residual[inside])
    return problem, solution


def _check_on_floor(sp, knots: np.ndarray, x_ref: np.ndarray) -> None:
    """A foot must come near the floor somewhere in the window: within the
    reach of `settle_on_floor`, which then puts the body on it."""
    plant, context = sp.plant, sp.plant.CreateDefaultContext()
    W = plant.world_frame()
    for values in x_ref:
        plant.SetPositions(context, sp.q_from_coordinates(values))
        for sphere in sp.skeleton.contact.spheres:
            p_WS = plant.CalcPointsPositions(context, sp.body_frame(sphere.body), np.array(sphere.p_BS), W)
            if p_WS[2, 0] < sphere.radius + FLOOR_REACH:
                return
    raise DrakecapError(f"no foot comes within {100 * FLOOR_REACH:g} cm of the floor between {knots[0]:g} and "
                        f"{knots[-1]:g} s: nothing to simulate against (is the floor at height 0?)")


def _kinetics(problem: TrackingProblem, solution: DynamicsSolution) -> Kinetics:
    """Actuator torques on their coordinates, residuals (zero) on the pelvis."""
    forces = solution.residual.copy()
    forces[:, solution.actuated] += solution.u
    return Kinetics(problem.sp.skeleton, solution.time, forces)


def foot_loads(solution: DynamicsSolution, bodies: list[str], side: str):
    """One foot's resultant: force f_W (K, 3), centre of pressure p_WP (K, 3)
    on the floor, free moment about the vertical (K,)."""
    on_foot = np.array([body.endswith(f"_{side}") for body in bodies])
    f = solution.f_W[:, on_foot]                        # (K, S, 3)
    p = solution.p_WC[:, on_foot]
    force = f.sum(axis=1)
    vertical = np.maximum(force[:, 2], 1e-9)
    cop = np.einsum("ks,ksi->ki", f[:, :, 2], p) / vertical[:, None]
    cop[:, 2] = 0.0
    arm = p - cop[:, None, :]
    free = (arm[:, :, 0] * f[:, :, 1] - arm[:, :, 1] * f[:, :, 0]).sum(axis=1)
    return force, cop, free


def ground_reactions(solution: DynamicsSolution, bodies: list[str]) -> TimeSeries:
    """Per foot, in OpenSim's ground (Y up) and GRF layout."""
    labels, columns = [], []
    for side in ("r", "l"):
        force, cop, free = foot_loads(solution, bodies, side)
        torque = np.column_stack([np.zeros_like(free), np.zeros_like(free), free])
        for name, array in (("ground_force_{s}_v", force), ("ground_force_{s}_p", cop),
                            ("ground_torque_{s}_", torque)):
            labels += [name.format(s=side) + axis for axis in "xyz"]
            columns.append(array @ R_WG_matrix)           # W -> G: v_G = R_WG^T v_W
    return TimeSeries(solution.time, labels, np.hstack(columns), name="GRF")


def _report(problem, solution, activity, kinematics_path, model, padded) -> dict:
    skeleton = problem.sp.skeleton
    names = problem.sp.coordinate_names
    error = solution.x - problem.x_ref
    scale = [100.0 if c.kind == "translational" else np.rad2deg(1.0) for c in skeleton.coordinates]
    residual = solution.residual[:, [names.index(n) for n in problem.unactuated]]
    report = {
        "inputs": {"kinematics": str(kinematics_path), "model": str(model), "activity": activity},
        "solver": {"converged": solution.converged, "iterations": solution.iterations,
                   "wall_time_s": solution.wall_time_s, "knots": int(len(solution.time)),
                   "final_violation": solution.history[-1].get("violation") if solution.history else None,
                   "history": solution.history},
        "tracking_rms": {n: float(np.sqrt(np.mean(error[:, i] ** 2)) * scale[i])
                         for i, n in enumerate(names)},
        "tracking_rms_units": "deg for rotations, cm for translations",
        "pelvis_residual_max": {"force_N": float(np.abs(residual[:, 3:]).max()),
                                "moment_Nm": float(np.abs(residual[:, :3]).max())},
    }
    report["outcomes"] = get_activity(activity).outcomes(_simulated(problem, solution, padded))
    return report


def _simulated(problem, solution, padded=None) -> Simulated:
    """What the activity's outcomes read of a solved window (`padded`: the whole span's
    problem and solution)."""
    bodies = [s.body for s in problem.sp.skeleton.contact.spheres]
    return Simulated(problem.sp, solution.time, solution.x, solution.xd,
                     {side: foot_loads(solution, bodies, side) for side in ("r", "l")},
                     _kinetics(problem, solution), _simulated(*padded) if padded else None)
