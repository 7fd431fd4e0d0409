"""Bad input a user may give: one `drakecap: error:` line, exit 2, nothing written."""

import hashlib

import pytest

from drakecap.app.cli import main
from helpers import needs_blazepose


def _one_line(capsys, *words):
    error = capsys.readouterr().err.strip()
    assert len(error.splitlines()) == 1 and error.startswith("drakecap: error:"), error
    for word in words:
        assert word in error, error
    return error


def test_refine_of_a_file_that_is_not_keypoints(tmp_path, capsys):
    (tmp_path / "notes.npz").write_text("some notes")
    (tmp_path / "camera.yaml").write_text("{}")
    assert main(["refine", str(tmp_path / "notes.npz"), "--camera", str(tmp_path / "camera.yaml"),
                 "--height", "1.7", "-o", str(tmp_path / "out")]) == 2
    error = _one_line(capsys, "not a drakecap keypoints file")
    assert "pickle" not in error
    assert not (tmp_path / "out").exists()


def test_garbled_settings_are_one_line(tmp_path, capsys):
    (tmp_path / "bad.yaml").write_text("refine:\n  filter_hz: [6\n  iterations: 20\n")
    (tmp_path / "k.npz").write_text("")
    assert main(["refine", str(tmp_path / "k.npz"), "--camera", str(tmp_path / "c.yaml"), "--height", "1.7",
                 "--config", str(tmp_path / "bad.yaml"), "-o", str(tmp_path / "out")]) == 2
    _one_line(capsys, "bad.yaml: not valid YAML (line")


def test_a_wheel_that_is_not_mediapipes_is_refused_even_with_a_cache(tmp_path, capsys):
    """The cache stays as it was."""
    needs_blazepose()
    from drakecap.pose.weights import MODELS, tflite_path

    before = {name: hashlib.sha256(tflite_path(name).read_bytes()).hexdigest() for name in MODELS}
    (tmp_path / "notes.txt").write_text("not a wheel")
    assert main(["setup", "--wheel", str(tmp_path / "notes.txt"), "--no-example"]) == 2
    _one_line(capsys, "notes.txt", "wheel")
    assert {name: hashlib.sha256(tflite_path(name).read_bytes()).hexdigest() for name in MODELS} == before


def test_a_reversed_window_says_so(tmp_path, capsys, generic):
    import numpy as np

    from drakecap.io.kinematics_file import write_kinematics
    from helpers import synthetic_motion

    generic.save(tmp_path / "model")
    times = np.arange(12) / 30
    write_kinematics(tmp_path / "k.mot", generic, times, synthetic_motion(generic, 12))
    assert main(["dynamics", str(tmp_path / "k.mot"), "--model", str(tmp_path / "model"), "--start", "0.3",
                 "--end", "0.1", "-o", str(tmp_path / "out")]) == 2
    _one_line(capsys, "0.300-0.100 s ends before it starts")
    assert main(["dynamics", str(tmp_path / "k.mot"), "--model", str(tmp_path / "model"), "--start", "0",
                 "--end", "5", "-o", str(tmp_path / "out")]) == 2
    _one_line(capsys, "0.000-5.000 s is not inside the kinematics (0.000-0.367 s)")
    assert not (tmp_path / "out").exists()


def test_a_video_with_nobody_in_it_is_one_line_and_leaves_no_folder(tmp_path, capsys):
    import cv2
    import numpy as np

    needs_blazepose()
    video = tmp_path / "empty_room.mp4"
    writer = cv2.VideoWriter(str(video), cv2.VideoWriter_fourcc(*"mp4v"), 30, (320, 240))
    for k in range(30):
        writer.write(np.full((240, 320, 3), 90 + k, np.uint8))
    writer.release()
    assert main(["process", str(video), "--height", "1.7", "--mass", "60", "-o", str(tmp_path / "out"),
                 "--quiet"]) == 2
    _one_line(capsys, "no person")
    assert not (tmp_path / "out").exists()


def _noise_video(path, frames=30, fps=30.0):
    import cv2
    import numpy as np

    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), fps, (160, 120))
    rng = np.random.default_rng(0)
    for _ in range(frames):
        writer.write(rng.integers(0, 255, (120, 160, 3), np.uint8))
    writer.release()
    return path


def test_an_empty_output_name_is_refused_and_nothing_lands_here(tmp_path, capsys, monkeypatch):
    """-o "" (an unset shell variable) would otherwise mean the current folder."""
    video = _noise_video(tmp_path / "clip.mp4")
    monkeypatch.chdir(tmp_path)
    for command in (["process", str(video), "--height", "1.7", "--mass", "60", "-o", "", "--quiet"],
                    ["keypoints", str(video), "-o", "", "--quiet"],
                    ["export-html", str(tmp_path), ""]):
        assert main(command) == 2
        _one_line(capsys, "name is empty")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["clip.mp4"]


def test_a_window_or_a_person_outside_the_video_is_refused_before_any_stage(tmp_path, capsys):
    video = _noise_video(tmp_path / "clip.mp4", frames=30)               # 1 s, 160 x 120
    assert main(["process", str(video), "--height", "1.7", "--mass", "60", "--window", "20", "25",
                 "-o", str(tmp_path / "out"), "--quiet"]) == 2
    _one_line(capsys, "window 20-25 s ends after the video's last frame (at 0.97 s)")
    for command in (["keypoints", str(video)], ["process", str(video), "--height", "1.7", "--mass", "60"]):
        assert main([*command, "--person", "500,60", "-o", str(tmp_path / "out"), "--quiet"]) == 2
        _one_line(capsys, "--person 500,60 is outside the video's 160x120 pixels")
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("command", ["process", "keypoints"])
def test_a_folder_or_a_still_image_is_not_a_video(tmp_path, capsys, command):
    import cv2
    import numpy as np

    cv2.imwrite(str(tmp_path / "photo.png"), np.full((240, 320, 3), 128, np.uint8))
    (tmp_path / "clips").mkdir()
    subject = ["--height", "1.7", "--mass", "60"] if command == "process" else []
    for video, message in ((tmp_path / "clips", "is a folder, not a video"),
                           (tmp_path / "photo.png", "a single image, not a video")):
        assert main([command, str(video), *subject, "-o", str(tmp_path / "out"), "--quiet"]) == 2
        _one_line(capsys, message)
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("text,message", [
    ("camera_matrix: [[1000, 0, 320]\n  [0, 1000: 240]\n", "at line 2"),
    ("width: 640\nheight: 480\n", "no 3x3 camera matrix"),
    ("camera_matrix: [1000, 0, 320]\n", "no 3x3 camera matrix"),
])
def test_a_calibration_that_cannot_be_read_is_one_line(tmp_path, capsys, text, message):
    (tmp_path / "intrinsics.yaml").write_text(text)
    video = _noise_video(tmp_path / "clip.mp4")
    assert main(["keypoints", str(video), "--intrinsics", str(tmp_path / "intrinsics.yaml"),
                 "-o", str(tmp_path / "out"), "--quiet"]) == 2
    _one_line(capsys, "intrinsics.yaml: not a calibration drakecap can read", message)
    assert not (tmp_path / "out").exists()


def test_a_marker_trial_too_short_or_cut_short_is_refused(tmp_path, capsys, generic):
    """Six frames are no movement; a header that promises more frames than the file holds is a
    file cut short."""
    from drakecap.io.opensim_files import write_trc
    from drakecap.models.plant import build_plant
    from helpers import synthetic_markers, synthetic_motion

    markers = synthetic_markers(build_plant(generic), synthetic_motion(generic, 6))
    write_trc(tmp_path / "six.trc", markers)
    assert main(["ik", str(tmp_path / "six.trc"), "--mass", "60", "--height", "1.7",
                 "-o", str(tmp_path / "out"), "--quiet"]) == 2
    _one_line(capsys, "six.trc: 6 frames; a movement trial needs at least 10")
    markers = synthetic_markers(build_plant(generic), synthetic_motion(generic, 20))
    write_trc(tmp_path / "cut.trc", markers)
    lines = (tmp_path / "cut.trc").read_text().splitlines(keepends=True)
    (tmp_path / "cut.trc").write_text("".join(lines[:-8]))
    assert main(["ik", str(tmp_path / "cut.trc"), "--mass", "60", "--height", "1.7",
                 "-o", str(tmp_path / "out"), "--quiet"]) == 2
    _one_line(capsys, "the header says 20 frames, the file holds 12")
    assert not (tmp_path / "out").exists()


def test_a_second_process_into_a_folder_in_use_is_refused(tmp_path, capsys):
    """One process holds the folder (here the test, as `process` does); another is told so and
    touches nothing."""
    from drakecap.io.outputs import folder_lock

    video = _noise_video(tmp_path / "clip.mp4")
    out = tmp_path / "out"
    out.mkdir()
    (out / "summary.json").write_text("{}")
    with folder_lock(out):
        assert main(["process", str(video), "--height", "1.7", "--mass", "60", "-o", str(out), "--quiet"]) == 2
        _one_line(capsys, "another drakecap process", "is writing there")
    assert sorted(p.name for p in out.iterdir()) == ["summary.json"]


def test_a_full_disk_is_one_line_and_leaves_nothing_partial(tmp_path, capsys):
    """The output on a 300 KiB file system: the overlay video fills it (OpenCV's writer says
    nothing of failed writes), and the folder is left as it was."""
    import subprocess

    from helpers import walker_clip

    needs_blazepose()
    video = walker_clip(tmp_path / "walker.mp4")
    small = tmp_path / "small"
    small.mkdir()
    mounted = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=300k", "tmpfs", str(small)],
                             capture_output=True, text=True)
    if mounted.returncode != 0:
        pytest.skip(f"a small file system could not be mounted here: {mounted.stderr.strip()}")
    try:
        assert main(["keypoints", str(video), "--overlay", "-o", str(small / "out"), "--quiet"]) == 2
        _one_line(capsys, "no space left on the device for", "nothing partial was kept")
        assert list(small.iterdir()) == []
    finally:
        subprocess.run(["umount", str(small)], check=True)
