"""Monocular refinement on what a phone would see of a real mocap trial, against the mocap truth,
over a family of viewing and error conditions.

    python benchmarks/synthetic_monocular.py [--trial FOLDER] [--name walking1 squats1 STS1]
                                             [--conditions default "left 45" ...] [--no-video]
                                             [--rig "two 45" | "front side" | three]

From the lab-validation markers (joint centres and feet from the mocap markers) it makes
the keypoints a phone would give, under each condition of CONDITIONS: projected into a
virtual camera at an azimuth from the subject's facing (0 frontal, +-30, +-45, +-60, +-90
sagittal; positive: their right side towards the camera), 2.5-5 m away, 0.8-1.6 m high,
iPhone-like intrinsics (26 mm equivalent), 1080x1920 portrait at 60 fps; 1-5 px of pixel
noise, twice that and a lower confidence on the far side, whose limbs are also hidden in
10 % of the frames (confidence 0.2, 15 px off); 0-5 % confident outliers of 30-60 px;
constant per-landmark offsets of 1-3 cm at the hips, knees, heels and toes in 2D and 3D
(a network's keypoint is not the model's joint); and an initial 3D estimate with the errors
a monocular network makes (per-frame jitter of 2 cm, depth jitter of 3 cm, depth scaled by
0.7-1.0, hip-centred: no global translation). Each condition and trial has its own fixed
seed. It runs `refine` (and `--no-refine`: the CV+IK baseline) and `ik --static-on-floor`,
as `process` does, and scores against `ik` of the mocap markers themselves (same model, same
scaling route): pelvis translation MAE, its vertical part, drift (the change of the pelvis
error from the first frame to the last), 3D marker MAE, and the MAE of 18 rotational
degrees of freedom (pelvis 3, hips 6, knees 2, ankles 2, subtalar 2, lumbar 3). The
monocular world's heading and origin on the floor are arbitrary: the virtual markers are
first mapped onto the mocap markers of the same names by the best rotation about the
vertical and horizontal shift (all frames), never a vertical one: the floor's height is
the pipeline's to get right. Then it prints the table (condition x trial) and the means.
Paper's figures: 4.8 deg and 3.4 cm refined, 9.3 deg and 11.0 cm for CV+IK.

With --rig, several calibrated phones (RIGS: their azimuths) see each trial at once, each under the
condition's other settings with noise of its own, and are refined together against the one phone of
the same condition; the legs' keypoints in 3D (hips, knees, ankles, after a rigid alignment) are
printed beside the angles, since that is what more views see better.

It also runs on the real 4-camera clip: the monocular result on cam01 against a
triangulation of BlazePose's keypoints in cam02-04 (with the clip's Qualisys calibration):
limb keypoint distances, and the legs' orientations that distances hardly see (the knee's
flexion plane, the foot's heading).
"""

from __future__ import annotations

import argparse
import tempfile
import time
import zlib
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from common import DEFAULT_DATA
from drakecap.body.fit import side_swaps, unswap
from drakecap.body.model import BodyModel
from drakecap.camera import Camera
from drakecap.io.keypoints_file import LANDMARK_NAMES, Keypoints
from drakecap.io.opensim_files import R_GW, MarkerData, read_trc, write_trc
from drakecap.kinematics import run_ik
from drakecap.refine import run_refine

DOFS = ["pelvis_tilt", "pelvis_list", "pelvis_rotation", "hip_flexion_r", "hip_adduction_r",
        "hip_rotation_r", "hip_flexion_l", "hip_adduction_l", "hip_rotation_l", "knee_angle_r",
        "knee_angle_l", "ankle_angle_r", "ankle_angle_l", "subtalar_angle_r", "subtalar_angle_l",
        "lumbar_extension", "lumbar_bending", "lumbar_rotation"]
RATE = 60.0
WIDTH, HEIGHT = 1080, 1920
FOCAL = 26.0 / (0.8 * np.hypot(36, 24)) * HEIGHT
ACTIVITY = {"walking": "walking", "squats": "squats", "sts": "sts", "dj": "jump"}


def keypoints_from_markers(markers: MarkerData) -> np.ndarray:
    """(T, 33, 3) BlazePose-like keypoints in W from the mocap markers."""
    p = {name: markers.p_GM[:, i] @ R_GW for i, name in enumerate(markers.names)}  # G -> W rows
    mean = lambda *names: np.mean([p[n] for n in names], axis=0)  # noqa: E731
    points = {}
    # The trials have lateral knee and ankle markers only: the joint centres lie half a knee
    # (ankle) width medially, along the pelvis's left-right axis.
    medial = p["L.ASIS"] - p["r.ASIS"]
    medial /= np.linalg.norm(medial, axis=1, keepdims=True)
    for side, s, S, sign in (("right", "r", "R", 1.0), ("left", "L", "L", -1.0)):
        hip = p[f"{S}_HJC"]
        knee = p[f"{s}_knee"] + sign * 0.05 * medial
        ankle = p[f"{s}_ankle"] + sign * 0.035 * medial
        elbow = mean(f"{S}_elbow_lat", f"{S}_elbow_med")
        wrist = mean(f"{S}_wrist_radius", f"{S}_wrist_ulna")
        hand = wrist + 0.08 * (wrist - elbow) / np.linalg.norm(wrist - elbow, axis=1, keepdims=True)
        heel, toe = p[f"{s}_calc"], p[f"{s}_toe"]
        points.update({f"{side}_hip": hip, f"{side}_knee": knee, f"{side}_ankle": ankle,
                       f"{side}_heel": heel, f"{side}_foot_index": toe + 0.3 * (toe - heel),
                       f"{side}_shoulder": p[f"{S}_Shoulder"], f"{side}_elbow": elbow,
                       f"{side}_wrist": wrist, f"{side}_index": hand, f"{side}_pinky": hand,
                       f"{side}_thumb": hand})
    up = np.array([0.0, 0.0, 1.0])
    across = points["left_shoulder"] - points["right_shoulder"]
    forward = np.cross(across, up)
    forward /= np.linalg.norm(forward, axis=1, keepdims=True)
    left = np.cross(up, forward)
    head = p["C7"] + 0.17 * up + 0.09 * forward
    face = {"nose": (0.1, 0.0, 0.0), "left_eye_inner": (0.08, 0.015, 0.03), "left_eye": (0.075, 0.03, 0.03),
            "left_eye_outer": (0.07, 0.045, 0.03), "right_eye_inner": (0.08, -0.015, 0.03),
            "right_eye": (0.075, -0.03, 0.03), "right_eye_outer": (0.07, -0.045, 0.03),
            "left_ear": (0.0, 0.075, 0.01), "right_ear": (0.0, -0.075, 0.01),
            "mouth_left": (0.085, 0.025, -0.04), "mouth_right": (0.085, -0.025, -0.04)}
    for name, (f, l, u) in face.items():
        points[name] = head + f * forward + l * left + u * up
    return np.stack([points[n] for n in LANDMARK_NAMES], axis=1)


def resample(markers: MarkerData, rate: float) -> MarkerData:
    """The markers at `rate`, their gaps (the mocap's, which a phone would not have) bridged."""
    grid = np.arange(markers.time[0], markers.time[-1], 1 / rate)
    flat = markers.p_GM.reshape(len(markers.time), -1)
    values = np.stack([np.interp(grid, markers.time[np.isfinite(c)], c[np.isfinite(c)]) if np.isfinite(c).any()
                       else np.full(len(grid), np.nan) for c in flat.T], 1).reshape(len(grid), -1, 3)
    return MarkerData(grid - grid[0], markers.names, values, rate)


@dataclass(frozen=True)
class Condition:
    """How the virtual phone sees the trial, and how wrong its network is.

    azimuth_deg: the camera's direction from the subject's facing, positive towards their right
    (their right side faces the camera; 90 is sagittal, 0 frontal); distance_m, height_m: the
    camera's; noise_px: pixel noise, doubled on the far side, whose confidence is also lower;
    outliers: the share of keypoints thrown 30-60 px, confidently; offset_m: per-landmark
    constant offsets (hips, knees, heels, toes) of up to this size in the body's heading frame, in
    2D and 3D (the network's keypoint is not the model's); depth_scale: the 3D landmarks' depth."""

    azimuth_deg: float = 45.0
    distance_m: float = 3.5
    height_m: float = 1.2
    noise_px: float = 2.0
    outliers: float = 0.0
    offset_m: float = 0.0
    depth_scale: float = 0.85


CONDITIONS = {
    "default": Condition(),
    "left 45": Condition(azimuth_deg=-45),
    "frontal": Condition(azimuth_deg=0),
    "right 30": Condition(azimuth_deg=30),
    "left 30": Condition(azimuth_deg=-30),
    "right 60": Condition(azimuth_deg=60),
    "left 60": Condition(azimuth_deg=-60),
    "right 90": Condition(azimuth_deg=90),
    "left 90": Condition(azimuth_deg=-90),
    "far high": Condition(distance_m=5.0, height_m=1.6),
    "near low": Condition(distance_m=2.5, height_m=0.8),
    "noise 5 px": Condition(noise_px=5.0),
    "noise 1 px": Condition(noise_px=1.0),
    "outliers 5%": Condition(outliers=0.05),
    "offsets 3 cm": Condition(offset_m=0.03),
    "depth 0.7": Condition(depth_scale=0.7),
    "depth 1.0": Condition(depth_scale=1.0),
    "all at once": Condition(azimuth_deg=-60, distance_m=4.5, height_m=0.9, noise_px=3.0, outliers=0.03,
                             offset_m=0.02, depth_scale=0.75),
}
OFFSET_LANDMARKS = [f"{side}_{part}" for side in ("left", "right") for part in ("hip", "knee", "heel", "foot_index")]


def phone(points_W: np.ndarray, condition: Condition, rng) -> tuple[Keypoints, Camera]:
    """What the virtual phone sees: keypoints and the camera they were made with (its pose in
    the lab's world too, as a calibration would give it)."""
    T = len(points_W)
    hips = points_W[:, [23, 24]]
    pelvis = hips.mean(1)
    centre = pelvis.mean(0)
    up = np.array([0.0, 0.0, 1.0])
    across = hips[:, 0] - hips[:, 1]                             # right hip -> left hip, per frame
    forward = np.cross(across, up)
    forward /= np.linalg.norm(forward, axis=1, keepdims=True)
    mean_forward = forward.mean(0)
    facing = np.arctan2(mean_forward[1], mean_forward[0])
    azimuth = facing - np.radians(condition.azimuth_deg)        # towards the subject's right
    if condition.offset_m > 0:
        # Constant in the body's heading frame (forward, left, up), per landmark, in 2D and 3D.
        left = np.cross(up, forward)
        points_W = points_W.copy()
        for name in OFFSET_LANDMARKS:
            direction = rng.normal(size=3)
            size = rng.uniform(condition.offset_m / 3, condition.offset_m)
            f, l, u = size * direction / np.linalg.norm(direction)
            points_W[:, LANDMARK_NAMES.index(name)] += f * forward + l * left + u * up
    eye = centre + condition.distance_m * np.array([np.cos(azimuth), np.sin(azimuth), 0.0])
    eye[2] = condition.height_m
    z = centre - eye
    z /= np.linalg.norm(z)
    x = np.cross(z, up)
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    R_CW = np.stack([x, y, z])                                 # rows: camera axes in W
    K = np.array([[FOCAL, 0, WIDTH / 2], [0, FOCAL, HEIGHT / 2], [0, 0, 1.0]])
    p_C = (points_W - eye) @ R_CW.T
    uv = p_C[..., :2] / p_C[..., 2:] * FOCAL + [WIDTH / 2, HEIGHT / 2]
    far = "left_" if condition.azimuth_deg > 0 else "right_" if condition.azimuth_deg < 0 else None
    far_side = [i for i, n in enumerate(LANDMARK_NAMES) if far and n.startswith(far)]
    noise = np.full(33, condition.noise_px)
    noise[far_side] *= 2.0
    uv += rng.normal(0, 1, uv.shape) * noise[:, None]
    visibility = np.full((T, 33), 0.95)
    visibility[:, far_side] = 0.7
    hidden = rng.random(T) < 0.1
    limbs = [i for i in far_side if any(k in LANDMARK_NAMES[i] for k in
                                        ("elbow", "wrist", "knee", "ankle", "heel", "foot"))]
    for k in np.nonzero(hidden)[0]:
        visibility[k, limbs] = 0.2
        uv[k, limbs] += rng.normal(0, 15.0, (len(limbs), 2))
    thrown = rng.random((T, 33)) < condition.outliers
    angle = rng.uniform(0, 2 * np.pi, thrown.sum())
    uv[thrown] += rng.uniform(30, 60, thrown.sum())[:, None] * np.column_stack([np.cos(angle), np.sin(angle)])
    # The network's 3D: camera-aligned, hip-centred, jittered, depth squashed.
    world = p_C - p_C[:, [23, 24]].mean(1, keepdims=True)
    world += rng.normal(0, 0.02, world.shape)
    world[..., 2] = condition.depth_scale * world[..., 2] + rng.normal(0, 0.03, (T, 1))
    pixels = np.concatenate([uv, np.zeros((T, 33, 1)), visibility[..., None], np.ones((T, 33, 1))], 2)
    box = np.column_stack([uv[..., 0].min(1), uv[..., 1].min(1), uv[..., 0].max(1), uv[..., 1].max(1)])
    keypoints = Keypoints(np.arange(T) / RATE, np.arange(T), pixels, world, box, np.ones(T),
                          np.ones(T, bool), np.zeros(T, np.int8),
                          {"width": WIDTH, "height": HEIGHT, "fps": RATE})
    return keypoints, Camera(WIDTH, HEIGHT, K, np.zeros(5), "virtual phone", R_CW, -R_CW @ eye)


def align(ours: np.ndarray, truth: np.ndarray):
    """(R, t) minimising |R ours + t - truth| over the rows (W, z up), R about the vertical and t
    horizontal: the heading and the origin on the floor are the monocular world's own, its
    floor's height is not."""
    a, b = ours[:, :2] - ours[:, :2].mean(0), truth[:, :2] - truth[:, :2].mean(0)
    u, _, vt = np.linalg.svd(a.T @ b)
    R2 = (u @ vt).T
    if np.linalg.det(R2) < 0:
        u[:, -1] *= -1
        R2 = (u @ vt).T
    R = np.eye(3)
    R[:2, :2] = R2
    t = truth.mean(0) - ours.mean(0) @ R.T
    t[2] = 0.0
    return R, t


@dataclass
class MonocularRun:
    """What `monocular_ik` made of one phone's view: the video's IK (its folder: out/ik), the
    refinement's report and time, the frames, and the aligned virtual markers' error (m)."""

    ik: object
    report: dict
    refine_s: float
    frames: int
    marker_error_m: float
    legs_error_m: float


def monocular_ik(folder: Path, trial: str, refine: bool, height: float, out: Path, condition: Condition,
                 rng, azimuths: tuple[float, ...] | None = None) -> MonocularRun:
    """The phone's keypoints of a lab trial under `condition`, then `refine` (or `--no-refine`)
    and `ik --static-on-floor` as `process` runs them, into out/; the virtual markers are first
    put on the lab's heading and origin on the floor (`align`), never its floor's height.
    `azimuths`: several calibrated phones at these azimuths (deg, as Condition's), each under
    the rest of `condition` with noise of its own, refined together (their extrinsics given,
    as a calibration would); the one phone gives its intrinsics only."""
    markers = resample(read_trc(folder / "MarkerData" / f"{trial}.trc"), RATE)
    points = keypoints_from_markers(markers)
    if azimuths is None:
        keypoints, camera = phone(points, condition, rng)
        keypoints.save(out / "keypoints.npz")
        replace(camera, R_CW=None, p_CW=None).save(out / "camera.yaml")
        keypoints_paths, camera_paths = out / "keypoints.npz", out / "camera.yaml"
    else:
        keypoints_paths, camera_paths = [], []
        for k, azimuth in enumerate(azimuths):
            keypoints, camera = phone(points, replace(condition, azimuth_deg=azimuth), rng)
            keypoints_paths.append(out / f"keypoints_{k}.npz")
            camera_paths.append(out / f"camera_{k}.yaml")
            keypoints.save(keypoints_paths[-1])
            camera.save(camera_paths[-1])
    activity = next((v for k, v in ACTIVITY.items() if trial.lower().startswith(k)), "other")
    start = time.perf_counter()
    report = run_refine(keypoints_paths, camera_paths, height, out / "refine",
                        activity=activity, refine=refine, progress=False).report
    refine_s = time.perf_counter() - start
    # The monocular world's heading and origin are its own: align the virtual markers with the
    # mocap markers of the same names before IK, so that the pelvis angles (whose Euler order
    # starts from the ground's axes) compare.
    virtual = read_trc(out / "refine" / "markers.trc")
    n = min(len(virtual.time), len(markers.time))
    names = [m for m in virtual.names if m in markers.names]
    p_ours = virtual.p_GM[:n, [virtual.names.index(m) for m in names]] @ R_GW    # G -> W rows
    p_truth = markers.p_GM[:n, [markers.names.index(m) for m in names]] @ R_GW
    R, t = align(p_ours.reshape(-1, 3), p_truth.reshape(-1, 3))
    marker_error = np.linalg.norm(p_ours @ R.T + t - p_truth, axis=2).mean()
    aligned = (virtual.p_GM @ R_GW) @ R.T + t
    write_trc(out / "aligned.trc", MarkerData(virtual.time, virtual.names, aligned @ R_GW.T, virtual.rate))
    ik = run_ik(markers_path=out / "aligned.trc", static_path=out / "refine" / "static.trc",
                mass=60.0, height=height, out_dir=out / "ik", static_on_floor=True, quiet=True)
    return MonocularRun(ik, report, refine_s, len(keypoints.times), float(marker_error),
                        _legs_error(out / "refine" / "refined.npz", points))


def _legs_error(refined_path: Path, points: np.ndarray) -> float:
    """m: the refined body's hip, knee and ankle keypoints against the generator's (noise and
    offsets aside), after the best turn about the vertical and shift (the vertical one too:
    the floor goes where the heels stand, and the generator's heels are the mocap's heel
    markers, 4 cm up): what the cameras see of the legs in 3D, before IK's segment frames."""
    legs = [LANDMARK_NAMES.index(f"{side}_{part}") for side in ("left", "right") for part in ("hip", "knee", "ankle")]
    ours = np.load(refined_path)["points"][:, BodyModel().keypoint_index][:, legs]
    n = min(len(ours), len(points))
    a, b = ours[:n].reshape(-1, 3), points[:n, legs].reshape(-1, 3)
    R, t = align(a, b)
    moved = a @ R.T + t
    return float(np.linalg.norm(moved + (b - moved).mean(0) - b, axis=1).mean())


def evaluate(folder: Path, trial: str, refine: bool, reference: dict, out: Path, condition: Condition,
             rng, azimuths: tuple[float, ...] | None = None) -> dict:
    run = monocular_ik(folder, trial, refine, reference["height"], out, condition, rng, azimuths)
    ours, report, refine_s, marker_error = run.ik.solution, run.report, run.refine_s, run.marker_error_m
    n = len(ours.time)
    truth = reference["ik"].solution
    n = min(n, len(truth.time))
    col = lambda s, name: s.coordinates[:n, s.coordinate_names.index(name)]  # noqa: E731
    pelvis_ours = np.stack([col(ours, f"pelvis_t{a}") for a in "xyz"], 1)
    pelvis_truth = np.stack([col(truth, f"pelvis_t{a}") for a in "xyz"], 1)
    offset = pelvis_ours - pelvis_truth
    error = np.linalg.norm(offset, axis=1)
    drift = np.linalg.norm(offset[-1] - offset[0])          # how far the error wandered
    dof = {}
    for name in DOFS:
        difference = col(ours, name) - col(truth, name)
        dof[name] = np.degrees(np.abs(np.angle(np.exp(1j * difference))).mean())
    # OpenSim's pelvis_ty is the vertical.
    return {"pelvis_cm": 100 * error.mean(), "vertical_cm": 100 * np.abs(offset[:, 1]).mean(),
            "drift_cm": 100 * drift, "marker_cm": 100 * marker_error, "legs_cm": 100 * run.legs_error_m,
            "dof_deg": float(np.mean(list(dof.values()))), "dofs": dof, "refine_s": refine_s,
            "frames": run.frames, "reprojection_px": report["final"]["reprojection_px"]["mean"]}


def reference_ik(folder: Path, trial: str, out: Path) -> dict:
    """IK of the mocap markers (out/mocap_ik) and the stature the video routes are given, which
    the mocap's scaled model takes too: the %BW*ht outcomes divide by it."""
    markers = resample(read_trc(folder / "MarkerData" / f"{trial}.trc"), RATE)
    write_trc(out / "mocap.trc", markers)
    static = read_trc(folder / "MarkerData" / "static1.trc")
    c7 = static.p_GM[:, static.names.index("C7"), 1].mean()
    # Stature from the C7 marker's height (C7 at 0.845 of stature, Drillis & Contini).
    height = float(c7 / 0.845)
    result = run_ik(markers_path=out / "mocap.trc", static_path=folder / "MarkerData" / "static1.trc",
                    mass=60.0, height=height, out_dir=out / "mocap_ik", quiet=True)
    return {"height": height, "ik": result}


# Several calibrated phones (azimuths, deg, as Condition's): each under a condition's other
# settings (distance, height, noise, outliers, offsets, depth), with noise of its own.
RIGS = {"two 45": (45.0, -45.0), "front side": (0.0, 90.0), "three": (-45.0, 0.0, 45.0)}
# A rig's conditions: the family less the ones that only turn the one phone (a rig sets its azimuths).
RIG_CONDITIONS = [c for c, v in CONDITIONS.items() if c == "default" or v.azimuth_deg == Condition().azimuth_deg]


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--trial", type=Path, default=DEFAULT_DATA / "mocap" / "labvalidation_subject4",
                        help="a folder in the lab-validation layout (MarkerData/NAME.trc, static1.trc)")
    parser.add_argument("--name", nargs="+", default=["walking1", "squats1", "STS1"])
    parser.add_argument("--conditions", nargs="+", choices=list(CONDITIONS), metavar="CONDITION",
                        help=f"default: all ({', '.join(CONDITIONS)}); with --rig, those that do not turn the "
                             f"phone ({', '.join(RIG_CONDITIONS)})")
    parser.add_argument("--rig", choices=list(RIGS), help="several calibrated phones ("
                        + "; ".join(f"{k}: {', '.join(f'{a:g}' for a in v)} deg" for k, v in RIGS.items())
                        + "), against the one phone of the same condition")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--video", type=Path, default=DEFAULT_DATA / "video" / "pose2sim_single_person",
                        help="the 4-camera clip (videos/cam01-04.mp4, calibration/Calib.qca.txt)")
    parser.add_argument("--no-video", action="store_true", help="skip the 4-camera clip")
    args = parser.parse_args()
    conditions = args.conditions or (RIG_CONDITIONS if args.rig else list(CONDITIONS))
    if (args.video / "videos").is_dir() and not args.no_video and not args.rig:
        multicamera(args.video)
    if not (args.trial / "MarkerData").is_dir():
        print(f"no lab-validation data at {args.trial}: nothing to benchmark")
        return
    # (label, refine, azimuths): the first is scored against the second.
    methods = ([(args.rig, True, RIGS[args.rig]), ("one view", True, None)] if args.rig
               else [("refined", True, None), ("CV+IK", False, None)])
    results = {}                                    # (condition, trial, label) -> figures
    for trial in args.name:
        with tempfile.TemporaryDirectory() as tmp:
            tmp = Path(tmp)
            reference = reference_ik(args.trial, trial, tmp)
            for condition in conditions:
                for label, refine, azimuths in methods:
                    out = tmp / f"{condition}-{label}".replace(" ", "_")
                    out.mkdir()
                    # Each condition and trial its own fixed seed, whichever others run: the same
                    # noise for both methods, and for a trial run alone.
                    seed = [args.seed, zlib.crc32(trial.encode()), zlib.crc32(condition.encode())]
                    r = evaluate(args.trial, trial, refine, reference, out, CONDITIONS[condition],
                                 np.random.default_rng(seed), azimuths)
                    results[condition, trial, label] = r
                    per_10s = r["refine_s"] * 10 * RATE / r["frames"]
                    worst = sorted(r["dofs"].items(), key=lambda kv: -kv[1])[:3]
                    print(f"{trial:9s} {condition:12s} {label:9s}: {r['dof_deg']:4.1f} deg, pelvis "
                          f"{r['pelvis_cm']:4.1f} cm (vertical {r['vertical_cm']:.1f}), drift {r['drift_cm']:.1f} cm, "
                          f"legs' keypoints {r['legs_cm']:.1f} cm, "
                          f"reprojection {r['reprojection_px']:.1f} px, {per_10s:.1f} s per 10 s; largest "
                          + ", ".join(f"{k} {v:.0f}" for k, v in worst), flush=True)
    table(results, conditions, args.name, [m[0] for m in methods])


def table(results: dict, conditions: list[str], trials: list[str], labels: list[str]) -> None:
    """Condition x trial: the first method's / the second's rotational MAE (deg) and pelvis MAE
    (cm, vertical); the means over all, and the figures the refinement is held to."""
    first, second = labels
    print()
    print(f"{'condition':14s}" + "".join(f"{t:>30s}" for t in trials) + f"{'mean':>30s}")
    print(f"{'':14s}" + f"{f'deg: {first} / {second}, pelvis cm (vertical)':>30s}".rjust(30 * (len(trials) + 1)))
    for condition in conditions:
        cells = []
        for trial in [*trials, None]:
            rows = [(results[condition, t, first], results[condition, t, second])
                    for t in ([trial] if trial else trials)]
            mean = lambda which, key: np.mean([r[which][key] for r in rows])  # noqa: E731
            cells.append(f"{mean(0, 'dof_deg'):4.1f}/{mean(1, 'dof_deg'):4.1f} "
                         f"{mean(0, 'pelvis_cm'):4.1f}({mean(0, 'vertical_cm'):3.1f})/"
                         f"{mean(1, 'pelvis_cm'):4.1f}({mean(1, 'vertical_cm'):3.1f})")
        print(f"{condition:14s}" + "".join(f"{c:>30s}" for c in cells))
    every = lambda label, key: [results[c, t, label][key] for c in conditions for t in trials]  # noqa: E731
    deg, deg0 = np.mean(every(first, "dof_deg")), np.mean(every(second, "dof_deg"))
    cm, cm0 = np.mean(every(first, "pelvis_cm")), np.mean(every(second, "pelvis_cm"))
    runs = [(c, t) for c in conditions for t in trials]
    worst = max(runs, key=lambda ct: results[ct[0], ct[1], first]["dof_deg"])
    better = sum(results[c, t, first]["dof_deg"] < results[c, t, second]["dof_deg"] for c, t in runs)
    print(f"\nover {len(conditions)} conditions x {len(trials)} trials: {first} {deg:.2f} deg, pelvis {cm:.2f} cm "
          f"(vertical {np.mean(every(first, 'vertical_cm')):.2f}); {second} {deg0:.2f} deg, {cm0:.2f} cm (vertical "
          f"{np.mean(every(second, 'vertical_cm')):.2f}); {first} better by {100 * (1 - deg / deg0):.0f}% in "
          f"rotation, {100 * (1 - cm / cm0):.0f}% in pelvis translation, in {better} of {len(runs)} runs; worst: "
          f"{worst[1]} {worst[0]} {results[worst[0], worst[1], first]['dof_deg']:.1f} deg, largest pelvis "
          f"{max(every(first, 'pelvis_cm')):.2f} cm (vertical {max(every(first, 'vertical_cm')):.2f}) "
          f"(paper: 4.8 deg, 3.4 cm refined; 9.3 deg, 11.0 cm CV+IK)")
    print(f"legs' keypoints in 3D (hips, knees, ankles): {first} {np.mean(every(first, 'legs_cm')):.2f} cm, "
          f"{second} {np.mean(every(second, 'legs_cm')):.2f} cm")
    per_10s = {t: [results[c, t, first]["refine_s"] * 10 * RATE / results[c, t, first]["frames"] for c in conditions]
               for t in trials}
    print(f"{first}: refine time per 10 s of 60 fps video: "
          + ", ".join(f"{t} {min(v):.1f}-{max(v):.1f} s" for t, v in per_10s.items()))


def triangulate(views: list[tuple[np.ndarray, Camera]]) -> np.ndarray:
    """(T, 33, 3) points from several calibrated views of BlazePose keypoints: per point, the
    visibility-weighted linear (DLT) solution over the views that see it (visibility > 0.5),
    NaN where fewer than two do. views: (pixels (T, 33, 5), camera with R_CW, p_CW)."""
    import cv2

    T = len(views[0][0])
    rows = []
    for pixels, camera in views:
        uv = cv2.undistortPoints(np.nan_to_num(pixels[..., :2]).reshape(-1, 1, 2), camera.K,
                                 camera.distortion).reshape(T, 33, 2)     # normalised coordinates
        P = np.hstack([camera.R_CW, camera.p_CW[:, None]])
        rows.append((uv, np.nan_to_num(pixels[..., 3]) * np.isfinite(pixels[..., 0]), P))
    points = np.full((T, 33, 3), np.nan)
    for k in range(T):
        for j in range(33):
            A = [w[k, j] * (uv[k, j, axis] * P[2] - P[axis]) for uv, w, P in rows for axis in (0, 1)
                 if w[k, j] > 0.5]
            if len(A) >= 4:
                X = np.linalg.svd(np.array(A))[2][-1]
                points[k, j] = X[:3] / X[3]
    return points


def multicamera(folder: Path):
    """Monocular on cam01 against a triangulation of cam02-04 (BlazePose in each view)."""
    from drakecap.camera import read_calibration
    from drakecap.keypoints import run_keypoints
    from drakecap.pose.blazepose import BlazePose

    calibration = folder / "calibration" / "Calib.qca.txt"
    limbs = [i for i, n in enumerate(LANDMARK_NAMES) if any(
        k in n for k in ("shoulder", "elbow", "wrist", "hip", "knee", "ankle", "heel", "foot_index"))]
    model = BlazePose()
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        views = []
        for name in ("cam01", "cam02", "cam03", "cam04"):
            video = folder / "videos" / f"{name}.mp4"
            keypoints = run_keypoints(video, tmp / name, calibration=calibration, progress=False, model=model)
            # BlazePose's left/right swaps undone, as the refinement undoes them in each view alone.
            swaps = side_swaps(keypoints.world, keypoints.usable)
            views.append((unswap(keypoints.pixels, swaps), read_calibration(calibration, name).scaled_to(
                keypoints.width, keypoints.height)))
        truth = triangulate(views[1:])
        # Stature from the nose's height above the floor (z = 0 in the lab) where the subject
        # stands tallest: the nose at 0.935 of stature (Drillis & Contini).
        height = float(np.nanpercentile(truth[:, 0, 2], 95) / 0.935)
        camera_by_camera(tmp, views, height)
        for refine in (True, False):
            out = tmp / ("refined" if refine else "cv")
            run_refine(tmp / "cam01" / "keypoints.npz", tmp / "cam01" / "camera.yaml", height, out,
                       refine=refine, progress=False)
            refined = np.load(out / "refined.npz")
            ours = refined["points"][:, BodyModel().keypoint_index][:, limbs]
            lab = truth[:, limbs]
            ok = np.isfinite(lab[..., 0])
            a, b = ours[ok], lab[ok]
            ca, cb = a.mean(0), b.mean(0)
            u, _, vt = np.linalg.svd((a - ca).T @ (b - cb))
            d = np.sign(np.linalg.det(u @ vt))
            R = (u @ np.diag([1, 1, d]) @ vt).T
            error = np.linalg.norm((a - ca) @ R.T + cb - b, axis=1)
            label = "refined" if refine else "CV+IK  "
            print(f"pose2sim cam01 {label}: limb keypoints against the cam02-04 triangulation, after "
                  f"a rigid alignment: {100 * error.mean():.1f} cm mean, {100 * np.median(error):.1f} cm "
                  f"median ({ok.sum()} points; height taken as {height:.2f} m from the triangulation); "
                  + "; ".join(_leg_orientation_errors(
                      refined["points"][:, BodyModel().keypoint_index] @ R.T, truth)))


def camera_by_camera(tmp: Path, views: list[tuple[np.ndarray, Camera]], height: float) -> None:
    """Each camera alone, as `process --to ik` runs it (its calibration's floor and vertical),
    against IK of the markers that the same refinement makes from a triangulation of the
    other three cameras (exact 3D, its projection into this camera as the 2D); and the
    spread between the cameras' own results. Joint angles: DOFS less the pelvis's rotation.
    The four references' spread between themselves (each from another three cameras) is
    printed beside it: how sure the reference itself is."""
    names = [d for d in DOFS if d != "pelvis_rotation"]
    mine, references, errors = [], [], []
    for c, (pixels, camera) in enumerate(views):
        name = f"cam{c + 1:02d}"
        ours = _refine_and_ik(tmp / name / "keypoints.npz", tmp / name / "camera.yaml", height, tmp / f"{name}_alone")
        others = triangulate([v for k, v in enumerate(views) if k != c])
        exact = _keypoints_from_points(others, camera, Keypoints.load(tmp / name / "keypoints.npz"))
        exact.save(tmp / f"{name}_exact.npz")
        truth = _refine_and_ik(tmp / f"{name}_exact.npz", tmp / name / "camera.yaml", height, tmp / f"{name}_truth")
        n = min(len(ours.time), len(truth.time))
        column = lambda s, d: np.degrees(s.coordinates[:n, s.coordinate_names.index(d)])  # noqa: E731
        per_dof = {d: float(np.abs(np.angle(np.exp(1j * np.radians(column(ours, d) - column(truth, d))))).mean())
                   * 180 / np.pi for d in names}
        errors.append(np.mean(list(per_dof.values())))
        mine.append(np.stack([column(ours, d) for d in names], 1))
        references.append(np.stack([column(truth, d) for d in names], 1))
        worst = sorted(per_dof.items(), key=lambda kv: -kv[1])[:3]
        print(f"pose2sim {name} alone against IK of the triangulation of the other three: {errors[-1]:.1f} deg "
              f"over {len(names)} DOFs; largest " + ", ".join(f"{k} {v:.0f}" for k, v in worst))
    n = min(len(m) for m in mine + references)

    def pairwise(series):                                   # (DOFs,) mean over the pairs
        return np.mean([np.abs(series[a][:n] - series[b][:n]).mean(0) for a in range(len(series))
                        for b in range(a + 1, len(series))], axis=0)

    spread = pairwise(mine)
    print(f"pose2sim: each camera against the others' triangulation {np.mean(errors):.1f} deg mean "
          f"({', '.join(f'{e:.1f}' for e in errors)}); between cameras {spread.mean():.1f} deg pairwise MAE; "
          "largest " + ", ".join(f"{names[i]} {spread[i]:.1f}" for i in np.argsort(-spread)[:4])
          + f"; the four references between themselves {pairwise(references).mean():.1f} deg pairwise MAE")


def _refine_and_ik(keypoints: Path, camera: Path, height: float, out: Path):
    run_refine(keypoints, camera, height, out / "refine", activity="other", progress=False)
    return run_ik(markers_path=out / "refine" / "markers.trc", static_path=out / "refine" / "static.trc",
                  mass=70.0, out_dir=out / "ik", static_on_floor=True, quiet=True).solution


def _keypoints_from_points(points_W: np.ndarray, camera: Camera, like: Keypoints) -> Keypoints:
    """Keypoints as an exact network would give them of points (T, 33, 3) in the calibration's
    world, seen by `camera` (with its extrinsics): their projection, and their camera-frame
    positions about the hips.
    Points no two other cameras saw are interpolated over time."""
    points = points_W.copy()
    T = len(points)
    for j in range(33):
        for axis in range(3):
            seen = np.isfinite(points[:, j, axis])
            points[:, j, axis] = np.interp(np.arange(T), np.flatnonzero(seen), points[seen, j, axis])
    import cv2

    p_C = points @ np.asarray(camera.R_CW).T + np.asarray(camera.p_CW)
    # Through the lens's distortion too: the refinement undistorts what it is given.
    uv = cv2.projectPoints(p_C.reshape(-1, 3), np.zeros(3), np.zeros(3), camera.K,
                           camera.distortion)[0].reshape(T, 33, 2)
    world = p_C - p_C[:, [23, 24]].mean(1, keepdims=True)
    pixels = np.concatenate([uv, np.zeros((T, 33, 1)), np.full((T, 33, 1), 0.95), np.ones((T, 33, 1))], 2)
    box = np.column_stack([uv[..., 0].min(1), uv[..., 1].min(1), uv[..., 0].max(1), uv[..., 1].max(1)])
    return Keypoints(like.times[:T], like.frame_index[:T], pixels, world, box, np.ones(T), np.ones(T, bool),
                     np.zeros(T, np.int8), dict(like.info))


def _leg_orientation_errors(ours: np.ndarray, lab: np.ndarray) -> list[str]:
    """What the distances hardly see: per leg, the angle between the knee's flexion
    planes (hip-knee-ankle, where the lab's knee bends over 25 deg, so that every variant is
    scored on the same frames: the thigh's twist and adduction) and between the feet's
    headings (heel to foot index, horizontal). ours, lab: (T, 33, 3), ours rotated onto the
    lab's axes."""
    def angle(u, v):
        cosine = np.sum(u * v, -1) / (np.linalg.norm(u, axis=-1) * np.linalg.norm(v, axis=-1))
        return np.degrees(np.arccos(np.clip(cosine, -1.0, 1.0)))

    figures = []
    for side in ("left", "right"):
        hip, knee, ankle, heel, toe = (LANDMARK_NAMES.index(f"{side}_{p}")
                                       for p in ("hip", "knee", "ankle", "heel", "foot_index"))
        bent = 180.0 - angle(lab[:, hip] - lab[:, knee], lab[:, ankle] - lab[:, knee]) > 25.0
        plane = [np.cross(P[bent, hip] - P[bent, knee], P[bent, ankle] - P[bent, knee]) for P in (ours, lab)]
        seen = np.isfinite(lab[:, heel, 0]) & np.isfinite(lab[:, toe, 0])
        heading = [(P[seen, toe] - P[seen, heel]) * [1.0, 1.0, 0.0] for P in (ours, lab)]
        figures.append(f"{side} knee plane {np.mean(angle(*plane)):.1f} deg ({bent.sum()} frames), "
                       f"foot heading {np.mean(angle(*heading)):.1f} deg")
    return figures


if __name__ == "__main__":
    main()
