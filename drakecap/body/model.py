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


def left_jacobian(v: torch.Tensor) -> torch.Tensor:
    """(..., 3) axis-angle -> (..., 3, 3) J with exp([v + dv]x) = exp([J dv]x) exp([v]x) to first
    order: the world-frame turn that a change of the axis-angle makes. Smooth at zero."""
    angle2 = (v * v).sum(-1, keepdim=True)
    angle = torch.sqrt(angle2 + 1e-12)
    small = angle2 < 1e-8
    # (1 - cos a)/a^2 and (a - sin a)/a^3, with their series near zero.
    a = torch.where(small, 0.5 - angle2 / 24, (1 - torch.cos(angle)) / (angle2 + 1e-12))
    b = torch.where(small, 1 / 6 - angle2 / 120, (angle - torch.sin(angle)) / (angle2 * angle + 1e-18))
    K = skew(v)
    eye = torch.eye(3, dtype=v.dtype, device=v.device).expand(K.shape)
    return eye + a[..., None] * K + b[..., None] * (K @ K)


def skew(v: torch.Tensor) -> torch.Tensor:
    x, y, z = v.unbind(-1)
    zero = torch.zeros_like(x)
    return torch.stack([zero, -z, y, z, zero, -x, -y, x, zero], -1).reshape(v.shape[:-1] + (3, 3))


def axis_angle_to_matrix(v: torch.Tensor) -> torch.Tensor:
    """(..., 3) axis-angle -> (..., 3, 3) rotation matrices (Rodrigues), smooth at zero."""
    angle2 = (v * v).sum(-1, keepdim=True)
    angle = torch.sqrt(angle2 + 1e-12)
    small = angle2 < 1e-8
    # sin(a)/a and (1 - cos a)/a^2, with their series near zero.
    a = torch.where(small, 1 - angle2 / 6, torch.sin(angle) / angle)
    b = torch.where(small, 0.5 - angle2 / 24, (1 - torch.cos(angle)) / (angle2 + 1e-12))
    K = skew(v)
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
        # ancestry[q, k]: joint k turns joint or point q (the joints, then the points).
        ancestry = np.zeros((len(self.joint_names) + len(self.point_names), len(self.joint_names)))
        for q, joint in enumerate(list(range(len(self.joint_names))) + self.point_joint):
            while joint >= 0:
                ancestry[q, joint] = 1.0
                joint = self.parents[joint]
        self.register_buffer("ancestry", torch.tensor(ancestry, dtype=torch.bool))
        # Each joint's three unknowns' columns in posed_with_jacobian's derivatives.
        self.joint_columns = torch.tensor([[0, 1, 2]] + [[6 + 3 * k + c for c in range(3)]
                                                         for k in range(len(self.joint_names) - 1)])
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
        joints, points, _ = self._posed(log_scale, root_rotation, root_position, rotations, keypoint_shift)
        return joints, points

    def posed_with_jacobian(self, log_scale: torch.Tensor, root_rotation: torch.Tensor,
                            root_position: torch.Tensor, rotations: torch.Tensor,
                            keypoint_shift: torch.Tensor | None = None, which: list[int] | None = None):
        """forward's joints (T, J, 3) and points (T, P, 3), and the derivatives of the joints
        and of the points `which` (default all; P' of them) by the frame's pose unknowns:
        (T, J, 3, n) and (T, P', 3, n), n = 6 + 3 (J-1), ordered as root_rotation,
        root_position, rotations (joint by joint). A change dv of joint k's axis-angle
        turns everything it carries about the joint by R_parent J_l(v) dv (world frame);
        unused hinge axes have zero columns."""
        joints, points, (R, v, flexion) = self._posed(log_scale, root_rotation, root_position, rotations,
                                                      keypoint_shift)
        T, J = joints.shape[:2]
        R_parent = torch.cat([torch.eye(3, dtype=R.dtype).expand(T, 1, 3, 3), R[:, self.parents[1:]]], 1)
        # d v_k / d (the joint's three unknowns): the hinge mask; for coupled knees, the
        # coupling's slope in flexion in the flexion column.
        dv = torch.diag_embed(torch.cat([torch.ones(1, 3, dtype=R.dtype), self.rotation_mask]))
        dv = dv.expand(T, J, 3, 3).clone()
        degrees = torch.arange(self.coupling.shape[1], dtype=R.dtype)
        slope_powers = degrees * flexion[..., None] ** (degrees - 1).clamp(min=0)     # d theta^d / d theta
        dv[:, [c + 1 for c in self.coupled], :, 1] = torch.einsum("tcd,cdk->tck", slope_powers, self.coupling)
        omega = R_parent @ left_jacobian(v) @ dv                                  # (T, J, 3, 3)
        which = list(range(len(self.point_names))) if which is None else list(which)
        q = torch.cat([joints, points[:, which]], 1)                               # (T, Q, 3)
        ancestry = self.ancestry[list(range(J)) + [J + i for i in which]]
        carried, carrier = torch.nonzero(ancestry, as_tuple=True)
        arm = q[:, carried] - joints[:, carrier]                                   # (T, pairs, 3)
        # Each of omega's columns x arm: (T, pairs, 3 unknowns, 3 xyz).
        w, a = omega[:, carrier].transpose(-1, -2), arm[:, :, None]
        turn = torch.stack([w[..., 1] * a[..., 2] - w[..., 2] * a[..., 1], w[..., 2] * a[..., 0] - w[..., 0] * a[..., 2],
                            w[..., 0] * a[..., 1] - w[..., 1] * a[..., 0]], -1)
        jacobian = q.new_zeros(T, q.shape[1], 3, 6 + 3 * (J - 1))
        jacobian[..., 3:6] = torch.eye(3, dtype=q.dtype)
        # Advanced indices on either side of a slice come first: (pairs, 3 unknowns, T, 3 xyz).
        jacobian[:, carried[:, None], :, self.joint_columns[carrier]] = turn.permute(1, 2, 0, 3)
        return joints, points, jacobian[:, :J], jacobian[:, J:]

    def shape_jacobian(self, log_scale: torch.Tensor, root_rotation: torch.Tensor, root_position: torch.Tensor,
                       rotations: torch.Tensor, keypoint_shift: torch.Tensor | None = None,
                       which: list[int] | None = None):
        """forward's points (T, P, 3), and the derivatives of the points `which` (default
        all) by the shape: (T, P', 3, G + 33 * 3), by log_scale (each group's offsets
        grow in proportion) then by keypoint_shift (a keypoint moves with its segment)."""
        _, points, (R, _, _) = self._posed(log_scale, root_rotation, root_position, rotations, keypoint_shift)
        which = list(range(len(self.point_names))) if which is None else list(which)
        scale = torch.exp(log_scale)
        T, J, G = len(R), self.n_joints, len(scale)
        groups = torch.eye(G, dtype=R.dtype)
        # Each offset in W at its scale (T, J, 3), the root's (zero) included.
        R_parent = torch.cat([torch.eye(3, dtype=R.dtype).expand(T, 1, 3, 3), R[:, self.parents[1:]]], 1)
        offsets_W = R_parent @ (self.offsets * scale[self.offset_group][:, None])[..., None]
        d_joints = torch.einsum("qk,kg,tka->tqag", self.ancestry[:J, :J].to(R.dtype), groups[self.offset_group],
                                offsets_W[..., 0])
        joint = [self.point_joint[i] for i in which]
        point_offsets = self.point_offsets[which] * scale[[self.point_group[i] for i in which]][:, None]
        own = (R[:, joint] @ point_offsets[..., None])[..., 0]                      # (T, P', 3)
        d_scale = d_joints[:, joint] + own[..., None] * groups[[self.point_group[i] for i in which]][:, None]
        d_shift = points.new_zeros(T, len(which), 3, len(self.keypoint_index), 3)
        for row, i in enumerate(which):
            if i in self.keypoint_index:
                d_shift[:, row, :, self.keypoint_index.index(i)] = R[:, self.point_joint[i]]
        return points, torch.cat([d_scale, d_shift.reshape(T, len(which), 3, -1)], -1)

    def _posed(self, log_scale, root_rotation, root_position, rotations, keypoint_shift):
        """Forward kinematics; also each joint's rotation in W (T, J, 3, 3), its local
        axis-angle (T, J, 3) and the coupled knees' flexion (T, C)."""
        scale = torch.exp(log_scale)
        rotations = rotations * self.rotation_mask
        flexion = rotations[:, self.coupled, 1]                                       # (T, C)
        powers = flexion[..., None] ** torch.arange(self.coupling.shape[1], dtype=flexion.dtype)
        rotations = rotations.clone()
        rotations[:, self.coupled] = torch.einsum("tcd,cdk->tck", powers, self.coupling)
        v = torch.cat([root_rotation[:, None], rotations], dim=1)
        R_local = axis_angle_to_matrix(v)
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
        return joints, points, (R, v, flexion)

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
