"""A compact parametric skeleton in Torch, in the spirit of SMPL, for the pose refinement.

A kinematic tree of 15 joints (pelvis; hips, knees, ankles; lumbar, neck;
shoulders, elbows, wrists), each a 3-DOF rotation; rigid feet and hands. Its rest
geometry, and the points it carries (the BlazePose keypoints and the virtual
markers), come from the musculoskeletal model standing in its default pose
(drakecap/data/body_template.yaml, made by models/body_template.py), so that the
markers mean what the model's markers mean.

Shape: one log-scale per segment group (symmetric), so a segment's offsets, and
the points on it, scale together; standing height is a function of the shape.
Pose: per frame, the pelvis position and orientation in the world and each
joint's rotation relative to the rest pose, as axis-angle vectors.

Frame: Drake's world W (x forward, y left, z up in the rest pose); metres, radians.
"""

from __future__ import annotations

from importlib import resources

import numpy as np
import torch
import yaml
from torch import nn

from drakecap.io.keypoints_file import LANDMARK_NAMES

GROUPS = ("pelvis", "thigh", "shank", "foot", "trunk", "head", "upper_arm", "forearm", "hand")
# The group of the segment that hangs from each joint (its children and its points).
SEGMENT_GROUP = {"pelvis": "pelvis", "hip": "thigh", "knee": "shank", "ankle": "foot",
                 "lumbar": "trunk", "neck": "head", "shoulder": "upper_arm", "elbow": "forearm",
                 "wrist": "hand"}
FOOT_POINTS = ("right_heel", "right_foot_index", "left_heel", "left_foot_index")
# Knees and elbows are hinges about the segment's left-right axis (y at rest): keypoints
# along a limb cannot tell a thigh's (upper arm's) long-axis rotation from a rotation at the
# knee (elbow), and the hinge's flexion plane is what settles it. A knee's flexion (the y
# component) also turns the shank as the musculoskeletal model's knee does (the template's
# `knee_coupling`): else the IK would find that turn at the hip.
HINGES = ("knee", "elbow")


def load_template() -> dict:
    return yaml.safe_load(resources.files("drakecap.data").joinpath("body_template.yaml").read_text())


def axis_angle_to_matrix(v: torch.Tensor) -> torch.Tensor:
    """(..., 3) axis-angle -> (..., 3, 3) rotation matrices (Rodrigues), smooth at zero."""
    angle2 = (v * v).sum(-1, keepdim=True)
    angle = torch.sqrt(angle2 + 1e-12)
    small = angle2 < 1e-8
    # sin(a)/a and (1 - cos a)/a^2, with their series near zero.
    a = torch.where(small, 1 - angle2 / 6, torch.sin(angle) / angle)
    b = torch.where(small, 0.5 - angle2 / 24, (1 - torch.cos(angle)) / (angle2 + 1e-12))
    x, y, z = v.unbind(-1)
    zero = torch.zeros_like(x)
    K = torch.stack([zero, -z, y, z, zero, -x, -y, x, zero], -1).reshape(v.shape[:-1] + (3, 3))
    eye = torch.eye(3, dtype=v.dtype, device=v.device).expand(K.shape)
    return eye + a[..., None] * K + b[..., None] * (K @ K)


class BodyModel(nn.Module):
    """The skeleton of the template; forward kinematics batched over frames.

    Buffers: offsets (J, 3) rest offset of each joint from its parent; point_offsets
    (P, 3) rest offset of each point from its joint. J = 15 joints, P points: the 33
    BlazePose keypoints (in LANDMARK_NAMES order, `keypoint_index`), the virtual
    markers (`marker_names`) and the top of the head.
    """

    def __init__(self, template: dict | None = None):
        super().__init__()
        template = template or load_template()
        joints = template["joints"]
        self.joint_names = list(joints)
        self.parents = [self.joint_names.index(j["parent"]) if j["parent"] else -1
                        for j in joints.values()]
        rest = np.array([j["p_W"] for j in joints.values()])
        offsets = np.array([rest[k] - rest[p] if p >= 0 else np.zeros(3)
                            for k, p in enumerate(self.parents)])
        segment = [GROUPS.index(SEGMENT_GROUP[name.split("_")[0]]) for name in self.joint_names]
        self.offset_group = [segment[p] if p >= 0 else 0 for p in self.parents]

        points = template["points"]
        self.point_names = list(points)
        self.point_joint = [self.joint_names.index(p["joint"]) for p in points.values()]
        point_offsets = np.array([np.array(p["p_W"]) - rest[j]
                                  for p, j in zip(points.values(), self.point_joint)])
        self.point_group = [segment[j] for j in self.point_joint]
        self.marker_names = list(template["markers"])
        self.keypoint_index = [self.point_names.index(n) for n in LANDMARK_NAMES]
        self.marker_index = [self.point_names.index(n) for n in self.marker_names]
        self.foot_index = [self.point_names.index(n) for n in FOOT_POINTS]
        self.template_height = float(template["height"])
        self.register_buffer("offsets", torch.tensor(offsets, dtype=torch.float64))
        self.register_buffer("point_offsets", torch.tensor(point_offsets, dtype=torch.float64))
        self.register_buffer("rest_pelvis", torch.tensor(rest[0], dtype=torch.float64))
        self.register_buffer("keypoint_rows", torch.tensor(self.keypoint_index))
        mask = np.ones((len(self.joint_names) - 1, 3))
        for k, name in enumerate(self.joint_names[1:]):
            if name.split("_")[0] in HINGES:
                mask[k] = (0.0, 1.0, 0.0)
        self.register_buffer("rotation_mask", torch.tensor(mask))
        coupling = template["knee_coupling"]
        self.coupled = [self.joint_names.index(name) - 1 for name in coupling]
        self.register_buffer("coupling", torch.tensor(np.array(list(coupling.values())).reshape(
            len(coupling), -1, 3), dtype=torch.float64))

    @property
    def n_joints(self) -> int:
        return len(self.joint_names)

    def forward(self, log_scale: torch.Tensor, root_rotation: torch.Tensor,
                root_position: torch.Tensor, rotations: torch.Tensor,
                keypoint_shift: torch.Tensor | None = None):
        """Posed joints and points.

        log_scale (G,); root_rotation (T, 3) axis-angle of the pelvis in W; root_position
        (T, 3) the pelvis joint in W; rotations (T, J-1, 3) axis-angle of the other joints
        relative to their parents (knees and elbows use only the y component, knees with
        their coupled turn);
        keypoint_shift (33, 3): where the detector's keypoints sit on their segments relative
        to the template's (rest frame, m), a part of the shape. Returns joints (T, J, 3),
        points (T, P, 3) in W.
        """
        scale = torch.exp(log_scale)
        rotations = rotations * self.rotation_mask
        flexion = rotations[:, self.coupled, 1]                                       # (T, C)
        powers = flexion[..., None] ** torch.arange(self.coupling.shape[1], dtype=flexion.dtype)
        rotations = rotations.clone()
        rotations[:, self.coupled] = torch.einsum("tcd,cdk->tck", powers, self.coupling)
        R_local = axis_angle_to_matrix(torch.cat([root_rotation[:, None], rotations], dim=1))
        offsets = self.offsets * scale[self.offset_group][:, None]
        R, p = [], []
        for k, parent in enumerate(self.parents):
            if parent < 0:
                R.append(R_local[:, k])
                p.append(root_position)
            else:
                R.append(R[parent] @ R_local[:, k])
                p.append(p[parent] + R[parent] @ offsets[k])
        R, joints = torch.stack(R, 1), torch.stack(p, 1)
        point_offsets = self.point_offsets * scale[self.point_group][:, None]
        if keypoint_shift is not None:
            point_offsets = point_offsets.index_add(0, self.keypoint_rows, keypoint_shift)
        points = joints[:, self.point_joint] + (R[:, self.point_joint] @ point_offsets[..., None])[..., 0]
        return joints, points

    def rest(self, log_scale: torch.Tensor, frames: int = 1):
        """The rest pose with this shape, feet on the floor (z = 0): joints, points."""
        zeros = torch.zeros(frames, 3, dtype=log_scale.dtype)
        joints, points = self(log_scale, zeros, zeros, torch.zeros(frames, self.n_joints - 1, 3,
                                                                   dtype=log_scale.dtype))
        floor = points[:, self.foot_index, 2].min(dim=1).values
        lift = torch.stack([torch.zeros_like(floor), torch.zeros_like(floor), -floor], -1)[:, None]
        return joints + lift, points + lift

    def height(self, log_scale: torch.Tensor) -> torch.Tensor:
        """Standing height: the top of the head above the lowest point of the feet, at rest."""
        _, points = self.rest(log_scale)
        return points[0, self.point_names.index("head_top"), 2]
