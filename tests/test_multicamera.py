"""Several calibrated cameras: triangulation, synchronisation, the refinement from every view,
and their bad input."""

import dataclasses
import json

import numpy as np
import pytest

from drakecap.app.cli import main
from drakecap.body.model import BodyModel
from drakecap.camera import Camera, match_cameras
from drakecap.io.keypoints_file import Keypoints
from drakecap.sync import estimate_offsets, synchronise
from drakecap.triangulation import triangulate, view_agreement
from helpers import RATE, synthetic_phone, synthetic_walk

PEOPLE = ("520,800", "510,820")       # a pixel on the man in cam02 and in cam01 of the 4-camera clip
# Phones round a walk along x (4 m away, 1.3 m high): at +45 deg, -45 deg and side-on (the
# three the tests use), and from behind at 45 deg.
EYES = [(2.83, 2.83 + 0.2, 1.3), (2.83, -2.83 + 0.2, 1.3), (0.0, 4.2, 1.1), (-2.83, 2.83 + 0.2, 1.2)]


def _cameras(count=3, f=1400.0):
    """`count` of EYES as (K, R_CW, p_CW), looking at (0, 0.2, 0.9)."""
    cameras = []
    for eye in EYES[:count]:
        eye = np.array(eye)
        z = np.array([0.0, 0.2, 0.9]) - eye
        z /= np.linalg.norm(z)
        x = np.cross(z, [0, 0, 1.0])
        x /= np.linalg.norm(x)
        R = np.stack([x, np.cross(z, x), z])
        cameras.append((np.array([[f, 0, 540], [0, f, 960], [0, 0, 1.0]]), R, -R @ eye))
    return cameras


def _seen(points, cameras, rng=None, noise_px=0.0):
    """points (T, K, 3) -> uv (V, T, K, 2) in each camera."""
    uv = []
    for K, R, p in cameras:
        p_C = points @ R.T + p
        projected = p_C[..., :2] / p_C[..., 2:] * K[0, 0] + K[:2, 2]
        uv.append(projected + (rng.normal(0, noise_px, projected.shape) if noise_px else 0.0))
    return np.stack(uv)


def _triangulated(uv, cameras, confidence=None):
    K, R, p = (np.stack(c) for c in zip(*cameras))
    return triangulate(uv, np.full(uv.shape[:3], 0.9) if confidence is None else confidence, K, R, p)


def test_triangulation_is_exact_then_noisy_then_drops_an_outlier_view():
    rng = np.random.default_rng(0)
    points = rng.uniform([-0.5, -0.3, 0.0], [0.5, 0.7, 1.8], (20, 33, 3))
    cameras = _cameras()
    exact = _triangulated(_seen(points, cameras), cameras)
    np.testing.assert_allclose(exact.points, points, atol=1e-8)
    assert exact.used.all() and np.nanmax(exact.error_px) < 1e-5
    noisy = _triangulated(_seen(points, cameras, rng, 1.0), cameras)
    error = np.linalg.norm(noisy.points - points, axis=-1)
    assert np.median(error) < 0.005 and noisy.used.all()
    # One view's keypoint on the wrong limb, 80 px off, at a tenth of the points.
    uv = _seen(points, cameras, rng, 1.0)
    wrong = rng.random((20, 33)) < 0.1
    uv[2][wrong] += [80.0, -40.0]
    robust = _triangulated(uv, cameras)
    assert not robust.used[2][wrong].any() and robust.used[:2][:, wrong].all()
    assert robust.used[2][~wrong].mean() > 0.98
    assert np.linalg.norm(robust.points - points, axis=-1)[wrong].max() < 0.02
    # Two views left: a keypoint only one view sees confidently is not triangulated.
    confidence = np.full((2, 20, 33), 0.9)
    confidence[1, :5, 0] = 0.2
    two = _triangulated(_seen(points, cameras[:2]), cameras[:2], confidence)
    assert np.isnan(two.points[:5, 0]).all() and (two.views[:5, 0] == 0).all()
    assert np.isfinite(two.points[5:]).all()


def test_a_view_whose_calibration_is_off_disagrees_with_the_others():
    """Each view against the points two others triangulate: exact views agree to a
    millipixel. One of four phones panned 1 deg from its calibration sits about f x 1 deg
    (24 px) from where every pair of the others puts the points, by a steady offset, and the
    others agree with the pair it is not in; of three, the fault is in every view's one pair,
    so three views tell that the rig disagrees, not which camera."""
    rng = np.random.default_rng(1)
    points = rng.uniform([-0.5, -0.3, 0.0], [0.5, 0.7, 1.8], (20, 33, 3))
    cameras = _cameras(4)
    K, R, p = (np.stack(c) for c in zip(*cameras))
    confidence = np.full((4, 20, 33), 0.9)
    exact = view_agreement(_seen(points, cameras), confidence, K, R, p)
    assert all(view["median_px"] < 1e-3 and view["points"] == 20 * 33 for view in exact)
    angle = np.radians(1.0)
    pan = np.array([[np.cos(angle), 0, np.sin(angle)], [0, 1, 0], [-np.sin(angle), 0, np.cos(angle)]])
    filmed = cameras[:2] + [(cameras[2][0], pan @ cameras[2][1], pan @ cameras[2][2])] + cameras[3:]
    off = view_agreement(_seen(points, filmed), confidence, K, R, p)      # against the calibration
    medians = [view["median_px"] for view in off]
    assert 15.0 < medians[2] < 35.0 and max(medians[:2] + medians[3:]) < 1e-3
    assert np.linalg.norm(off[2]["offset_px"]) > 0.8 * medians[2]     # steady, not scatter
    three = view_agreement(_seen(points, filmed[:3]), confidence[:3], K[:3], R[:3], p[:3])
    assert min(view["median_px"] for view in three) > 15.0
    assert view_agreement(_seen(points, cameras[:2]), confidence[:2], K[:2], R[:2], p[:2]) == [None, None]


@pytest.fixture(scope="module")
def views(tmp_path_factory):
    """Three phones' keypoints and calibrated camera files of one synthetic walk."""
    folder = tmp_path_factory.mktemp("views")
    body = BodyModel()
    _, joints, points = synthetic_walk(body, 75, 1.75)
    rng = np.random.default_rng(1)
    paths = []
    for k, eye in enumerate(EYES[:3]):
        keypoints, camera = synthetic_phone(body, points, rng, eye=eye)
        keypoints.save(folder / f"k{k}.npz")
        camera.save(folder / f"c{k}.yaml")
        paths.append((folder / f"k{k}.npz", folder / f"c{k}.yaml"))
    return folder, paths, joints


def test_the_offset_of_a_shifted_pair_is_estimated(views):
    """The second video started 9 frames before the first: its frame 9 is the first's 0. The
    walk is strictly periodic, which any lag of a whole step would match as well: the person
    also crouches once (both views see it)."""
    _, paths, _ = views
    first, second = (Keypoints.load(p) for p, _ in paths[:2])
    for keypoints in (first, second):
        keypoints.pixels[..., 1] += 60.0 * np.exp(-((keypoints.times - 1.2) / 0.2) ** 2)[:, None]
    cut = dataclasses.replace(first, times=first.times[:-9], frame_index=first.frame_index[:-9],
                              **{f: getattr(first, f)[9:] for f in ("pixels", "world", "box", "presence",
                                                                     "usable", "reason")})
    offsets, correlation = estimate_offsets([cut, second])
    assert offsets[1] == pytest.approx(9 / RATE, abs=0.5 / RATE) and correlation[1] > 0.8
    synced = synchronise([cut, second], auto=True)
    assert len(synced.keypoints[0].times) == len(synced.keypoints[1].times) == 66
    np.testing.assert_allclose(synced.keypoints[1].pixels, second.pixels[9:], atol=1e-9)
    # Given as frames or seconds, the same.
    for given in (["0", "9"], ["0s", f"{9 / RATE}s"]):
        assert synchronise([cut, second], offsets=given).offsets_s[1] == pytest.approx(9 / RATE)


def test_a_negative_offset_in_seconds_is_a_value_on_the_command_line(views, tmp_path):
    """The first video started later than the second: the second's offset is negative, and
    "-0.3s" is read as its value, not as an option."""
    _, paths, _ = views
    first, second = (Keypoints.load(p) for p, _ in paths[:2])
    late = dataclasses.replace(first, times=first.times[:-9], frame_index=first.frame_index[:-9],
                               **{f: getattr(first, f)[9:] for f in ("pixels", "world", "box", "presence",
                                                                      "usable", "reason")})
    second.save(tmp_path / "second.npz")
    late.save(tmp_path / "late.npz")
    assert main(["refine", str(tmp_path / "second.npz"), str(tmp_path / "late.npz"), "--camera",
                 str(paths[1][1]), str(paths[0][1]), "--offsets", "0", "-0.3s", "--height", "1.75",
                 "-o", str(tmp_path / "out"), "--quiet"]) == 0
    report = json.loads((tmp_path / "out" / "refine_report.json").read_text())
    assert report["sync"]["offsets_s"] == [0.0, -0.3] and report["frames"] == 66


def test_videos_of_different_rates_are_resampled_to_the_slowest(views):
    _, paths, _ = views
    first, second = (Keypoints.load(p) for p, _ in paths[:2])
    half = dataclasses.replace(second, times=second.times[::2], frame_index=second.frame_index[::2],
                               **{f: getattr(second, f)[::2] for f in ("pixels", "world", "box", "presence",
                                                                        "usable", "reason")})
    synced = synchronise([first, half], offsets=["0", "0"])
    np.testing.assert_allclose(synced.keypoints[0].times, half.times, atol=1e-9)
    np.testing.assert_allclose(synced.keypoints[0].pixels, first.pixels[::2], atol=1e-9)


def test_two_cameras_recover_the_walk_better_than_one(views, tmp_path):
    folder, paths, joints = views
    reports, errors = {}, {}
    for name, chosen in (("one", paths[:1]), ("two", paths[:2])):
        keypoints, cameras = zip(*chosen)
        assert main(["refine", *map(str, keypoints), "--camera", *map(str, cameras), "--height", "1.75",
                     "--activity", "walking", "-o", str(tmp_path / name), "--quiet"]) == 0
        refined = np.load(tmp_path / name / "refined.npz")
        reports[name] = json.loads((tmp_path / name / "refine_report.json").read_text())
        # The calibration's world is the truth's: no alignment.
        errors[name] = (np.linalg.norm(refined["root_position"] - joints[:, 0], axis=1).mean(),
                        np.linalg.norm(refined["joints"] - joints, axis=2).mean())
        assert refined["R_CW"].shape == (len(chosen), 3, 3)
    assert errors["two"][0] < 0.01 and errors["two"][1] < 0.015
    assert errors["two"][1] < 0.5 * errors["one"][1]
    report = reports["two"]
    assert [v["keypoints"] for v in report["views"]] == [str(p) for p, _ in paths[:2]]
    assert report["sync"]["how"] == "equal length and frame rate"
    assert len(report["final"]["reprojection_px_by_view"]) == 2
    assert report["frames_with_a_limb_in_fewer_than_two_views"] == []


def test_the_cameras_move_only_when_asked(views, tmp_path):
    _, paths, _ = views
    keypoints, cameras = zip(*paths[:2])
    held = Camera.load(cameras[0])
    for name, extra in (("held", []), ("free", ["--refine-extrinsics"])):
        assert main(["refine", *map(str, keypoints), "--camera", *map(str, cameras), "--height", "1.75",
                     "-o", str(tmp_path / name), "--quiet", *extra]) == 0
    moved = {name: np.abs(np.load(tmp_path / name / "refined.npz")["R_CW"][0] - held.R_CW).max()
             for name in ("held", "free")}
    assert moved["held"] < 1e-9 < moved["free"] < 0.05


@pytest.mark.parametrize("case, message", [
    ("count", "2 keypoints files but 1 camera files"),
    ("no extrinsics", "has no extrinsics"),
    ("no overlap", "overlap in 0 frames"),
    ("offsets count", "--offsets gives 1 values for 2 videos"),
    ("unequal", "differ in length"),
])
def test_bad_views_are_one_line_and_nothing_written(views, tmp_path, capsys, case, message):
    folder, paths, _ = views
    keypoints, cameras = [str(p) for p, _ in paths[:2]], [str(c) for _, c in paths[:2]]
    extra = []
    if case == "count":
        cameras = cameras[:1]
    elif case == "no extrinsics":
        camera = Camera.load(cameras[1])
        dataclasses.replace(camera, R_CW=None, p_CW=None).save(tmp_path / "bare.yaml")
        cameras[1] = str(tmp_path / "bare.yaml")
    elif case == "no overlap":
        extra = ["--offsets", "0", "80"]
    elif case == "offsets count":
        extra = ["--offsets", "0"]
    elif case == "unequal":
        short = Keypoints.load(keypoints[1])
        short = dataclasses.replace(short, **{f: getattr(short, f)[:60] for f in (
            "times", "frame_index", "pixels", "world", "box", "presence", "usable", "reason")})
        short.save(tmp_path / "short.npz")
        keypoints[1] = str(tmp_path / "short.npz")
    assert main(["refine", *keypoints, "--camera", *cameras, "--height", "1.75", "-o", str(tmp_path / "out"),
                 "--quiet", *extra]) == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1
    assert not (tmp_path / "out").exists()


def test_cameras_are_matched_to_videos_by_name_else_by_order(tmp_path):
    calibration = tmp_path / "Calib.toml"
    calibration.write_text("".join(
        f'[{name}]\nname = "{name}"\nsize = [1080.0, 1920.0]\nmatrix = [[1400.0, 0.0, 540.0], '
        f'[0.0, 1400.0, 960.0], [0.0, 0.0, 1.0]]\ndistortions = [0.0, 0.0, 0.0, 0.0]\n'
        f'rotation = [0.0, 0.0, 0.0]\ntranslation = [0.0, 0.0, 4.0]\n\n' for name in ("cam_a", "cam_b")))
    assert match_cameras(calibration, ["x/cam_b.mp4", "x/cam_a.mp4"]) == (["cam_b", "cam_a"], "by name")
    names, how = match_cameras(calibration, ["left.mp4", "right.mp4"])
    assert names == ["cam_a", "cam_b"] and how.startswith("by order") and "left.mp4: cam_a" in how
    from drakecap.errors import DrakecapError

    with pytest.raises(DrakecapError, match="holds 2 cameras .* for 3 videos"):
        match_cameras(calibration, ["a.mp4", "b.mp4", "c.mp4"])


def _clip(path, frames=20):
    import cv2

    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), 30.0, (320, 240))
    rng = np.random.default_rng(0)
    for _ in range(frames):
        writer.write(rng.integers(0, 255, (240, 320, 3), dtype=np.uint8))
    writer.release()
    return str(path)


def _toml(path, names, extrinsics=True):
    pose = "rotation = [0.0, 0.0, 0.0]\ntranslation = [0.0, 0.0, 4.0]\n" if extrinsics else ""
    path.write_text("".join(
        f'[{n}]\nname = "{n}"\nsize = [320.0, 240.0]\nmatrix = [[300.0, 0.0, 160.0], [0.0, 300.0, 120.0], '
        f'[0.0, 0.0, 1.0]]\ndistortions = [0.0, 0.0, 0.0, 0.0]\n{pose}\n' for n in names))
    return str(path)


@pytest.mark.parametrize("case, message", [
    ("no calibration", "2 videos need --calibration"),
    ("a camera missing", "holds 1 camera (cam_a) for 2 videos: a camera is missing"),
    ("no extrinsics", "camera cam_a has no extrinsics"),
    ("unreadable", "broken.mp4"),
    ("no overlap", "overlap 0.00 s"),
    ("different lengths", "differ in length or frame rate"),
    ("offsets count", "--offsets gives 3 values for 2 videos"),
    ("one video with offsets", "for several videos"),
    ("person count", "--person gives 1 points for 2 videos"),
    ("person outside", "outside"),
    ("one video, no camera named", "names none of them: name the video after its camera (e.g. cam_a.mp4)"),
])
def test_bad_cameras_for_process_are_one_line_before_any_stage(tmp_path, capsys, case, message):
    videos = [_clip(tmp_path / "cam_a.mp4"), _clip(tmp_path / "cam_b.mp4")]
    extra = ["--calibration", _toml(tmp_path / "calib.toml", ["cam_a", "cam_b"])]
    if case == "no calibration":
        extra = []
    elif case == "a camera missing":
        extra = ["--calibration", _toml(tmp_path / "one.toml", ["cam_a"])]
    elif case == "no extrinsics":
        extra = ["--calibration", _toml(tmp_path / "bare.toml", ["cam_a", "cam_b"], extrinsics=False)]
    elif case == "unreadable":
        (tmp_path / "broken.mp4").write_bytes(b"not a video")
        videos[1] = str(tmp_path / "broken.mp4")
        extra = ["--calibration", _toml(tmp_path / "calib.toml", ["cam_a", "broken"])]
    elif case == "no overlap":
        extra += ["--offsets", "0", "25"]
    elif case == "different lengths":
        videos[1] = _clip(tmp_path / "cam_b.mp4", 30)
    elif case == "offsets count":
        extra += ["--offsets", "0", "1", "2"]
    elif case == "one video with offsets":
        videos, extra = videos[:1], ["--offsets", "0"]
    elif case == "person count":
        extra += ["--person", "100,100"]
    elif case == "one video, no camera named":
        videos = [_clip(tmp_path / "side.mp4")]
    elif case == "person outside":
        extra += ["--person", "100,100", "900,100"]
    out = tmp_path / "out"
    assert main(["process", *videos, "--height", "1.7", "--mass", "60", "-o", str(out), *extra]) == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1
    assert not out.exists()


def test_two_cameras_of_the_real_clip_through_process(tmp_path):
    """Two videos of the 4-camera clip, matched to the calibration's cameras by name, to the IK."""
    from helpers import needs_blazepose, needs_shared

    needs_blazepose()
    clip = needs_shared("video", "pose2sim_single_person")
    out = tmp_path / "out"
    # The man in each view, by a pixel on him.
    assert main(["process", str(clip / "videos" / "cam02.mp4"), str(clip / "videos" / "cam01.mp4"),
                 "--calibration", str(clip / "calibration" / "Calib.qca.txt"), "--height", "1.63", "--mass", "70",
                 "--person", *PEOPLE, "--to", "ik", "-o", str(out), "--quiet"]) == 0
    assert json.loads((out / "keypoints" / "views.json").read_text()) == ["cam02", "cam01"]
    summary = json.loads((out / "summary.json").read_text())
    assert summary["inputs"]["cameras"] == {"names": ["cam02", "cam01"], "matched": "by name"}
    cameras = summary["cameras"]
    assert [v["camera"].split("[")[1][:5] for v in cameras["views"]] == ["cam02", "cam01"]
    assert cameras["offsets_s"] == [0.0, 0.0] and all(v["reprojection_px"] < 15 for v in cameras["views"])
    refined = np.load(out / "refine" / "refined.npz")
    assert refined["R_CW"].shape == (2, 3, 3)
    assert (out / "ik" / "kinematics.mot").is_file()
    assert "Cameras (2, refined together)" in (out / "report.html").read_text()
    for view, point in zip(("cam02", "cam01"), PEOPLE):
        chosen = json.loads((out / "keypoints" / view / "keypoints_report.json").read_text())
        assert chosen["person"]["why"] == f"nearest to --person {point}"


def test_the_real_clips_offsets_are_found(tmp_path):
    """Two cameras of the 4-camera clip (filmed in sync): no offset as filmed, and 20 frames
    (a third of a second) where the first video is cut to start later."""
    from drakecap.body.fit import side_swaps, unswap
    from drakecap.keypoints import run_keypoints
    from helpers import needs_blazepose, needs_shared

    needs_blazepose()
    clip = needs_shared("video", "pose2sim_single_person")
    views = []
    for name in ("cam01", "cam03"):
        keypoints = run_keypoints(clip / "videos" / f"{name}.mp4", tmp_path / name, progress=False)
        views.append(dataclasses.replace(keypoints, pixels=unswap(keypoints.pixels,
                                                                  side_swaps(keypoints.world, keypoints.usable))))
    rate = 60.0
    assert abs(estimate_offsets(views)[0][1]) * rate <= 1.0
    first = views[0]
    late = dataclasses.replace(first, times=first.times[:-20], frame_index=first.frame_index[:-20],
                               **{f: getattr(first, f)[20:] for f in ("pixels", "world", "box", "presence",
                                                                      "usable", "reason")})
    assert estimate_offsets([late, views[1]])[0][1] * rate == pytest.approx(20, abs=2)
