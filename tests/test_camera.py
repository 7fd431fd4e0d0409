"""Camera intrinsics from calibration files, the phone table and the default lens."""

import json
import math

import cv2
import numpy as np
import pytest

from drakecap.camera import Camera, camera_for_video, phone_models, read_calibration
from drakecap.errors import DrakecapError
from helpers import needs_shared


def test_qualisys_calibration_gives_pixels_and_world_pose():
    path = needs_shared("video", "pose2sim_single_person", "calibration", "Calib.qca.txt")
    camera = read_calibration(path, "cam01")
    assert (camera.width, camera.height) == (1088, 1920)
    assert camera.K[0, 0] == pytest.approx(107599.671875 / 64)
    assert camera.K[1, 2] == pytest.approx(60680.792969 / 64)
    assert camera.distortion[0] == pytest.approx(-0.046183)
    # The .qca gives the camera's pose in the world (mm): its centre is at (1.460, -1.909, 1.897) m.
    centre = -camera.R_CW.T @ camera.p_CW
    np.testing.assert_allclose(centre, [1.4602324, -1.9091590, 1.8965059], atol=1e-6)
    np.testing.assert_allclose(camera.R_CW @ camera.R_CW.T, np.eye(3), atol=1e-6)
    with pytest.raises(DrakecapError, match="cam01, cam02"):
        read_calibration(path)                          # four cameras: which one?


def test_sports2d_toml_and_the_video_size():
    path = needs_shared("video", "sports2d_demo", "Calib_demo.toml")
    camera = camera_for_video(1768, 994, calibration=path)
    assert camera.K[0, 0] == pytest.approx(2520.0897058227038)
    half = camera_for_video(884, 497, calibration=path)           # the same camera, half size
    assert half.K[0, 0] == pytest.approx(2520.0897058227038 / 2)
    portrait = camera_for_video(994, 1768, calibration=path)      # the phone turned
    assert portrait.K[0, 0] == pytest.approx(2520.0897058227038)
    assert (portrait.K[0, 2], portrait.K[1, 2]) == pytest.approx((994 - 497, 884))
    with pytest.raises(DrakecapError, match="aspect ratio"):
        camera_for_video(1000, 1000, calibration=path)


def test_opencv_yaml_and_json(tmp_path):
    K = np.array([[1500.0, 0, 540], [0, 1510.0, 960], [0, 0, 1]])
    dist = np.array([[0.1, -0.2, 0.001, 0.002, 0.05]])
    storage = cv2.FileStorage(str(tmp_path / "calib.yaml"), cv2.FILE_STORAGE_WRITE)
    storage.write("image_width", 1080)
    storage.write("image_height", 1920)
    storage.write("camera_matrix", K)
    storage.write("distortion_coefficients", dist)
    storage.release()
    camera = read_calibration(tmp_path / "calib.yaml")
    np.testing.assert_allclose(camera.K, K)
    np.testing.assert_allclose(camera.distortion, dist.ravel())
    assert (camera.width, camera.height) == (1080, 1920)
    (tmp_path / "calib.json").write_text(json.dumps({"K": K.tolist(), "dist": [0.1, 0.0, 0, 0]}))
    assert read_calibration(tmp_path / "calib.json").K[1, 1] == 1510.0


def test_phone_table_and_default_lens():
    models = phone_models()
    assert {"iPhone11,2", "iPhone13,3", "iPhone17,1"} <= set(models)
    assert all(m["source"] and 20 <= m["focal_35mm"] <= 30 for m in models.values())
    pro = camera_for_video(1080, 1920, device="iPhone 14 Pro")
    plain = camera_for_video(1080, 1920, device="iPhone14,7")
    assert pro.K[0, 0] < plain.K[0, 0]                  # 24 mm is wider than 26 mm
    assert "iPhone 14 Pro" in pro.source
    # A 26 mm-equivalent lens spans 2 atan(34.6 / 52) = 67 degrees across the long side.
    default = camera_for_video(1080, 1920)
    fov = 2 * math.degrees(math.atan(960 / default.K[0, 0]))
    assert fov == pytest.approx(67.3, abs=0.2)
    assert default.K[0, 2] == 540
    with pytest.raises(DrakecapError, match="unknown device"):
        camera_for_video(1080, 1920, device="Nokia 3310")


def test_camera_file_round_trip_and_bad_files(tmp_path):
    camera = camera_for_video(1080, 1920, device="iPhone13,3")
    camera.save(tmp_path / "camera.yaml")
    again = Camera.load(tmp_path / "camera.yaml")
    np.testing.assert_allclose(again.K, camera.K)
    assert again.source == camera.source
    (tmp_path / "bad.yaml").write_text("just: text\n")
    with pytest.raises(DrakecapError, match="not a drakecap camera file"):
        Camera.load(tmp_path / "bad.yaml")
    with pytest.raises(DrakecapError, match="not a calibration"):
        read_calibration(tmp_path / "bad.yaml")
    with pytest.raises(DrakecapError, match="no such calibration"):
        read_calibration(tmp_path / "missing.toml")
