from pathlib import Path

import numpy as np
import pytest

from drakecap.errors import DrakecapError
from drakecap.models.library import load_model
from drakecap.models.osim import convert_osim
from drakecap.models.plant import R_WG_matrix, build_plant
from drakecap.models.skeleton import Skeleton
from helpers import MODELS, needs_shared

CONTACT = Path(__file__).resolve().parents[1] / "models" / "data" / "opencap_foot_contact.yaml"

LAI_COORDINATES = [
    "pelvis_tilt", "pelvis_list", "pelvis_rotation", "pelvis_tx", "pelvis_ty", "pelvis_tz",
    "hip_flexion_r", "hip_adduction_r", "hip_rotation_r", "knee_angle_r", "ankle_angle_r",
    "subtalar_angle_r", "mtp_angle_r", "hip_flexion_l", "hip_adduction_l", "hip_rotation_l",
    "knee_angle_l", "ankle_angle_l", "subtalar_angle_l", "mtp_angle_l", "lumbar_extension",
    "lumbar_bending", "lumbar_rotation", "arm_flex_r", "arm_add_r", "arm_rot_r", "elbow_flex_r",
    "pro_sup_r", "arm_flex_l", "arm_add_l", "arm_rot_l", "elbow_flex_l", "pro_sup_l"]


def _convert_shared():
    needs_shared("models/LaiUhlrich2022.osim")
    return convert_osim(MODELS / "LaiUhlrich2022.osim",
                        marker_set=MODELS / "LaiUhlrich2022_markers_mocap.xml",
                        ik_setup=MODELS / "Setup_IK_Mocap.xml",
                        scale_setup=MODELS / "Setup_scaling_LaiUhlrich2022_Mocap.xml",
                        contact=CONTACT, locked_for_ik=("mtp_angle_r", "mtp_angle_l"),
                        extra_markers=CONTACT.parent / "monocular_markers.yaml")


def test_shipped_model_has_the_33_opensim_coordinates(generic, generic_plant):
    assert [c.name for c in generic.coordinates] == LAI_COORDINATES
    assert len(generic_plant.q_index) == 33
    assert len(generic.markers) == 57 and len(generic.bodies) == 22
    assert generic.mass == pytest.approx(75.337, abs=0.01)
    locked = {c.name for c in generic.coordinates if c.locked_for_ik}
    assert locked == {"mtp_angle_r", "mtp_angle_l"}


def _assert_same(a, b, path="model"):
    """Equal structure and text, numbers within 1e-7 (fits differ in the last digits)."""
    if isinstance(a, dict):
        assert a.keys() == b.keys(), path
        for key in a:
            _assert_same(a[key], b[key], f"{path}.{key}")
    elif isinstance(a, list):
        assert len(a) == len(b), path
        for i, (x, y) in enumerate(zip(a, b)):
            _assert_same(x, y, f"{path}[{i}]")
    elif isinstance(a, float):
        assert a == pytest.approx(b, abs=1e-7), path
    elif isinstance(a, str) and "fitted" in a:
        assert a.split(":")[0] == b.split(":")[0], path
    else:
        assert a == b, path


def test_shipped_model_is_what_the_converter_makes_of_the_osim(generic):
    import dataclasses

    _assert_same(dataclasses.asdict(_convert_shared()), dataclasses.asdict(generic))


def test_yaml_round_trip(tmp_path, generic):
    path = generic.save(tmp_path / "m")
    assert path.name == "model.yaml" and Skeleton.load(tmp_path / "m") == generic


def test_drake_kinematics_match_opensim():
    """Oracle: OpenSim places every marker where the Drake plant does."""
    osim = pytest.importorskip("opensim")
    skeleton = _convert_shared()
    sp = build_plant(skeleton)
    model = osim.Model(str(MODELS / "LaiUhlrich2022.osim"))
    model.updateMarkerSet(osim.MarkerSet(str(MODELS / "LaiUhlrich2022_markers_mocap.xml")))
    for marker in skeleton.markers:                  # the extra virtual markers, given to OpenSim too
        if not model.getMarkerSet().contains(marker.name):
            model.addMarker(osim.Marker(marker.name, model.getBodySet().get(marker.body),
                                        osim.Vec3(*marker.p_BM)))
    state = model.initSystem()
    rng = np.random.default_rng(0)
    for _ in range(3):
        values = np.array([rng.uniform(max(c.range[0], -1), min(c.range[1], 1.5))
                           for c in skeleton.coordinates])
        for name, value in zip(sp.coordinate_names, values):
            model.getCoordinateSet().get(name).setValue(state, value, False)
        model.assemble(state)
        model.realizePosition(state)
        p_GM = sp.marker_positions(values[None])[0]
        for marker, p in zip(skeleton.markers, p_GM):
            p_opensim = model.getMarkerSet().get(marker.name).getLocationInGround(state).to_numpy()
            error = np.linalg.norm(p - p_opensim)
            assert error < 1e-6, marker.name


def test_walker_knee_follows_opensim_over_0_to_120_deg():
    """The knee's coupled rotations and translations are splines of the knee
    angle: the tibia origin stays on OpenSim's path over 0-120 deg."""
    osim = pytest.importorskip("opensim")
    skeleton = _convert_shared()
    sp = build_plant(skeleton)
    model = osim.Model(str(MODELS / "LaiUhlrich2022.osim"))
    state = model.initSystem()
    context = sp.plant.CreateDefaultContext()
    femur, tibia = sp.body_frame("femur_r"), sp.body_frame("tibia_r")
    errors = []
    for angle in np.deg2rad(np.linspace(0, 120, 25)):
        model.getCoordinateSet().get("knee_angle_r").setValue(state, angle)
        model.realizePosition(state)
        p_opensim = model.getBodySet().get("tibia_r").findStationLocationInAnotherFrame(
            state, osim.Vec3(0, 0, 0), model.getBodySet().get("femur_r")).to_numpy()
        values = sp.default_coordinates()
        values[sp.coordinate_names.index("knee_angle_r")] = angle
        sp.plant.SetPositions(context, sp.q_from_coordinates(values))
        p_ours = sp.plant.CalcPointsPositions(context, tibia, np.zeros(3), femur).ravel()
        errors.append(np.linalg.norm(p_ours - p_opensim))
    assert max(errors) < 1e-6


def test_coupled_motions_add_plant_positions_not_coordinates(generic, generic_plant):
    # Per knee: 2 off-axis rotations and 3 translations; per patella: 1 and 2.
    assert sum(len(c.q_indices) for c in generic_plant.couplings) == 16
    assert generic_plant.plant.num_positions() == 33 + 16
    values = generic_plant.default_coordinates()
    knee = generic_plant.coordinate_names.index("knee_angle_r")
    values[knee] = 1.0
    G = generic_plant.coupling_jacobian(values)
    step = np.zeros_like(values)
    step[knee] = 1e-6
    finite = (generic_plant.q_from_coordinates(values + step)
              - generic_plant.q_from_coordinates(values - step)) / 2e-6
    np.testing.assert_allclose(G[:, knee], finite, atol=1e-7)


def test_plant_world_is_z_up_with_the_person_standing_on_the_floor(generic_plant):
    p_GM = generic_plant.marker_positions(generic_plant.default_coordinates()[None])[0]
    p_WM = p_GM @ R_WG_matrix.T
    names = [m.name for m in generic_plant.skeleton.markers]
    assert p_WM[names.index("C7"), 2] > 1.3
    assert 0.0 < p_WM[names.index("r_calc"), 2] < 0.05


def test_builder_registers_visual_geometry(generic):
    from pydrake.systems.framework import DiagramBuilder

    builder = DiagramBuilder()
    sp = build_plant(generic, builder)
    inspector = sp.scene_graph.model_inspector()
    assert inspector.num_geometries() >= len(generic.bodies)


TINY_OSIM = """<?xml version="1.0"?>
<OpenSimDocument Version="40000"><Model name="tiny">
<BodySet><objects>
  <Body name="link"><mass>2</mass><mass_center>0 -0.5 0</mass_center><inertia>0.2 0.01 0.2 0 0 0</inertia></Body>
</objects></BodySet>
<JointSet><objects>
  <{joint} name="j"><socket_parent_frame>ground_offset</socket_parent_frame><socket_child_frame>link_offset</socket_child_frame>
    <coordinates><Coordinate name="q"><default_value>0</default_value><range>-1 1</range></Coordinate></coordinates>
    <frames>
      <PhysicalOffsetFrame name="ground_offset"><socket_parent>/ground</socket_parent><translation>0 1 0</translation><orientation>0 0 0</orientation></PhysicalOffsetFrame>
      <PhysicalOffsetFrame name="link_offset"><socket_parent>/bodyset/link</socket_parent><translation>0 0 0</translation><orientation>0 0 0</orientation></PhysicalOffsetFrame>
    </frames>
  </{joint}>
</objects></JointSet>
<MarkerSet><objects><Marker name="tip"><socket_parent_frame>/bodyset/link</socket_parent_frame><location>0 -1 0</location></Marker></objects></MarkerSet>
</Model></OpenSimDocument>
"""


def test_converter_builds_a_pendulum_from_a_pin_joint(tmp_path):
    path = tmp_path / "tiny.osim"
    path.write_text(TINY_OSIM.format(joint="PinJoint"))
    skeleton = convert_osim(path)
    sp = build_plant(skeleton)
    # A pin about Z of ground (Y up): the tip swings in the X-Y plane.
    p = sp.marker_positions(np.array([[0.0], [np.pi / 2]]))
    np.testing.assert_allclose(p[0, 0], [0.0, 0.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(p[1, 0], [1.0, 1.0, 0.0], atol=1e-12)


def test_converter_rejects_unsupported_joints(tmp_path):
    path = tmp_path / "ball.osim"
    path.write_text(TINY_OSIM.format(joint="BallJoint"))
    with pytest.raises(DrakecapError, match="<BallJoint> is not supported"):
        convert_osim(path)


def test_unknown_model_name_is_a_clear_error():
    with pytest.raises(DrakecapError, match="neither a shipped model"):
        load_model("NoSuchModel")
