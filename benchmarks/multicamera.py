"""Several cameras of the real 4-camera clip, processed together, against each other and against
what the cameras left out see.

    python benchmarks/multicamera.py [--video FOLDER]

The clip (Pose2Sim's single-person demo: one man balancing on one leg, four synchronised,
calibrated cameras) has no mocap, so each set of cameras is scored against the others:
- every pair (6): `refine` of its two videos together and `ik --static-on-floor`, as `process`
  runs them, against the same from the exact projections of the other two cameras'
  triangulation into those two cameras (what a perfect keypoint network would give there);
  and the six pairs against each other;
- every triple (4) against the four cameras together;
- the time of `refine` for one camera (cam01 alone) and for each pair, in the same run.
Joint angles: the 18 rotational DOFs of synthetic_monocular.py less the pelvis's rotation
(a heading), MAE in degrees over the frames.
"""

from __future__ import annotations

import argparse
import itertools
import tempfile
import time
from pathlib import Path

import numpy as np

from common import DEFAULT_DATA
from synthetic_monocular import DOFS, _keypoints_from_points
from drakecap.body.fit import KEYPOINT_WEIGHTS, observations, side_swaps
from drakecap.io.keypoints_file import Keypoints
from drakecap.kinematics import run_ik
from drakecap.refine import run_refine
from drakecap.triangulation import triangulate

CAMERAS = ("cam01", "cam02", "cam03", "cam04")
NAMES = [d for d in DOFS if d != "pelvis_rotation"]


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--video", type=Path, default=DEFAULT_DATA / "video" / "pose2sim_single_person",
                        help="the 4-camera clip (videos/cam01-04.mp4, calibration/Calib.qca.txt)")
    args = parser.parse_args()
    if not (args.video / "videos").is_dir():
        print(f"no 4-camera clip at {args.video}: nothing to benchmark")
        return
    from drakecap.keypoints import run_keypoints
    from drakecap.pose.blazepose import BlazePose

    calibration = args.video / "calibration" / "Calib.qca.txt"
    model = BlazePose()
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        for name in CAMERAS:
            run_keypoints(args.video / "videos" / f"{name}.mp4", tmp / name, calibration=calibration,
                          progress=False, model=model)
        views = {name: _view(tmp / name) for name in CAMERAS}
        everything = _triangulation(views, CAMERAS)
        # Stature from the nose's height above the floor (z = 0 in the lab) where the subject
        # stands tallest: the nose at 0.935 of stature (Drillis & Contini).
        height = float(np.nanpercentile(everything[:, 0, 2], 95) / 0.935)
        print(f"height from the four cameras' triangulation: {height:.2f} m")
        angles, seconds = {}, {}
        for chosen in [c for r in (1, 2, 3, 4) for c in itertools.combinations(CAMERAS, r)]:
            if len(chosen) == 1 and chosen[0] != "cam01":
                continue
            angles[chosen], seconds[chosen] = _refine_and_ik(tmp, chosen, height, "-".join(chosen))
        pairs = list(itertools.combinations(CAMERAS, 2))
        print("\npair          against the other two's triangulation   largest")
        to_reference = []
        for pair in pairs:
            others = tuple(c for c in CAMERAS if c not in pair)
            points = _triangulation(views, others)
            for name in others:
                exact = _keypoints_from_points(points, views[name][1], Keypoints.load(tmp / name / "keypoints.npz"))
                exact.save(tmp / f"{name}_exact_{'-'.join(pair)}.npz")
            reference, _ = _refine_and_ik(tmp, others, height, f"reference-{'-'.join(pair)}",
                                          [tmp / f"{name}_exact_{'-'.join(pair)}.npz" for name in others])
            per_dof = _mae(angles[pair], reference)
            to_reference.append(per_dof.mean())
            worst = np.argsort(-per_dof)[:3]
            print(f"{'+'.join(pair):13s} {per_dof.mean():5.1f} deg" + " " * 31
                  + ", ".join(f"{NAMES[i]} {per_dof[i]:.0f}" for i in worst))
        between = [_mae(angles[a], angles[b]).mean() for a, b in itertools.combinations(pairs, 2)]
        triples = [c for c in angles if len(c) == 3]
        to_all = {t: _mae(angles[t], angles[CAMERAS]).mean() for t in triples}
        pair_to_all = {p: _mae(angles[p], angles[CAMERAS]).mean() for p in pairs}
        print(f"\npairs against the other two's triangulation: {np.mean(to_reference):.1f} deg mean, "
              f"{max(to_reference):.1f} largest (held to 4.0)")
        print(f"pairs against each other: {np.mean(between):.1f} deg mean pairwise MAE, {max(between):.1f} largest "
              f"(held to 4.0)")
        print("triples against the four cameras: " + ", ".join(f"{'+'.join(t)} {v:.1f}" for t, v in to_all.items())
              + " deg (held to 3.0)")
        print("pairs against the four cameras: " + ", ".join(f"{'+'.join(p)} {v:.1f}" for p, v in pair_to_all.items())
              + " deg")
        alone = _mae(angles[("cam01",)], angles[CAMERAS]).mean()
        print(f"cam01 alone against the four cameras: {alone:.1f} deg")
        one = seconds[("cam01",)]
        print(f"refine time: cam01 alone {one:.1f} s; pairs {min(seconds[p] for p in pairs):.1f}-"
              f"{max(seconds[p] for p in pairs):.1f} s ({min(seconds[p] for p in pairs) / one:.2f}-"
              f"{max(seconds[p] for p in pairs) / one:.2f}x); the four {seconds[CAMERAS]:.1f} s "
              f"({seconds[CAMERAS] / one:.2f}x)")


def _view(folder: Path):
    """(observations as the refinement makes them, the camera with its extrinsics)."""
    from drakecap.camera import Camera

    keypoints = Keypoints.load(folder / "keypoints.npz")
    camera = Camera.load(folder / "camera.yaml")
    return observations(keypoints, camera, 0.0, side_swaps(keypoints.world, keypoints.usable)), camera


def _triangulation(views: dict, names) -> np.ndarray:
    """(T, 33, 3) the triangulation of `names`' keypoints (NaN where fewer than two agree)."""
    obs = [views[n][0] for n in names]
    cameras = [views[n][1] for n in names]
    return triangulate(np.stack([o.uv for o in obs]), np.stack([o.confidence for o in obs]) / KEYPOINT_WEIGHTS,
                       np.stack([o.K for o in obs]), np.stack([c.R_CW for c in cameras]),
                       np.stack([c.p_CW for c in cameras])).points


def _refine_and_ik(tmp: Path, names, height: float, label: str, keypoints=None):
    """-> ((T, DOFs) degrees, the refinement's seconds)."""
    keypoints = keypoints or [tmp / n / "keypoints.npz" for n in names]
    out = tmp / label
    start = time.perf_counter()
    run_refine(keypoints, [tmp / n / "camera.yaml" for n in names], height, out / "refine", progress=False)
    elapsed = time.perf_counter() - start
    solution = run_ik(markers_path=out / "refine" / "markers.trc", static_path=out / "refine" / "static.trc",
                      mass=70.0, out_dir=out / "ik", static_on_floor=True, quiet=True).solution
    columns = [solution.coordinates[:, solution.coordinate_names.index(d)] for d in NAMES]
    return np.degrees(np.stack(columns, 1)), elapsed


def _mae(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    n = min(len(a), len(b))
    return np.degrees(np.abs(np.angle(np.exp(1j * np.radians(a[:n] - b[:n])))).mean(0))


if __name__ == "__main__":
    main()
