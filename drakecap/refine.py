"""The refinement stage: keypoints + camera + height -> a refined 3D body, virtual markers.

OpenCap Monocular's pose refinement, with our Torch skeleton (drakecap/body/model.py)
in place of SMPL:
- initial estimate: the skeleton fitted to BlazePose's metric world landmarks (shape
  from their median segment lengths, scaled to the known height), placed in the
  camera by the 2D keypoints (projection is linear in the translation once the
  orientation is known), the floor and gravity from the feet;
- stage 1, shape and camera extrinsics (pose held): reprojection, height, shape;
- stage 2, pose, root translation and camera (shape held): reprojection, camera
  deviation from stage 1, foot-contact velocity, foot slide, flat floor, smoothness,
  and two priors of ours: lumbopelvic rhythm, and feet level across their width while
  flat on the floor (BlazePose's heel, toe and ankle hardly show a foot's roll).
Each term is divided by its value at the start of its stage (or a floor, where that is
near zero); the whole sequence is solved at once with L-BFGS. The weights are the
activity's `refine:` settings (configs/).
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from scipy.spatial.transform import Rotation
from tqdm import tqdm

from drakecap.body import fit
from drakecap.body.fit import Observations
from drakecap.body.model import FOOT_POINTS, BodyModel
from drakecap.camera import Camera
from drakecap.config import RefineConfig, load_config
from drakecap.errors import DrakecapError
from drakecap.io.keypoints_file import Keypoints
from drakecap.io.opensim_files import R_GW, MarkerData, write_trc
from drakecap.io.outputs import staged_output, write_json

MIN_HEIGHT, MAX_HEIGHT = 0.5, 2.5
MIN_USABLE_FRAMES = 10
HEELS = [0, 2]                   # right_heel, left_heel in FOOT_POINTS
STATIC_FRAMES = 10
# Where a term starts near zero, it is divided by this instead (its units).
FLOORS = {"reprojection": 1.0, "height": 1e-4, "shape": 1e-4, "camera": 0.05 ** 2,
          "foot_velocity": 0.05 ** 2, "foot_slide": 0.01 ** 2, "flat_floor": 0.01 ** 2,
          "smoothness": 0.1 ** 2, "lumbopelvic": 0.05 ** 2, "foot_roll": 0.05 ** 2}


@dataclass
class Refined:
    """The refined body. log_scale (G,); root_rotation, root_position (T, 3) in W;
    rotations (T, J-1, 3); joints (T, J, 3) and points (T, P, 3) in W; the camera's
    R_CW (3, 3), p_CW (3,) and K (3, 3); contact probabilities (T, 4)."""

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
        np.savez_compressed(partial, format="drakecap.refined/1", joint_names=np.array(body.joint_names),
                            point_names=np.array(body.point_names), **self.__dict__)
        partial.replace(path)


def run_refine(keypoints_path, camera_path, height: float, out_dir, activity: str = "other",
               config_path=None, refine: bool = True, progress: bool = True) -> dict:
    """Writes OUT/refined.npz, markers.trc, static.trc, contacts.csv, refine_report.json;
    returns the report."""
    if not MIN_HEIGHT <= height <= MAX_HEIGHT:
        raise DrakecapError(f"height {height:g} m is outside {MIN_HEIGHT}-{MAX_HEIGHT} m (give it in metres)")
    settings = load_config(config_path or activity).refine
    keypoints = Keypoints.load(keypoints_path)
    camera = Camera.load(camera_path)
    if (camera.width, camera.height) != (keypoints.width, keypoints.height):
        raise DrakecapError(f"the keypoints are for {keypoints.width}x{keypoints.height} frames, the "
                            f"camera for {camera.width}x{camera.height}: not the same video")
    if keypoints.usable.sum() < MIN_USABLE_FRAMES:
        raise DrakecapError(f"{keypoints_path}: only {int(keypoints.usable.sum())} usable frames, "
                            f"at least {MIN_USABLE_FRAMES} are needed")

    start = time.perf_counter()
    body = BodyModel()
    obs = fit.observations(keypoints, camera, settings.filter_hz)
    state = _initial_estimate(body, obs, height, settings)
    report = {"activity": activity if config_path is None else str(config_path), "height_m": height,
              "frames": len(obs.times), "usable_frames": int(keypoints.usable.sum()),
              "floor_from": state.pop("floor_from"), "stages": {}}
    report["initial"] = _figures(body, state, obs)
    if refine:
        report["stages"]["shape_and_camera"] = _stage1(body, state, obs, height, settings.stage1,
                                                       settings.iterations, progress)
        report["stages"]["pose"] = _stage2(body, state, obs, settings, progress)
    report["floor_moved_m"] = _stand_on_floor(body, state, obs, settings.filter_hz)
    report["final"] = _figures(body, state, obs)
    report["refined"] = refine
    report["wall_time_s"] = round(time.perf_counter() - start, 2)
    result = _result(body, state, obs)
    report["height_of_body_m"] = round(result.height, 4)
    with staged_output(out_dir) as staging:
        result.save(staging / "refined.npz", body)
        _write_markers(staging / "markers.trc", body, result)
        _write_static(staging / "static.trc", body, result, obs.rate)
        _write_contacts(staging / "contacts.csv", result, state["bouts"])
        write_json(staging / "refine_report.json", report)
    return report


def _initial_estimate(body: BodyModel, obs: Observations, height: float, settings: RefineConfig) -> dict:
    log_scale = fit.initial_shape(body, obs.world, obs.confidence, height)
    posed = fit.fit_to_world_landmarks(body, log_scale, obs)
    t_C = fit.translations_from_pixels(posed["points_C"], body.keypoint_index, obs, settings.filter_hz)
    R_C = Rotation.from_rotvec(posed["root_rotation"])
    up_C = fit.standing_up(posed["points_C"], body.keypoint_index)
    foot_C = posed["points_C"][:, body.foot_index] + t_C[:, None]
    R_CW, p_CW, how = fit.floor_frame(foot_C, up_C, t_C)
    root_rotation = (Rotation.from_matrix(R_CW.T) * R_C).as_rotvec()
    root_position = (t_C - p_CW) @ R_CW                      # R_CW^T (p_C - p_CW), row-wise
    state = {
        "log_scale": torch.tensor(log_scale),
        "root_rotation": torch.tensor(root_rotation),
        "root_position": torch.tensor(root_position),
        "rotations": torch.tensor(posed["rotations"]),
        "camera_rotvec": torch.zeros(3, dtype=torch.float64),
        "keypoint_shift": torch.zeros(33, 3, dtype=torch.float64),
        "R_CW0": torch.tensor(R_CW),
        "p_CW": torch.tensor(p_CW),
        "floor_from": how,
    }
    _set_contacts(body, state, obs, settings.filter_hz)
    return state


def _stand_on_floor(body, state, obs, filter_hz) -> float:
    """Moves the floor (z = 0) to where the feet stand: the median over the
    frames of the lower heel above its rest height (not the toes: the
    template's rigid foot dips its toe tip below its rest height when the
    heel rises, and took the synthetic walks 2-3 cm into the floor). The first floor
    is the lowest 5 % of the initial estimate's feet, whose depth jumps from
    frame to frame; the refined feet stood 8 cm above it in the Sports2D demo.
    Body and camera move together, so the image is unchanged.
    -> how far the floor moved up (m)."""
    with torch.no_grad():
        _, points = _pose(body, state)
    above_rest = points[:, body.foot_index, 2].numpy() - state["rest_height"].numpy()
    lift = float(np.median(above_rest[:, HEELS].min(axis=1)))
    R_CW = fit.axis_angle_to_matrix(state["camera_rotvec"]) @ state["R_CW0"]
    state["root_position"] = state["root_position"] - torch.tensor([0.0, 0.0, lift], dtype=torch.float64)
    state["p_CW"] = state["p_CW"] + lift * R_CW[:, 2]
    _set_contacts(body, state, obs, filter_hz)
    return round(lift, 4)


def _set_contacts(body, state, obs, filter_hz):
    with torch.no_grad():
        _, points = _pose(body, state)
        rest = body.rest(state["log_scale"])[1][0, body.foot_index, 2]
    foot = points[:, body.foot_index].numpy()
    state["rest_height"] = rest
    state["contact"] = fit.contact_probabilities(foot, rest.numpy(), fit.foot_image_speed(obs),
                                                 obs.rate, filter_hz)
    state["bouts"] = fit.contact_bouts(state["contact"])


def _pose(body, state):
    return body(state["log_scale"], state["root_rotation"], state["root_position"], state["rotations"],
                state["keypoint_shift"])


def _minimise(parameters, terms, weights: dict, iterations: int, label: str, progress: bool) -> dict:
    """L-BFGS on sum(weight * term / its value at the start); -> each term before and after."""
    with torch.no_grad():
        first = {k: float(v) for k, v in terms().items()}
    scale = {k: max(first[k], FLOORS[k]) for k in first}
    optimizer = torch.optim.LBFGS(parameters, max_iter=iterations, history_size=50,
                                  line_search_fn="strong_wolfe", tolerance_grad=1e-10,
                                  tolerance_change=1e-12)
    bar = tqdm(total=int(iterations * 1.25), desc=label, unit="eval", disable=not progress, leave=False)

    def closure():
        optimizer.zero_grad()
        values = terms()
        loss = sum(weights[k] * values[k] / scale[k] for k in values if weights[k])
        loss.backward()
        bar.update()
        return loss

    optimizer.step(closure)
    bar.close()
    with torch.no_grad():
        last = {k: float(v) for k, v in terms().items()}
    total = lambda values: sum(weights[k] * values[k] / scale[k] for k in values)  # noqa: E731
    report = {k: {"before": first[k], "after": last[k], "weight": weights[k]} for k in first}
    report["objective"] = {"before": total(first), "after": total(last)}
    return report


def _stage1(body, state, obs, height, weights, iterations, progress) -> dict:
    uv, confidence, K = _observed(obs)
    names = ("log_scale", "keypoint_shift", "camera_rotvec", "p_CW")
    for name in names:
        state[name] = state[name].clone().requires_grad_(True)

    def terms():
        _, points = _pose(body, state)
        camera = (state["camera_rotvec"], state["R_CW0"], state["p_CW"], K)
        scale = state["log_scale"]
        # Shape: proportions near the template's, keypoints near the template's places on
        # their segments (m^2, the two on comparable scales: 0.1 of log-scale ~ 3 cm).
        shape = ((scale - scale.mean()) ** 2).mean() + (state["keypoint_shift"] ** 2).sum(-1).mean() / 0.3 ** 2
        return {"reprojection": fit.reprojection(points[:, body.keypoint_index], camera, uv, confidence),
                "height": (body.height(scale) - height) ** 2,
                "shape": shape}

    result = _minimise([state[n] for n in names], terms,
                       {"reprojection": weights.reprojection, "height": weights.height,
                        "shape": weights.shape}, iterations, "refine: shape and camera", progress)
    for name in names:
        state[name] = state[name].detach()
    return result


def _stage2(body, state, obs, settings: RefineConfig, progress) -> dict:
    uv, confidence, K = _observed(obs)
    weights = settings.stage2
    _set_contacts(body, state, obs, settings.filter_hz)
    probability = torch.tensor(state["contact"])
    camera1 = (state["camera_rotvec"].clone(), state["p_CW"].clone())
    names = ("root_rotation", "root_position", "rotations", "camera_rotvec", "p_CW")
    for name in names:
        state[name] = state[name].clone().requires_grad_(True)
    # Across each foot: fifth metatarsal and big toe (r, l), square to heel-toe (FOOT_POINTS).
    lateral, medial = ([body.point_names.index(n) for n in names]
                       for names in (("r_5meta", "L_5meta"), ("r_bigtoe", "L_bigtoe")))
    heel, toe = [body.foot_index[0], body.foot_index[2]], [body.foot_index[1], body.foot_index[3]]

    def across(points):
        return fit.foot_across(points[..., lateral, :], points[..., medial, :], points[..., heel, :],
                               points[..., toe, :])

    rest_rise = across(body.rest(state["log_scale"])[1][0])[:, 2]
    flat = torch.minimum(probability[:, [0, 2]], probability[:, [1, 3]])

    def terms():
        joints, points = _pose(body, state)
        foot = points[:, body.foot_index]
        camera = (state["camera_rotvec"], state["R_CW0"], state["p_CW"], K)
        return {
            "reprojection": fit.reprojection(points[:, body.keypoint_index], camera, uv, confidence),
            "camera": ((state["camera_rotvec"] - camera1[0]) ** 2).sum()
                      + ((state["p_CW"] - camera1[1]) ** 2).sum() / 0.1 ** 2,
            "foot_velocity": fit.foot_velocity(foot, probability, obs.rate),
            "foot_slide": fit.foot_slide(foot, state["bouts"]),
            "flat_floor": fit.flat_floor(foot, probability, state["rest_height"]),
            "smoothness": fit.smoothness(joints, obs.rate),
            "lumbopelvic": fit.lumbopelvic(body, state["rotations"]),
            "foot_roll": fit.foot_roll(across(points), rest_rise, flat),
        }

    result = _minimise([state[n] for n in names], terms, weights.__dict__, settings.iterations,
                       "refine: pose", progress)
    for name in names:
        state[name] = state[name].detach()
    _set_contacts(body, state, obs, settings.filter_hz)
    return result


def _observed(obs: Observations):
    return (torch.tensor(obs.uv), torch.tensor(obs.confidence), torch.tensor(obs.K))


def _figures(body, state, obs) -> dict:
    """Reprojection error (px) of the current body, over the confident keypoints."""
    uv, confidence, K = _observed(obs)
    with torch.no_grad():
        _, points = _pose(body, state)
        camera = (state["camera_rotvec"], state["R_CW0"], state["p_CW"], K)
        error = torch.linalg.norm(fit.project(points[:, body.keypoint_index], *camera) - uv, dim=-1)
    mask = confidence > 0.5
    values = error[mask].numpy()
    return {"reprojection_px": {"mean": round(float(values.mean()), 2),
                                "median": round(float(np.median(values)), 2),
                                "p95": round(float(np.percentile(values, 95)), 2)}}


def _result(body, state, obs) -> Refined:
    with torch.no_grad():
        joints, points = _pose(body, state)
        R_CW = fit.axis_angle_to_matrix(state["camera_rotvec"]) @ state["R_CW0"]
        height = float(body.height(state["log_scale"]))
    return Refined(obs.times, state["log_scale"].numpy(), height, state["root_rotation"].numpy(),
                   state["root_position"].numpy(), state["rotations"].numpy(), joints.numpy(),
                   points.numpy(), R_CW.numpy(), state["p_CW"].numpy(), obs.K, state["contact"])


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
    partial = Path(path).with_suffix(".part")
    partial.write_text("\n".join([header, *rows]) + "\n")
    partial.replace(path)
