"""The keypoint stage: its file format, frame filter, person choice, and bad input."""

import json

import cv2
import numpy as np
import pytest

from drakecap.app.cli import main
from drakecap.errors import DrakecapError
from drakecap.io.keypoints_file import REASONS, Keypoints
from drakecap.io.video import frames, video_info
from drakecap.keypoints import frame_quality, run_keypoints
from drakecap.pose.blazepose import BlazePose, Detection, Pose
from drakecap.pose.tracking import choose_track, distinct, link_tracks, others_in_view, pick_detection
from helpers import needs_blazepose, needs_shared, tag_rotation, walker_clip


def _write_video(path, images, fps=30.0):
    height, width = images[0].shape[:2]
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), fps, (width, height))
    for image in images:
        writer.write(image)
    writer.release()
    return path


def _detection(x, y, size=400.0, score=0.9):
    """A detector answer whose region is `size` pixels, hips at (x, y)."""
    radius = size / 2 / 1.25
    keypoints = np.array([[x, y], [x, y - radius], [x, y], [x, y]], float)
    return Detection(score, np.array([x - 100, y - 200, x + 100, y + 200.0]), keypoints)


def test_video_reading_gives_size_rate_and_times(tmp_path):
    rng = np.random.default_rng(0)
    images = [rng.integers(0, 255, (120, 160, 3), np.uint8) for _ in range(12)]
    path = _write_video(tmp_path / "clip.mp4", images, fps=24.0)
    info = video_info(path)
    assert (info.width, info.height, info.fps, info.frame_count) == (160, 120, 24.0, 12)
    decoded = list(frames(path, every=5))
    assert [i for i, _, rgb in decoded if rgb is not None] == [0, 5, 10]
    np.testing.assert_allclose([t for _, t, _ in decoded], np.arange(12) / 24.0, atol=1e-6)


@pytest.mark.parametrize("degrees", [0, 90, 180, 270])
def test_a_rotation_tag_turns_the_frames_and_their_size(tmp_path, degrees):
    """A phone's portrait clip is landscape frames with a rotation tag: the frames and the size
    come out as the user saw them, whatever the OpenCV version reports as the size."""
    image = np.zeros((120, 160, 3), np.uint8)
    image[:40, :60] = 255                               # a corner that shows which way it turned
    path = _write_video(tmp_path / "clip.mp4", [image] * 6)
    tag_rotation(path, degrees)
    upright = np.rot90(image, -degrees // 90)
    info = video_info(path)
    assert (info.height, info.width, info.rotation) == (*upright.shape[:2], degrees)
    for _, _, rgb in frames(path):
        assert rgb.shape == upright.shape and np.abs(rgb.astype(int) - upright).mean() < 5


def test_a_portrait_phone_clip_gives_the_keypoints_of_its_upright_frames(tmp_path):
    """The walker of the example video, cut to a portrait strip: stored sideways with a 90 deg
    tag, as phones do, it gives the landmarks of the same strip stored upright."""
    needs_blazepose()
    a = run_keypoints(walker_clip(tmp_path / "upright.mp4"), tmp_path / "a", progress=False)
    b = run_keypoints(walker_clip(tmp_path / "phone.mp4", upright=False), tmp_path / "b", progress=False)
    assert b.usable.sum() >= 0.9 * a.usable.sum() > 30
    both = a.usable & b.usable
    error = np.linalg.norm(a.pixels[both][..., :2] - b.pixels[both][..., :2], axis=-1)
    assert np.median(error) < 2.0, np.median(error)
    assert json.loads((tmp_path / "b" / "keypoints_report.json").read_text())["rotation_applied_deg"] == 90


def test_frames_decoded_ahead_are_the_same_frames_and_the_thread_ends(tmp_path):
    import threading

    rng = np.random.default_rng(1)
    images = [rng.integers(0, 255, (120, 160, 3), np.uint8) for _ in range(12)]
    path = _write_video(tmp_path / "clip.mp4", images)
    plain = list(frames(path, every=3))
    ahead = list(frames(path, every=3, prefetch=2))
    assert [(i, t) for i, t, _ in ahead] == [(i, t) for i, t, _ in plain]
    assert all((a is None and b is None) or np.array_equal(a, b) for (_, _, a), (_, _, b) in zip(ahead, plain))
    assert [i for i, _, _ in frames(path, start=7, prefetch=2)] == list(range(7, 12))
    # A reader that stops early stops the decoding thread with it; a decoding error reaches the reader.
    before = threading.active_count()
    reader = frames(path, prefetch=2)
    next(reader)
    reader.close()
    assert threading.active_count() == before
    (tmp_path / "bad.mp4").write_bytes(b"not a video" * 10)
    with pytest.raises(DrakecapError, match="not a video"):
        list(frames(tmp_path / "bad.mp4", prefetch=2))


class _Blobs:
    """BlazePose's stand-in over clips of white blocks on black: the detector finds each block
    (a person whose region is 200 px), the landmark model the block nearest its region. The
    stage's own logic (scan, stop, choice, resumed or guided pass) runs on it unchanged."""

    roi_from_detection = staticmethod(BlazePose.roi_from_detection)

    @staticmethod
    def _blocks(rgb):
        count, _, _, centres = cv2.connectedComponentsWithStats((rgb[..., 0] > 128).astype(np.uint8))
        return centres[1:]

    def detect(self, rgb):
        return [_detection(x, y, size=200.0) for x, y in self._blocks(rgb)]

    def landmarks(self, rgb, roi):
        blocks = self._blocks(rgb)
        near = [b for b in blocks if np.hypot(b[0] - roi.x, b[1] - roi.y) < roi.size / 2]
        if not near:
            return Pose(np.zeros((33, 5), np.float32), np.zeros((33, 3), np.float32), 0.0, np.zeros((2, 2)))
        x, y = min(near, key=lambda b: np.hypot(b[0] - roi.x, b[1] - roi.y))
        landmarks = np.column_stack([x + np.linspace(-20, 20, 33), y + np.linspace(-100, 100, 33),
                                     np.zeros(33), np.ones(33), np.ones(33)]).astype(np.float32)
        landmarks[23:25, :2] = x, y
        return Pose(landmarks, np.zeros((33, 3), np.float32), 1.0, np.array([[x, y], [x, y - 80.0]]))


def _blocks_clip(path, people, frames=90):
    """A 30 fps clip of `people`: functions frame -> (x, y) in pixels, or None where away."""
    images = []
    for t in range(frames):
        image = np.zeros((480, 640, 3), np.uint8)
        for where in people:
            if where(t) is not None:
                x, y = (int(v) for v in where(t))
                image[y - 30:y + 30, x - 10:x + 10] = 255
        images.append(image)
    return _write_video(path, images)


def test_distinct_people_and_others_in_view():
    one, twice, other = _detection(300, 700), _detection(310, 690, size=440), _detection(1200, 700)
    assert distinct([one, twice, other]) == [one, other]
    assert others_in_view([one, other], followed=np.array([305.0, 700.0])) == 1
    assert others_in_view([one], followed=np.array([305.0, 700.0])) == 0
    assert others_in_view([one, other], followed=None) == 1


def test_a_bystander_followed_first_is_dropped_for_the_walker(tmp_path):
    """The detector finds the bystander first, so the pass as MediaPipe's follows them; where
    the walker is seen twice running it stops, and one pass follows the walker, who moves
    most, wherever the scan saw them."""
    walker = lambda t: (600 - 5 * (t - 30), 300) if t >= 30 else None  # noqa: E731
    clip = _blocks_clip(tmp_path / "clip.mp4", [lambda t: (60, 120), walker])
    keypoints = run_keypoints(clip, tmp_path / "out", progress=False, model=_Blobs())
    report = json.loads((tmp_path / "out" / "keypoints_report.json").read_text())
    assert report["landmark_passes"] == 1 and report["first_pass_resumed_at_frame"] is None
    assert len(report["person"]["candidates"]) == 2 and "moved most" in report["person"]["why"]
    hips = keypoints.pixels[:, 23, :2]
    assert np.isnan(hips[:24]).all()
    np.testing.assert_allclose(hips[30:, 0], [600 - 5 * (t - 30) for t in range(30, 90)], atol=1.5)


def test_a_pass_with_the_chosen_person_goes_on_where_someone_else_appears(tmp_path):
    """The walker from the start, a bystander from frame 40: the pass stops where the scan
    sees them twice running (frame 48), and goes on from there, as a pass guided from the
    start (--person) would have followed the walker."""
    walker = lambda t: (600 - 5 * t, 300)  # noqa: E731
    bystander = lambda t: (60, 120) if t >= 40 else None  # noqa: E731
    clip = _blocks_clip(tmp_path / "clip.mp4", [walker, bystander])
    keypoints = run_keypoints(clip, tmp_path / "a", progress=False, model=_Blobs())
    report = json.loads((tmp_path / "a" / "keypoints_report.json").read_text())
    assert report["landmark_passes"] == 1 and report["first_pass_resumed_at_frame"] == 48
    guided = run_keypoints(clip, tmp_path / "b", progress=False, model=_Blobs(), person=(600, 300))
    assert np.array_equal(keypoints.pixels, guided.pixels, equal_nan=True)
    np.testing.assert_allclose(keypoints.pixels[:, 23, 0], 600 - 5 * np.arange(90), atol=1.5)


def test_one_person_the_detector_answers_twice_for_is_one_person(tmp_path):
    """cam02 of the 4-camera clip: at frame 84 the detector gives a second box on the same man;
    it is no second person, and the first pass is the only one."""
    video = needs_shared("video", "pose2sim_single_person", "videos", "cam02.mp4")
    needs_blazepose()
    keypoints = run_keypoints(video, tmp_path / "out", progress=False)
    report = json.loads((tmp_path / "out" / "keypoints_report.json").read_text())
    assert report["landmark_passes"] == 1 and report["first_pass_resumed_at_frame"] is None
    assert len(report["person"]["candidates"]) == 1
    assert np.array_equal(keypoints.frame_index, np.arange(100)) and keypoints.usable.mean() > 0.9


@pytest.mark.parametrize("content,message", [
    (b"", "not a video"),
    (b"this is a text file, not a video\n" * 50, "not a video"),
])
def test_files_that_are_not_videos_are_refused(tmp_path, content, message, capsys):
    path = tmp_path / "clip.mp4"
    path.write_bytes(content)
    out = tmp_path / "out"
    assert main(["keypoints", str(path), "-o", str(out), "--quiet"]) == 2
    error = capsys.readouterr().err.strip()
    assert message in error and len(error.splitlines()) == 1
    assert not out.exists()


def test_a_video_without_a_person_is_refused_and_nothing_is_written(tmp_path):
    needs_blazepose()
    rng = np.random.default_rng(1)
    images = [cv2.GaussianBlur(rng.integers(0, 255, (240, 320, 3), np.uint8), (9, 9), 3)
              for _ in range(10)]
    path = _write_video(tmp_path / "empty.mp4", images)
    with pytest.raises(DrakecapError, match="no person"):
        run_keypoints(path, tmp_path / "out", progress=False)
    assert not (tmp_path / "out").exists()


def test_frame_filter_names_the_first_failed_rule():
    width, height = 1000, 2000
    pixels = np.full((5, 33, 5), 1.0)
    pixels[..., 3] = 0.9
    box = np.array([[300, 400, 700, 1600],      # fine
                    [300, 400, 700, 600],       # 10 % of the height: too small
                    [300, 40, 700, 1990],       # 97 %: too large
                    [0, 400, 700, 1600],        # touching the left edge
                    [300, 400, 700, 1600]], float)
    pixels[4, :20, 3] = 0.1                    # only 13 confident landmarks
    reason = frame_quality(pixels, box, width, height)
    assert [REASONS[r] for r in reason] == ["usable", "person too small", "person too large",
                                            "at the image edge", "too few confident landmarks"]
    pixels[0] = np.nan
    assert REASONS[frame_quality(pixels, box, width, height)[0]] == "no person"


def test_tracks_link_people_and_the_one_who_moves_is_chosen():
    """A walker crossing the view and a bystander, with a spurious oversized detection."""
    scan = []
    for k in range(20):
        detections = [_detection(1500 - 60 * k, 800), _detection(300, 700, score=0.8)]
        if k == 5:
            detections.append(_detection(1200, 600, size=1500, score=0.6))
        scan.append((6 * k, k * 0.2, detections))
    tracks = link_tracks(scan)
    walker, why = choose_track(tracks, len(scan))
    assert len(walker.frames) == 20 and walker.extent == pytest.approx(60 * 19)
    assert "moved most" in why
    bystander, why = choose_track(tracks, len(scan), hint=(310, 690))
    assert bystander.extent == 0 and "--person" in why
    # Re-detection in the landmark pass takes the walker's detection, not the bystander's.
    chosen = pick_detection([_detection(300, 700), _detection(1500 - 60 * 10 - 20, 805)],
                            walker, 60, None)
    assert chosen.keypoints[0, 0] == 1500 - 600 - 20
    assert pick_detection([_detection(300, 700)], walker, 60, None) is None


def test_keypoints_file_round_trip(tmp_path):
    T = 4
    keypoints = Keypoints(np.arange(T) / 30, np.arange(T), np.random.rand(T, 33, 5),
                          np.random.rand(T, 33, 3), np.random.rand(T, 4), np.ones(T),
                          np.ones(T, bool), np.zeros(T, np.int8), {"width": 1080, "height": 1920})
    keypoints.save(tmp_path / "keypoints.npz")
    again = Keypoints.load(tmp_path / "keypoints.npz")
    np.testing.assert_allclose(again.pixels, keypoints.pixels, rtol=1e-6)
    assert again.info == keypoints.info and (again.width, again.height) == (1080, 1920)
    np.savez(tmp_path / "other.npz", x=np.zeros(3))
    with pytest.raises(DrakecapError, match="not a drakecap keypoints file"):
        Keypoints.load(tmp_path / "other.npz")


def test_keypoints_command_on_the_lab_clip(tmp_path, capsys):
    video = needs_shared("video", "pose2sim_single_person", "videos", "cam01.mp4")
    calibration = needs_shared("video", "pose2sim_single_person", "calibration", "Calib.qca.txt")
    needs_blazepose()
    out = tmp_path / "out"
    assert main(["keypoints", str(video), "--intrinsics", str(calibration), "--overlay",
                 "-o", str(out), "--quiet"]) == 0
    assert sorted(p.name for p in out.iterdir()) == ["camera.yaml", "keypoints.npz",
                                                    "keypoints_report.json", "overlay.webm"]
    keypoints = Keypoints.load(out / "keypoints.npz")
    assert keypoints.pixels.shape == (100, 33, 5) and keypoints.usable.all()
    np.testing.assert_allclose(np.diff(keypoints.times), 1 / 60, atol=1e-6)
    # A person 1.5-2 m tall: BlazePose's metric world landmarks, heel to nose.
    world = keypoints.world
    stature = np.linalg.norm(world[:, 0] - world[:, 29:31].mean(1), axis=1)
    assert 1.2 < np.median(stature) < 1.9
    report = json.loads((out / "keypoints_report.json").read_text())
    assert report["camera"].startswith("calibration Calib.qca.txt [cam01]")
    assert video_info(out / "overlay.webm").frame_count == 100
    assert "100 of 100 frames usable" in capsys.readouterr().out


@pytest.mark.parametrize("clip,cut,message", [
    (("video", "pose2sim_single_person", "videos", "cam01.mp4"), 200_000, "not a video"),  # index lost
    (("video", "sports2d_demo", "demo.mp4"), 200_000, "no frames that can be decoded"),
])
def test_truncated_files_are_refused(tmp_path, capsys, clip, cut, message):
    video = needs_shared(*clip)
    truncated = tmp_path / video.name
    truncated.write_bytes(video.read_bytes()[:cut])
    assert main(["keypoints", str(truncated), "-o", str(tmp_path / "out"), "--quiet"]) == 2
    error = capsys.readouterr().err.strip()
    assert message in error and len(error.splitlines()) == 1
    assert not (tmp_path / "out").exists()


def test_an_output_that_cannot_be_a_folder_is_refused_before_the_video_is_read(tmp_path, capsys):
    taken = tmp_path / "taken.txt"
    taken.write_text("mine")
    (tmp_path / "clip.mp4").write_bytes(b"not a video")
    for out in (taken, taken / "sub"):
        assert main(["keypoints", str(tmp_path / "clip.mp4"), "-o", str(out), "--quiet"]) == 2
        error = capsys.readouterr().err.strip()
        assert "is a file" in error and len(error.splitlines()) == 1
    assert taken.read_text() == "mine"


def test_a_second_person_stops_the_first_pass_and_one_pass_follows_the_chosen(tmp_path):
    """The example video: the man on the box from the start, the walker from frame 60. The
    pass as MediaPipe's stops where the scan sees both; the walker, who moves most, is then
    followed in one pass, as a pass guided from the start (--person) follows her."""
    import json

    from drakecap.examples import example_video
    from drakecap.keypoints import run_keypoints
    from helpers import needs_blazepose

    needs_blazepose()
    if not example_video().is_file():
        pytest.skip(f"the example video is not in {example_video().parent}: run `drakecap setup`")
    chosen = run_keypoints(example_video(), tmp_path / "a", progress=False)
    report = json.loads((tmp_path / "a" / "keypoints_report.json").read_text())
    assert report["landmark_passes"] == 1 and "moved most" in report["person"]["why"]
    start = report["person"]["chosen"]["start_xy_px"]
    hinted = run_keypoints(example_video(), tmp_path / "b", person=tuple(start), progress=False)
    assert json.loads((tmp_path / "b" / "keypoints_report.json").read_text())["landmark_passes"] == 1
    assert np.array_equal(chosen.pixels, hinted.pixels, equal_nan=True)
