"""Helpers for the tests: shared-data paths and synthetic marker data."""

from pathlib import Path

import numpy as np
import pytest

from drakecap.io.opensim_files import MarkerData

RATE = 30.0                     # the synthetic walker's frames per second

SHARED = Path(__file__).resolve().parents[1] / ".." / "shared" / "data"
MODELS = SHARED / "models"
SUBJECT4 = SHARED / "mocap" / "labvalidation_subject4"


def needs_shared(*parts) -> Path:
    """The shared path, or a skip saying what is missing."""
    path = SHARED.joinpath(*parts)
    if not path.exists():
        pytest.skip(f"shared data not found: {path} (tests that read ../shared need it)")
    return path


def synthetic_motion(skeleton, frames: int, seed: int = 0) -> np.ndarray:
    """(frames, N) smooth coordinates inside the joint limits: each free
    coordinate a sinusoid, the body turned 2 rad and standing 0.9 m high."""
    rng = np.random.default_rng(seed)
    names = [c.name for c in skeleton.coordinates]
    t = np.linspace(0.0, 1.0, frames)
    motion = np.tile([c.default for c in skeleton.coordinates], (frames, 1))
    for i, c in enumerate(skeleton.coordinates):
        if c.locked_for_ik:
            continue
        low, high = max(c.range[0], -0.6), min(c.range[1], 0.9)
        phase, speed = rng.uniform(0, 2 * np.pi), rng.uniform(0.5, 1.5)
        motion[:, i] = 0.5 * (low + high) + (high - low) / 3 * np.sin(2 * np.pi * speed * t + phase)
    motion[:, names.index("pelvis_rotation")] += 2.0
    motion[:, names.index("pelvis_ty")] = 0.9
    motion[:, names.index("pelvis_tx")] = np.linspace(0.0, 1.0, frames)
    return motion


def synthetic_markers(sp, motion, rate=100.0, noise=0.0, seed=0) -> MarkerData:
    """Model markers by forward kinematics, in G, with Gaussian noise (m)."""
    p_GM = sp.marker_positions(motion)
    p_GM += np.random.default_rng(seed).normal(0.0, noise, p_GM.shape)
    time = np.arange(len(motion)) / rate
    return MarkerData(time=time, names=[m.name for m in sp.skeleton.markers], p_GM=p_GM, rate=rate)


def needs_blazepose():
    """Skips unless the BlazePose weights are set up (`drakecap setup`, which .ci/run runs)."""
    from drakecap.pose.weights import cache_dir, is_set_up

    if not is_set_up():
        pytest.skip(f"BlazePose weights not in {cache_dir()}: run `drakecap setup`")


def tag_rotation(path, degrees: int) -> None:
    """Gives an .mp4 the display rotation a phone writes for a clip held sideways: players
    (and OpenCV) show its frames turned `degrees` clockwise. Patches the track header's
    display matrix in place (ISO/IEC 14496-12 tkhd: a, b, u, c, d, v, x, y, w in 16.16 and
    2.30 fixed point), as no test may need FFmpeg's command line."""
    import struct

    data = bytearray(Path(path).read_bytes())
    box = data.find(b"tkhd")
    assert box > 0, f"{path}: no track header"
    # version/flags, then times and ids (20 or 32 bytes), reserved, layer, group, volume, reserved
    matrix = box + 8 + (32 if data[box + 4] == 1 else 20) + 16
    c, s = {0: (1, 0), 90: (0, 1), 180: (-1, 0), 270: (0, -1)}[degrees]
    one = 1 << 16
    data[matrix:matrix + 36] = struct.pack(">9i", c * one, s * one, 0, -s * one, c * one, 0, 0, 0, 1 << 30)
    Path(path).write_bytes(bytes(data))


def walker_clip(path, upright: bool = True):
    """45 frames of the example video's walker, cut to a portrait strip (558 x 994), as .mp4:
    stored upright, or sideways with a 90 deg rotation tag as phones store portrait clips.
    Skips unless `drakecap setup` fetched the example video."""
    import cv2

    from drakecap.examples import example_video
    from drakecap.io.video import frames

    if not example_video().is_file():
        pytest.skip(f"the example video is not in {example_video().parent}: run `drakecap setup`")
    strips = [bgr for index, _, rgb in frames(example_video()) if 50 <= index < 95
              for bgr in [np.ascontiguousarray(rgb[:, 1000:1558, ::-1])]]
    if not upright:
        strips = [np.ascontiguousarray(np.rot90(strip)) for strip in strips]
    height, width = strips[0].shape[:2]
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), 30.0, (width, height))
    for strip in strips:
        writer.write(strip)
    writer.release()
    if not upright:
        tag_rotation(path, 90)
    return Path(path)


def synthetic_walk(body, T: int, height: float):
    """A body walking 1 m/s along x, legs swinging; -> (shape, joints, points) in W."""
    import torch

    from drakecap.body.model import GROUPS

    t = np.arange(T) / RATE
    shape = torch.full((len(GROUPS),), np.log(height / body.template_height), dtype=torch.float64)
    rotations = torch.zeros(T, body.n_joints - 1, 3, dtype=torch.float64)
    phase = 2 * np.pi * 0.9 * t
    index = {name: k - 1 for k, name in enumerate(body.joint_names)}
    rotations[:, index["hip_r"], 1] = torch.tensor(-0.4 * np.sin(phase))
    rotations[:, index["hip_l"], 1] = torch.tensor(0.4 * np.sin(phase))
    rotations[:, index["knee_r"], 1] = torch.tensor(0.5 * (1 + np.cos(phase)))
    rotations[:, index["knee_l"], 1] = torch.tensor(0.5 * (1 - np.cos(phase)))
    rotations[:, index["shoulder_r"], 1] = torch.tensor(0.3 * np.sin(phase))
    rotations[:, index["shoulder_l"], 1] = torch.tensor(-0.3 * np.sin(phase))
    pelvis = torch.tensor(np.column_stack([1.0 * t - 1.0, 0.2 * np.ones(T),
                                           0.93 * height / 1.705 + 0.01 * np.cos(2 * phase)]))
    with torch.no_grad():
        joints, points = body(shape, torch.zeros(T, 3, dtype=torch.float64), pelvis, rotations)
    # On the floor: the lower heel at its rest height in the median frame, as a walker's
    # stance heel is for most of a gait cycle (where the refinement puts the floor).
    rest = body.rest(shape)[1][0, body.foot_index, 2]
    floor = (points[:, body.foot_index, 2] - rest)[:, [0, 2]].min(dim=1).values.median()
    lift = torch.tensor([0.0, 0.0, float(floor)], dtype=torch.float64)
    return shape, (joints - lift).numpy(), (points - lift).numpy()


def synthetic_phone(body, points, rng, width=1080, height=1920, eye=(2.83, 2.83 + 0.2, 1.3)):
    """A camera 4 m away at 45 deg, 1.3 m high (or at `eye`, looking at the same place);
    keypoints as BlazePose would give them; -> (Keypoints, Camera with its extrinsics)."""
    from drakecap.camera import Camera
    from drakecap.io.keypoints_file import Keypoints

    f = 1440.0
    K = np.array([[f, 0, width / 2], [0, f, height / 2], [0, 0, 1.0]])
    eye = np.asarray(eye, float)
    z = np.array([0.0, 0.2, 0.9]) - eye
    z /= np.linalg.norm(z)
    x = np.cross(z, [0, 0, 1.0])
    x /= np.linalg.norm(x)
    R_CW = np.stack([x, np.cross(z, x), z])
    kp = points[:, body.keypoint_index]
    p_C = (kp - eye) @ R_CW.T
    uv = p_C[..., :2] / p_C[..., 2:] * f + K[:2, 2] + rng.normal(0, 1.0, p_C[..., :2].shape)
    T = len(uv)
    world = p_C - p_C[:, [23, 24]].mean(1, keepdims=True) + rng.normal(0, 0.01, p_C.shape)
    world[..., 2] *= 0.9
    pixels = np.concatenate([uv, np.zeros((T, 33, 1)), np.full((T, 33, 1), 0.9), np.ones((T, 33, 1))], 2)
    box = np.column_stack([uv[..., 0].min(1), uv[..., 1].min(1), uv[..., 0].max(1), uv[..., 1].max(1)])
    keypoints = Keypoints(np.arange(T) / RATE, np.arange(T), pixels, world, box, np.ones(T),
                          np.ones(T, bool), np.zeros(T, np.int8), {"width": width, "height": height})
    return keypoints, Camera(width, height, K, np.zeros(5), "test camera", R_CW, -R_CW @ eye)


def synthetic_box_drop(body, height: float, box_m: float = 0.3, rate: float = RATE):
    """A body standing on a box `box_m` high, stepping off it (a free fall), landing on the
    floor with the knees bending, jumping (a 0.4 s flight) and landing again, standing after;
    -> (times (T,), phases {name: (start, end) s}, joints, points in W). Each foot is on its
    level wherever the body is not in the air."""
    import torch

    from drakecap.body.model import GROUPS
    from drakecap.constants import GRAVITY

    phases = {"box": (0.0, 0.5), "drop": (0.5, 0.5 + np.sqrt(2 * box_m / GRAVITY)), "contact": (None, None),
              "flight": (None, None), "stand": (None, None)}
    phases["contact"] = (phases["drop"][1], phases["drop"][1] + 0.6)
    phases["flight"] = (phases["contact"][1], phases["contact"][1] + 0.4)
    phases["stand"] = (phases["flight"][1], phases["flight"][1] + 0.6)
    t = np.arange(int(phases["stand"][1] * rate)) / rate
    T = len(t)
    shape = torch.full((len(GROUPS),), np.log(height / body.template_height), dtype=torch.float64)
    index = {name: k - 1 for k, name in enumerate(body.joint_names)}
    # The knees bend over the contact and after the second landing (up to 70 deg), hips and
    # ankles with them, so that the shank and trunk stay near upright.
    bend = np.zeros(T)
    for name, depth in (("contact", 1.2), ("stand", 0.6)):
        a, b = phases[name]
        inside = (t >= a) & (t < b)
        bend[inside] = depth * np.sin(np.pi * (t[inside] - a) / (b - a)) ** 2
    rotations = torch.zeros(T, body.n_joints - 1, 3, dtype=torch.float64)
    for side in ("r", "l"):
        rotations[:, index[f"hip_{side}"], 1] = torch.tensor(-0.5 * bend)
        rotations[:, index[f"knee_{side}"], 1] = torch.tensor(bend)
        rotations[:, index[f"ankle_{side}"], 1] = torch.tensor(-0.5 * bend)
    pelvis = torch.zeros(T, 3, dtype=torch.float64)
    with torch.no_grad():
        _, points = body(shape, torch.zeros(T, 3, dtype=torch.float64), pelvis, rotations)
    rest = body.rest(shape)[1][0, body.foot_index, 2]
    # The pelvis height that puts the lower heel/toe on its level at rest height.
    on = -(points[:, body.foot_index, 2] - rest).min(dim=1).values.numpy()
    z = on + np.where(t < phases["drop"][0], box_m, 0.0)
    for name, level_before in (("drop", box_m), ("flight", 0.0)):
        a, b = phases[name]
        k0, k1 = int(round(a * rate)), int(round(b * rate))
        tau, duration = t[k0:k1] - a, b - a
        z0 = on[k0] + level_before
        v0 = (on[k1] - z0 + GRAVITY * duration ** 2 / 2) / duration
        z[k0:k1] = z0 + v0 * tau - GRAVITY * tau ** 2 / 2
    pelvis = torch.tensor(np.column_stack([np.zeros(T), np.full(T, 0.2), z]))
    with torch.no_grad():
        joints, points = body(shape, torch.zeros(T, 3, dtype=torch.float64), pelvis, rotations)
    return t, phases, joints.numpy(), points.numpy()
