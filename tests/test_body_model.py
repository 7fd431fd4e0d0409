"""The Torch skeleton of the refinement: its geometry, shape and kinematics."""

import numpy as np
import pytest
import torch
from scipy.spatial.transform import Rotation

from drakecap.body.model import GROUPS, BodyModel, axis_angle_to_matrix, load_template
from drakecap.io.keypoints_file import LANDMARK_NAMES
from drakecap.io.opensim_files import R_GW


@pytest.fixture(scope="module")
def body():
    return BodyModel()


def test_rest_pose_is_the_template(body):
    template = load_template()
    joints, points = body.rest(torch.zeros(len(GROUPS), dtype=torch.float64))
    for k, name in enumerate(body.point_names):
        np.testing.assert_allclose(points[0, k].numpy(), template["points"][name]["p_W"], atol=1e-6)
    assert joints.shape == (1, 15, 3)
    assert [body.point_names[i] for i in body.keypoint_index] == list(LANDMARK_NAMES)


def test_height_is_a_function_of_shape(body):
    zero = torch.zeros(len(GROUPS), dtype=torch.float64)
    assert float(body.height(zero)) == pytest.approx(body.template_height)
    taller = zero + np.log(1.1)
    assert float(body.height(taller)) == pytest.approx(1.1 * body.template_height)
    longer_shanks = zero.clone()
    longer_shanks[GROUPS.index("shank")] = np.log(1.2)
    gained = float(body.height(longer_shanks)) - body.template_height
    shank = load_template()["joints"]
    length = shank["knee_r"]["p_W"][2] - shank["ankle_r"]["p_W"][2]
    assert gained == pytest.approx(0.2 * length, rel=1e-6)


def test_axis_angle_matches_scipy_and_is_smooth_at_zero():
    rng = np.random.default_rng(0)
    v = rng.normal(size=(50, 3))
    np.testing.assert_allclose(axis_angle_to_matrix(torch.tensor(v)).numpy(),
                               Rotation.from_rotvec(v).as_matrix(), atol=1e-12)
    zero = torch.zeros(1, 3, dtype=torch.float64, requires_grad=True)
    axis_angle_to_matrix(zero).sum().backward()
    assert torch.isfinite(zero.grad).all()


def test_posing_moves_the_children_only(body):
    """Bending the right knee by 90 deg swings the shank backwards, leaves the thigh."""
    T = 1
    shape = torch.zeros(len(GROUPS), dtype=torch.float64)
    rotations = torch.zeros(T, body.n_joints - 1, 3, dtype=torch.float64)
    rotations[0, body.joint_names.index("knee_r") - 1] = torch.tensor([0.3, np.pi / 2, 0.2])
    zero = torch.zeros(T, 3, dtype=torch.float64)
    rest_j, rest_p = body(shape, zero, zero, torch.zeros_like(rotations))
    joints, points = body(shape, zero, zero, rotations)
    knee, ankle = body.joint_names.index("knee_r"), body.joint_names.index("ankle_r")
    np.testing.assert_allclose(joints[0, knee], rest_j[0, knee])
    shank = (joints[0, ankle] - joints[0, knee]).numpy()
    assert shank[0] < -0.39 and abs(shank[2]) < 0.03             # swung back; x, z of the rotation
    hinge = rotations.clone()                                     # are ignored:
    hinge[0, knee - 1] = torch.tensor([0.0, np.pi / 2, 0.0])
    np.testing.assert_allclose(body(shape, zero, zero, hinge)[1], points)
    np.testing.assert_allclose(points[0, body.point_names.index("left_heel")],
                               rest_p[0, body.point_names.index("left_heel")])


def test_the_knee_turns_the_shank_as_the_models_knee_does(body, generic_plant):
    """The Walker knee's screw home: the shank's long axis and the ankle's left-right axis
    (malleoli) at 30, 60 and 90 deg of flexion, the thigh held at rest."""
    sp = generic_plant
    context = sp.plant.CreateDefaultContext()
    zero = torch.zeros(1, 3, dtype=torch.float64)
    shape = torch.zeros(len(GROUPS), dtype=torch.float64)
    knee = body.joint_names.index("knee_r")
    markers = [body.point_names.index(n) for n in ("r_ankle", "r_mankle")]
    for degrees in (30, 60, 90):
        rotations = torch.zeros(1, body.n_joints - 1, 3, dtype=torch.float64)
        rotations[0, knee - 1, 1] = np.radians(degrees)
        joints, points = body(shape, zero, zero, rotations)
        values = sp.default_coordinates()
        values[sp.coordinate_names.index("knee_angle_r")] = np.radians(degrees)
        sp.plant.SetPositions(context, sp.q_from_coordinates(values))
        R_WT = sp.body_frame("tibia_r").CalcPoseInWorld(context).rotation().matrix()
        sp.plant.SetPositions(context, sp.q_from_coordinates(sp.default_coordinates()))
        R_WT0 = sp.body_frame("tibia_r").CalcPoseInWorld(context).rotation().matrix()
        ours = (points[0, markers[0]] - points[0, markers[1]]).numpy()
        _, rest = body(shape, zero, zero, torch.zeros_like(rotations))
        theirs = R_WT @ R_WT0.T @ (rest[0, markers[0]] - rest[0, markers[1]]).numpy()
        cosine = ours @ theirs / np.linalg.norm(ours) / np.linalg.norm(theirs)
        assert np.degrees(np.arccos(min(cosine, 1.0))) < 0.5


def test_the_ground_frame_matches_the_plant():
    from drakecap.models.plant import R_WG_matrix

    np.testing.assert_allclose(R_GW, R_WG_matrix.T, atol=1e-12)


def test_shipped_template_is_what_the_model_gives(generic):
    from drakecap.models.body_template import body_template

    fresh = body_template(generic)
    shipped = load_template()
    assert fresh["markers"] == shipped["markers"] and fresh["height"] == pytest.approx(shipped["height"])
    for kind in ("joints", "points"):
        assert list(fresh[kind]) == list(shipped[kind])
        for name in fresh[kind]:
            np.testing.assert_allclose(fresh[kind][name]["p_W"], shipped[kind][name]["p_W"], atol=1e-5)
    for knee in ("knee_r", "knee_l"):
        np.testing.assert_allclose(fresh["knee_coupling"][knee], shipped["knee_coupling"][knee], atol=1e-6)
    model_markers = {m.name for m in generic.markers}
    assert set(shipped["markers"]) <= model_markers          # what refine writes, ik can track


def _jacobian_by_forward_mode(function, x):
    from torch.func import jacfwd

    return jacfwd(function)(x)


def test_pose_derivatives_are_those_of_forward(body):
    """posed_with_jacobian against Torch's forward mode through `forward`: bent knees and
    elbows (the coupled and hinged joints), the rest pose (the small-angle series), a subset
    of points."""
    generator = torch.Generator().manual_seed(1)
    T, n = 3, 6 + 3 * (body.n_joints - 1)
    X = 0.6 * torch.randn(T, n, generator=generator, dtype=torch.float64)
    X[0, 6:] = 0.0
    log_scale = 0.1 * torch.randn(len(GROUPS), generator=generator, dtype=torch.float64)
    unpack = lambda X: (X[:, :3], X[:, 3:6], X[:, 6:].reshape(len(X), -1, 3))  # noqa: E731
    which = body.keypoint_index[::3] + [body.point_names.index("r_5meta")]

    def posed(X):
        joints, points = body(log_scale, *unpack(X))
        return torch.cat([joints, points[:, which]], 1)

    full = _jacobian_by_forward_mode(posed, X)                          # (T, Q, 3, T, n)
    expected = torch.stack([full[t, :, :, t] for t in range(T)])
    joints, points, d_joints, d_points = body.posed_with_jacobian(log_scale, *unpack(X), which=which)
    torch.testing.assert_close(torch.cat([d_joints, d_points], 1), expected, atol=1e-10, rtol=0)
    torch.testing.assert_close(points, body(log_scale, *unpack(X))[1])


def test_shape_derivatives_are_those_of_forward(body):
    generator = torch.Generator().manual_seed(2)
    T = 3
    X = 0.6 * torch.randn(T, 6 + 3 * (body.n_joints - 1), generator=generator, dtype=torch.float64)
    pose = (X[:, :3], X[:, 3:6], X[:, 6:].reshape(T, -1, 3))
    shape = torch.cat([0.1 * torch.randn(len(GROUPS), generator=generator, dtype=torch.float64),
                       0.02 * torch.randn(33 * 3, generator=generator, dtype=torch.float64)])
    which = body.keypoint_index + [body.point_names.index("head_top")]
    expected = _jacobian_by_forward_mode(
        lambda s: body(s[:len(GROUPS)], *pose, s[len(GROUPS):].reshape(33, 3))[1][:, which], shape)
    _, derivatives = body.shape_jacobian(shape[:len(GROUPS)], *pose, shape[len(GROUPS):].reshape(33, 3), which=which)
    torch.testing.assert_close(derivatives, expected, atol=1e-12, rtol=0)
