"""The pieces of the pose refinement: observations, the initial estimate, the floor, foot
contacts, and the loss terms of the two stages.

Frames: C the camera (x right, y down, z along the optical axis, OpenCV's), W the
world (z up, floor at z = 0, x the camera's viewing direction made horizontal).
p_C = R_CW p_W + p_CW. Pixels undistorted. Shapes: T frames, K = 33 keypoints.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
import torch
from scipy.optimize import minimize
from scipy.spatial.transform import Rotation

from drakecap.body.model import FOOT_POINTS, GROUPS, BodyModel, axis_angle_to_matrix, left_jacobian, skew
from drakecap.constants import GRAVITY
from drakecap.filters import low_pass, true_runs
from drakecap.io.keypoints_file import LANDMARK_NAMES as N

# Lumbopelvic rhythm: of the flexion between trunk and thighs, the lumbar spine takes
# about this share of the hips' (the rest tilts the pelvis): with the trunk upright when
# seated, the pelvis tilts back ~20 deg; in a deep squat it tilts forward less than the
# trunk. Keypoints cannot tell the two apart (the pelvis turns about the hips' axis).
LUMBAR_SHARE = 0.18
# Reprojection weights per keypoint: the face (11 landmarks) and hands (6) outnumber the
# limbs and trunk, and their positions on our skeleton are the least certain (they hang on
# one neck and two wrist joints); the nose and ears keep some weight for the head.
# The toes (foot_index) share the hands' 0.2, which they had got by matching "index":
# at 1.0 the synthetic benchmark's squats and sit-to-stand gain (their ankles dorsiflex
# 30 deg, which the heel alone cannot show: 5.3/5.4 -> 4.0/4.7 deg) but walking1 loses
# (5.1 -> 5.7) and cam01's left foot heading against its triangulation goes 12.2 -> 24.0
# deg: BlazePose's real toe point is not the generator's (the cam02-04 triangulation).
KEYPOINT_WEIGHTS = np.array([0.3 if n in ("nose", "left_ear", "right_ear")
                             else 0.05 if i <= 10
                             else 0.2 if n.split("_", 1)[1] in ("pinky", "index", "thumb", "foot_index")
                             else 1.0 for i, n in enumerate(N)])
# Left and right landmarks (indices, in pairs): the upper body, the legs.
SIDE_GROUPS = tuple(
    ([N.index(f"left_{p}") for p in parts] + extra[:1], [N.index(f"right_{p}") for p in parts] + extra[1:])
    for parts, extra in ((("eye_inner", "eye", "eye_outer", "ear", "shoulder", "elbow", "wrist", "pinky", "index",
                           "thumb"), [N.index("mouth_left"), N.index("mouth_right")]),
                         (("hip", "knee", "ankle", "heel", "foot_index"), [])))
SWAP_PENALTY = 1.0          # a change of side labelling, against 1 - cos of the heading's turn between frames
SWAP_MIN_ACROSS = 0.5       # shoulders or hips this share of their median width apart, at least, to give a heading
CONTACT_HEIGHT = 0.10       # m above the frame's lowest heel/toe (over rest heights): may be down
FLIGHT_HEIGHT = 0.20        # m above its rest height: off the floor
CONTACT_IMAGE_SPEED = 0.7   # body sizes per second in the image: and this slow
CONTACT_ON, CONTACT_OFF = 0.6, 0.4
MIN_BOUT_FRAMES = 3

# Segment lengths measured on BlazePose's landmarks, for the initial shape (landmark pairs):
# the limbs only. BlazePose's hips and shoulders lie outside the joint centres, so pelvis
# and trunk widths measured on them would be too wide; those groups take the body's
# overall proportion.
SEGMENTS = {
    "thigh": [("left_hip", "left_knee"), ("right_hip", "right_knee")],
    "shank": [("left_knee", "left_ankle"), ("right_knee", "right_ankle")],
    "foot": [("left_heel", "left_foot_index"), ("right_heel", "right_foot_index")],
    "upper_arm": [("left_shoulder", "left_elbow"), ("right_shoulder", "right_elbow")],
    "forearm": [("left_elbow", "left_wrist"), ("right_elbow", "right_wrist")],
}


@dataclass
class Observations:
    """uv (T, K, 2) undistorted, low-passed pixels; confidence (T, K) in [0, 1] (0 where unseen),
    BlazePose's visibility times KEYPOINT_WEIGHTS;
    world (T, K, 3) BlazePose's metric landmarks (C axes, hip-centred); K (3, 3); times (T,)."""

    uv: np.ndarray
    confidence: np.ndarray
    world: np.ndarray
    K: np.ndarray
    times: np.ndarray
    rate: float


def side_swaps(world: np.ndarray, usable: np.ndarray) -> np.ndarray:
    """(T, 2) bool: the frames where BlazePose has named the upper body's (SIDE_GROUPS[0]) or
    the legs' (SIDE_GROUPS[1]) left and right landmarks after the other side. world (T, K,
    3) its metric landmarks, usable (T,).

    The network now and then takes a person for one facing the other way, for a stretch
    of frames (cam02 of the 4-camera clip, a man facing the camera: 33 of its 100 frames,
    the legs' landmarks 250-300 px from where they were a frame before). A group's heading
    (its shoulders' or hips' left-to-right vector across the body's up, the up being the
    same whichever side is which) then turns round from one frame to the next, where a
    person turns round in half a second or more. Per group, each frame's labelling (as
    given, or swapped: the heading reversed) is the one that keeps the heading steadiest,
    with SWAP_PENALTY for each change of labelling: a dynamic programme over the frames
    whose shoulders or hips are at least SWAP_MIN_ACROSS of their median width apart in
    the landmarks (a short one's heading is the network's guess: cam02's hips shrank to
    2 cm while it turned the man round); the other frames take the nearest such frame's,
    the legs the upper body's where the shoulders are wide enough. The labelling that holds
    in most frames is taken as right."""
    T = len(world)
    swapped = np.zeros((T, len(SIDE_GROUPS)), bool)
    hips = [N.index("left_hip"), N.index("right_hip")]
    shoulders = [N.index("left_shoulder"), N.index("right_shoulder")]
    up = world[:, shoulders].mean(1) - world[:, hips].mean(1)
    wide = np.zeros((T, len(SIDE_GROUPS)), bool)
    for g, pair in enumerate((shoulders, hips)):
        across = world[:, pair[0]] - world[:, pair[1]]
        width = np.linalg.norm(across, axis=-1)
        seen = usable & np.isfinite(width) & np.isfinite(up).all(-1)
        if seen.sum() < 2:
            continue
        wide[:, g] = seen & (width >= SWAP_MIN_ACROSS * np.median(width[seen]))
        frames = np.flatnonzero(wide[:, g])
        heading = np.cross(across[frames], up[frames])
        heading /= np.maximum(np.linalg.norm(heading, axis=-1, keepdims=True), 1e-9)
        turn = (heading[1:] * heading[:-1]).sum(-1)                  # cos of the turn between frames
        # cost[s]: the least total turning up to this frame with it labelled s (0 given, 1 swapped).
        cost, back = np.zeros(2), np.zeros((len(frames), 2), int)
        for i in range(1, len(frames)):
            same, crossed = 1 - turn[i - 1], 1 + turn[i - 1] + SWAP_PENALTY
            total = cost[:, None] + np.array([[same, crossed], [crossed, same]])
            back[i] = total.argmin(0)
            cost = total.min(0)
        state = np.zeros(len(frames), int)
        state[-1] = cost.argmin()
        for i in range(len(frames) - 1, 0, -1):
            state[i - 1] = back[i, state[i]]
        majority = int(state.sum() > len(frames) / 2)
        # Each frame's nearest wide frame, by bisection (a T x frames table of distances
        # would be gigabytes for a long video).
        t = np.arange(T)
        after = np.searchsorted(frames, t).clip(0, len(frames) - 1)
        before = (after - 1).clip(0)
        nearest = np.where(np.abs(t - frames[before]) <= np.abs(frames[after] - t), before, after)
        swapped[:, g] = seen & (state[nearest] != majority)
    # The network turns the whole person round: where the hips are too narrow to tell and
    # the shoulders are not, the legs go with the upper body.
    follow = usable & wide[:, 0] & ~wide[:, 1]
    swapped[follow, 1] = swapped[follow, 0]
    return swapped


def unswap(values: np.ndarray, swapped: np.ndarray) -> np.ndarray:
    """values (T, K, ...) with each group's left and right landmarks exchanged where `swapped`
    (T, 2) says so."""
    values = values.copy()
    for g, (left, right) in enumerate(SIDE_GROUPS):
        rows = swapped[:, g]
        values[np.ix_(rows, left + right)] = values[np.ix_(rows, right + left)]
    return values


def observations(keypoints, camera, filter_hz: float, swaps: np.ndarray | None = None) -> Observations:
    """The keypoints made ready: each side's landmarks put back where `swaps` (T, 2, from
    side_swaps) says the network swapped them, undistorted, gaps bridged, low-pass
    filtered, confidences."""
    pixels = keypoints.pixels.astype(np.float64)
    world = keypoints.world.astype(np.float64)
    if swaps is not None:
        pixels, world = unswap(pixels, swaps), unswap(world, swaps)
    T = len(pixels)
    seen = keypoints.usable[:, None] & np.isfinite(pixels[:, :, 0])
    uv = pixels[:, :, :2].copy()
    flat = uv[seen].reshape(-1, 1, 2)
    if len(flat):
        uv[seen] = cv2.undistortPoints(flat, camera.K, camera.distortion, P=camera.K).reshape(-1, 2)
    rate = 1.0 / np.median(np.diff(keypoints.times)) if T > 1 else 30.0
    frames = np.arange(T)
    for k in range(uv.shape[1]):
        ok = seen[:, k]
        for axis in (0, 1):
            uv[:, k, axis] = np.interp(frames, frames[ok], uv[ok, k, axis]) if ok.any() else 0.0
    confidence = np.where(seen, np.nan_to_num(pixels[:, :, 3]), 0.0) * KEYPOINT_WEIGHTS
    # Per landmark: a keypoint generator may leave one landmark of a usable frame out (NaN).
    for k in range(world.shape[1]):
        ok = keypoints.usable & np.isfinite(world[:, k]).all(-1)
        for axis in range(3):
            world[:, k, axis] = np.interp(frames, frames[ok], world[ok, k, axis]) if ok.any() else 0.0
    # BlazePose's depth jitters from frame to frame; the 3D landmarks are filtered like the 2D.
    uv, world = (low_pass(x, filter_hz, rate) for x in (uv, world))
    return Observations(uv, confidence, world, camera.K.copy(), keypoints.times.copy(), rate)


def initial_shape(body: BodyModel, world: np.ndarray, confidence: np.ndarray, height: float) -> np.ndarray:
    """(G,) log-scales: the template's segments in the proportions of BlazePose's landmarks
    (robust medians over the frames), the whole scaled to the given height."""
    _, rest_points = body.rest(torch.zeros(len(GROUPS), dtype=torch.float64))
    rest = rest_points[0].numpy()[body.keypoint_index]
    log_scale = np.zeros(len(GROUPS))
    ratios = {}
    for group, pairs in SEGMENTS.items():
        values = []
        for a, b in pairs:
            i, j = N.index(a), N.index(b)
            good = (confidence[:, i] > 0.5) & (confidence[:, j] > 0.5)
            if good.sum() >= 5:
                measured = np.median(np.linalg.norm(world[good, i] - world[good, j], axis=1))
                values.append(measured / np.linalg.norm(rest[i] - rest[j]))
        if values:
            ratios[group] = float(np.median(values))
    overall = float(np.median(list(ratios.values()))) if ratios else 1.0
    for g, group in enumerate(GROUPS):
        # Each group within a factor 1.3 of the body's overall proportion: a landmark model's
        # limb lengths are noisier than people's.
        log_scale[g] = np.log(np.clip(ratios.get(group, overall) / overall, 1 / 1.3, 1.3))
    current = float(body.height(torch.tensor(log_scale)))
    return log_scale + np.log(height / current)


def torso_frames(world: np.ndarray) -> np.ndarray:
    """(T, 3) axis-angle of the body's rest frame (x forward, y left, z up) in C, from the
    hips and shoulders of BlazePose's landmarks: the starting orientation of the pelvis."""
    hips = world[:, N.index("left_hip")] - world[:, N.index("right_hip")]
    up = (world[:, [N.index("left_shoulder"), N.index("right_shoulder")]].mean(1)
          - world[:, [N.index("left_hip"), N.index("right_hip")]].mean(1))
    y = hips / np.linalg.norm(hips, axis=1, keepdims=True)
    z = up - (up * y).sum(1, keepdims=True) * y
    z /= np.linalg.norm(z, axis=1, keepdims=True)
    x = np.cross(y, z)
    return Rotation.from_matrix(np.stack([x, y, z], axis=-1)).as_rotvec()


def fit_to_world_landmarks(body: BodyModel, log_scale: np.ndarray, world: np.ndarray, confidence: np.ndarray,
                           iterations: int = 60) -> dict:
    """Per-frame pose fitted to 3D landmarks world (T, K, 3), hip-centred (BlazePose's, in C
    axes; or a triangulation's, in W axes), scaled to the body, the whole sequence at once, in
    the landmarks' axes: root_rotation (T, 3), rotations (T, J-1, 3), and the points
    ("points_C", the root at the origin). confidence (T, K): 0 where a landmark is unseen."""
    T = len(world)
    shape = torch.tensor(log_scale)
    with torch.no_grad():
        rest = body.rest(shape)[1][0].numpy()[body.keypoint_index]
    legs = [(N.index(a), N.index(b)) for a, b in SEGMENTS["thigh"] + SEGMENTS["shank"]]
    body_length = np.mean([np.linalg.norm(rest[i] - rest[j]) for i, j in legs])
    landmark_length = np.median([np.linalg.norm(world[:, i] - world[:, j], axis=1) for i, j in legs])
    target = torch.tensor(world * body_length / landmark_length)
    # Per keypoint, not per visibility: a hidden limb's landmarks are the network's guess,
    # and weighted down they only slow the fit, which stops with the limb near the straight
    # rest pose (seen: STS1's far knee 4-9 deg too straight, the pelvis 1-2 cm off).
    weight = torch.tensor(np.clip(np.where(confidence > 0, KEYPOINT_WEIGHTS, 0.0), 0.05, 1.0))[..., None]
    n = body.n_joints - 1
    start = np.concatenate([torso_frames(world), np.zeros((T, 3 + 3 * n))], axis=1).ravel()
    # L-BFGS from the rest pose, stopped early: what it leaves near the rest pose is what the
    # landmarks hardly fix (a thigh's twist). Run to convergence (Gauss-Newton), the fit
    # follows the landmarks' noise there, and the refinement starts further off (walking1
    # CV+IK 6.0 -> 8.2 deg, benchmarks/synthetic_monocular.py). SciPy's L-BFGS rather than
    # Torch's: a Torch optimiser's first use imports torch._dynamo (1.4 s, a short clip's
    # whole refinement).

    def unpack(x):
        x = x.reshape(T, -1)
        return x[:, :3], x[:, 3:6], x[:, 6:].reshape(T, n, 3)

    def loss(x):
        x = torch.tensor(x, requires_grad=True)
        root_rotation, centre, rotations = unpack(x)
        _, points = body(shape, root_rotation, centre, rotations)
        value = (weight * (points[:, body.keypoint_index] - target) ** 2).sum() / T
        value = value + 1e-4 * (rotations ** 2).sum() / T + 10.0 * (lumbopelvic(body, rotations) ** 2).sum()
        value.backward()
        return float(value.detach()), x.grad.numpy()

    solution = minimize(loss, start, jac=True, method="L-BFGS-B",
                        options={"maxiter": iterations, "maxfun": iterations * 5 // 4, "maxcor": 100})
    root_rotation, _, rotations = (torch.tensor(v) for v in unpack(solution.x))
    with torch.no_grad():
        _, points = body(shape, root_rotation, torch.zeros(T, 3, dtype=torch.float64), rotations)
    return {"root_rotation": root_rotation.numpy(), "rotations": rotations.numpy(),
            "points_C": points.numpy()}


def translations_from_pixels(points_R: np.ndarray, keypoint_index: list[int], views: list[Observations],
                             R_CR: np.ndarray, p_CR: np.ndarray, filter_hz: float) -> np.ndarray:
    """(T, 3) pelvis positions in a reference frame R such that the posed body (points_R:
    (T, P, 3) in R's axes, the pelvis at the origin) projects onto every view's keypoints:
    with the body's orientation known, projection is linear in the translation, solved per
    frame by weighted least squares over all views. R_CR (V, 3, 3), p_CR (V, 3): each
    camera's pose in R (one camera: R its own frame, the identity and zero). Frames without
    keypoints are interpolated, and the whole low-pass filtered."""
    X = points_R[:, keypoint_index]
    T = len(X)
    t = np.full((T, 3), np.nan)
    for k in range(T):
        A, b, w = [], [], []
        for obs, R, p in zip(views, R_CR, p_CR):
            fx, fy, cx, cy = obs.K[0, 0], obs.K[1, 1], obs.K[0, 2], obs.K[1, 2]
            # p_C = R (x + t) + p = a + R t; fx X_C - du Z_C = 0 and fy Y_C - dv Z_C = 0.
            a = X[k] @ R.T + p
            for axis, f, d in ((0, fx, obs.uv[k, :, 0] - cx), (1, fy, obs.uv[k, :, 1] - cy)):
                A.append(f * R[axis][None] - d[:, None] * R[2][None])
                b.append(d * a[:, 2] - f * a[:, axis])
                w.append(obs.confidence[k])
        w = np.concatenate(w)
        if (w > 0.3).sum() < 12:
            continue
        sw = np.sqrt(w)
        t[k] = np.linalg.lstsq(np.concatenate(A) * sw[:, None], np.concatenate(b) * sw, rcond=None)[0]
    found = np.isfinite(t[:, 0])
    frames = np.arange(T)
    for axis in range(3):
        t[:, axis] = np.interp(frames, frames[found], t[found, axis])
    return low_pass(t, filter_hz, views[0].rate)


def standing_up(points_C: np.ndarray, keypoint_index: list[int]) -> np.ndarray:
    """(3,) the vertical in C, from the frames where the body stands tallest: there the line
    from the ankles to the shoulders is plumb (a leaning trunk or bent legs shorten it)."""
    kp = points_C[:, keypoint_index]
    ankles = kp[:, [N.index("left_ankle"), N.index("right_ankle")]].mean(1)
    shoulders = kp[:, [N.index("left_shoulder"), N.index("right_shoulder")]].mean(1)
    axis = shoulders - ankles
    length = np.linalg.norm(axis, axis=1)
    tallest = length >= np.percentile(length, 90)
    up = (axis[tallest] / length[tallest, None]).mean(0)
    return up / np.linalg.norm(up)


def floor_frame(foot_C: np.ndarray, up_C: np.ndarray, pelvis_C: np.ndarray,
                optical_axis: np.ndarray = np.array([0.0, 0.0, 1.0])):
    """The world frame from the feet: (R_CW, p_CW, how).

    foot_C: (T, F, 3) heel and toe positions in C (or any frame the body is posed in, with
    the camera's optical axis `optical_axis` in it); up_C: (3,) the vertical the body
    shows (standing_up). Where the feet travel over the floor (footprints along a path, as in
    walking: the body's vertical is a few degrees off there, as legs swing) the floor contains
    the path's direction through the lowest foot positions and is otherwise the body's
    horizontal; feet that stay in place (squats, sit-to-stand) span too small a patch for its
    tilt, and the body's vertical is used.
    """
    points = foot_C.reshape(-1, 3)
    heights = points @ up_C
    low = points[heights <= np.percentile(heights, 30)]
    normal, how = up_C, "the body's vertical where it stands tallest"
    if len(low) >= 10:
        centred = low - low.mean(0)
        _, spread, axes = np.linalg.svd(centred, full_matrices=False)
        candidate = axes[2] * np.sign(axes[2] @ up_C)
        spread = spread / np.sqrt(len(low))                   # standard deviations, m
        if spread[0] > 0.3 and spread[1] > 0.04 and candidate @ normal > np.cos(np.radians(15)):
            # Along the path the footprints span metres, across it only the feet's spacing
            # (a centimetre of heel height there tilts the plane 3 deg: measured 3.3 deg on a
            # synthetic walk, which listed the pelvis 5 deg): the floor holds the path's
            # direction, the pelvis's (its mean height is the floor's over steps), and takes
            # the tilt across it from the body's vertical.
            along = np.linalg.svd(pelvis_C - pelvis_C.mean(0), full_matrices=False)[2][0]
            normal = up_C - (up_C @ along) * along
            normal /= np.linalg.norm(normal)
            how = "the body's vertical across the walking path, the pelvis's path along it"
    level = np.percentile(points @ normal, 5)
    view = optical_axis - (optical_axis @ normal) * normal      # the optical axis, made horizontal
    x = view / np.linalg.norm(view)
    y = np.cross(normal, x)
    R_CW = np.stack([x, y, normal], axis=1)
    p0 = pelvis_C[0]
    p_CW = p0 - (p0 @ normal - level) * normal
    return R_CW, p_CW, how


def foot_image_speed(obs: Observations) -> np.ndarray:
    """(T, 4) speed of each heel/toe keypoint in the image, in body sizes
    (shoulders to feet, px) per second."""
    index = [N.index(n) for n in FOOT_POINTS]
    shoulders = [N.index("left_shoulder"), N.index("right_shoulder")]
    feet = obs.uv[:, index]
    size = np.linalg.norm(feet.mean(axis=1) - obs.uv[:, shoulders].mean(axis=1), axis=1)
    if len(feet) < 2:
        return np.zeros(feet.shape[:2])
    return np.linalg.norm(np.gradient(feet, axis=0), axis=2) * obs.rate / np.maximum(size, 1.0)[:, None]


def contact_probabilities(foot_W: np.ndarray, rest_height: np.ndarray, image_speed: np.ndarray,
                          rate: float, filter_hz: float, levels: np.ndarray | None = np.zeros(1)) -> np.ndarray:
    """(T, 4) probability that each heel/toe is on the floor, low-pass filtered.

    Slow: its keypoint nearly still in the image (the camera is static). A
    stance foot's 3D estimate from a video creeps at 0.3-0.8 m/s while its
    keypoint stays within 0.1-0.4 body sizes per second of still; a swinging
    foot moves at 2-3.5 (measured on the Sports2D demo). Low: within
    CONTACT_HEIGHT of the frame's lowest heel/toe (above their rest heights)
    and under FLIGHT_HEIGHT: the floor and the body's depth are centimetres
    off, so only a loose, relative height test is safe. FLIGHT_HEIGHT is measured from the
    nearest of the contact `levels` (L,) m below the point (`contact_levels`; the floor, 0,
    where there is one), from the floor where none is below; None: no such test (to find
    the levels)."""
    height = foot_W[:, :, 2] - rest_height
    relative = height - height.min(axis=1, keepdims=True)
    low = 1 / (1 + np.exp((relative - CONTACT_HEIGHT) / 0.02))
    if levels is not None:
        below = np.where(levels <= height[..., None] + CONTACT_HEIGHT, levels, -np.inf).max(axis=-1)
        above = height - np.where(np.isfinite(below), below, 0.0)
        low = low / (1 + np.exp((above - FLIGHT_HEIGHT) / 0.02))
    slow = 1 / (1 + np.exp((image_speed - CONTACT_IMAGE_SPEED) / 0.1))
    return np.clip(low_pass(low * slow, filter_hz, rate), 0.0, 1.0)


def contact_levels(foot_W: np.ndarray, rest_height: np.ndarray, bouts, gap: float,
                   min_frames: int = 1) -> np.ndarray:
    """(L,) the heights (m, over rest heights, ascending) of the surfaces the contact bouts
    stand on: each bout's median heel/toe height, sorted and split where neighbours are more
    than `gap` apart (a box, a step), each group's median, weighted by the bouts' frames; a
    group of fewer than `min_frames` frames in all is no level. The floor first; one level at
    0 where no bout is found."""
    found = sorted((float(np.median(foot_W[a:b, k, 2] - rest_height[k])), b - a)
                   for k, point in enumerate(bouts) for a, b in point)
    if not found:
        return np.zeros(1)
    heights, frames = np.array(found).T
    cuts = np.flatnonzero(np.diff(heights) > gap) + 1
    levels = [float(np.median(np.repeat(h, f.astype(int))))
              for h, f in zip(np.split(heights, cuts), np.split(frames, cuts)) if f.sum() >= min_frames]
    return np.array(levels or [float(np.median(heights))])


def level_index(height: np.ndarray, levels: np.ndarray) -> np.ndarray:
    """Which of `levels` (L,) each height (over its rest height, any shape) is nearest to."""
    return np.abs(height[..., None] - levels).argmin(axis=-1)


def contact_bouts(probability: np.ndarray) -> list[list[tuple[int, int]]]:
    """Per foot point, the contact bouts [start, end) from the probabilities, with hysteresis."""
    bouts = []
    for column in probability.T:
        on, start, found = False, 0, []
        for k, p in enumerate(column):
            if not on and p > CONTACT_ON:
                on, start = True, k
            elif on and p < CONTACT_OFF:
                on = False
                if k - start >= MIN_BOUT_FRAMES:
                    found.append((start, k))
        if on and len(column) - start >= MIN_BOUT_FRAMES:
            found.append((start, len(column)))
        bouts.append(found)
    return bouts


def project(points_W: torch.Tensor, rotvec_CW: torch.Tensor, R_CW0: torch.Tensor,
            p_CW: torch.Tensor, K: torch.Tensor) -> torch.Tensor:
    """(T, P, 3) world points -> (V, T, P, 2) pixels in each of V cameras: camera v is
    R_CW = Rot(rotvec_CW[v]) R_CW0[v], p_CW[v], intrinsics K[v] (shapes (V, 3), (V, 3, 3),
    (V, 3), (V, 3, 3))."""
    p_C = _in_cameras(points_W, rotvec_CW, R_CW0, p_CW)[1]
    z = p_C[..., 2:].clamp(min=0.05)
    return (p_C[..., :2] / z) * _focal(K) + K[:, None, None, :2, 2]


def _in_cameras(points_W, rotvec_CW, R_CW0, p_CW):
    """The cameras' R_CW (V, 3, 3), and the points (T, P, 3) in each camera's axes (V, T, P, 3):
    turned only (p_WC) and placed (p_C)."""
    R_CW = axis_angle_to_matrix(rotvec_CW) @ R_CW0
    p_WC = torch.einsum("vij,tpj->vtpi", R_CW, points_W)
    return R_CW, p_WC + p_CW[:, None, None], p_WC


def _focal(K: torch.Tensor) -> torch.Tensor:
    return torch.stack([K[:, 0, 0], K[:, 1, 1]], -1)[:, None, None]      # (V, 1, 1, 2)


def share(weight: torch.Tensor) -> torch.Tensor:
    """sqrt(weight / its sum): residuals so scaled sum to a weighted mean of their squares."""
    return (weight / weight.sum().clamp(min=1e-9)).sqrt()


# The loss terms. Each returns residuals r whose sum of squares is the term (a mean of
# squares), so that a Gauss-Newton solve can use them as they are; the first dimension
# of each frame-wise term is its frame (of its first frame, for differences).

def reprojection(points_W, camera, obs_uv: torch.Tensor, confidence: torch.Tensor) -> torch.Tensor:
    """Confidence-weighted mean squared pixel error over every view: (T, V K, 2) px, view by
    view along the keypoints. camera: (rotvec_CW, R_CW0, p_CW, K) as `project` takes them;
    obs_uv (V, T, K, 2), confidence (V, T, K)."""
    r = share(confidence)[..., None] * (project(points_W, *camera) - obs_uv)
    return _views_along_keypoints(r)


def _views_along_keypoints(values: torch.Tensor) -> torch.Tensor:
    """(V, T, K, ...) -> (T, V K, ...): a frame's residuals of every view in one block."""
    moved = values.movedim(0, 1)
    return moved.reshape(moved.shape[0], -1, *moved.shape[3:])


def reprojection_jacobian(points_W, dpoints_W, camera, confidence: torch.Tensor, cameras_free: bool = True):
    """`reprojection`'s residuals by the frame's unknowns, (T, V K, 2, n), from the points'
    derivatives dpoints_W (T, K, 3, n); and by the cameras' rotation vectors and p_CW,
    (T, V K, 2, 6 V): columns as the cameras' unknowns are laid out, every view's rotation
    vector, then every view's p_CW (no columns where the cameras are held, not `cameras_free`)."""
    rotvec_CW, R_CW0, p_CW, K = camera
    R_CW, p_C, p_WC = _in_cameras(points_W, rotvec_CW, R_CW0, p_CW)
    V = len(R_CW)
    z = p_C[..., 2].clamp(min=0.05)
    f = _focal(K)                                                     # (V, 1, 1, 2)
    # d pixel / d p_C (V, T, K, 2, 3): f / z on the image axes, - f p / z^2 along the optical axis.
    d_pC = torch.zeros(p_C.shape[:-1] + (2, 3), dtype=p_C.dtype)
    d_pC[..., 0, 0], d_pC[..., 1, 1] = f[..., 0] / z, f[..., 1] / z
    d_pC[..., :, 2] = -f * p_C[..., :2] / z[..., None] ** 2
    d_pC = share(confidence)[..., None, None] * d_pC
    J_X = _views_along_keypoints(d_pC @ R_CW[:, None, None] @ dpoints_W)
    if not cameras_free:
        return J_X, J_X.new_zeros(J_X.shape[:-1] + (0,))
    # A change d of the rotation vector turns p_WC by J_l(rotvec) d (world-frame turn).
    d_rotvec = -d_pC @ skew(p_WC) @ left_jacobian(rotvec_CW)[:, None, None]
    # Each view's rows move with its own camera only.
    J_camera = p_C.new_zeros(p_C.shape[:-1] + (2, 2, V, 3))
    for v in range(V):
        J_camera[v, ..., 0, v, :] = d_rotvec[v]
        J_camera[v, ..., 1, v, :] = d_pC[v]
    return J_X, _views_along_keypoints(J_camera.flatten(-3))


def foot_velocity(foot_W: torch.Tensor, probability: torch.Tensor, rate: float) -> torch.Tensor:
    """Heel/toe squared speed, weighted by contact probability: (T-1, 4, 3) m/s."""
    return foot_velocity_scale(probability, rate)[..., None] * (foot_W[1:] - foot_W[:-1])


def foot_velocity_scale(probability: torch.Tensor, rate: float) -> torch.Tensor:
    """(T-1, 4) what `foot_velocity` multiplies each heel/toe step by (1/s)."""
    return share(0.5 * (probability[1:] + probability[:-1])) * rate


def bout_index(bouts, frames: int) -> torch.Tensor:
    """(T, 4) the number of the contact bout each heel/toe frame belongs to (bouts counted
    point by point, as `bouts` lists them), -1 outside every bout."""
    index = torch.full((frames, len(bouts)), -1, dtype=torch.long)
    count = 0
    for k, point_bouts in enumerate(bouts):
        for start, end in point_bouts:
            index[start:end, k] = count
            count += 1
    return index


def bout_centres(foot_W: torch.Tensor, index: torch.Tensor) -> torch.Tensor:
    """(B, 3) the mean heel/toe position of each contact bout (`bout_index`)."""
    inside = index >= 0
    count = int(index.max()) + 1 if inside.any() else 0
    total = foot_W.new_zeros(count, 3).index_add(0, index[inside], foot_W[inside])
    frames = foot_W.new_zeros(count).index_add(0, index[inside], foot_W.new_ones(int(inside.sum())))
    return total / frames[:, None]


def foot_slide(foot_W: torch.Tensor, index: torch.Tensor, centres: torch.Tensor) -> torch.Tensor:
    """Mean squared distance (m^2) of each heel/toe from its bout's centre, over the frames
    in contact: (T, 4, 3) m. `centres` (B, 3) are unknowns of their own: at their best,
    the bouts' means, this is the spread within each bout."""
    return foot_slide_scale(index)[..., None] * (foot_W - centres[index.clamp(min=0)])


def foot_slide_scale(index: torch.Tensor) -> torch.Tensor:
    """(T, 4) what `foot_slide` multiplies each heel/toe's distance by."""
    return share((index >= 0).to(torch.float64))


def flat_floor(foot_W: torch.Tensor, probability: torch.Tensor, rest_height: torch.Tensor,
               levels: torch.Tensor, index: torch.Tensor) -> torch.Tensor:
    """Heights of the heels/toes above their rest heights, less the level (of `levels` (L,))
    that each stands on (`index` (T, 4)), weighted by contact probability: (T, 4) m. At the
    best levels, their weighted means, this is the variance of the heights over contacts."""
    return share(probability) * (foot_W[..., 2] - rest_height - levels[index])


def foot_across(lateral_W: torch.Tensor, medial_W: torch.Tensor, heel_W: torch.Tensor,
                toe_W: torch.Tensor) -> torch.Tensor:
    """(..., 3) unit vector across each foot, medial to lateral, square to its heel-toe line.
    All inputs (..., 3)."""
    along = toe_W - heel_W
    along = along / along.norm(dim=-1, keepdim=True)
    across = lateral_W - medial_W
    across = across - (across * along).sum(-1, keepdim=True) * along
    return across / across.norm(dim=-1, keepdim=True)


def foot_roll(across_W: torch.Tensor, rest_rise: torch.Tensor, probability: torch.Tensor) -> torch.Tensor:
    """Roll (sin) of each foot while flat on the floor: the vertical component of its
    across-foot axis less the rest pose's, weighted by the probability that heel and toe
    are both down: (T, 2). across_W (T, 2, 3); rest_rise (2,); probability (T, 2)."""
    return share(probability) * (across_W[..., 2] - rest_rise)


def foot_roll_jacobian(lateral_W, medial_W, heel_W, toe_W, d_points, rest_rise, probability):
    """`foot_roll`'s residuals (T, 2) by the frame's unknowns, (T, 2, n): the across-foot
    axis's derivative by its four points times
    their derivatives d_points (T, 2, 4, 3, n) (lateral, medial, heel, toe)."""
    # Each foot's rise depends on its own four points only: one gradient of their sum gives all.
    points = torch.stack([lateral_W, medial_W, heel_W, toe_W], -2).detach().requires_grad_(True)  # (T, 2, 4, 3)
    with torch.enable_grad():
        foot_across(*points.unbind(-2))[..., 2].sum().backward()
    d_rise = points.grad
    return share(probability)[..., None] * torch.einsum("tfpa,tfpan->tfn", d_rise, d_points)


def lumbopelvic(body: BodyModel, rotations: torch.Tensor) -> torch.Tensor:
    """Departure of the lumbar flexion from LUMBAR_SHARE of the hips', its mean square the
    term: (T,) rad.

    Flexion is the rotation about the left-right axis (y at rest): + leans the trunk forward
    at the lumbar joint, - swings the thigh forward at a hip."""
    names = body.joint_names[1:]
    lumbar = rotations[:, names.index("lumbar"), 1]
    hips = -0.5 * (rotations[:, names.index("hip_r"), 1] + rotations[:, names.index("hip_l"), 1])
    return (lumbar - LUMBAR_SHARE * hips) / len(rotations) ** 0.5


def smoothness(joints_W: torch.Tensor, rate: float) -> torch.Tensor:
    """Joint linear velocities, their mean squared norm the term: (T-1, J, 3) m/s."""
    return (joints_W[1:] - joints_W[:-1]) * smoothness_scale(*joints_W.shape[:2], rate)


def pose_prior(rotations: torch.Tensor, reference: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """Departure of the rotations that `mask` (J-1, 3) picks from a reference pose's (both
    (T, J-1, 3) axis-angles), its mean square over those the term: (T, J-1, 3) rad."""
    return mask * (rotations - reference) / (len(rotations) * mask.sum()) ** 0.5


# The body's centre of mass as a fixed blend of the joint centres, from de Leva's (1996)
# segment masses and centres of mass (male): joint name -> share of the body mass carried
# there. The head's centre lies 0.4 of the lumbar-to-neck length beyond the neck, the trunk's
# 0.45 of the way from the neck to the hips' midpoint; a foot's and a hand's at their ankle
# and wrist.
_SEGMENTS_MASS = (  # (mass share, {joint: weight of the segment's centre})
    (0.0694, {"neck": 1.4, "lumbar": -0.4}),
    (0.4346, {"neck": 0.55, "hip_r": 0.225, "hip_l": 0.225}),
    *((0.1416, {f"hip_{s}": 0.59, f"knee_{s}": 0.41}) for s in "rl"),
    *((0.0433, {f"knee_{s}": 0.554, f"ankle_{s}": 0.446}) for s in "rl"),
    *((0.0137, {f"ankle_{s}": 1.0}) for s in "rl"),
    *((0.0271, {f"shoulder_{s}": 0.577, f"elbow_{s}": 0.423}) for s in "rl"),
    *((0.0162, {f"elbow_{s}": 0.543, f"wrist_{s}": 0.457}) for s in "rl"),
    *((0.0061, {f"wrist_{s}": 1.0}) for s in "rl"),
)


def centre_of_mass_weights(joint_names: list[str]) -> torch.Tensor:
    """(J,) the weights whose sum over the joint centres (J, 3) is the centre of mass."""
    weights = torch.zeros(len(joint_names), dtype=torch.float64)
    for mass, blend in _SEGMENTS_MASS:
        for joint, share_ in blend.items():
            weights[joint_names.index(joint)] += mass * share_
    return weights / weights.sum()


def flight_weight(probability: np.ndarray, min_frames: int = 3) -> np.ndarray:
    """(T,) how surely each frame is in flight: 1 less its most probable heel/toe contact,
    0 outside stretches of at least `min_frames` frames with no contact above CONTACT_OFF."""
    weight = np.zeros(len(probability))
    for a, b in true_runs(probability.max(axis=1) < CONTACT_OFF):
        if b - a >= min_frames:
            weight[a:b] = 1.0 - probability[a:b].max(axis=1)
    return weight


def ballistic(centre_W: torch.Tensor, flight: torch.Tensor, rate: float) -> torch.Tensor:
    """The centre of mass's acceleration less gravity's, where the body flies: (T-2, 3) m/s^2,
    second differences of the centre (T, 3) at frames 0..T-3 (of frames t, t+1, t+2), each
    weighted by the least `flight` (T,) (`flight_weight`) of its three frames, so that none
    reaches into a landing's impact; their weighted mean square the term."""
    gravity = torch.tensor([0.0, 0.0, -GRAVITY], dtype=centre_W.dtype)
    acceleration = (centre_W[2:] - 2 * centre_W[1:-1] + centre_W[:-2]) * rate ** 2
    return ballistic_scale(flight)[:, None] * (acceleration - gravity)


def ballistic_scale(flight: torch.Tensor) -> torch.Tensor:
    """(T-2,) what `ballistic` multiplies each second difference by (before rate^2)."""
    return share(torch.minimum(torch.minimum(flight[:-2], flight[1:-1]), flight[2:]))


def smoothness_scale(frames: int, joints: int, rate: float) -> float:
    """What `smoothness` multiplies each joint's step by (1/s)."""
    return rate / ((frames - 1) * joints) ** 0.5
