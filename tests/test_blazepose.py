"""The steps around the BlazePose networks, each against what MediaPipe's calculators do."""

import math

import numpy as np
import pytest

from drakecap.pose.blazepose import (
    Roi, RoiSmoother, anchors, apply, crop, refine_on_heatmap, roi_from_points,
    roi_transform, weighted_nms)


def test_anchors_follow_the_ssd_layout():
    centres = anchors()
    assert centres.shape == (2254, 2)
    # Stride 8: 28x28 cells, two anchors each, row by row.
    np.testing.assert_allclose(centres[:4], [[0.5 / 28, 0.5 / 28]] * 2 + [[1.5 / 28, 0.5 / 28]] * 2)
    # The three stride-32 layers merge into six anchors per 7x7 cell.
    np.testing.assert_allclose(centres[-6:], [[6.5 / 7, 6.5 / 7]] * 6)
    assert np.all((centres > 0) & (centres < 1))


def test_upright_person_gives_an_unrotated_square_region():
    roi = roi_from_points(np.array([500.0, 800.0]), np.array([500.0, 500.0]))
    assert roi.rotation == pytest.approx(0.0)
    assert (roi.x, roi.y) == (500.0, 800.0)
    assert roi.size == pytest.approx(2 * 300 * 1.25)
    lying = roi_from_points(np.array([500.0, 800.0]), np.array([800.0, 800.0]))
    assert lying.rotation == pytest.approx(math.pi / 2)    # head to the right: turned clockwise
    upside_down = roi_from_points(np.array([500.0, 500.0]), np.array([500.0, 800.0]))
    assert abs(upside_down.rotation) == pytest.approx(math.pi)


def test_crop_and_its_transform_agree():
    """A bright dot in the image lands where roi_transform says, rotated or not."""
    image = np.zeros((400, 300, 3), np.uint8)
    image[118:123, 198:203] = 255                          # a dot at (200, 120)
    for rotation in (0.0, 0.4, -1.2):
        roi = Roi(150.0, 150.0, 220.0, rotation)
        tensor = crop(image, roi, 64, 0)
        row, col = np.unravel_index(tensor[:, :, 0].argmax(), tensor.shape[:2])
        back = apply(roi_transform(roi, 64), np.array([[col + 0.5, row + 0.5]]))[0]
        assert np.linalg.norm(back - [200.5, 120.5]) < 220 / 64 * 1.5


def test_weighted_nms_averages_overlapping_boxes_by_score():
    boxes = np.array([[0, 0, 10, 10], [1, 1, 11, 11], [50, 50, 60, 60]], float)
    scores = np.array([0.9, 0.3, 0.8])
    keypoints = np.stack([np.full((4, 2), v) for v in (1.0, 3.0, 55.0)])
    kept = weighted_nms(scores, boxes, keypoints)
    assert [d.score for d in kept] == [0.9, 0.8]
    np.testing.assert_allclose(kept[0].box, (0.9 * boxes[0] + 0.3 * boxes[1]) / 1.2)
    np.testing.assert_allclose(kept[0].keypoints, np.full((4, 2), 1.5))
    np.testing.assert_allclose(kept[1].box, boxes[2])


def test_heatmap_refinement_moves_to_the_confident_centroid():
    heatmap = np.full((64, 64, 2), -20.0, np.float32)
    heatmap[30, 40, 0] = 5.0                   # landmark 0: a sharp peak near its estimate
    heatmap[10, 10, 1] = -1.0                  # landmark 1: nothing confident: left alone
    points = np.array([[41.5 / 64, 31.2 / 64], [10 / 64, 10 / 64]])
    refined = refine_on_heatmap(points, heatmap)
    np.testing.assert_allclose(refined[0], [40 / 64, 30 / 64], atol=1e-6)
    np.testing.assert_array_equal(refined[1], points[1])


def test_roi_smoother_holds_still_points_and_follows_fast_ones():
    smoother = RoiSmoother()
    still = np.array([[100.0, 200.0], [100.0, 0.0]])
    for _ in range(5):
        np.testing.assert_allclose(smoother(still), still)
    jittered = smoother(still + 1.0)
    assert np.abs(jittered - still).max() < 0.2            # 1 px of jitter mostly filtered out
    smoother.reset()
    smoother(still)
    for step in range(1, 30):
        moved = smoother(still + [[20.0 * step, 0.0]] * 2)
    assert moved[0, 0] > still[0, 0] + 0.8 * 20 * 29       # a walking person is followed


def test_traced_networks_are_cached_and_rebuilt_when_stale(tmp_path, monkeypatch):
    """The second model loads both networks traced by the first, answers the same, and an
    entry that cannot be read, or one for another converted graph, is traced again."""
    import torch

    from drakecap.pose import blazepose, weights
    from helpers import needs_blazepose

    needs_blazepose()
    monkeypatch.setattr(weights, "traced_folder", lambda: tmp_path)
    first = blazepose.BlazePose("cpu")
    entries = sorted(tmp_path.glob("*.pt"))
    assert [p.name.split("-")[0] for p in entries] == ["pose_detection", "pose_landmark_full"]
    image = torch.rand(1, blazepose.LANDMARK_SIZE, blazepose.LANDMARK_SIZE, 3)

    def never(*args, **kwargs):
        raise AssertionError("traced again although cached")

    with monkeypatch.context() as patch:
        patch.setattr(blazepose.network, "TFLiteNet", never)
        second = blazepose.BlazePose("cpu")
    with torch.inference_mode():
        for a, b in zip(first.landmarker(image), second.landmarker(image)):
            assert torch.equal(a, b)
    entries[1].write_bytes(b"cut short")
    blazepose.BlazePose("cpu")
    assert sorted(tmp_path.glob("*.pt")) == entries and entries[1].stat().st_size > 1000
    monkeypatch.setattr(weights, "graph_stamp", lambda name: "set up again")
    blazepose.BlazePose("cpu")
    renewed = sorted(tmp_path.glob("*.pt"))
    assert len(renewed) == 2 and not set(renewed) & set(entries)
