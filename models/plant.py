"""Builds a Drake MultibodyPlant from a `Skeleton`.

Every coordinate becomes one 1-DOF Drake joint (revolute or prismatic) named
after the coordinate; a multi-DOF OpenSim joint becomes a chain of them
through massless links, so the plant's positions are exactly the OpenSim
coordinates (in Drake's tree order: use `SkeletonPlant.q_index`).

OpenSim's ground G (Y up) is a frame welded to Drake's world W (Z up):
X_WG rotates +90 deg about x, so y_G = z_W and the floor is z_W = 0.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydrake.math import RigidTransform, RollPitchYaw, RotationMatrix
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph, MultibodyPlant
from pydrake.multibody.tree import (
    FixedOffsetFrame, PrismaticJoint, RevoluteJoint, RotationalInertia, SpatialInertia,
    WeldJoint)

from drakecap.models.skeleton import Pose, Skeleton

GROUND_FRAME = "ground"
R_WG = RotationMatrix.MakeXRotation(np.pi / 2)
# Drake's world W from OpenSim's ground G, as a plain matrix for data arrays.
R_WG_matrix = R_WG.matrix()


@dataclass
class SkeletonPlant:
    """A finalized plant with the skeleton it came from.

    coordinate_names: the skeleton's coordinates, in skeleton order.
    q_index: (N,) int, plant position index of each coordinate.
    """

    plant: MultibodyPlant
    skeleton: Skeleton
    coordinate_names: list[str]
    q_index: np.ndarray
    scene_graph: object = None

    def q_from_coordinates(self, values: np.ndarray) -> np.ndarray:
        """(..., N) coordinates in skeleton order -> (..., nq) plant positions."""
        q = np.zeros(values.shape[:-1] + (self.plant.num_positions(),))
        q[..., self.q_index] = values
        return q

    def coordinates_from_q(self, q: np.ndarray) -> np.ndarray:
        """(..., nq) plant positions -> (..., N) coordinates in skeleton order."""
        return q[..., self.q_index]

    def default_coordinates(self) -> np.ndarray:
        return np.array([c.default for c in self.skeleton.coordinates])

    def body_frame(self, name: str):
        if name == GROUND_FRAME:
            return self.plant.GetFrameByName(GROUND_FRAME)
        return self.plant.GetBodyByName(name).body_frame()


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
    for body in skeleton.bodies:
        plant.AddRigidBody(body.name, _spatial_inertia(body))
    coordinates = {c.name: c for c in skeleton.coordinates}
    for joint in skeleton.joints:
        _add_joint(plant, joint, coordinates)
    if scene_graph is not None:
        _register_visuals(plant, skeleton)
    plant.Finalize()
    names = [c.name for c in skeleton.coordinates]
    q_index = np.array([plant.GetJointByName(n).position_start() for n in names], dtype=int)
    return SkeletonPlant(plant, skeleton, names, q_index, scene_graph)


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
        drake_joint = plant.AddJoint(kind(motion.coordinate, frame_on_parent, frame_on_child,
                                          np.array(motion.axis)))
        coordinate = coordinates[motion.coordinate]
        drake_joint.set_position_limits([coordinate.range[0]], [coordinate.range[1]])
        drake_joint.set_default_positions([coordinate.default])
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
