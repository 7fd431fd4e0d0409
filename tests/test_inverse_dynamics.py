"""Inverse dynamics: analytic cases, and OpenSim's InverseDynamicsTool as an oracle."""

import numpy as np
import pytest

from drakecap.app.cli import main
from drakecap.io.external_loads import ExternalLoad
from drakecap.io.opensim_files import read_storage
from drakecap.filters import smooth_derivatives
from drakecap.models.osim import convert_osim
from drakecap.models.plant import build_plant
from drakecap.solvers.inverse_dynamics import generalized_forces
from helpers import SUBJECT4, needs_shared

G = 9.80665
FREE_JOINT = """<CustomJoint name="free"><socket_parent_frame>ground_offset</socket_parent_frame>
<socket_child_frame>box_offset</socket_child_frame><coordinates>
{coordinates}</coordinates><frames>
<PhysicalOffsetFrame name="ground_offset"><socket_parent>/ground</socket_parent><translation>0 0 0</translation><orientation>0 0 0</orientation></PhysicalOffsetFrame>
<PhysicalOffsetFrame name="box_offset"><socket_parent>/bodyset/box</socket_parent><translation>0 0 0</translation><orientation>0 0 0</orientation></PhysicalOffsetFrame>
</frames><SpatialTransform>{axes}</SpatialTransform></CustomJoint>"""
AXES = [("rotation1", "rz", "0 0 1"), ("rotation2", "rx", "1 0 0"), ("rotation3", "ry", "0 1 0"),
        ("translation1", "tx", "1 0 0"), ("translation2", "ty", "0 1 0"), ("translation3", "tz", "0 0 1")]


def _box_model(tmp_path):
    """A 10 kg box on a 6-DOF joint, OpenSim's pelvis layout."""
    coordinates = "".join(f'<Coordinate name="{c}"><range>-9 9</range></Coordinate>' for _, c, _ in AXES)
    axes = "".join(f'<TransformAxis name="{n}"><coordinates>{c}</coordinates><axis>{a}</axis>'
                   '<LinearFunction name="function"><coefficients> 1 0</coefficients></LinearFunction>'
                   '</TransformAxis>' for n, c, a in AXES)
    path = tmp_path / "box.osim"
    path.write_text(f"""<?xml version="1.0"?><OpenSimDocument Version="40000"><Model name="box">
<gravity>0 -{G} 0</gravity><BodySet><objects><Body name="box"><mass>10</mass><mass_center>0 0 0</mass_center>
<inertia>0.1 0.2 0.3 0 0 0</inertia></Body></objects></BodySet><JointSet><objects>
{FREE_JOINT.format(coordinates=coordinates, axes=axes)}</objects></JointSet></Model></OpenSimDocument>""")
    return build_plant(convert_osim(path))


def _still(sp, frames, **values):
    x = np.zeros((frames, len(sp.coordinate_names)))
    for name, value in values.items():
        x[:, sp.coordinate_names.index(name)] = value
    return x


def test_a_box_held_by_an_off_centre_force_needs_the_balancing_moment(tmp_path):
    sp = _box_model(tmp_path)
    x = _still(sp, 3, tx=0.5, ty=1.0, tz=0.2)
    zero = np.zeros_like(x)
    load = ExternalLoad("plate", "box", np.arange(3.0), force=np.tile([0, 10 * G, 0], (3, 1)),
                        p_GP=np.tile([0.5, 0.0, 0.3], (3, 1)), torque=np.zeros((3, 3)))
    tau = generalized_forces(sp, x, zero, zero, [load])
    expected = dict(rz=0.0, rx=10 * G * 0.1, ry=0.0, tx=0.0, ty=0.0, tz=0.0)
    np.testing.assert_allclose(tau[0], [expected[n] for n in sp.coordinate_names], atol=1e-9)


def test_a_falling_box_needs_no_force_and_a_resting_one_its_weight(tmp_path):
    sp = _box_model(tmp_path)
    time = np.linspace(0, 1, 50)
    x = _still(sp, 50, ty=10.0)
    x[:, sp.coordinate_names.index("ty")] -= 0.5 * G * time ** 2
    values, speeds, accelerations = smooth_derivatives(time, x, None)
    falling = generalized_forces(sp, values, speeds, accelerations, [])
    assert np.abs(falling[5:-5]).max() < 1e-6
    still = np.zeros((2, 6))
    resting = generalized_forces(sp, still, still, still, [])
    assert resting[0, sp.coordinate_names.index("ty")] == pytest.approx(10 * G)


def test_a_box_read_from_millisecond_times_needs_no_force_to_glide_and_fall(tmp_path):
    """A box gliding at 1.1 m/s (a treadmill walk's pelvis, the belt taken
    out) as it falls, written at 60 Hz with OpenSim's millisecond times: read
    back and differentiated it needs no force, as it would on exact times."""
    sp = _box_model(tmp_path)
    time = np.arange(60) / 60.0
    x = _still(sp, 60, ty=10.0)
    x[:, sp.coordinate_names.index("tx")] = 1.1 * time
    x[:, sp.coordinate_names.index("ty")] -= 0.5 * G * time ** 2
    labels = "\t".join(["time", *sp.coordinate_names])
    rows = [f"{t:.3f}\t" + "\t".join(f"{v:.9f}" for v in values) for t, values in zip(time, x)]
    path = tmp_path / "glide.mot"
    path.write_text(f"glide\nversion=1\nnRows={len(rows)}\nnColumns=7\ninDegrees=no\nendheader\n{labels}\n"
                    + "\n".join(rows) + "\n")
    series = read_storage(path)
    values, speeds, accelerations = smooth_derivatives(series.time, series.values, None)
    gliding = generalized_forces(sp, values, speeds, accelerations, [])
    assert np.abs(gliding[5:-5]).max() < 0.05                       # N (read as written: 480 N)


PENDULUM = """<?xml version="1.0"?><OpenSimDocument Version="40000"><Model name="pendulum">
<gravity>0 -9.80665 0</gravity><BodySet><objects><Body name="link"><mass>2</mass>
<mass_center>0 -0.5 0</mass_center><inertia>0.01 0.01 0.01 0 0 0</inertia></Body></objects></BodySet>
<JointSet><objects><PinJoint name="pin"><socket_parent_frame>ground_offset</socket_parent_frame>
<socket_child_frame>link_offset</socket_child_frame><coordinates><Coordinate name="q"><range>-3 3</range>
</Coordinate></coordinates><frames>
<PhysicalOffsetFrame name="ground_offset"><socket_parent>/ground</socket_parent><translation>0 2 0</translation><orientation>0 0 0</orientation></PhysicalOffsetFrame>
<PhysicalOffsetFrame name="link_offset"><socket_parent>/bodyset/link</socket_parent><translation>0 0 0</translation><orientation>0 0 0</orientation></PhysicalOffsetFrame>
</frames></PinJoint></objects></JointSet></Model></OpenSimDocument>"""


def test_pendulum_torque_is_gravity_plus_inertia(tmp_path):
    path = tmp_path / "pendulum.osim"
    path.write_text(PENDULUM)
    sp = build_plant(convert_osim(path))
    q, qd, qdd = 0.7, 1.3, -2.0
    tau = generalized_forces(sp, np.array([[q]]), np.array([[qd]]), np.array([[qdd]]), [])
    inertia = 0.01 + 2 * 0.5 ** 2                    # about the pin
    assert tau[0, 0] == pytest.approx(inertia * qdd + 2 * G * 0.5 * np.sin(q), rel=1e-9)


@pytest.fixture(scope="module")
def walking_id(tmp_path_factory):
    """drakecap id on the lab-validation walking trial with AddBiomechanics' model."""
    model_osim = needs_shared("mocap/labvalidation_subject4/Models/optimized_scale_and_markers.osim")
    work = tmp_path_factory.mktemp("id")
    assert main(["convert-osim", str(model_osim), "-o", str(work / "model")]) == 0
    out = work / "out"
    code = main(["id", str(SUBJECT4 / "IK/walking1_ik.mot"), "--model", str(work / "model"),
                 "--grf", str(SUBJECT4 / "ID/walking1_grf.mot"),
                 "--external-forces", str(SUBJECT4 / "ID/walking1_external_forces.xml"),
                 "--apply", "ForcePlate1=calcn_r", "--apply", "ForcePlate2=calcn_l",
                 "--filter", "0", "-o", str(out), "--quiet"])
    assert code == 0
    return work, model_osim, read_storage(out / "joint_moments.sto")


def test_id_writes_moments_and_normalised_moments(walking_id):
    _, _, moments = walking_id
    knee = moments.column("knee_angle_r_moment")
    assert 30 < np.abs(knee).max() < 150                        # Nm, a walking knee
    normalised = moments.column("knee_angle_r_moment_pct_bw_ht")
    np.testing.assert_allclose(normalised, knee / (62.6 * G * 1.70) * 100, rtol=1e-3)


def test_id_matches_opensim_inverse_dynamics_tool(walking_id):
    osim = pytest.importorskip("opensim")
    work, model_osim, ours = walking_id
    loads = work / "loads.xml"
    loads.write_text((SUBJECT4 / "ID/walking1_external_forces.xml").read_text()
                     .replace("<applied_to_body>talus_r</applied_to_body>", "<applied_to_body>X</applied_to_body>", 2)
                     .replace("X", "calcn_r", 1).replace("X", "calcn_l", 1)
                     .replace("</objects>", f"</objects><datafile>{SUBJECT4 / 'ID/walking1_grf.mot'}</datafile>"))
    model = osim.Model(str(model_osim))
    tool = osim.InverseDynamicsTool()
    tool.setModel(model)
    tool.setCoordinatesFileName(str(SUBJECT4 / "IK/walking1_ik.mot"))
    tool.setExternalLoadsFileName(str(loads))
    tool.setLowpassCutoffFrequency(-1)
    tool.setStartTime(0.05)
    tool.setEndTime(1.2)
    excluded = osim.ArrayStr()
    excluded.append("Muscles")
    tool.setExcludedForces(excluded)
    tool.setResultsDir(str(work))
    tool.setOutputGenForceFileName("opensim_id.sto")
    tool.run()
    theirs = read_storage(work / "opensim_id.sto")
    inside = (ours.time >= 0.1) & (ours.time <= 1.15)
    for name in ("hip_flexion_r", "hip_adduction_l", "knee_angle_r", "ankle_angle_l", "subtalar_angle_r"):
        reference = np.interp(ours.time[inside], theirs.time, theirs.column(f"{name}_moment"))
        assert np.mean(np.abs(ours.column(f"{name}_moment")[inside] - reference)) < 0.5, name


def test_id_bad_inputs_give_one_line(tmp_path, capsys, walking_id):
    work, _, _ = walking_id
    args = ["id", str(SUBJECT4 / "IK/walking1_ik.mot"), "--model", str(work / "model"),
            "--grf", str(SUBJECT4 / "ID/walking1_grf.mot"), "-o", str(tmp_path / "out")]
    assert main(args + ["--external-forces", str(tmp_path / "none.xml")]) == 2
    assert "no such file" in capsys.readouterr().err
    assert main(args + ["--external-forces", str(SUBJECT4 / "ID/walking1_external_forces.xml"),
                        "--apply", "ForcePlate1=wing"]) == 2
    assert "no body named 'wing'" in capsys.readouterr().err
    assert main(args + ["--external-forces", str(SUBJECT4 / "ID/walking1_external_forces.xml"),
                        "--start", "5", "--end", "6"]) == 2
    assert "window" in capsys.readouterr().err
    assert not (tmp_path / "out").exists()
