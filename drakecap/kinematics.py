"""The kinematics stage: scale a model to the subject and run marker IK.

Input: a marker trial (.trc or .c3d), optionally a static trial, the subject's
mass and height. Output (`KinematicsResult.save`): `model/model.yaml` (the
scaled, reloadable model), `kinematics.mot` (OpenSim coordinates, degrees)
and `ik_report.json`.
"""

from __future__ import annotations

import json
import logging
import math
import time
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from tqdm import tqdm

from drakecap.errors import DrakecapError
from drakecap.io.c3d import read_c3d
from drakecap.io.layout import IK_REPORT, KINEMATICS_FILE, MODEL_DIR
from drakecap.io.opensim_files import MarkerData, read_trc
from drakecap.io.kinematics_file import read_kinematics, write_kinematics
from drakecap.io.outputs import check_output_folder, staged_output, write_json
from drakecap.models.library import DEFAULT_MODEL, load_model
from drakecap.models.plant import build_plant
from drakecap.models.skeleton import Skeleton
from drakecap.solvers.ik import IKSolution, marker_targets, solve_trial
from drakecap.solvers.scaling import ScalingReport, check_subject, scale_to_subject

# Fewer frames are no movement to speak of: velocities and the later stages' 6 Hz low-pass
# need a tenth of a second at 100 Hz.
MIN_TRIAL_FRAMES = 10


@dataclass
class KinematicsResult:
    """The stage's output: the scaled model and the IK solution."""

    skeleton: Skeleton
    solution: IKSolution
    report: dict

    def save(self, out_dir: str | Path) -> None:
        out_dir = Path(out_dir)
        self.skeleton.save(out_dir / MODEL_DIR)
        write_kinematics(out_dir / KINEMATICS_FILE, self.skeleton, self.solution.time,
                         self.solution.coordinates)
        write_json(out_dir / IK_REPORT, self.report)

    @classmethod
    def load(cls, out_dir: str | Path) -> "KinematicsResult":
        """Reloads the model and coordinates (marker errors are in the report)."""
        out_dir = Path(out_dir)
        skeleton = Skeleton.load(out_dir / MODEL_DIR)
        time_s, coordinates = read_kinematics(out_dir / KINEMATICS_FILE, skeleton)
        report = json.loads((out_dir / IK_REPORT).read_text())
        solution = IKSolution(time_s, [c.name for c in skeleton.coordinates], coordinates,
                              list(report["markers"]), np.full((len(time_s), 0), np.nan))
        return cls(skeleton, solution, report)


def read_markers(path: str | Path) -> MarkerData:
    suffix = Path(path).suffix.lower()
    if suffix == ".trc":
        return read_trc(path)
    if suffix == ".c3d":
        return read_c3d(path)[0]
    raise DrakecapError(f"{path}: marker files must be .trc or .c3d")


def run_ik(*, markers_path: str | Path, out_dir: str | Path, mass: float,
           height: float | None = None, static_path: str | Path | None = None,
           model: str = DEFAULT_MODEL, solver: str = "gauss-newton",
           static_on_floor: bool = False, quiet: bool = False) -> KinematicsResult:
    """Scales the model (static trial, or height and mass) and runs IK;
    `static_on_floor`: the static trial stands on z = 0 (the video's rest
    pose), so the model's feet are put there too."""
    check_subject(mass, height)
    check_output_folder(out_dir)
    trial = read_markers(markers_path)
    if len(trial.time) < MIN_TRIAL_FRAMES:
        raise DrakecapError(f"{markers_path}: {len(trial.time)} frames; a movement trial needs at least "
                            f"{MIN_TRIAL_FRAMES} (a static trial for scaling goes to --static)")
    static = read_markers(static_path) if static_path is not None else None
    generic = load_model(model)
    skeleton, scaling = scale_to_subject(
        generic, mass=mass, height=height,
        static_names=static.names if static else None,
        static_p_GM=static.p_GM if static else None,
        static_time=static.time if static else None, feet_on_floor=static_on_floor)
    sp = build_plant(skeleton)
    targets = marker_targets(sp, trial.names, trial.p_GM, trial.time)
    start = time.perf_counter()
    with tqdm(total=len(trial.time), desc="IK", unit="frame", disable=quiet) as bar:
        solution = solve_trial(sp, targets, solver=solver, progress=bar.update)
    wall = time.perf_counter() - start
    report = ik_report(solution, targets.weights, scaling, wall, solver,
                       markers_path=str(markers_path), static_path=static_path)
    report["gaps"] = _gaps(trial, {m.name for m in skeleton.markers})
    result = KinematicsResult(skeleton, solution, report)
    with staged_output(out_dir) as staging:
        result.save(staging)
    return result


def _gaps(trial: MarkerData, used: set[str]) -> dict:
    """What of the trial IK could not use, said as a warning too: markers of the model's that
    the trial names but never places (rows cut short), frames with no marker at all."""
    seen = np.isfinite(trial.p_GM).all(axis=-1)                                    # (T, M)
    never = [name for name, column in zip(trial.names, seen.T) if name in used and not column.any()]
    empty = int((~seen.any(axis=1)).sum())
    log = logging.getLogger("drakecap")
    if never:
        log.warning(f"{len(never)} of the trial's {len(trial.names)} markers have no position in any "
                    f"frame: {', '.join(never[:8])}{' ...' if len(never) > 8 else ''}")
    if empty:
        log.warning(f"{empty} of {len(trial.time)} frames have no marker at all: IK holds the pose "
                    f"of the frame before there (ik_report.json: gaps)")
    return {"markers_never_seen": never, "frames_without_markers": empty}


def _finite(value: float) -> float | None:
    return None if not math.isfinite(value) else float(value)


def ik_report(solution: IKSolution, weights: np.ndarray, scaling: ScalingReport, wall: float,
              solver: str, **inputs) -> dict:
    """Per-marker RMS and max error, per-frame RMS (m), timing, scaling."""
    e = solution.marker_error
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)     # all-NaN columns
        per_marker_rms = np.sqrt(np.nanmean(e ** 2, axis=0))
        per_marker_max = np.nanmax(e, axis=0)
        per_frame_rms = np.sqrt(np.nanmean(e ** 2, axis=1))
    return {
        "inputs": {k: (str(v) if v is not None else None) for k, v in inputs.items()},
        "solver": solver,
        "frames": int(len(solution.time)),
        "wall_time_s": wall,
        "frames_per_second": len(solution.time) / wall if wall > 0 else None,
        "marker_rms_m": {"mean": _finite(np.nanmean(per_frame_rms)),
                         "max": _finite(np.nanmax(per_frame_rms))},
        "markers": {name: {"weight": float(w), "rms_m": _finite(r), "max_m": _finite(m)}
                    for name, w, r, m in zip(solution.marker_names, weights, per_marker_rms,
                                             per_marker_max)},
        "per_frame_rms_m": [_finite(v) for v in per_frame_rms],
        "scaling": {"mass_kg": scaling.mass, "height_m": scaling.height,
                    "factors": scaling.factors, "measurements": scaling.measurements,
                    "static_marker_rms_m": scaling.static_marker_rms,
                    "static_pose": scaling.static_coordinates},
    }

