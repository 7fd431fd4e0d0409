"""The refinement stage on synthetic keypoints of a known body, and its bad input."""

import dataclasses
import json

import numpy as np
import pytest
import torch
from scipy.spatial.transform import Rotation

from drakecap.app.cli import main
from drakecap.body import fit
from drakecap.body.model import GROUPS, BodyModel
from drakecap.camera import Camera
from drakecap.io.keypoints_file import LANDMARK_NAMES, Keypoints
from drakecap.io.opensim_files import read_trc
from drakecap.refine import RefineResult, run_refine
from helpers import RATE, synthetic_phone, synthetic_walk



@pytest.fixture(scope="module")
def scene(tmp_path_factory):
    folder = tmp_path_factory.mktemp("scene")
    body = BodyModel()
    shape, joints, points = synthetic_walk(body, 75, 1.75)
    keypoints, camera = synthetic_phone(body, points, np.random.default_rng(0))
    keypoints.save(folder / "keypoints.npz")
    # The phone's intrinsics only, as a phone gives them; camera_calibrated.yaml has the
    # extrinsics too, as a lab's calibration would.
    dataclasses.replace(camera, R_CW=None, p_CW=None).save(folder / "camera.yaml")
    camera.save(folder / "camera_calibrated.yaml")
    return folder, body, joints


def _aligned_error(ours: np.ndarray, truth: np.ndarray) -> np.ndarray:
    """Per-frame distance after the best rotation about z and translation (the world's
    heading and origin are the refinement's own)."""
    a, b = ours - ours.mean(0), truth - truth.mean(0)
    u, _, vt = np.linalg.svd(a[:, :2].T @ b[:, :2])
    R = np.eye(3)
    R[:2, :2] = (u @ vt).T
    return np.linalg.norm(a @ R.T - b, axis=1)


def test_refinement_recovers_thesynthetic_walk(scene, tmp_path):
    folder, body, joints = scene
    report = run_refine(folder / "keypoints.npz", folder / "camera.yaml", 1.75, tmp_path / "out",
                        activity="walking", progress=False).report
    out = tmp_path / "out"
    assert sorted(p.name for p in out.iterdir()) == ["contacts.csv", "markers.trc", "refine_report.json",
                                                    "refined.npz", "settings.yaml", "static.trc"]
    # The settings it ran with, resolved, read back as a settings file gives the same.
    from drakecap.config import load_config

    assert load_config(str(out / "settings.yaml")).refine == load_config("walking").refine
    assert report["final"]["reprojection_px"]["mean"] < report["initial"]["reprojection_px"]["mean"]
    assert report["final"]["reprojection_px"]["mean"] < 3.0
    assert report["height_of_body_m"] == pytest.approx(1.75, abs=0.01)
    refined = np.load(out / "refined.npz")
    loaded = RefineResult.load(out)
    np.testing.assert_array_equal(loaded.refined.root_position, refined["root_position"])
    assert loaded.refined.height == pytest.approx(report["height_of_body_m"], abs=1e-4)
    assert loaded.report == json.loads((out / "refine_report.json").read_text())
    pelvis_error = _aligned_error(refined["root_position"], joints[:, 0])
    assert pelvis_error.mean() < 0.05
    # The floor is found: the pelvis stands at its height above it.
    assert np.median(refined["root_position"][:, 2]) == pytest.approx(np.median(joints[:, 0, 2]), abs=0.04)
    markers = read_trc(out / "markers.trc")
    assert markers.names == body.marker_names and markers.rate == RATE
    assert len(read_trc(out / "static.trc").time) == 10
    stages = json.loads((out / "refine_report.json").read_text())["stages"]
    for stage in stages.values():
        assert stage["objective"]["after"] < stage["objective"]["before"]
    assert stages["pose"]["reprojection"]["after"] < stages["pose"]["reprojection"]["before"]
    header = (out / "contacts.csv").read_text().splitlines()[0]
    assert header.startswith("time,right_heel_probability")


def test_a_landmark_left_out_of_usable_frames_is_bridged(scene, tmp_path):
    """Another keypoint generator may leave a landmark of a usable frame out (NaN), in 2D or
    3D: the refinement bridges it from the frames around, as it does a frame without anyone."""
    folder, body, joints = scene
    keypoints = Keypoints.load(folder / "keypoints.npz")
    hip = LANDMARK_NAMES.index("left_hip")
    keypoints.world[10:12, hip] = np.nan
    keypoints.pixels[30, LANDMARK_NAMES.index("right_knee"), :2] = np.nan
    keypoints.save(tmp_path / "gaps.npz")
    report = run_refine(tmp_path / "gaps.npz", folder / "camera.yaml", 1.75, tmp_path / "out",
                        activity="walking", progress=False, refine=False).report
    assert np.isfinite(report["final"]["reprojection_px"]["mean"])
    assert np.isfinite(np.load(tmp_path / "out" / "refined.npz")["joints"]).all()


def test_no_refine_writes_the_initial_estimate(scene, tmp_path, capsys):
    folder, _, _ = scene
    out = tmp_path / "cv"
    assert main(["refine", str(folder / "keypoints.npz"), "--camera", str(folder / "camera.yaml"),
                 "--height", "1.75", "--no-refine", "-o", str(out), "--quiet"]) == 0
    report = json.loads((out / "refine_report.json").read_text())
    assert report["refined"] is False and report["stages"] == {}
    assert "initial estimate" in capsys.readouterr().out


@pytest.mark.parametrize("args,message", [
    (["--height", "175"], "outside 0.5-2.5 m"),
    (["--height", "1.75", "--config", "typo.yaml"], "unknown key"),
])
def test_bad_input_is_refused_and_nothing_written(scene, tmp_path, capsys, args, message):
    folder, _, _ = scene
    (tmp_path / "typo.yaml").write_text("refine:\n  iteratons: 20\n")
    args = [a.replace("typo.yaml", str(tmp_path / "typo.yaml")) for a in args]
    out = tmp_path / "out"
    assert main(["refine", str(folder / "keypoints.npz"), "--camera", str(folder / "camera.yaml"),
                 *args, "-o", str(out), "--quiet"]) == 2
    assert message in capsys.readouterr().err
    assert not out.exists()


def test_keypoints_and_camera_of_different_videos_are_refused(scene, tmp_path, capsys):
    folder, _, _ = scene
    other = Camera.load(folder / "camera.yaml").scaled_to(540, 960)
    other.save(tmp_path / "camera.yaml")
    assert main(["refine", str(folder / "keypoints.npz"), "--camera", str(tmp_path / "camera.yaml"),
                 "--height", "1.75", "-o", str(tmp_path / "out"), "--quiet"]) == 2
    assert "not the same video" in capsys.readouterr().err


def test_contact_bouts_need_hysteresis():
    p = np.array([0.1, 0.7, 0.5, 0.55, 0.7, 0.3, 0.5, 0.65, 0.7, 0.7, 0.1])[:, None]
    assert fit.contact_bouts(p) == [[(1, 5), (7, 10)]]
    assert fit.contact_bouts(np.array([[0.1], [0.9], [0.2]])) == [[]]      # one frame is no bout


def test_contacts_follow_the_still_keypoints_despite_a_creeping_3d_foot():
    """A stance foot whose 3D estimate creeps at 0.5 m/s and bobs by 4 cm (as
    on video) is still found down while its keypoint is still in the image;
    the swinging foot, moving 3 body sizes per second, is not."""
    T = 90
    rng = np.random.default_rng(1)
    stance = (np.arange(T) // 30) % 2 == 0                  # right foot down 0-1 s and 2-3 s
    image_speed = np.where(stance, 0.2, 3.0)[:, None] * np.ones((T, 4))
    image_speed[:, 2:] = np.where(stance, 3.0, 0.2)[:, None]  # the left foot the other way round
    foot_W = np.zeros((T, 4, 3))
    foot_W[:, :, 0] = 0.5 * np.arange(T)[:, None] / RATE      # everything creeps forwards
    foot_W[:, :, 2] = 0.04 * rng.random((T, 4))
    foot_W[~stance, :2, 2] += 0.15                            # the right foot swings high
    foot_W[stance, 2:, 2] += 0.15
    probability = fit.contact_probabilities(foot_W, np.zeros(4), image_speed, RATE, 6.0)
    down = probability > 0.5
    settled = np.r_[5:25, 35:55, 65:85]                      # away from the switches
    assert (down[settled, :2] == stance[settled, None]).all()
    assert (down[settled, 2:] == ~stance[settled, None]).all()
    flying = foot_W.copy()
    flying[:, :, 2] += 0.3                                    # a jump: both feet far off the floor
    assert (fit.contact_probabilities(flying, np.zeros(4), image_speed, RATE, 6.0) < 0.1).all()


def test_foot_image_speed_is_in_body_sizes_per_second():
    T = 10
    uv = np.zeros((T, 33, 2))
    names = fit.N
    uv[:, [names.index("left_shoulder"), names.index("right_shoulder")], 1] = -500.0   # 500 px tall
    feet = [names.index(n) for n in ("right_heel", "right_foot_index", "left_heel", "left_foot_index")]
    uv[:, :, 0] = 100.0 * np.arange(T)[:, None]           # the body crosses at 100 px per frame
    uv[:, feet[2:], 0] = 0.0                                  # but for a left foot kept still
    uv[:, feet[2:], 1] = uv[:, feet[:2], 1]
    obs = fit.Observations(uv, np.ones((T, 33)), np.zeros((T, 33, 3)), np.eye(3), np.arange(T) / RATE, RATE)
    speed = fit.foot_image_speed(obs)
    size = np.hypot(50.0 * np.arange(T), 500.0)              # shoulders to the feet's mean
    np.testing.assert_allclose(speed[:, :2], np.repeat(100.0 * RATE / size[:, None], 2, axis=1), rtol=1e-9)
    np.testing.assert_allclose(speed[:, 2:], 0.0, atol=1e-9)


def test_floor_of_a_walk_takes_its_tilt_across_the_path_from_the_body():
    """A 3 m walk whose right heel and toe keypoints sit 1.5 cm higher on the foot than the
    left's: a plane through the footprints tilts 4 deg across the path; the floor takes that
    tilt from the body's vertical and the slope along the path from the walk."""
    from scipy.spatial.transform import Rotation

    rng = np.random.default_rng(3)
    R_CW_true = Rotation.from_euler("xyz", [-100, 5, 30], degrees=True).as_matrix()  # W axes in C
    x = np.linspace(0.0, 3.0, 90)                            # pelvis along W's x, 1 m/s at 30 fps
    step = 0.7
    feet_W = np.zeros((len(x), 4, 3))                        # right heel, toe, left heel, toe
    for foot, (offset, y, lift) in enumerate(((0.0, -0.1, 0.015), (step / 2, 0.1, 0.0))):
        footprint = np.floor((x + offset) / step) * step - offset  # the last one planted
        for k, dx in enumerate((-0.05, 0.15)):
            feet_W[:, 2 * foot + k] = np.column_stack([footprint + dx, np.full_like(x, y), np.full_like(x, lift)])
    feet_W += rng.normal(0, 0.002, feet_W.shape)
    pelvis_W = np.column_stack([x, np.zeros_like(x), np.full_like(x, 0.9)])
    origin_C = np.array([0.0, 1.0, 5.0])
    foot_C, pelvis_C = feet_W @ R_CW_true.T + origin_C, pelvis_W @ R_CW_true.T + origin_C
    up_true = R_CW_true[:, 2]
    # The body's vertical: 2 deg off, tipped along the path (legs swinging), true across it.
    up_C = Rotation.from_rotvec(np.radians(2) * R_CW_true[:, 1]).apply(up_true)
    R_CW, _, how = fit.floor_frame(foot_C, up_C, pelvis_C)
    assert "path" in how
    assert np.degrees(np.arccos(np.clip(R_CW[:, 2] @ up_true, -1.0, 1.0))) < 0.5



def test_a_hidden_limb_is_posed_from_the_networks_guess():
    """BlazePose's landmarks of a limb it cannot see (low visibility) still bend it: the
    world-landmark fit follows them rather than leaving the knee near the straight rest pose."""
    body = BodyModel()
    T = 60
    _, _, points = synthetic_walk(body, T, 1.75)
    R_CW = np.array([[0.0, -1.0, 0.0], [0.0, 0.0, -1.0], [1.0, 0.0, 0.0]])   # looking along x
    p_C = points[:, body.keypoint_index] @ R_CW.T
    world = p_C - p_C[:, [23, 24]].mean(1, keepdims=True)
    confidence = np.tile(fit.KEYPOINT_WEIGHTS, (T, 1))
    left_leg = [i for i, n in enumerate(fit.N) if n.startswith("left_") and
                any(k in n for k in ("knee", "ankle", "heel", "foot"))]
    confidence[:, left_leg] *= 0.2
    obs = fit.Observations(np.zeros((T, 33, 2)), confidence, world, np.eye(3), np.arange(T) / RATE, RATE)
    posed = fit.fit_to_world_landmarks(body, np.full(len(GROUPS), np.log(1.75 / body.template_height)),
                                       obs.world, obs.confidence)
    knee = body.joint_names.index("knee_l") - 1
    phase = 2 * np.pi * 0.9 * np.arange(T) / RATE
    error = np.degrees(np.abs(posed["rotations"][:, knee, 1] - 0.5 * (1 - np.cos(phase))))
    assert error.mean() < 2.0


def test_foot_roll_is_a_flat_foots_tilt_across_its_width():
    """Zero for a foot level across its width whatever its heading and pitch (less the rest
    pose's own tilt), sin^2 of the roll where heel and toe are down, nothing in the air."""
    body = BodyModel()
    rest = body.rest(torch.zeros(len(GROUPS), dtype=torch.float64))[1][0]
    foot = rest[[body.point_names.index(n) for n in ("r_5meta", "r_bigtoe", "right_heel", "right_foot_index")]]
    rest_rise = fit.foot_across(*foot[:, None])[:, 2]

    def roll(yaw, pitch, angle, down):
        R = torch.tensor(Rotation.from_euler("ZYX", [yaw, pitch, angle]).as_matrix())
        across = fit.foot_across(*(foot @ R.T)[:, None, None])
        return float((fit.foot_roll(across, rest_rise, torch.full((1, 1), down, dtype=torch.float64)) ** 2).sum())

    assert roll(0.7, 0.3, 0.0, 1.0) < np.sin(np.radians(0.5)) ** 2
    assert roll(0.7, 0.3, 0.2, 1.0) ** 0.5 == pytest.approx(np.sin(0.2), rel=0.1)
    assert roll(0.7, 0.3, 0.2, 0.0) == 0.0


def _stage_problems(scene, calibrated: bool = False):
    from drakecap import refine
    from drakecap.config import load_config

    folder, body, _ = scene
    settings = load_config("walking").refine
    camera = Camera.load(folder / ("camera_calibrated.yaml" if calibrated else "camera.yaml"))
    obs = fit.observations(Keypoints.load(folder / "keypoints.npz"), camera, settings.filter_hz)
    state = refine._initial_estimate(body, obs, 1.75, settings, camera)
    return body, state, obs, settings, refine


@pytest.mark.parametrize("calibrated", [False, True])
def test_the_stages_derivatives_are_those_of_their_terms(scene, calibrated):
    """Each stage's hand-made derivatives (the skeleton's Jacobian through each term)
    against Torch's forward mode through the terms themselves, away from the start; with
    the camera free, and held by a calibration."""
    from drakecap.solvers.least_squares import LeastSquares, _ForwardMode

    body, state, obs, _, refine = _stage_problems(scene, calibrated)
    assert state["camera_known"] == calibrated
    generator = torch.Generator().manual_seed(3)
    for problem in (refine._shape_problem(body, state, [obs], 1.75), refine._pose_problem(body, state, [obs])):
        X = problem.X + 0.05 * torch.randn(problem.X.shape, generator=generator, dtype=torch.float64)
        g = problem.g + 0.01 * torch.randn(problem.g.shape, generator=generator, dtype=torch.float64)
        names = problem.terms(X, g)
        given = problem.linearize(X, g)
        expected = _ForwardMode(LeastSquares(problem.terms, dict.fromkeys(names, 1.0), X, g), X, g)(X, g)
        assert set(given) == set(expected)
        for name, block in expected.items():
            mine = given[name]
            torch.testing.assert_close(mine.r.reshape(block.r.shape), block.r)
            if block.J_X is not None:
                torch.testing.assert_close(mine.J_X.reshape(block.J_X.shape), block.J_X, atol=1e-9, rtol=1e-7,
                                           msg=lambda m: f"{name}: {m}")
            J_g = torch.zeros_like(block.J_g)
            J_g[..., mine.columns] = mine.J_g.reshape(block.J_g.shape[:-1] + (-1,))
            torch.testing.assert_close(J_g, block.J_g, atol=1e-9, rtol=1e-7)


def test_keypoint_shifts_do_not_take_up_the_held_poses_error(scene):
    """Stage 1 holds the pose. With the knees held 20 deg off, free keypoint shifts move the
    legs' keypoints to where the wrong pose reprojects best; the keypoint_shift term keeps
    them near the template's places, and weighted as shipped still learns most of a constant
    3 cm offset of the knee keypoints (a detector's own definition of the knee)."""
    from drakecap import refine

    body, state, obs, settings, _ = _stage_problems(scene)
    knees = [body.joint_names.index(n) - 1 for n in ("knee_r", "knee_l")]
    legs = [i for i, n in enumerate(LANDMARK_NAMES) if any(k in n for k in ("knee", "ankle", "heel", "foot"))]

    def shifts(trial_state, observations, weight):
        trial = {k: (v.clone() if isinstance(v, torch.Tensor) else v) for k, v in trial_state.items()}
        problem = refine._shape_problem(body, trial, [observations], 1.75)
        _, g, _ = refine._minimise(problem, dict(settings.stage1.__dict__, keypoint_shift=weight), settings,
                                   "test", False)
        return problem.globals.unpack(g)["keypoint_shift"]

    wrong = {**state, "rotations": state["rotations"].clone()}
    wrong["rotations"][:, knees, 1] += np.radians(20.0)
    free, held = (float(shifts(wrong, obs, w)[legs].norm(dim=1).mean()) for w in (0.0, 100.0))
    assert held < 0.005 and free > 0.03
    # The knees' keypoints 3 cm along the image's x in every frame (the camera is 4 m away).
    offset = obs.uv.copy()
    kneepoints = [LANDMARK_NAMES.index(n) for n in ("left_knee", "right_knee")]
    offset[:, kneepoints, 0] += 0.03 * obs.K[0, 0] / 4.0
    learned = shifts(state, dataclasses.replace(obs, uv=offset), settings.stage1.keypoint_shift)
    other = [i for i in range(33) if i not in kneepoints]
    knee_shift = learned[kneepoints].norm(dim=1)
    assert float(knee_shift.min()) > 0.015 and float(knee_shift.mean()) > 5 * float(learned[other].norm(dim=1).mean())


def test_the_pose_prior_holds_what_2d_sees_least_near_the_3d_fit_or_neutral(scene):
    """Weighted, it keeps the hips' flexion and adduction and the ankles' rotations near the
    fit to the 3D landmarks, and the thighs' twist and the lumbar joint's twist and side bend
    (each started 10 deg off) near neutral; the knees, which it leaves alone, move as freely
    as without it."""
    from drakecap import refine

    body, state, obs, settings, _ = _stage_problems(scene)
    index = {name: body.joint_names.index(name) - 1 for name in body.joint_names[1:]}
    neutral = [(index[joint], axis) for joint, axes in refine.PRIOR_NEUTRAL.items() for axis in axes]
    to_fit = [(index[joint], axis) for joint, axes in refine.PRIOR_FIT.items() for axis in axes]
    rows, columns = (list(v) for v in zip(*neutral))
    state["rotations"][:, rows, columns] = np.radians(10.0)
    start = state["rotations"].clone()
    knees = [index[n] for n in ("knee_r", "knee_l")]
    moved = {}
    for weight in (0.0, 1000.0):
        trial = {k: (v.clone() if isinstance(v, torch.Tensor) else v) for k, v in state.items()}
        problem = refine._pose_problem(body, trial, [obs])
        X, _, _ = refine._minimise(problem, dict(settings.stage2.__dict__, pose_prior=weight), settings,
                                   "test", False)
        rotations = problem.frames.unpack(X)[2]
        change = (rotations - start).abs()
        moved[weight] = (float(np.mean([change[:, j, a].mean() for j, a in to_fit])),
                         float(change[:, knees, 1].mean()),
                         float(rotations[:, rows, columns].abs().mean()))
    assert moved[1000.0][0] < 0.2 * moved[0.0][0]
    assert moved[1000.0][1] > 0.5 * moved[0.0][1]
    assert moved[1000.0][2] < 0.2 * np.radians(10.0) < moved[0.0][2]


def test_a_calibrations_floor_and_camera_are_used_and_ignored_on_request(scene, tmp_path):
    """With extrinsics, the world is the calibration's (its vertical, the camera held where it
    is, the floor's level where the heels stand: the walker's floor is the calibration's, so
    it moves less than a centimetre); --ignore-extrinsics estimates them from the body as
    without."""
    folder, body, joints = scene
    calibrated = Camera.load(folder / "camera_calibrated.yaml")
    out = {}
    for name, args in (("used", []), ("ignored", ["--ignore-extrinsics"])):
        assert main(["refine", str(folder / "keypoints.npz"), "--camera", str(folder / "camera_calibrated.yaml"),
                     "--height", "1.75", "--activity", "walking", "-o", str(tmp_path / name), "--quiet", *args]) == 0
        out[name] = (np.load(tmp_path / name / "refined.npz"),
                     json.loads((tmp_path / name / "refine_report.json").read_text()))
    refined, report = out["used"]
    assert "calibration's extrinsics" in report["floor_from"] and abs(report["floor_moved_m"]) < 0.01
    np.testing.assert_allclose(refined["R_CW"][0], calibrated.R_CW, atol=1e-9)
    # Moved only along the world's vertical, by the floor's lift.
    np.testing.assert_allclose(refined["p_CW"][0], calibrated.p_CW + report["floor_moved_m"] * calibrated.R_CW[:, 2],
                               atol=1e-4)
    # The calibration's world is the truth's: the pelvis is where it was, not only up to a turn.
    assert np.linalg.norm(refined["root_position"] - joints[:, 0], axis=1).mean() < 0.05
    refined, report = out["ignored"]
    assert "calibration" not in report["floor_from"]
    assert np.abs(refined["R_CW"][0] - calibrated.R_CW).max() > 1e-3


def _swapped(keypoints: Keypoints, rows: slice) -> Keypoints:
    """The keypoints with every left and right landmark exchanged in `rows`, as BlazePose
    labels a person it takes for one facing the other way."""
    swaps = np.zeros((len(keypoints.times), 2), bool)
    swaps[rows] = True
    return dataclasses.replace(keypoints, pixels=fit.unswap(keypoints.pixels, swaps),
                               world=fit.unswap(keypoints.world, swaps))


def test_a_stretch_of_swapped_sides_is_put_back(scene, tmp_path):
    folder, _, joints = scene
    keypoints = Keypoints.load(folder / "keypoints.npz")
    swapped = _swapped(keypoints, slice(30, 50))
    found = fit.side_swaps(swapped.world, swapped.usable)
    expected = np.zeros(len(found), bool)
    expected[30:50] = True
    np.testing.assert_array_equal(found, np.column_stack([expected, expected]))
    assert not fit.side_swaps(keypoints.world, keypoints.usable).any()
    # Hips squeezed together at the stretch's end give no heading: the legs go with the shoulders.
    squeezed = swapped.world.copy()
    hips = [23, 24]
    squeezed[45:50, hips] = squeezed[45:50, hips].mean(1, keepdims=True)
    np.testing.assert_array_equal(fit.side_swaps(squeezed, swapped.usable), np.column_stack([expected, expected]))
    swapped.save(tmp_path / "swapped.npz")
    (tmp_path / "off.yaml").write_text("refine:\n  unswap_sides: false\n")
    errors = {}
    for name, config in (("on", None), ("off", tmp_path / "off.yaml")):
        report = run_refine(tmp_path / "swapped.npz", folder / "camera.yaml", 1.75, tmp_path / name,
                            activity="walking", config_path=config, progress=False).report
        refined = np.load(tmp_path / name / "refined.npz")
        T, J = joints.shape[:2]
        errors[name] = _aligned_error(refined["joints"].reshape(-1, 3),
                                      joints.reshape(-1, 3)).reshape(T, J)[30:50].mean()
        assert report["sides_swapped_frames"] == ({"upper_body": 20, "legs": 20} if config is None
                                                  else {"upper_body": 0, "legs": 0})
    assert errors["on"] < 0.05 < errors["off"]


def test_a_person_turning_round_keeps_their_sides():
    """A half turn in 0.5 s (a quick one; 30 frames at 60 Hz) is a turn, not a swap."""
    body = BodyModel()
    T = 90
    shape = torch.full((len(GROUPS),), np.log(1.75 / body.template_height), dtype=torch.float64)
    yaw = np.pi * np.clip((np.arange(T) - 30) / 30, 0, 1)
    root = torch.tensor(np.column_stack([np.zeros(T), np.zeros(T), yaw]))
    pelvis = torch.tensor([[0.0, 0.2, 0.93]]).double().expand(T, 3)
    with torch.no_grad():
        _, points = body(shape, root, pelvis, torch.zeros(T, body.n_joints - 1, 3, dtype=torch.float64))
    keypoints, _ = synthetic_phone(body, points.numpy(), np.random.default_rng(1))
    assert not fit.side_swaps(keypoints.world, keypoints.usable).any()
