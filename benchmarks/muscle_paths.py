"""Muscle-tendon lengths and moment arms against OpenSim 4.6, on the scaled lab subject.

    python benchmarks/muscle_paths.py [--data ../shared/data] [--trials walking1 squats1 STS1]

drakecap ik scales LaiUhlrich2022 on static1 and solves each trial's IK; OpenSim scales the
same .osim by the same factors (Model.scale) and evaluates its muscles at our IK's
coordinates, every frame. Printed: the scaled optimal fibre and tendon slack lengths, and per
trial the RMS length error of every muscle and the RMS moment-arm error of every
muscle-coordinate pair whose moment arm exceeds 5 mm somewhere (the worst ten of each).

OpenSim caches a wrap point's position in ground the first time its path is evaluated in a
state; a path with two wrap objects (the gastrocnemii) that moves its tangent points in a
later iteration then adds straight segments to the old points and the wrap's arc from the
new ones. Its reported length is then not the length of its own path. The benchmark also
prints that path's own length (OpenSim's points, their positions recomputed) for those
muscles, which is what drakecap computes.
"""

from __future__ import annotations

import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import lab_validation_arguments  # noqa: E402

from drakecap.io.kinematics_file import read_kinematics  # noqa: E402
from drakecap.kinematics import run_ik  # noqa: E402
from drakecap.models.muscle_paths import MusclePaths  # noqa: E402
from drakecap.models.plant import build_plant  # noqa: E402
from drakecap.models.skeleton import Skeleton  # noqa: E402

MASS = 60.0
LEG = ("hip_flexion", "hip_adduction", "hip_rotation", "knee_angle", "ankle_angle",
       "subtalar_angle", "mtp_angle")
SIGNIFICANT = 0.005      # m: moment arms scored where they exceed this somewhere


def _opensim_model(osim_path: Path, skeleton: Skeleton):
    import opensim as osim

    model = osim.Model(str(osim_path))
    state = model.initSystem()
    scales = osim.ScaleSet()
    for body, factors in skeleton.scale_factors.items():
        scale = osim.Scale()
        scale.setSegmentName(body)
        scale.setScaleFactors(osim.Vec3(*factors))
        scale.setApply(True)
        scales.cloneAndAppend(scale)
    # Mass too: the moments a peer computes from this model depend on it.
    model.scale(state, scales, True, float(skeleton.mass))
    state = model.initSystem()
    return model, state


def _opensim_paths(model, state, names, coordinates, muscles, columns):
    """OpenSim's lengths (T, M), its own path's recomputed length (T, M) and moment arms
    (T, M, N) at `columns` (per muscle, the coordinate indices to evaluate)."""
    import opensim as osim

    coordinate_set = model.getCoordinateSet()
    handles = [coordinate_set.get(n) for n in names]
    muscle_set = model.getMuscles()
    T, M = len(coordinates), len(muscles)
    lengths, own, arms = np.zeros((T, M)), np.zeros((T, M)), np.zeros((T, M, len(names)))
    for k, values in enumerate(coordinates):
        for handle, value in zip(handles, values):
            handle.setValue(state, float(value), False)
        model.assemble(state)
        model.realizePosition(state)
        for j, name in enumerate(muscles):
            muscle = muscle_set.get(name)
            lengths[k, j] = muscle.getLength(state)
            path = osim.GeometryPath.safeDownCast(muscle.getPath()).getCurrentPath(state)
            points = []
            for i in range(path.getSize()):
                point = path.get(i)
                X_GF = point.getParentFrame().getTransformInGround(state)
                p = X_GF.shiftFrameStationToBase(point.getLocation(state)).to_numpy()
                wrap = osim.PathWrapPoint.safeDownCast(point)
                points.append((p, wrap.getWrapLength(state) if wrap else None,
                               point.getWrapObject().getName() if point.getWrapObject() else None))
            total = 0.0
            for (pa, _, wa), (pb, arc, wb) in zip(points[:-1], points[1:]):
                total += arc if (wa is not None and wa == wb) else float(np.linalg.norm(pb - pa))
            own[k, j] = total
            for i in columns[j]:
                arms[k, j, i] = muscle.computeMomentArm(state, handles[i])
    return lengths, own, arms


def main() -> int:
    args, subject = lab_validation_arguments(__doc__.splitlines()[0], opensim=True)
    if subject is None:
        return 1
    osim_path = args.data / "models/LaiUhlrich2022.osim"
    work = Path(tempfile.mkdtemp(prefix="muscle_paths_"))
    model = state = None
    worst_length, worst_arm = [], []
    for trial in args.trials:
        out = work / trial
        run_ik(markers_path=subject / f"MarkerData/{trial}.trc",
               static_path=subject / "MarkerData/static1.trc", mass=MASS, out_dir=out, quiet=True)
        skeleton = Skeleton.load(out / "model")
        if model is None:
            model, state = _opensim_model(osim_path, skeleton)
            _print_parameters(model, skeleton)
        names = [c.name for c in skeleton.coordinates]
        _, coordinates = read_kinematics(out / "kinematics.mot", skeleton)
        paths = MusclePaths(build_plant(skeleton))
        muscles = [m.name for m in paths.muscles]
        columns = [[names.index(f"{c}_{m[-1]}") for c in LEG] for m in muscles]
        begin = time.perf_counter()
        ours = paths.evaluate(coordinates)
        our_wall = time.perf_counter() - begin
        begin = time.perf_counter()
        lengths, own, arms = _opensim_paths(model, state, names, coordinates, muscles, columns)
        their_wall = time.perf_counter() - begin
        length_rms = np.sqrt(np.mean((ours.lengths - lengths) ** 2, axis=0))
        own_rms = np.sqrt(np.mean((ours.lengths - own) ** 2, axis=0))
        print(f"\n== {trial}: {len(coordinates)} frames, {len(muscles)} muscles; drakecap {our_wall:.1f} s "
              f"(lengths and all moment arms), OpenSim {their_wall:.1f} s (lengths, 7 moment arms each)")
        print(f"length RMS error: median {np.median(length_rms) * 1e3:.3f} mm, max "
              f"{length_rms.max() * 1e3:.3f} mm; muscles over 1 mm: "
              f"{', '.join(m for m, e in zip(muscles, length_rms) if e > 1e-3) or 'none'}")
        print("worst ten lengths (RMS mm; against OpenSim's own path where it differs):")
        for j in np.argsort(-length_rms)[:10]:
            print(f"  {muscles[j]:14s} {length_rms[j] * 1e3:7.3f}   own path {own_rms[j] * 1e3:7.3f}")
        pairs = []
        for j, cols in enumerate(columns):
            for i in cols:
                if np.abs(arms[:, j, i]).max() > SIGNIFICANT:
                    error = np.sqrt(np.mean((ours.moment_arms[:, j, i] - arms[:, j, i]) ** 2))
                    pairs.append((error, muscles[j], names[i], np.abs(arms[:, j, i]).max()))
        pairs.sort(reverse=True)
        over = [p for p in pairs if p[0] > 2e-3]
        print(f"moment arms: {len(pairs)} pairs over 5 mm; RMS error median "
              f"{np.median([p[0] for p in pairs]) * 1e3:.3f} mm, max {pairs[0][0] * 1e3:.3f} mm; "
              f"pairs over 2 mm: {len(over)}")
        print("worst ten moment arms (RMS error mm, peak |moment arm| mm):")
        for error, muscle, coordinate, peak in pairs[:10]:
            print(f"  {muscle:14s} {coordinate:18s} {error * 1e3:7.3f} {peak * 1e3:7.1f}")
        worst_length.append(max(own_rms.max(), 0.0))
        worst_arm.append(pairs[0][0])
    print(f"\nall trials: worst length RMS against OpenSim's own paths {max(worst_length) * 1e3:.3f} mm "
          f"(target 1), worst moment-arm RMS {max(worst_arm) * 1e3:.3f} mm (target 2)")
    return 0


def _print_parameters(model, skeleton: Skeleton) -> None:
    """OpenSim scales a muscle's lengths by its path's length ratio too; for the
    gastrocnemii that ratio carries its stale wrap points (see above)."""
    muscle_set = model.getMuscles()
    errors = {}
    for muscle in skeleton.muscles:
        theirs = muscle_set.get(muscle.name)
        errors[muscle.name] = max(abs(muscle.optimal_fiber_length / theirs.getOptimalFiberLength() - 1),
                                  abs(muscle.tendon_slack_length / theirs.getTendonSlackLength() - 1))
    double = [m.name for m in skeleton.muscles if len(m.wraps) > 1]
    single = max(e for name, e in errors.items() if name not in double)
    print(f"scaled optimal fibre and tendon slack lengths against OpenSim's Model.scale: largest relative "
          f"difference {single:.1e} (one or no wrap object); {', '.join(f'{n} {errors[n]:.1e}' for n in double)}")


if __name__ == "__main__":
    sys.exit(main())
