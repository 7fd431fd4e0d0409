"""The refinement stage: keypoints + camera + height -> a refined 3D body, virtual markers.

OpenCap Monocular's pose refinement, with our Torch skeleton (drakecap/body/model.py)
in place of SMPL:
- initial estimate: the skeleton fitted to BlazePose's metric world landmarks (shape
  from their median segment lengths, scaled to the known height), placed in the
  camera by the 2D keypoints (projection is linear in the translation once the
  orientation is known), the floor and gravity from the feet;
- stage 1, shape and camera extrinsics (pose held): reprojection, height, shape,
  keypoint shifts on their segments;
- stage 2, pose, root translation and camera (shape held): reprojection, camera
  deviation from stage 1, foot-contact velocity, foot slide, flat floor, smoothness,
  and three priors of ours: lumbopelvic rhythm, feet level across their width while
  flat on the floor (BlazePose's heel, toe and ankle hardly show a foot's roll), and a
  pose prior on what the 2D keypoints see least of: the hips' flexion and adduction and
  the ankles' rotations near the initial fit to the 3D landmarks, the thighs' twist and the
  trunk's twist and side bend near neutral.
Several calibrated cameras (a list of views): the same stages, the reprojection term summed over
every view, the start fitted to the keypoints' triangulation (drakecap/triangulation.py) in the
calibration's world, the cameras held where it puts them.
Each term is divided by its value at the start of its stage (or a floor, where that is
near zero); each stage is solved over the whole sequence at once by Gauss-Newton
(solvers/least_squares.py) with the skeleton's analytic Jacobian, or by L-BFGS
(`solver: lbfgs`). The weights are the activity's `refine:` settings (configs/).
"""

from __future__ import annotations

import dataclasses
import json
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from scipy.spatial.transform import Rotation
from torch.autograd.functional import jacobian
from tqdm import tqdm

from drakecap.activities.measures import flight_phases
from drakecap.body import fit
from drakecap.body.fit import Observations
from drakecap.body.model import FOOT_POINTS, BodyModel
from drakecap.camera import Camera
from drakecap.config import SETTINGS_FILE, RefineConfig, load_config, write_settings
from drakecap.errors import DrakecapError
from drakecap.io.keypoints_file import Keypoints
from drakecap.io.layout import CONTACTS_FILE, MARKERS_FILE, REFINE_REPORT, REFINED_FILE, STATIC_FILE
from drakecap.io.npz import read_npz
from drakecap.io.opensim_files import R_GW, MarkerData, write_trc
from drakecap.io.outputs import check_output_folder, staged_output, write_json, write_text
from drakecap.io.keypoints_file import LANDMARK_NAMES
from drakecap.solvers.least_squares import LeastSquares, Linearized, solve
from drakecap.sync import parse_offsets, synchronise
from drakecap.threads import set_threads
from drakecap.triangulation import MIN_CONFIDENCE, triangulate, view_agreement

MIN_HEIGHT, MAX_HEIGHT = 0.5, 2.5
MIN_USABLE_FRAMES = 10
# A calibration whose world z axis is further than this from the body's vertical is not
# taken for a floor's normal (a world set up on a wall, or z down).
MAX_CALIBRATION_TILT_DEG = 30.0
HEELS = [0, 2]                   # right_heel, left_heel in FOOT_POINTS
# The limbs' keypoints, whose views the report counts.
LIMBS = [i for i, n in enumerate(LANDMARK_NAMES) if n.split("_", 1)[-1] in
         ("shoulder", "elbow", "wrist", "hip", "knee", "ankle", "heel", "foot_index")]
STATIC_FRAMES = 10
MIN_LEVEL_S = 0.3                # a contact level's bouts last this long in all, at least (else: the nearest level's)
# Where a term starts near zero, it is divided by this instead (its units).
FLOORS = {"reprojection": 1.0, "height": 1e-4, "shape": 1e-4, "keypoint_shift": 0.02 ** 2, "camera": 0.05 ** 2,
          "foot_velocity": 0.05 ** 2, "foot_slide": 0.01 ** 2, "flat_floor": 0.01 ** 2, "pose_prior": 0.13 ** 2,
          "smoothness": 0.1 ** 2, "lumbopelvic": 0.05 ** 2, "foot_roll": 0.05 ** 2,
          "ballistic": 1.0 ** 2}
# The pose prior: what the 2D keypoints see least of, as each joint's axes (x forward, y left,
# z up at rest). Held near the fit to the 3D landmarks: a hip's flexion and adduction, the
# ankle's three. Held near neutral (0), since the fit takes them from the landmarks' depth,
# their least sure part: a thigh's twist (the fit's was further off than neutral on the
# 4-camera clip and on the synthetic trials: docs/validation.md) and the trunk's twist and
# side bend (the fit's 16-31 deg off per camera on the clip).
PRIOR_FIT = {"hip_r": [0, 1], "hip_l": [0, 1], "ankle_r": [0, 1, 2], "ankle_l": [0, 1, 2]}
PRIOR_NEUTRAL = {"hip_r": [2], "hip_l": [2], "lumbar": [0, 2]}
# A stage stops early when an iteration lowers its objective by less than this share.
TOLERANCE = 1e-6


REFINED_FORMAT = "drakecap.refined/2"


@dataclass
class Refined:
    """The refined body. log_scale (G,); root_rotation, root_position (T, 3) in W;
    rotations (T, J-1, 3); joints (T, J, 3) and points (T, P, 3) in W; the V cameras'
    R_CW (V, 3, 3), p_CW (V, 3) and K (V, 3, 3), in the order of the videos; contact
    probabilities (T, 4)."""

    times: np.ndarray
    log_scale: np.ndarray
    height: float
    root_rotation: np.ndarray
    root_position: np.ndarray
    rotations: np.ndarray
    joints: np.ndarray
    points: np.ndarray
    R_CW: np.ndarray
    p_CW: np.ndarray
    K: np.ndarray
    contact: np.ndarray

    def save(self, path, body: BodyModel):
        partial = Path(path).with_suffix(".part.npz")
        np.savez_compressed(partial, format=REFINED_FORMAT, joint_names=np.array(body.joint_names),
                            point_names=np.array(body.point_names), **self.__dict__)
        partial.replace(path)

    @classmethod
    def load(cls, path) -> "Refined":
        with read_npz(path, REFINED_FORMAT, "a drakecap refined.npz (drakecap refine writes one)") as data:
            return cls(**{f.name: (float(data[f.name]) if f.name == "height" else data[f.name])
                          for f in dataclasses.fields(cls)})


@dataclass
class RefineResult:
    """The stage's output: the refined body and the stage's report (refine_report.json)."""

    refined: Refined
    report: dict

    def save(self, out_dir, body: BodyModel, rate: float) -> None:
        """refined.npz, markers.trc and static.trc (at `rate`, frames/s), contacts.csv and the
        report into `out_dir`."""
        out_dir = Path(out_dir)
        self.refined.save(out_dir / REFINED_FILE, body)
        _write_markers(out_dir / MARKERS_FILE, body, self.refined)
        _write_static(out_dir / STATIC_FILE, body, self.refined, rate)
        _write_contacts(out_dir / CONTACTS_FILE, self.refined, fit.contact_bouts(self.refined.contact))
        write_json(out_dir / REFINE_REPORT, self.report)

    @classmethod
    def load(cls, out_dir) -> "RefineResult":
        out_dir = Path(out_dir)
        refined = Refined.load(out_dir / REFINED_FILE)
        try:
            report = json.loads((out_dir / REFINE_REPORT).read_text())
        except (OSError, ValueError):
            raise DrakecapError(f"{out_dir}: no readable {REFINE_REPORT} (drakecap refine writes one)") from None
        return cls(refined, report)


def run_refine(keypoints_path, camera_path, height: float, out_dir, activity: str = "other",
               config_path=None, refine: bool = True, progress: bool = True,
               threads: int | None = None, extrinsics: bool = True, offsets: list[str] | None = None,
               sync_auto: bool = False, refine_extrinsics: bool = False) -> RefineResult:
    """Writes OUT/refined.npz, markers.trc, static.trc, contacts.csv, refine_report.json and
    the settings it ran with; returns the result. `keypoints_path`, `camera_path`: one video's
    files, or lists of several videos' (one camera file each, with a calibration's extrinsics;
    on one clock by `offsets` or `sync_auto`, see drakecap.sync). `threads`: see
    drakecap.threads; `extrinsics`: take the floor and the vertical (and one camera's pose)
    from the camera files' extrinsics where they have them, else from the body;
    `refine_extrinsics`: let calibrated cameras move a little with the body (held otherwise)."""
    set_threads(threads)
    check_output_folder(out_dir)
    if not MIN_HEIGHT <= height <= MAX_HEIGHT:
        raise DrakecapError(f"height {height:g} m is outside {MIN_HEIGHT}-{MAX_HEIGHT} m (give it in metres)")
    keypoints_paths, camera_paths = _listed(keypoints_path), _listed(camera_path)
    if len(keypoints_paths) != len(camera_paths):
        raise DrakecapError(f"{len(keypoints_paths)} keypoints files but {len(camera_paths)} camera files: "
                            "give one camera file per video")
    if len(keypoints_paths) == 1 and (offsets is not None or sync_auto):
        raise DrakecapError("--offsets and --sync are for several keypoints files of one take")
    if offsets is not None:
        if sync_auto:
            raise DrakecapError("--offsets and --sync auto: give one or the other")
        offsets = parse_offsets(offsets, len(keypoints_paths))
    settings = load_config(config_path or activity).refine
    keypoints = [Keypoints.load(path) for path in keypoints_paths]
    cameras = [Camera.load(path) for path in camera_paths]
    for path, k, camera in zip(keypoints_paths, keypoints, cameras):
        if (camera.width, camera.height) != (k.width, k.height):
            raise DrakecapError(f"the keypoints are for {k.width}x{k.height} frames, the "
                                f"camera for {camera.width}x{camera.height}: not the same video ({path})")
        if len(cameras) > 1 and camera.R_CW is None:
            raise DrakecapError(f"{path}: its camera has no extrinsics (R_CW, p_CW); several videos need a "
                                "calibration of where each camera stands")
    start = time.perf_counter()
    # The sides put back first, in each video's own frames: the clock's estimate compares each
    # side's motion across the views.
    swaps = [fit.side_swaps(k.world, k.usable) if settings.unswap_sides else None for k in keypoints]
    keypoints = [k if s is None else dataclasses.replace(k, pixels=fit.unswap(k.pixels, s),
                                                         world=fit.unswap(k.world, s))
                 for k, s in zip(keypoints, swaps)]
    sync = synchronise(keypoints, offsets, sync_auto) if len(keypoints) > 1 else None
    if sync is not None:
        keypoints = sync.keypoints
    for path, k in zip(keypoints_paths, keypoints):
        if k.usable.sum() < MIN_USABLE_FRAMES:
            raise DrakecapError(f"{path}: only {int(k.usable.sum())} usable frames, "
                                f"at least {MIN_USABLE_FRAMES} are needed")
    body = BodyModel()
    views = [fit.observations(k, camera, settings.filter_hz) for k, camera in zip(keypoints, cameras)]
    report = {"activity": activity if config_path is None else str(config_path), "height_m": height,
              "frames": len(views[0].times), "usable_frames": int(np.all([k.usable for k in keypoints], 0).sum()),
              "stages": {},
              "sides_swapped_frames": {part: sum(int(s[:, g].sum()) for s in swaps if s is not None)
                                       for g, part in enumerate(("upper_body", "legs"))}}
    if len(views) > 1:
        state, seen_by = _initial_from_views(body, views, cameras, height, settings, extrinsics)
        report.update(seen_by)
        for entry, path in zip(report["views"], keypoints_paths):
            entry["keypoints"] = str(path)
        report["sync"] = {"offsets_s": sync.offsets_s, "how": sync.how, "correlation": sync.correlation}
    else:
        state = _initial_estimate(body, views[0], height, settings, cameras[0] if extrinsics else None)
    state["camera_free"] |= refine_extrinsics
    report["floor_from"] = state.pop("floor_from")
    report["initial"] = _figures(body, state, views)
    if refine:
        report["stages"]["shape_and_camera"] = _stage1(body, state, views, height, settings.stage1,
                                                       settings, progress)
        report["stages"]["pose"] = _stage2(body, state, views, settings, progress)
    # The floor goes where the heels stand, a calibrated one too (its vertical kept): a
    # calibration's z = 0 is where its target lay, and the keypoints' heels are not the model's
    # (the synthetic rigs' heel keypoints, on the mocap's heel markers, stood the body 4 cm
    # above the lab's floor, its feet clear of it for the dynamics).
    report["floor_moved_m"] = _stand_on_floor(body, state, views, settings)
    report["contact_levels_m"] = [round(float(level), 3) for level in state["levels"]]
    report["final"] = _figures(body, state, views)
    report["refined"] = refine
    report["wall_time_s"] = round(time.perf_counter() - start, 2)
    refined = _result(body, state, views)
    report["height_of_body_m"] = round(refined.height, 4)
    result = RefineResult(refined, report)
    with staged_output(out_dir) as staging:
        result.save(staging, body, views[0].rate)
        write_settings(staging / SETTINGS_FILE, "refine", settings)
    return result


def _listed(paths) -> list:
    return list(paths) if isinstance(paths, (list, tuple)) else [paths]


def _initial_estimate(body: BodyModel, obs: Observations, height: float, settings: RefineConfig,
                      camera: Camera | None = None) -> dict:
    """The first body seen by one camera: posed on BlazePose's 3D landmarks (in the camera's
    axes), placed by the 2D keypoints; the floor and the vertical from `camera`'s extrinsics
    where it has them (a lab calibration: world z up, the floor at z = 0), else from the body."""
    log_scale = fit.initial_shape(body, obs.world, obs.confidence, height)
    posed = fit.fit_to_world_landmarks(body, log_scale, obs.world, obs.confidence)
    calibrated = None if camera is None or camera.R_CW is None else (np.asarray(camera.R_CW, float),
                                                                     np.asarray(camera.p_CW, float))
    return _placed(body, [obs], log_scale, posed, np.eye(3)[None], np.zeros((1, 3)), calibrated, settings)


def _initial_from_views(body: BodyModel, views: list[Observations], cameras: list[Camera], height: float,
                        settings: RefineConfig, extrinsics: bool) -> tuple[dict, list]:
    """The first body seen by several calibrated cameras: posed on the triangulation of their
    keypoints (drakecap/triangulation.py) in the calibration's world, BlazePose's 3D landmarks
    (of the most confident view, turned into the world) only where no two views saw a landmark;
    a view that the triangulation found to be an outlier for a keypoint is left out of the
    refinement there. -> the state, and a report of each view."""
    R = np.stack([np.asarray(c.R_CW, float) for c in cameras])
    p = np.stack([np.asarray(c.p_CW, float) for c in cameras])
    uv = np.stack([v.uv for v in views])
    seen = np.stack([v.confidence for v in views]) / fit.KEYPOINT_WEIGHTS
    triangulation = triangulate(uv, seen, np.stack([v.K for v in views]), R, p)
    outlier = (seen > MIN_CONFIDENCE) & ~triangulation.used & (triangulation.views >= 2)[None]
    for v, obs in enumerate(views):
        obs.confidence[outlier[v]] = 0.0
    points = triangulation.points.copy()
    best = np.argmax(seen, axis=0)                                         # (T, K) the most confident view
    landmarks_W = np.einsum("vji,vtkj->vtki", R, np.stack([v.world for v in views]))  # C axes -> W axes
    frames = np.arange(len(points))
    for k in range(points.shape[1]):
        ok = np.isfinite(points[:, k, 0])
        if ok.sum() >= 2:
            for axis in range(3):
                points[:, k, axis] = np.interp(frames, frames[ok], points[ok, k, axis])
    hips = [LANDMARK_NAMES.index("left_hip"), LANDMARK_NAMES.index("right_hip")]
    centred = points - points[:, hips].mean(1, keepdims=True)
    missing = ~np.isfinite(centred[..., 0])
    guessed = np.take_along_axis(landmarks_W, best[None, ..., None], 0)[0]
    centred[missing] = guessed[missing]
    confidence = np.where(triangulation.views >= 2, 1.0, 0.0)
    log_scale = fit.initial_shape(body, centred, confidence, height)
    posed = fit.fit_to_world_landmarks(body, log_scale, centred, confidence)
    state = _placed(body, views, log_scale, posed, R, p, (np.eye(3), np.zeros(3)) if extrinsics else None,
                    settings)
    fewer = (triangulation.views[:, LIMBS] < 2).any(1)
    agreement = view_agreement(uv, seen, np.stack([v.K for v in views]), R, p)
    report = {"views": [{"camera": c.source, "outlier_keypoints": int(outlier[v].sum()),
                         "against_the_others": agreement[v]} for v, c in enumerate(cameras)],
              "frames_with_a_limb_in_fewer_than_two_views": _spans(fewer, views[0].times)}
    return state, report


def _spans(flags: np.ndarray, times: np.ndarray) -> list[list[float]]:
    """[[start, end], ...] s of the runs of frames where `flags` (T,) holds."""
    edges = np.flatnonzero(np.diff(np.concatenate([[0], flags.astype(int), [0]])))
    return [[round(float(times[a]), 3), round(float(times[b - 1]), 3)] for a, b in zip(edges[::2], edges[1::2])]


def _placed(body, views, log_scale, posed, R_CR, p_CR, calibrated, settings) -> dict:
    """The posed body (in a reference frame R's axes: the one camera's, or the calibration's
    world) placed by the keypoints of the views (cameras at R_CR, p_CR in R), and the world
    (z up, the floor at z = 0): `calibrated`'s (R_RW, p_RW: where the world is in R) where its
    z axis is the body's vertical, else the floor and vertical the body shows."""
    t_R = fit.translations_from_pixels(posed["points_C"], body.keypoint_index, views, R_CR, p_CR, settings.filter_hz)
    R_root = Rotation.from_rotvec(posed["root_rotation"])
    up_R = fit.standing_up(posed["points_C"], body.keypoint_index)
    foot_R = posed["points_C"][:, body.foot_index] + t_R[:, None]
    R_RW, p_RW, how = fit.floor_frame(foot_R, up_R, t_R, R_CR[0][2])
    known = calibrated is not None
    if known:
        tilt = float(np.degrees(np.arccos(np.clip(calibrated[0][:, 2] @ up_R, -1.0, 1.0))))
        if tilt <= MAX_CALIBRATION_TILT_DEG:
            R_RW, p_RW = calibrated
            how = (f"the calibration's extrinsics (world z up; {tilt:.0f} deg from the body's vertical; "
                   f"the floor's level from the heels)")
        else:
            known = False
            how += (f" (the calibration's world z axis is {tilt:.0f} deg from the body's vertical: "
                    f"not a floor's normal, not used)")
    root_rotation = (Rotation.from_matrix(R_RW.T) * R_root).as_rotvec()
    root_position = (t_R - p_RW) @ R_RW                      # R_RW^T (p_R - p_RW), row-wise
    state = {
        "log_scale": torch.tensor(log_scale),
        "root_rotation": torch.tensor(root_rotation),
        "root_position": torch.tensor(root_position),
        "rotations": torch.tensor(posed["rotations"]),
        "camera_rotvec": torch.zeros(len(views), 3, dtype=torch.float64),
        "keypoint_shift": torch.zeros(33, 3, dtype=torch.float64),
        "R_CW0": torch.tensor(R_CR @ R_RW),
        "p_CW": torch.tensor(R_CR @ p_RW + p_CR),
        "floor_from": how,
        "camera_known": known,
        "camera_free": not known,
    }
    _set_contacts(body, state, views, settings)
    return state


def _stand_on_floor(body, state, views, settings) -> float:
    """Moves the floor (z = 0) to where the feet stand: the median over the
    frames on the lowest contact level (all, where there is one level) of the
    lower heel above its rest height (not the toes: the
    template's rigid foot dips its toe tip below its rest height when the
    heel rises, and took the synthetic walks 2-3 cm into the floor). The first floor
    is the lowest 5 % of the initial estimate's feet, whose depth jumps from
    frame to frame; the refined feet stood 8 cm above it in the Sports2D demo.
    Body and camera move together, so the image is unchanged.
    -> how far the floor moved up (m)."""
    with torch.no_grad():
        _, points = _pose(body, state)
    above_rest = points[:, body.foot_index, 2].numpy() - state["rest_height"].numpy()
    lower = above_rest[:, HEELS].min(axis=1)
    # A box's level is no floor: the frames whose lower heel is nearer another level are left out.
    floor = fit.level_index(lower, state["levels"]) == 0
    lift = float(np.median(lower[floor] if floor.any() else lower))
    R_CW = fit.axis_angle_to_matrix(state["camera_rotvec"]) @ state["R_CW0"]
    state["root_position"] = state["root_position"] - torch.tensor([0.0, 0.0, lift], dtype=torch.float64)
    state["p_CW"] = state["p_CW"] + lift * R_CW[..., 2]
    _set_contacts(body, state, views, settings)
    return round(lift, 4)


def _set_contacts(body, state, views, settings):
    """Contact probabilities and bouts of the heels and toes, and the levels they stand on
    (`contact_level_gap_m`; one, the floor, where it is 0)."""
    with torch.no_grad():
        _, points = _pose(body, state)
        rest = body.rest(state["log_scale"])[1][0, body.foot_index, 2]
    foot = points[:, body.foot_index].numpy()
    state["rest_height"] = rest
    # A swinging foot moves in every view (but one it swings towards); a standing one in none.
    speed = np.mean([fit.foot_image_speed(obs) for obs in views], axis=0)
    rate, filter_hz = views[0].rate, settings.filter_hz
    levels = np.zeros(1)
    flying = np.ones(len(foot))
    if settings.contact_level_gap_m > 0:
        # A foot slows to a stop in the image at a flight's apex as on a box: where the pelvis
        # falls freely nothing stands. The levels come from the other bouts, found without a
        # height test, then each point's height is tested from the level below it.
        times = views[0].times
        for a, b in flight_phases(times, state["root_position"][:, 2].numpy()):
            flying[(times >= a) & (times <= b)] = 0.0
        loose = fit.contact_probabilities(foot, rest.numpy(), speed, rate, filter_hz, None) * flying[:, None]
        levels = fit.contact_levels(foot, rest.numpy(), fit.contact_bouts(loose), settings.contact_level_gap_m,
                                    round(MIN_LEVEL_S * rate))
    state["levels"] = levels
    state["contact"] = fit.contact_probabilities(foot, rest.numpy(), speed, rate, filter_hz, levels) * flying[:, None]
    state["bouts"] = fit.contact_bouts(state["contact"])


def _pose(body, state):
    return body(state["log_scale"], state["root_rotation"], state["root_position"], state["rotations"],
                state["keypoint_shift"])


def _minimise(problem: "_Problem", weights: dict, settings: RefineConfig, label: str, progress: bool):
    """Minimises sum(weight * term / its value at the start) over the problem's frames X
    (T, n) and globals g, each term the sum of squares of its residuals; -> X, g and a
    report of each term before and after."""
    def values(X, g):
        with torch.no_grad():
            return {k: float((r ** 2).sum()) for k, (r, _) in problem.terms(X, g).items()}

    first = values(problem.X, problem.g)
    normalised = {k: weights[k] / max(first[k], FLOORS[k]) for k in first}
    least_squares = LeastSquares(problem.terms, normalised, problem.X, problem.g, problem.linearize)
    with tqdm(total=settings.iterations, desc=label, unit="it", disable=not progress, leave=False) as bar:
        solution = solve(least_squares, settings.solver, settings.iterations, tolerance=TOLERANCE,
                         progress=lambda _: bar.update())
    last = values(solution.frames, solution.globals)
    total = lambda v: sum(normalised[k] * v[k] for k in v)  # noqa: E731
    report = {k: {"before": first[k], "after": last[k], "weight": weights[k]} for k in first}
    report["objective"] = {"before": total(first), "after": total(last)}
    report["solver"] = {"name": settings.solver, "iterations": solution.iterations,
                        "converged": solution.converged, "wall_time_s": round(solution.wall_time_s, 2)}
    return solution.frames, solution.globals, report


@dataclass
class _Problem:
    """A stage's problem as solvers/least_squares.py takes it: `terms(X, g)` -> {name:
    (residuals, span)}, `linearize(X, g)` -> {name: Linearized}; the starting frames X
    and globals g; and the layouts that unpack them."""

    terms: object
    linearize: object
    X: torch.Tensor
    g: torch.Tensor
    globals: "_Layout"
    frames: "_FrameLayout | None" = None


def _stage1(body, state, views, height, weights, settings, progress) -> dict:
    problem = _shape_problem(body, state, views, height)
    _, g, report = _minimise(problem, {"reprojection": weights.reprojection, "height": weights.height,
                                       "shape": weights.shape, "keypoint_shift": weights.keypoint_shift},
                             settings, "refine: shape and camera", progress)
    state.update(problem.globals.unpack(g))
    return report


def _shape_problem(body, state, views, height) -> _Problem:
    """Shape, keypoint shifts and cameras, the pose held: every unknown is global."""
    uv, confidence, K = _observed(views)
    camera_names = _camera_unknowns(state)
    layout = _Layout(state, ("log_scale", "keypoint_shift") + camera_names)
    g0 = layout.pack(state)

    def shape(v):
        scale = v["log_scale"]
        return (scale - scale.mean()) / len(scale) ** 0.5

    def keypoint_shift(v):
        # m, the mean square over the keypoints. Stage 1 holds the pose, so a shift that
        # is free also takes up the held pose's error (4-6 cm at the knees and hips of a
        # real video), which stage 2 then cannot see.
        return v["keypoint_shift"].reshape(-1) / len(v["keypoint_shift"]) ** 0.5

    def posed(v):
        return body(v["log_scale"], state["root_rotation"], state["root_position"], state["rotations"],
                    v["keypoint_shift"])[1][:, body.keypoint_index]

    def terms(_, g):
        v = {**state, **layout.unpack(g)}
        camera = (v["camera_rotvec"], state["R_CW0"], v["p_CW"], K)
        return {"reprojection": (fit.reprojection(posed(v), camera, uv, confidence), 0),
                "height": ((body.height(v["log_scale"]) - height)[None], 0),
                "shape": (shape(v), 0), "keypoint_shift": (keypoint_shift(v), 0)}

    columns = layout.columns()
    shape_columns = layout.columns_of(("log_scale", "keypoint_shift"))
    camera_columns = layout.columns_of(camera_names)
    # Both are linear: their Jacobians are constant.
    J_shape = jacobian(lambda x: shape({"log_scale": x}), g0[columns["log_scale"]])
    J_shift = jacobian(lambda x: keypoint_shift({"keypoint_shift": x.reshape(-1, 3)}), g0[columns["keypoint_shift"]])

    def linearize(_, g):
        v = {**state, **layout.unpack(g)}
        points, d_points = body.shape_jacobian(v["log_scale"], state["root_rotation"], state["root_position"],
                                               state["rotations"], v["keypoint_shift"], which=body.keypoint_index)
        points = points[:, body.keypoint_index]
        camera = (v["camera_rotvec"], state["R_CW0"], v["p_CW"], K)
        J_points, J_camera = fit.reprojection_jacobian(points, d_points, camera, confidence, state["camera_free"])
        return {"reprojection": Linearized(fit.reprojection(points, camera, uv, confidence).reshape(1, -1), 0, None,
                                           torch.cat([shape_columns, camera_columns]),
                                           torch.cat([J_points, J_camera], -1)
                                           .reshape(1, -1, len(g))),
                "height": Linearized((body.height(v["log_scale"]) - height).reshape(1, 1), 0, None,
                                     columns["log_scale"], jacobian(body.height, v["log_scale"]).reshape(1, 1, -1)),
                "shape": Linearized(shape(v)[None], 0, None, columns["log_scale"], J_shape[None]),
                "keypoint_shift": Linearized(keypoint_shift(v)[None], 0, None, columns["keypoint_shift"],
                                             J_shift.reshape(1, -1, len(columns["keypoint_shift"])))}

    return _Problem(terms, linearize, torch.zeros(0, 0, dtype=torch.float64), g0, layout)


def _stage2(body, state, views, settings: RefineConfig, progress) -> dict:
    _set_contacts(body, state, views, settings)
    problem = _pose_problem(body, state, views)
    X, g, report = _minimise(problem, settings.stage2.__dict__, settings, "refine: pose", progress)
    state.update(problem.globals.unpack(g))
    state["root_rotation"], state["root_position"], state["rotations"] = problem.frames.unpack(X)
    _set_contacts(body, state, views, settings)
    return report


def _pose_problem(body, state, views) -> _Problem:
    """Pose and root per frame; cameras, contact-bout centres and the floor's level global."""
    uv, confidence, K = _observed(views)
    obs = views[0]                              # the clock, which every view shares
    probability = torch.tensor(state["contact"])
    camera1 = (state["camera_rotvec"].clone(), state["p_CW"].clone())
    rotations1, prior = _prior_reference(body, state["rotations"])
    # Across each foot: fifth metatarsal and big toe (r, l), square to heel-toe (FOOT_POINTS).
    lateral, medial = ([body.point_names.index(n) for n in names]
                       for names in (("r_5meta", "L_5meta"), ("r_bigtoe", "L_bigtoe")))
    heel, toe = [body.foot_index[0], body.foot_index[2]], [body.foot_index[1], body.foot_index[3]]

    def across(points):
        return fit.foot_across(points[..., lateral, :], points[..., medial, :], points[..., heel, :],
                               points[..., toe, :])

    rest_rise = across(body.rest(state["log_scale"])[1][0])[:, 2]
    flat = torch.minimum(probability[:, [0, 2]], probability[:, [1, 3]])
    bout = fit.bout_index(state["bouts"], len(obs.times))
    with torch.no_grad():
        foot = _pose(body, state)[1][:, body.foot_index]
    # The bouts' centres and the levels start where they are best (their means).
    state["bout_centres"] = fit.bout_centres(foot, bout)
    level = torch.tensor(fit.level_index((foot[..., 2] - state["rest_height"]).numpy(), state["levels"]))
    on_level = torch.nn.functional.one_hot(level, len(state["levels"])).to(torch.float64)     # (T, 4, L)
    weight = probability[..., None] * on_level
    state["floor_level"] = ((weight * (foot[..., 2] - state["rest_height"])[..., None]).sum((0, 1))
                            / weight.sum((0, 1)).clamp(min=1e-9))
    flight = torch.tensor(fit.flight_weight(state["contact"]))
    com_weights = fit.centre_of_mass_weights(body.joint_names)
    frames = _FrameLayout(len(obs.times), body.n_joints - 1)
    camera_names = _camera_unknowns(state)
    layout = _Layout(state, camera_names + ("bout_centres", "floor_level"))

    def blocks(joints, points, rotations, v):
        foot = points[:, body.foot_index]
        camera = (v["camera_rotvec"], state["R_CW0"], v["p_CW"], K)
        return {
            "reprojection": (fit.reprojection(points[:, body.keypoint_index], camera, uv, confidence), 1),
            "camera": (torch.cat([(v["camera_rotvec"] - camera1[0]).reshape(-1),
                                  ((v["p_CW"] - camera1[1]) / 0.1).reshape(-1)]), 0),
            "foot_velocity": (fit.foot_velocity(foot, probability, obs.rate), 2),
            "foot_slide": (fit.foot_slide(foot, bout, v["bout_centres"]), 1),
            "flat_floor": (fit.flat_floor(foot, probability, state["rest_height"], v["floor_level"], level), 1),
            "ballistic": (fit.ballistic(torch.einsum("j,tjc->tc", com_weights, joints), flight, obs.rate), 3),
            "smoothness": (fit.smoothness(joints, obs.rate), 2),
            "lumbopelvic": (fit.lumbopelvic(body, rotations), 1),
            "foot_roll": (fit.foot_roll(across(points), rest_rise, flat), 1),
            "pose_prior": (fit.pose_prior(rotations, rotations1, prior), 1),
        }

    def terms(X, g):
        root_rotation, root_position, rotations = frames.unpack(X)
        joints, points = body(state["log_scale"], root_rotation, root_position, rotations, state["keypoint_shift"])
        return blocks(joints, points, rotations, {**state, **layout.unpack(g)})

    columns = layout.columns()
    camera_columns = layout.columns_of(camera_names)
    n = frames.width
    derived = body.keypoint_index + lateral + medial       # the points whose derivatives the terms need
    # lumbopelvic and pose_prior are linear in the rotations: rows of derivatives (of one
    # frame's term: both divide by the square root of the frame count), every frame alike.
    T = len(obs.times)
    rotation_rows = {name: jacobian(lambda x: term(frames.unpack(x[None])[2]).reshape(-1),
                                    torch.zeros(n, dtype=torch.float64)) / T ** 0.5
                     for name, term in (("lumbopelvic", lambda r: fit.lumbopelvic(body, r)),
                                        ("pose_prior", lambda r: fit.pose_prior(r, torch.zeros_like(r), prior)))}
    none = torch.zeros(0, dtype=torch.long)

    def linearize(X, g):
        """The blocks and their derivatives, from the skeleton's own Jacobian."""
        root_rotation, root_position, rotations = frames.unpack(X)
        v = {**state, **layout.unpack(g)}
        joints, points, d_joints, d_points = body.posed_with_jacobian(
            state["log_scale"], root_rotation, root_position, rotations, state["keypoint_shift"], which=derived)
        r = {k: value for k, (value, _) in blocks(joints, points, rotations, v).items()}
        d_foot = d_points[:, [derived.index(i) for i in body.foot_index]]           # (T, 4, 3, n)
        camera = (v["camera_rotvec"], state["R_CW0"], v["p_CW"], K)
        J_X, J_camera = fit.reprojection_jacobian(points[:, body.keypoint_index],
                                                  d_points[:, :len(body.keypoint_index)], camera, confidence,
                                                  state["camera_free"])
        free, V = len(camera_columns), len(views)              # free: 0 where the calibration holds the cameras
        out = {"reprojection": Linearized(r["reprojection"], 1, J_X[..., None, :], camera_columns, J_camera),
               "camera": Linearized(r["camera"], 0, None, camera_columns,
                                    torch.diag(torch.tensor([1.0] * 3 * V + [10.0] * 3 * V, dtype=X.dtype))
                                    [None, :, :free])}
        # Differences of neighbouring frames: -/+ the frames' derivatives.
        for name, scale, d_values in (
                ("foot_velocity", fit.foot_velocity_scale(probability, obs.rate)[..., None, None], d_foot),
                ("smoothness", fit.smoothness_scale(T, body.n_joints, obs.rate), d_joints)):
            J = torch.stack([-scale * d_values[:-1], scale * d_values[1:]], -2)
            out[name] = Linearized(r[name], 2, J, none, X.new_zeros(r[name].shape + (0,)))
        scale = fit.foot_slide_scale(bout)                                                # (T, 4)
        J_centres = X.new_zeros(T, 4, 3, len(columns["bout_centres"]))
        t, k = torch.nonzero(bout >= 0, as_tuple=True)
        for axis in range(3):
            J_centres[t, k, axis, 3 * bout[t, k] + axis] = -scale[t, k]
        out["foot_slide"] = Linearized(r["foot_slide"], 1, (scale[..., None, None] * d_foot)[..., None, :],
                                       columns["bout_centres"], J_centres)
        scale = fit.share(probability)
        out["flat_floor"] = Linearized(r["flat_floor"], 1, (scale[..., None] * d_foot[..., 2, :])[..., None, :],
                                       columns["floor_level"], -scale[..., None] * on_level)
        # Second differences of the centre of mass: frames t, t+1, t+2 at 1, -2, 1.
        d_centre = obs.rate ** 2 * torch.einsum("j,tjcn->tcn", com_weights, d_joints)
        scale = fit.ballistic_scale(flight)[:, None, None]
        out["ballistic"] = Linearized(r["ballistic"], 3, torch.stack(
            [scale * d_centre[:-2], -2 * scale * d_centre[1:-1], scale * d_centre[2:]], -2), none,
            X.new_zeros(T - 2, 3, 0))
        for name, rows in rotation_rows.items():
            out[name] = Linearized(r[name], 1, rows[:, None].expand(T, -1, 1, n), none,
                                   X.new_zeros(T, len(rows), 0))
        parts = [lateral, medial, heel, toe]
        roll = fit.foot_roll_jacobian(*(points[:, i] for i in parts),
                                      torch.stack([d_points[:, [derived.index(j) for j in i]] for i in parts], 2),
                                      rest_rise, flat)
        out["foot_roll"] = Linearized(r["foot_roll"], 1, roll[..., None, :], none, X.new_zeros(T, 2, 0))
        return out

    return _Problem(terms, linearize, frames.pack(state), layout.pack(state), layout, frames)


def _camera_unknowns(state) -> tuple[str, ...]:
    """The cameras' poses are solved for, unless a calibration holds them."""
    return ("camera_rotvec", "p_CW") if state["camera_free"] else ()


def _prior_reference(body, rotations: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """The pose prior's reference (T, J-1, 3) and mask (J-1, 3): PRIOR_FIT's rotations at
    the fit to the 3D landmarks (`rotations`), PRIOR_NEUTRAL's at 0."""
    mask = torch.zeros(body.n_joints - 1, 3, dtype=torch.float64)
    reference = rotations.clone()
    names = body.joint_names[1:]
    for joint, axes in PRIOR_FIT.items():
        mask[names.index(joint), axes] = 1.0
    for joint, axes in PRIOR_NEUTRAL.items():
        mask[names.index(joint), axes] = 1.0
        reference[:, names.index(joint), axes] = 0.0
    return reference, mask


class _Layout:
    """Named state tensors packed into one vector of unknowns, and back."""

    def __init__(self, state: dict, names):
        self.shapes = {n: state[n].shape for n in names}

    def pack(self, state: dict) -> torch.Tensor:
        return torch.cat([state[n].reshape(-1) for n in self.shapes])

    def columns(self) -> dict:
        """Each name's places in the vector."""
        places, start = {}, 0
        for name, shape in self.shapes.items():
            places[name] = torch.arange(start, start + shape.numel())
            start += shape.numel()
        return places

    def columns_of(self, names) -> torch.Tensor:
        """The places of `names`, one after the other (empty for none)."""
        columns = self.columns()
        return torch.cat([columns[n] for n in names]) if names else torch.zeros(0, dtype=torch.long)

    def unpack(self, g: torch.Tensor) -> dict:
        return {name: g[places].reshape(self.shapes[name]) for name, places in self.columns().items()}


class _FrameLayout:
    """A frame's unknowns, one row of X (T, 6 + 3 (J-1)): the pelvis's axis-angle and
    position in W, then each joint's axis-angle."""

    def __init__(self, frames: int, joints: int):
        self.frames, self.joints = frames, joints
        self.width = 6 + 3 * joints

    def pack(self, state: dict) -> torch.Tensor:
        return torch.cat([state["root_rotation"], state["root_position"],
                          state["rotations"].reshape(self.frames, -1)], 1)

    def unpack(self, X: torch.Tensor):
        return X[:, :3], X[:, 3:6], X[:, 6:].reshape(len(X), self.joints, 3)


def _observed(views: list[Observations]):
    """uv (V, T, K, 2), confidence (V, T, K), K (V, 3, 3) of the views, as tensors."""
    return tuple(torch.tensor(np.stack([getattr(obs, name) for obs in views])) for name in ("uv", "confidence", "K"))


def _figures(body, state, views) -> dict:
    """Reprojection error (px) of the current body, over the confident keypoints: of all views,
    and of each where there are several."""
    uv, confidence, K = _observed(views)
    with torch.no_grad():
        _, points = _pose(body, state)
        camera = (state["camera_rotvec"], state["R_CW0"], state["p_CW"], K)
        error = torch.linalg.norm(fit.project(points[:, body.keypoint_index], *camera) - uv, dim=-1)
    mask = confidence > 0.5

    def figures(values):
        values = values.numpy()
        return {"mean": round(float(values.mean()), 2), "median": round(float(np.median(values)), 2),
                "p95": round(float(np.percentile(values, 95)), 2)}

    result = {"reprojection_px": figures(error[mask])}
    if len(views) > 1:
        result["reprojection_px_by_view"] = [figures(error[v][mask[v]]) for v in range(len(views))]
    return result


def _result(body, state, views) -> Refined:
    with torch.no_grad():
        joints, points = _pose(body, state)
        R_CW = fit.axis_angle_to_matrix(state["camera_rotvec"]) @ state["R_CW0"]
        height = float(body.height(state["log_scale"]))
    obs = views[0]
    return Refined(obs.times, state["log_scale"].numpy(), height, state["root_rotation"].numpy(),
                   state["root_position"].numpy(), state["rotations"].numpy(), joints.numpy(),
                   points.numpy(), R_CW.numpy(), state["p_CW"].numpy(), np.stack([v.K for v in views]),
                   state["contact"])


def _uniform(times: np.ndarray, values: np.ndarray, rate: float):
    """Values resampled at a constant rate (phone clips have variable frame rates)."""
    grid = times[0] + np.arange(int(round((times[-1] - times[0]) * rate)) + 1) / rate
    flat = values.reshape(len(times), -1)
    resampled = np.stack([np.interp(grid, times, column) for column in flat.T], axis=1)
    return grid, resampled.reshape((len(grid),) + values.shape[1:])


def _write_markers(path, body, result: Refined):
    rate = round(1.0 / np.median(np.diff(result.times))) if len(result.times) > 1 else 30
    p_W = result.points[:, body.marker_index]
    grid, p_W = _uniform(result.times, p_W, rate)
    write_trc(path, MarkerData(grid - grid[0], body.marker_names, p_W @ R_GW.T, float(rate)))


def _write_static(path, body, result: Refined, rate: float):
    """The same markers on the refined body standing in its rest pose: the scaling trial."""
    with torch.no_grad():
        _, points = body.rest(torch.tensor(result.log_scale), STATIC_FRAMES)
    p_W = points[:, body.marker_index].numpy()
    rate = round(rate)
    write_trc(path, MarkerData(np.arange(STATIC_FRAMES) / rate, body.marker_names, p_W @ R_GW.T, float(rate)))


def _write_contacts(path, result: Refined, bouts):
    names = [n.replace("foot_index", "toe") for n in FOOT_POINTS]
    flags = np.zeros(result.contact.shape, int)
    for k, point_bouts in enumerate(bouts):
        for start, end in point_bouts:
            flags[start:end, k] = 1
    header = "time," + ",".join(f"{n}_probability" for n in names) + "," + ",".join(f"{n}_contact" for n in names)
    rows = [f"{t:.6f}," + ",".join(f"{p:.4f}" for p in probs) + "," + ",".join(str(f) for f in flag)
            for t, probs, flag in zip(result.times, result.contact, flags)]
    write_text(path, "\n".join([header, *rows]) + "\n")
