"""BlazePose in Torch against MediaPipe 0.10.21's legacy Pose solution on the shared clips.

The reference files were made by benchmarks/mediapipe_reference.py (MediaPipe in its own
venv, smoothing off), with the region MediaPipe's graph used in each frame. Only frames this
OpenCV decodes exactly as the reference's did are compared (VP9 decoders differ between
builds).

Two checks: frame by frame, on MediaPipe's own regions, the whole landmark path (crop,
network, heatmap refinement, projection) must agree to a small fraction of a pixel; end
to end, with our own tracking, the landmark model feeds its regions back, so differences
of 1e-3 px grow (MediaPipe itself moves by 0.9-4 px mean when one grey level of noise is
added to these clips) and the bounds are looser.
"""

from pathlib import Path

import numpy as np
import pytest

from drakecap.io.video import frames
from drakecap.keypoints import run_keypoints
from drakecap.pose.blazepose import BlazePose, Roi
from helpers import needs_blazepose, needs_shared

REFERENCE = Path(__file__).parent / "data" / "mediapipe_reference"

CLIPS = {
    "pose2sim_single_person_cam01": ("video", "pose2sim_single_person", "videos", "cam01.mp4"),
    "pose2sim_single_person_cam02": ("video", "pose2sim_single_person", "videos", "cam02.mp4"),
    "pose2sim_single_person_cam03": ("video", "pose2sim_single_person", "videos", "cam03.mp4"),
    "pose2sim_single_person_cam04": ("video", "pose2sim_single_person", "videos", "cam04.mp4"),
    "demo": ("video", "sports2d_demo", "demo.mp4"),
}


@pytest.fixture(scope="module")
def blazepose():
    needs_blazepose()
    return BlazePose()


def _clip(name):
    video = needs_shared(*CLIPS[name])
    reference = np.load(REFERENCE / f"{name}.npz")
    decoded = [(index, rgb) for index, _, rgb in frames(video)]
    same = np.array([rgb.sum(dtype=np.int64) for _, rgb in decoded]) == reference["frame_sums"]
    if same.mean() < 0.9:
        pytest.skip(f"this OpenCV decodes {video.name} differently from the reference's")
    return video, reference, decoded, same


@pytest.mark.parametrize("name", sorted(CLIPS))
def test_each_frame_matches_mediapipe_on_its_region(name, blazepose):
    _, reference, decoded, same = _clip(name)
    errors, world, visibility = [], [], []
    for index, rgb in decoded:
        roi = reference["roi"][index]
        if not (same[index] and np.isfinite(roi[0])):
            continue
        pose = blazepose.landmarks(rgb, Roi(*roi))
        expected = reference["landmarks"][index]
        errors.append(np.linalg.norm(pose.landmarks[:, :2] - expected[:, :2], axis=1).mean())
        world.append(np.abs(pose.world - reference["world"][index]).max())
        visibility.append(np.abs(pose.landmarks[:, 3:] - expected[:, 3:]).max())
    assert len(errors) > 80
    assert np.mean(errors) < 0.05 and np.max(errors) < 1.0          # pixels
    assert np.max(world) < 0.01                                      # metres
    assert np.max(visibility) < 0.01


def test_detection_region_matches_mediapipe(blazepose):
    _, reference, decoded, _ = _clip("pose2sim_single_person_cam01")
    index, rgb = decoded[0]                                        # MediaPipe detects here
    roi = blazepose.roi_from_detection(blazepose.detect(rgb)[0])
    np.testing.assert_allclose([roi.x, roi.y, roi.size], reference["roi"][index][:3], atol=0.05)
    assert roi.rotation == pytest.approx(reference["roi"][index][3], abs=1e-4)


@pytest.mark.parametrize("name", ["pose2sim_single_person_cam01", "pose2sim_single_person_cam04"])
def test_tracking_end_to_end_stays_with_mediapipe(name, tmp_path):
    video, reference, _, same = _clip(name)
    ours = run_keypoints(video, tmp_path, progress=False).pixels
    theirs = reference["landmarks"]
    per_frame = np.linalg.norm(ours[same, :, :2] - theirs[same, :, :2], axis=2).mean(1)
    assert same.sum() >= 95 and np.isfinite(per_frame).all()
    assert np.median(per_frame) < 2.0 and per_frame.mean() < 2.0


def test_the_walker_is_chosen_over_the_man_on_the_box(tmp_path):
    """Two people in the Sports2D demo: the woman walks across the park, right to left,
    from about frame 55 to 192; the man stands on a box, then jumps down."""
    video = needs_shared(*CLIPS["demo"])
    needs_blazepose()
    walker = run_keypoints(video, tmp_path / "walker", progress=False)
    hips = walker.pixels[:, 23:25, :2].mean(1)
    seen = np.isfinite(hips[:, 0])
    assert 110 <= seen.sum() <= 150
    assert hips[seen][:10, 0].mean() - hips[seen][-10:, 0].mean() > 900    # crossed the view
    assert "moved most" in walker.info["person"]["why"]
    man = run_keypoints(video, tmp_path / "man", person=(680, 430), progress=False)
    assert "--person" in man.info["person"]["why"]
    hips = man.pixels[10, 23:25, :2].mean(0)
    assert np.linalg.norm(hips - [680, 430]) < 150
