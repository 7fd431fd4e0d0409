"""Builds a Drake MultibodyPlant from a `Skeleton`.

Every elementary motion becomes one 1-DOF Drake joint (revolute or
prismatic); a multi-DOF OpenSim joint is a chain of them through massless
links. A motion that is its coordinate's value is a joint named after the
coordinate; a coupled motion (`Motion.function`, the Walker knee's off-axis
rotations and translations) is a joint named `<joint>_<i>` whose position
the coordinate's spline sets. So the plant has nq >= N positions for the N
coordinates: go through `q_from_coordinates` and `coupling_jacobian`
(positions are in Drake's tree order, not the skeleton's).

OpenSim's ground G (Y up) is a frame welded to Drake's world W (Z up):
X_WG rotates +90 deg about x, so y_G = z_W and the floor is z_W = 0.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.interpolate import CubicSpline
from pydrake.math import RigidTransform, RollPitchYaw, RotationMatrix
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph, MultibodyPlant
from pydrake.multibody.tree import (
    FixedOffsetFrame, PrismaticJoint, RevoluteJoint, RotationalInertia, SpatialInertia,
    WeldJoint)

from drakecap.errors import DrakecapError
from drakecap.models.skeleton import Pose, Skeleton

GROUND_FRAME = "ground"
R_WG = RotationMatrix.MakeXRotation(np.pi / 2)
# Drake's world W from OpenSim's ground G, as a plain matrix for data arrays.
R_WG_matrix = R_WG.matrix()


@dataclass
class Coupling:
    """Plant positions `q_indices` = spline(coordinate `coordinate_index`):
    one vector-valued spline for all the motions one coordinate drives."""

    q_indices: np.ndarray
    coordinate_index: int
    spline: CubicSpline


@dataclass
class SkeletonPlant:
    """A finalized plant with the skeleton it came from.

    coordinate_names: the skeleton's coordinates, in skeleton order.
    q_index: (N,) int, plant position index of each coordinate.
    couplings: the plant positions that splines of coordinates set.
    """

    plant: MultibodyPlant
    skeleton: Skeleton
    coordinate_names: list[str]
    q_index: np.ndarray
    couplings: list[Coupling]
    scene_graph: object = None

    def q_from_coordinates(self, values: np.ndarray) -> np.ndarray:
        """(..., N) coordinates in skeleton order -> (..., nq) plant positions."""
        values = np.asarray(values, dtype=float)
        q = np.zeros(values.shape[:-1] + (self.plant.num_positions(),))
        q[..., self.q_index] = values
        for c in self.couplings:
            q[..., c.q_indices] = c.spline(values[..., c.coordinate_index])
        return q

    def coupling_jacobian(self, values: np.ndarray) -> np.ndarray:
        """dq/dvalues at (N,) coordinates: G (nq, N), so that v = G qdot_coordinates."""
        G = np.zeros((self.plant.num_positions(), len(self.coordinate_names)))
        G[self.q_index, np.arange(len(self.q_index))] = 1.0
        for c in self.couplings:
            G[c.q_indices, c.coordinate_index] = c.spline(values[c.coordinate_index], 1)
        return G

    def coupling_bias(self, values: np.ndarray, speeds: np.ndarray) -> np.ndarray:
        """The velocity-product part of the coupled accelerations: with
        q_c = f(x), qddot_c = f'(x) xddot + f''(x) xdot^2, this is (nq,) with
        f''(x) xdot^2 at coupled positions, so vdot = G xddot + bias."""
        bias = np.zeros(self.plant.num_positions())
        for c in self.couplings:
            x, xdot = values[c.coordinate_index], speeds[c.coordinate_index]
            bias[c.q_indices] = c.spline(x, 2) * xdot ** 2
        return bias

    def coordinates_from_q(self, q: np.ndarray) -> np.ndarray:
        """(..., nq) plant positions -> (..., N) coordinates in skeleton order."""
        return q[..., self.q_index]

    def default_coordinates(self) -> np.ndarray:
        return np.array([c.default for c in self.skeleton.coordinates])

    def marker_positions(self, coordinates: np.ndarray, names: list[str] | None = None) -> np.ndarray:
        """Forward kinematics of the model markers.

        coordinates: (T, N) in skeleton order. Returns p_GM: (T, M, 3) m in
        OpenSim's ground G (the frame .trc files use), markers in `names`
        order (default: all the skeleton's markers).
        """
        markers = [self.skeleton.marker(n) for n in names] if names else self.skeleton.markers
        context = self.plant.CreateDefaultContext()
        G = self.plant.GetFrameByName(GROUND_FRAME)
        p_GM = np.empty((len(coordinates), len(markers), 3))
        for k, values in enumerate(coordinates):
            self.plant.SetPositions(context, self.q_from_coordinates(values))
            for j, marker in enumerate(markers):
                p_GM[k, j] = self.plant.CalcPointsPositions(
                    context, self.body_frame(marker.body), np.array(marker.p_BM), G).ravel()
        return p_GM

    def body_frame(self, name: str):
        return _frame(self.plant, name)


def transform(pose: Pose) -> RigidTransform:
    return RigidTransform(RollPitchYaw(pose.rpy), pose.translation)


def build_plant(skeleton: Skeleton, builder=None) -> SkeletonPlant:
    """Builds and finalizes the plant.

    With a DiagramBuilder, the plant is added with a SceneGraph and the
    skeleton's visual geometry is registered (for Meshcat); without, a bare
    continuous plant is made (for kinematics and dynamics).
    """
    scene_graph = None
    if builder is not None:
        plant, scene_graph = AddMultibodyPlantSceneGraph(builder, time_step=0.0)
    else:
        plant = MultibodyPlant(time_step=0.0)
    plant.AddFrame(FixedOffsetFrame(GROUND_FRAME, plant.world_frame(), RigidTransform(R_WG)))
    plant.mutable_gravity_field().set_gravity_vector(R_WG_matrix @ np.array(skeleton.gravity))
    for body in skeleton.bodies:
        plant.AddRigidBody(body.name, _spatial_inertia(body))
    coordinates = {c.name: c for c in skeleton.coordinates}
    for joint in skeleton.joints:
        _add_joint(plant, joint, coordinates)
    if scene_graph is not None:
        _register_visuals(plant, skeleton)
    plant.Finalize()
    names = [c.name for c in skeleton.coordinates]
    missing = [n for n in names if not plant.HasJointNamed(n)]
    if missing:
        raise DrakecapError(f"coordinates {', '.join(missing)} drive no joint directly "
                            "(each needs one motion that is its own value)")
    q_index = np.array([plant.GetJointByName(n).position_start() for n in names], dtype=int)
    return SkeletonPlant(plant, skeleton, names, q_index, _couplings(plant, skeleton, names),
                         scene_graph)


def _couplings(plant, skeleton, names) -> list[Coupling]:
    """Coupled motions grouped by driving coordinate and knots, so that one
    spline evaluation sets them all (this is IK's inner loop)."""
    groups = {}
    for joint in skeleton.joints:
        for i, motion in enumerate(joint.motions):
            if motion.function is None:
                continue
            key = (motion.coordinate, tuple(motion.function["x"]))
            q = plant.GetJointByName(f"{joint.name}_{i}").position_start()
            groups.setdefault(key, []).append((q, motion.function["y"]))
    return [Coupling(np.array([q for q, _ in members]), names.index(coordinate),
                     CubicSpline(x, np.array([y for _, y in members]).T, bc_type="natural"))
            for (coordinate, x), members in groups.items()]


def _spatial_inertia(body) -> SpatialInertia:
    Ixx, Iyy, Izz, Ixy, Ixz, Iyz = body.inertia
    return SpatialInertia.MakeFromCentralInertia(
        body.mass, np.array(body.p_BBcm), RotationalInertia(Ixx, Iyy, Izz, Ixy, Ixz, Iyz))


def _frame(plant, body_name):
    if body_name == GROUND_FRAME:
        return plant.GetFrameByName(GROUND_FRAME)
    return plant.GetBodyByName(body_name).body_frame()


def _add_joint(plant, joint, coordinates) -> None:
    frame_F = plant.AddFrame(FixedOffsetFrame(f"{joint.name}_F", _frame(plant, joint.parent),
                                              transform(joint.X_PF)))
    frame_M = plant.AddFrame(FixedOffsetFrame(f"{joint.name}_M", _frame(plant, joint.child),
                                              transform(joint.X_CM)))
    if not joint.motions:
        plant.AddJoint(WeldJoint(joint.name, frame_F, frame_M, RigidTransform()))
        return
    frame_on_parent = frame_F
    for i, motion in enumerate(joint.motions):
        if i == len(joint.motions) - 1:
            frame_on_child = frame_M
        else:
            link = plant.AddRigidBody(f"{joint.name}_link{i}", SpatialInertia.Zero())
            frame_on_child = link.body_frame()
        kind = RevoluteJoint if motion.kind == "revolute" else PrismaticJoint
        coordinate = coordinates[motion.coordinate]
        if motion.function is None:
            drake_joint = plant.AddJoint(kind(motion.coordinate, frame_on_parent, frame_on_child,
                                              np.array(motion.axis)))
            drake_joint.set_position_limits([coordinate.range[0]], [coordinate.range[1]])
            drake_joint.set_default_positions([coordinate.default])
        else:
            drake_joint = plant.AddJoint(kind(f"{joint.name}_{i}", frame_on_parent, frame_on_child,
                                              np.array(motion.axis)))
            spline = CubicSpline(motion.function["x"], motion.function["y"], bc_type="natural")
            drake_joint.set_default_positions([float(spline(coordinate.default))])
        frame_on_parent = frame_on_child


def _register_visuals(plant, skeleton) -> None:
    from pydrake.geometry import Capsule, Ellipsoid

    bone = np.array([0.85, 0.82, 0.75, 1.0])
    for body in skeleton.bodies:
        drake_body = plant.GetBodyByName(body.name)
        for i, g in enumerate(body.geometry):
            if g.kind == "capsule":
                p_BA, p_BZ = np.array(g.p_BA), np.array(g.p_BZ)
                length = float(np.linalg.norm(p_BZ - p_BA))
                # Drake's capsule runs along its frame's z axis.
                R_BG = RotationMatrix.MakeFromOneVector(p_BZ - p_BA, 2)
                X_BG = RigidTransform(R_BG, 0.5 * (p_BA + p_BZ))
                shape = Capsule(g.radius, length)
            else:
                X_BG = RigidTransform(np.array(g.p_BA))
                shape = Ellipsoid(*g.radii)
            plant.RegisterVisualGeometry(drake_body, X_BG, shape, f"{body.name}_visual{i}", bone)
