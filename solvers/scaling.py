"""Scaling a generic skeleton to a subject, as OpenSim's Scale tool does.

1. Scale factors: each measurement's factor is the mean, over its marker
   pairs, of the experimental distance (averaged over the static trial)
   divided by the model's distance in the default pose; it scales its bodies
   along its axes. Bodies no measurement covers take the height ratio.
   Without a static trial, every body takes height / model height.
2. The skeleton is scaled: every point fixed on a body (joint frames, mass
   centre, markers, geometry) is multiplied per axis by that body's factors;
   masses are multiplied by one factor so they sum to the subject's mass
   (the mass distribution is kept); inertias follow the stretch of a body of
   that mass (second moments S' = D S D, D = diag(factors)). Muscle paths move
   with their bodies, and the muscles' optimal fibre and tendon slack lengths
   follow their path's length in the default pose.
3. Marker placement: IK of the static pose (the set-up's marker weights and
   coordinate targets) on the time-averaged markers, then every marker
   measured in the static trial is moved to where it was seen, in its body.
"""

from __future__ import annotations

import copy
import pickle
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from scipy.optimize import least_squares
from scipy.spatial.transform import Rotation

from drakecap.errors import DrakecapError
from drakecap.io.cache import kept_array
from drakecap.models import muscle_paths as paths_module, plant as plant_module, skeleton as skeleton_module
from drakecap.models.muscle_paths import MusclePaths
from drakecap.models.plant import R_WG_matrix, build_plant
from drakecap.models.skeleton import Skeleton
from drakecap.solvers.ik import MarkerIK, marker_targets

MASS_RANGE = (10.0, 300.0)      # kg
HEIGHT_RANGE = (0.5, 2.5)       # m
VERTICAL = "pelvis_ty"          # the coordinate that moves the whole body up (OpenSim's y)
# The coordinates (less the side) that level a foot on the floor: its pitch and its roll.
FOOT_LEVELLERS = ("ankle_angle", "subtalar_angle")


@dataclass
class ScalingReport:
    """What scaling found: factors per body, per measurement ratio, and the
    static pose's marker RMS (m) before markers were moved."""

    mass: float
    height: float | None
    factors: dict[str, list[float]]
    measurements: dict[str, float] = field(default_factory=dict)
    static_marker_rms: float | None = None
    static_coordinates: dict[str, float] = field(default_factory=dict)


def check_subject(mass: float, height: float | None) -> None:
    if not MASS_RANGE[0] <= mass <= MASS_RANGE[1]:
        raise DrakecapError(f"mass {mass:g} kg is outside {MASS_RANGE[0]:g}-{MASS_RANGE[1]:g} kg")
    if height is not None and not HEIGHT_RANGE[0] <= height <= HEIGHT_RANGE[1]:
        raise DrakecapError(f"height {height:g} m is outside "
                            f"{HEIGHT_RANGE[0]:g}-{HEIGHT_RANGE[1]:g} m")


def measured_factors(skeleton: Skeleton, static_names: list[str], p_GM: np.ndarray,
                     fallback: float) -> tuple[dict[str, list[float]], dict[str, float]]:
    """Per-body scale factors from the skeleton's measurements.

    p_GM: (T, M, 3) static-trial markers (m); a pair with a missing marker is
    skipped, a measurement with no usable pair takes `fallback`.
    """
    sp = build_plant(skeleton)
    needed = sorted({n for m in skeleton.measurements for pair in m.marker_pairs for n in pair})
    model_names = {m.name for m in skeleton.markers}
    present = [n for n in needed if n in model_names]
    p_GM_model = sp.marker_positions(sp.default_coordinates()[None], present)[0]
    model_p = dict(zip(present, p_GM_model))
    factors = {body.name: [fallback] * 3 for body in skeleton.bodies}
    ratios = {}
    for measurement in skeleton.measurements:
        values = []
        for a, b in measurement.marker_pairs:
            if a not in model_p or b not in model_p or a not in static_names or b not in static_names:
                continue
            d = np.linalg.norm(p_GM[:, static_names.index(a)] - p_GM[:, static_names.index(b)], axis=1)
            if np.all(np.isnan(d)):
                continue
            values.append(np.nanmean(d) / np.linalg.norm(model_p[a] - model_p[b]))
        ratio = float(np.mean(values)) if values else fallback
        ratios[measurement.name] = ratio
        for body in measurement.bodies:
            if body not in factors:
                continue
            for axis in measurement.axes:
                factors[body]["XYZ".index(axis)] = ratio
    return factors, ratios


def scale_skeleton(skeleton: Skeleton, factors: dict[str, list[float]], mass: float) -> Skeleton:
    """A new skeleton with bodies stretched by `factors` and mass `mass` (kg)."""
    scaled = copy.deepcopy(skeleton)
    mass_ratio = mass / skeleton.mass
    s = {name: np.asarray(f, dtype=float) for name, f in factors.items()}
    one = np.ones(3)
    for body in scaled.bodies:
        f = s.get(body.name, one)
        body.p_BBcm = (np.array(body.p_BBcm) * f).tolist()
        body.inertia = _stretched_inertia(body.inertia, f, mass_ratio).tolist()
        body.mass = body.mass * mass_ratio
        for g in body.geometry:
            g.p_BA = (np.array(g.p_BA) * f).tolist()
            if g.p_BZ is not None:
                g.p_BZ = (np.array(g.p_BZ) * f).tolist()
            if g.radius is not None:
                g.radius = float(g.radius * np.median(f))
            if g.radii is not None:
                g.radii = (np.array(g.radii) * f).tolist()
    for joint in scaled.joints:
        f_parent = s.get(joint.parent, one)
        joint.X_PF.translation = (np.array(joint.X_PF.translation) * f_parent).tolist()
        joint.X_CM.translation = (np.array(joint.X_CM.translation) * s.get(joint.child, one)).tolist()
        _stretch_coupled_translations(joint, f_parent)
    for marker in scaled.markers:
        marker.p_BM = (np.array(marker.p_BM) * s.get(marker.body, one)).tolist()
    _scale_muscles(skeleton, scaled, s)
    for sphere in scaled.contact.spheres:
        # OpenCap moves the spheres with the foot's length and width, not its height.
        f = s.get(sphere.body, one) * np.array([1.0, 0.0, 1.0]) + np.array([0.0, 1.0, 0.0])
        sphere.p_BS = (np.array(sphere.p_BS) * f).tolist()
    scaled.height = skeleton.height * _stature_factor(factors)
    scaled.scale_factors = {name: list(map(float, f)) for name, f in factors.items()}
    return scaled


def _scale_muscles(skeleton: Skeleton, scaled: Skeleton, s: dict[str, np.ndarray]) -> None:
    """As OpenSim's ScaleTool: path points and wrap cylinders move with their bodies, a
    cylinder's radius by the mean stretch of its x and y axes and its length by that of z,
    and each muscle's optimal fibre and tendon slack lengths by its path's length ratio in
    the default pose."""
    if not scaled.muscles:
        return
    one = np.ones(3)
    for muscle in scaled.muscles:
        for point in muscle.points:
            point.p_BP = (np.array(point.p_BP) * s.get(point.body, one)).tolist()
    for cylinder in scaled.wrap_cylinders:
        f = s.get(cylinder.body, one)
        R_BC = Rotation.from_euler("xyz", cylinder.X_BW.rpy).as_matrix()
        cylinder.X_BW.translation = (np.array(cylinder.X_BW.translation) * f).tolist()
        stretch = np.linalg.norm(R_BC * f[:, None], axis=0)
        cylinder.radius = float(cylinder.radius * 0.5 * (stretch[0] + stretch[1]))
        cylinder.length = float(cylinder.length * stretch[2])
    before = _generic_path_lengths(skeleton)
    after = _default_path_lengths(scaled)
    for muscle, ratio in zip(scaled.muscles, after / before):
        muscle.optimal_fiber_length *= float(ratio)
        muscle.tendon_slack_length *= float(ratio)


def _default_path_lengths(skeleton: Skeleton) -> np.ndarray:
    sp = build_plant(skeleton)
    return MusclePaths(sp).evaluate(sp.default_coordinates()[None], moment_arms=False).lengths[0]


def _generic_path_lengths(skeleton: Skeleton) -> np.ndarray:
    """_default_path_lengths of the skeleton scaled from, the same for every subject: kept in
    the cache, keyed by the skeleton and the code that computes them (0.3-0.4 s to compute
    again, a sixth of a short trial's whole `ik` command)."""
    code = [Path(module.__file__).read_bytes() for module in (paths_module, plant_module, skeleton_module)]
    return kept_array("default_path_lengths", [pickle.dumps(skeleton, protocol=4), *code],
                      lambda: _default_path_lengths(skeleton))


def _stretch_coupled_translations(joint, f_parent: np.ndarray) -> None:
    """Coupled translations (the Walker knee's) move in F, fixed on the
    parent: stretch them with the parent, D_F = R_PF^T diag(f) R_PF, which
    may turn their axis when the factors differ. They precede the joint's
    rotations, as OpenSim's do."""
    R_PF = Rotation.from_euler("xyz", joint.X_PF.rpy).as_matrix()
    D_F = R_PF.T @ np.diag(f_parent) @ R_PF
    for motion in joint.motions:
        if motion.kind != "prismatic" or motion.function is None:
            continue
        stretched = D_F @ np.array(motion.axis)
        length = float(np.linalg.norm(stretched))
        motion.axis = (stretched / length).tolist()
        motion.function["y"] = (np.array(motion.function["y"]) * length).tolist()


def _stature_factor(factors) -> float:
    """Vertical (Y) factors of the segments that stack up to standing height."""
    chain = [b for b in ("pelvis", "femur_r", "tibia_r", "torso") if b in factors]
    if not chain:
        return float(np.mean([f[1] for f in factors.values()]))
    return float(np.mean([factors[b][1] for b in chain]))


def _stretched_inertia(inertia6, f: np.ndarray, mass_ratio: float) -> np.ndarray:
    Ixx, Iyy, Izz, Ixy, Ixz, Iyz = inertia6
    I = np.array([[Ixx, Ixy, Ixz], [Ixy, Iyy, Iyz], [Ixz, Iyz, Izz]])
    S = 0.5 * np.trace(I) * np.eye(3) - I          # second moments of mass
    S = np.diag(f) @ S @ np.diag(f)
    I = mass_ratio * (np.trace(S) * np.eye(3) - S)
    return np.array([I[0, 0], I[1, 1], I[2, 2], I[0, 1], I[0, 2], I[1, 2]])


def place_markers(skeleton: Skeleton, static_names: list[str], p_GM: np.ndarray,
                  time: np.ndarray, feet_on_floor: bool = False) -> tuple[Skeleton, float, dict[str, float]]:
    """Solves the static pose and moves the static trial's markers onto the
    model where they were seen. With `feet_on_floor` (a static trial known to
    stand on z = 0, as the video's rest pose does), the pose is first moved
    up or down until the lowest contact sphere touches the floor.
    -> (skeleton, marker RMS before, pose)."""
    sp = build_plant(skeleton)
    mean_p_GM = np.nanmean(p_GM, axis=0, keepdims=True)                 # (1, M, 3)
    weights = skeleton.static_pose.marker_weights or None
    targets = marker_targets(sp, static_names, mean_p_GM, time[:1], weights)
    coordinate_targets = {name: tuple(v) for name, v in skeleton.static_pose.coordinate_targets.items()
                          if name in sp.coordinate_names}
    ik = MarkerIK(sp, targets.names, targets.weights, coordinate_targets)
    p_WM = targets.p_WM[0]
    values = ik.solve_frame(p_WM, ik.initial_guess(p_WM))[0]
    errors = ik.marker_errors(values, p_WM)
    rms = float(np.sqrt(np.mean(errors ** 2)))
    plant, context = sp.plant, sp.plant.CreateDefaultContext()
    plant.SetPositions(context, sp.q_from_coordinates(values))
    if feet_on_floor and skeleton.contact.spheres and VERTICAL in sp.coordinate_names:
        # The video's rest pose stands on flat soles: the model's feet are levelled first, so
        # that a foot flat in the video is flat on the model. With the ankles at their static
        # targets, the model stood on its heels, the toes' spheres 1.7 cm up (4.5 deg).
        values = level_feet(sp, values)
        plant.SetPositions(context, sp.q_from_coordinates(values))
        # The template's foot markers sit 3 cm lower on the foot than the model's: placed from
        # the markers alone, the model's feet stood 4-5 cm into the video's floor.
        values[sp.coordinate_names.index(VERTICAL)] -= sphere_bottoms(sp, context, skeleton.contact.spheres).min()
        plant.SetPositions(context, sp.q_from_coordinates(values))
    placed = copy.deepcopy(skeleton)
    model_names = {m.name for m in placed.markers}
    for j, name in enumerate(static_names):
        if name not in model_names or np.isnan(mean_p_GM[0, j]).any():
            continue
        marker = placed.marker(name)
        p_WM_seen = R_WG_matrix @ mean_p_GM[0, j]
        X_WB = sp.body_frame(marker.body).CalcPoseInWorld(context)
        marker.p_BM = (X_WB.inverse() @ p_WM_seen).tolist()
    pose = dict(zip(sp.coordinate_names, map(float, values)))
    return placed, rms, pose


def sphere_bottoms(sp, context, spheres) -> np.ndarray:
    """(S,) heights (m) above the floor of the lowest points of `spheres` (ContactSphere) in the
    pose that `context` holds."""
    W = sp.plant.world_frame()
    return np.array([sp.plant.CalcPointsPositions(context, sp.body_frame(s.body), np.array(s.p_BS, dtype=float),
                                                  W)[2, 0] - s.radius for s in spheres])


def level_feet(sp, values: np.ndarray) -> np.ndarray:
    """Coordinates (N,) with each foot's FOOT_LEVELLERS turned so that the lowest points of
    its contact spheres are at one height: the sole flat on a level floor, the rest of the
    pose as given. A foot without spheres or those coordinates is left as it is."""
    plant, context = sp.plant, sp.plant.CreateDefaultContext()
    values = values.copy()
    for side in "rl":
        columns = [sp.coordinate_names.index(f"{name}_{side}") for name in FOOT_LEVELLERS
                   if f"{name}_{side}" in sp.coordinate_names]
        spheres = [s for s in sp.skeleton.contact.spheres if s.body.endswith(f"_{side}")]
        if not columns or len(spheres) < 3:
            continue

        def spread(angles):
            values[columns] = angles
            plant.SetPositions(context, sp.q_from_coordinates(values))
            bottoms = sphere_bottoms(sp, context, spheres)
            return bottoms - bottoms.mean()

        values[columns] = least_squares(spread, values[columns], xtol=1e-10).x
    return values


def scale_to_subject(skeleton: Skeleton, *, mass: float, height: float | None = None,
                     static_names: list[str] | None = None, static_p_GM: np.ndarray | None = None,
                     static_time: np.ndarray | None = None,
                     feet_on_floor: bool = False) -> tuple[Skeleton, ScalingReport]:
    """Scales from a static trial when given, else from height and mass;
    `feet_on_floor`: see place_markers."""
    check_subject(mass, height)
    height_ratio = 1.0 if height is None else height / skeleton.height
    if static_p_GM is None:
        if height is None:
            raise DrakecapError("scaling needs a static trial or the subject's height")
        factors = {body.name: [height_ratio] * 3 for body in skeleton.bodies}
        scaled = scale_skeleton(skeleton, factors, mass)
        scaled.height = height
        return scaled, ScalingReport(mass, height, factors)
    factors, ratios = measured_factors(skeleton, static_names, static_p_GM, height_ratio)
    scaled = scale_skeleton(skeleton, factors, mass)
    if height is not None:
        scaled.height = height
    placed, rms, pose = place_markers(scaled, static_names, static_p_GM, static_time, feet_on_floor)
    return placed, ScalingReport(mass, height, factors, ratios, rms, pose)
