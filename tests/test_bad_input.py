"""Bad input a user may give: one `drakecap: error:` line, exit 2, nothing written."""

import hashlib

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
