"""Muscles: path geometry, the muscle model, the redundancy solve and the muscles stage."""

import json
import subprocess
import sys

import numpy as np
import pytest

from helpers import needs_shared
from drakecap.errors import DrakecapError
from drakecap.io.kinematics_file import write_kinematics
from drakecap.io.layout import DYNAMICS_REPORT, MOMENTS_FILE, SIMULATED_KINEMATICS_FILE
from drakecap.io.moments_file import Kinetics
from drakecap.models.muscle_model import (
    active_force_length, fiber_state, force_velocity, passive_force_length, tendon_force_length, tendon_stretch)
from drakecap.models.muscle_paths import MANDATORY_WRAP, NO_WRAP, MusclePaths, wrap_line
from drakecap.models.osim import convert_osim
from drakecap.models.skeleton import Muscle, PathPoint
from drakecap.models.plant import build_plant
from drakecap.muscles import MusclesResult, run_muscles
from drakecap.solvers.muscle_redundancy import RedundancyGoals, RedundancyProblem, solve_redundancy
from drakecap.solvers.scaling import scale_skeleton

# A forearm on a pin (about z of ground, at the origin) and one muscle from (0, A, 0) on the
# ground to (B, 0, 0) on the forearm; WRAP adds a cylinder on the ground at the origin.
A, B = 0.30, 0.05
ARM_OSIM = """<?xml version="1.0"?>
<OpenSimDocument Version="40000"><Model name="arm">
<Ground name="ground">{ground_wraps}</Ground>
<BodySet><objects>
  <Body name="forearm"><mass>1</mass><mass_center>0.1 0 0</mass_center><inertia>0.01 0.01 0.01 0 0 0</inertia></Body>
</objects></BodySet>
<JointSet><objects>
  <PinJoint name="elbow"><socket_parent_frame>ground_offset</socket_parent_frame><socket_child_frame>forearm_offset</socket_child_frame>
    <coordinates><Coordinate name="elbow_flex"><default_value>0</default_value><range>-1.5 1.5</range></Coordinate></coordinates>
    <frames>
      <PhysicalOffsetFrame name="ground_offset"><socket_parent>/ground</socket_parent><translation>0 0 0</translation><orientation>0 0 0</orientation></PhysicalOffsetFrame>
      <PhysicalOffsetFrame name="forearm_offset"><socket_parent>/bodyset/forearm</socket_parent><translation>0 0 0</translation><orientation>0 0 0</orientation></PhysicalOffsetFrame>
    </frames>
  </PinJoint>
</objects></JointSet>
<ForceSet><objects>{muscles}</objects></ForceSet>
</Model></OpenSimDocument>
"""
MUSCLE = """<Millard2012EquilibriumMuscle name="flexor">
  <GeometryPath><PathPointSet><objects>
    <PathPoint name="origin"><socket_parent_frame>/ground</socket_parent_frame><location>0 {a} 0</location></PathPoint>
    <PathPoint name="insertion"><socket_parent_frame>/bodyset/forearm</socket_parent_frame><location>{b} 0 0</location></PathPoint>
  </objects></PathPointSet>{wraps}</GeometryPath>
  <max_isometric_force>1000</max_isometric_force><optimal_fiber_length>{l_opt}</optimal_fiber_length>
  <tendon_slack_length>0.1</tendon_slack_length><pennation_angle_at_optimal>0</pennation_angle_at_optimal>
  <FiberForceLengthCurve><strain_at_one_norm_force>0.6</strain_at_one_norm_force></FiberForceLengthCurve>
</Millard2012EquilibriumMuscle>"""


def _length(theta):
    return np.sqrt(A ** 2 + B ** 2 - 2 * A * B * np.sin(theta))


def _arm(tmp_path, l_opt=None, muscles=True):
    l_opt = _length(0.0) - 0.1 if l_opt is None else l_opt
    path = tmp_path / "arm.osim"
    path.write_text(ARM_OSIM.format(ground_wraps="", muscles=MUSCLE.format(a=A, b=B, l_opt=l_opt, wraps="")
                                    if muscles else ""))
    return convert_osim(path)


def test_one_muscle_arm_has_the_hand_computed_length_and_moment_arm(tmp_path):
    skeleton = _arm(tmp_path)
    theta = np.linspace(-1.2, 1.2, 9)
    state = MusclePaths(build_plant(skeleton)).evaluate(theta[:, None])
    np.testing.assert_allclose(state.lengths[:, 0], _length(theta), atol=1e-12)
    # r = -dL/dtheta = A B cos(theta) / L
    np.testing.assert_allclose(state.moment_arms[:, 0, 0], A * B * np.cos(theta) / _length(theta), atol=1e-12)


def test_one_muscle_arm_meets_a_moment_with_the_activation_its_force_needs(tmp_path):
    skeleton = _arm(tmp_path)
    theta = np.full((20, 1), 0.3)
    state = MusclePaths(build_plant(skeleton)).evaluate(theta)
    fibers = fiber_state(skeleton.muscles, state.lengths, np.zeros_like(state.lengths))
    l_fiber = (_length(0.3) - 0.1) / (_length(0.0) - 0.1)
    r = A * B * np.cos(0.3) / _length(0.3)
    f_active = 1000.0 * active_force_length(l_fiber) * force_velocity(0.0)
    f_passive = 1000.0 * max(passive_force_length(l_fiber), 0.0)
    moment = 10.0
    problem = RedundancyProblem(np.linspace(0, 0.19, 20), state.moment_arms, fibers.active, fibers.passive,
                                np.full((20, 1), moment), RedundancyGoals())
    solution = solve_redundancy(problem)
    # min a^2 + e^2 subject to c a + e = m, with c = r F_active and m = moment - r F_passive:
    # a = m c / (c^2 + 1), the reserve e = m / (c^2 + 1) (1 Nm per unit, weights 1).
    c, m = r * f_active, moment - r * f_passive
    np.testing.assert_allclose(solution.activations[:, 0], m * c / (c ** 2 + 1), rtol=1e-6)
    np.testing.assert_allclose(solution.reserves[:, 0], m / (c ** 2 + 1), rtol=1e-4)
    np.testing.assert_allclose(r * solution.forces[:, 0] + solution.reserves[:, 0], moment, rtol=1e-8)


def _arm_id_folder(tmp_path, tension):
    """The one-muscle arm swinging for 0.5 s, as `drakecap id` would leave it (OUT/id), with the
    moment that `tension(time, moment arm)` N pulls with -> (skeleton, time, moment arm)."""
    skeleton = _arm(tmp_path)
    skeleton.save(tmp_path / "model")
    time_s = np.linspace(0.0, 0.5, 51)
    theta = 0.2 + 0.3 * np.sin(2 * np.pi * time_s)
    write_kinematics(tmp_path / "kinematics.mot", skeleton, time_s, theta[:, None])
    r = A * B * np.cos(theta) / _length(theta)
    (tmp_path / "id").mkdir()
    Kinetics(skeleton, time_s, (tension(time_s) * r)[:, None]).save(tmp_path / "id" / MOMENTS_FILE, skeleton.height)
    (tmp_path / "id" / "id_report.json").write_text(json.dumps(
        {"inputs": {"kinematics": str(tmp_path / "kinematics.mot"), "model": str(tmp_path / "model"),
                    "cutoff_hz": None}}))
    return skeleton, time_s, r


def test_a_moment_beyond_the_muscles_is_met_by_the_reserves_and_flagged(tmp_path):
    # 1.5 x F_max after 0.25 s
    _, time_s, r = _arm_id_folder(tmp_path, lambda t: np.where(t > 0.25, 1.5 * 1000.0, 0.5 * 1000.0))
    result = run_muscles(tmp_path / "id", tmp_path / "muscles", quiet=True)
    report = result.report
    loaded = MusclesResult.load(tmp_path / "muscles")
    assert loaded.muscles == ["flexor"] and loaded.coordinates == ["elbow_flex"]
    np.testing.assert_allclose(loaded.forces, result.forces, rtol=1e-7)
    reserves = loaded.reserves[:, 0]
    # Where the moment exceeds what full activation gives, the reserve gives the rest.
    late = time_s > 0.25
    assert reserves[late].max() > 0.3 * 1000.0 * r.min()
    assert [f["coordinate"] for f in report["flags"] if f["flag"] == "reserves"] == ["elbow_flex"]
    assert report["reserves"]["elbow_flex"]["share_of_peak_moment"] > 0.05


def test_a_simulation_past_a_range_is_taken_at_its_edge_and_flagged(tmp_path):
    """A simulation has no joint limits (the toes bend up to 55 deg past theirs off the floor):
    its kinematics past a range are the model's motion, taken at the range's edge and
    reported, where measured kinematics that far out are refused (the bad-input test)."""
    skeleton = _arm(tmp_path)
    skeleton.save(tmp_path / "model")
    time_s = np.linspace(0.0, 0.5, 51)
    theta = np.linspace(1.0, 2.2, 51)                             # the range ends at 1.5 rad
    folder = tmp_path / "dynamics"
    folder.mkdir()
    write_kinematics(folder / SIMULATED_KINEMATICS_FILE, skeleton, time_s, theta[:, None])
    Kinetics(skeleton, time_s, np.full((51, 1), 5.0)).save(folder / MOMENTS_FILE, skeleton.height)
    (folder / DYNAMICS_REPORT).write_text(json.dumps({"inputs": {"model": str(tmp_path / "model")}}))
    result = run_muscles(folder, tmp_path / "muscles", quiet=True)
    flag = next(f for f in result.report["flags"] if f["flag"] == "coordinate outside the model's range")
    assert flag["coordinate"] == "elbow_flex" and flag["beyond"] == pytest.approx(np.degrees(0.7), abs=0.1)
    past = theta > 1.8                                             # past the speeds' settling at the edge
    np.testing.assert_allclose(result.forces[past, 0], result.forces[past, 0].mean(), rtol=5e-3)
    # The 5 Nm met through the edge's moment arm, with the reserve.
    edge_arm = A * B * np.cos(1.5) / _length(1.5)
    np.testing.assert_allclose(result.forces[past, 0] * edge_arm + result.reserves[past, 0], 5.0, rtol=1e-3)


def test_activation_rises_no_faster_than_its_dynamics_allow(tmp_path):
    skeleton = _arm(tmp_path)
    K = 61
    time_s = np.linspace(0.0, 0.3, K)
    state = MusclePaths(build_plant(skeleton)).evaluate(np.zeros((K, 1)))
    fibers = fiber_state(skeleton.muscles, state.lengths, np.zeros_like(state.lengths))
    capacity = state.moment_arms[0, 0, 0] * fibers.active[0, 0]
    moment = np.where(time_s >= 0.1, 0.8 * capacity, 0.05 * capacity)[:, None]
    solution = solve_redundancy(RedundancyProblem(time_s, state.moment_arms, fibers.active, fibers.passive,
                                                  moment, RedundancyGoals()))
    a = solution.activations[:, 0]
    dt = np.diff(time_s)
    s = 0.5 + 1.5 * a[1:]
    assert np.all(np.diff(a) <= dt * (1 - a[1:]) / (0.015 * s) + 2e-3)
    # The step asks for ~0.8 at once, which static optimisation gives; with its dynamics the
    # activation needs tens of ms to get there, the reserves bridge the gap, and it gets there.
    static = solve_redundancy(RedundancyProblem(time_s, state.moment_arms, fibers.active, fibers.passive,
                                                moment, RedundancyGoals(), dynamics=False)).activations[:, 0]
    step = np.searchsorted(time_s, 0.1)
    assert static[step] == pytest.approx(static[-1]) and static[-1] > 0.75
    assert a[step] < static[step] - 0.2 and solution.reserves[step, 0] > 0.1 * capacity
    assert a[-1] == pytest.approx(static[-1], abs=2e-3)
    assert solution.converged


def test_cylinder_wrap_matches_the_analytic_geodesic():
    radius = 0.05
    p1, p2 = np.array([[-0.2, -0.03, 0.0]]), np.array([[0.15, -0.04, 0.0]])

    def planar(p1, p2):
        d1, d2 = np.linalg.norm(p1[0, :2]), np.linalg.norm(p2[0, :2])
        angle = np.arccos(np.clip(p1[0, :2] @ p2[0, :2] / (d1 * d2), -1, 1))
        arc = angle - np.arccos(radius / d1) - np.arccos(radius / d2)
        return np.sqrt(d1 ** 2 - radius ** 2) + np.sqrt(d2 ** 2 - radius ** 2) + radius * arc

    code, r1, r2, arc = wrap_line(p1, p2, radius, 1.0)
    assert code[0] == MANDATORY_WRAP
    length = np.linalg.norm(r1 - p1) + arc[0] + np.linalg.norm(p2 - r2)
    assert length == pytest.approx(planar(p1, p2), abs=1e-9)
    np.testing.assert_allclose(np.linalg.norm(r1[0, :2]), radius, atol=1e-12)
    # Out of the plane the geodesic unrolls to a straight line: hypot(planar, axial); OpenSim's
    # tangency adjustment (used where a path has several wrap objects) gets there to 0.1 deg.
    p2_up = p2 + [0.0, 0.0, 0.08]
    code, r1, r2, arc = wrap_line(p1, p2_up, radius, 1.0, adjust=True)
    length = np.linalg.norm(r1 - p1) + arc[0] + np.linalg.norm(p2_up - r2)
    assert length == pytest.approx(np.hypot(planar(p1, p2), 0.08), abs=2e-4)
    # A segment that passes the cylinder by does not wrap; nor one beyond its length; the
    # quadrant of the side it touches changes nothing.
    assert wrap_line(p1 - [0, 0.2, 0], p2 - [0, 0.2, 0], radius, 1.0)[0][0] == NO_WRAP
    assert wrap_line(p1 + [0, 0, 0.6], p2 + [0, 0, 0.6], radius, 1.0)[0][0] == NO_WRAP
    code, r1_q, _, arc_q = wrap_line(p1, p2, radius, 1.0, quadrant="-y")
    assert code[0] == MANDATORY_WRAP and arc_q[0] == pytest.approx(wrap_line(p1, p2, radius, 1.0)[3][0])


def test_muscle_paths_scale_with_their_bodies(tmp_path):
    skeleton = _arm(tmp_path)
    scaled = scale_skeleton(skeleton, {b.name: [1.2, 1.2, 1.2] for b in skeleton.bodies}, mass=skeleton.mass)
    # Ground does not scale: the origin stays, the insertion moves out by 1.2.
    assert scaled.muscles[0].points[1].p_BP == pytest.approx([1.2 * B, 0.0, 0.0])
    ratio = MusclePaths(build_plant(scaled)).evaluate(np.zeros((1, 1))).lengths[0, 0] / _length(0.0)
    assert scaled.muscles[0].optimal_fiber_length == pytest.approx(skeleton.muscles[0].optimal_fiber_length * ratio)
    assert scaled.muscles[0].tendon_slack_length == pytest.approx(0.1 * ratio)
    assert ratio != pytest.approx(1.0)


def test_scaling_takes_each_models_own_kept_path_lengths(tmp_path, monkeypatch):
    # The generic model's lengths are kept in the cache: another model, scaled after it, must
    # not be given them (here the same arm with its insertion twice as far out).
    monkeypatch.setenv("DRAKECAP_CACHE", str(tmp_path / "cache"))
    factors = {"forearm": [1.2, 1.2, 1.2]}
    first = scale_skeleton(_arm(tmp_path), factors, mass=1.0)
    other = _arm(tmp_path)
    other.muscles[0].points[1].p_BP = [2 * B, 0.0, 0.0]
    moved = scale_skeleton(other, factors, mass=1.0)
    again = scale_skeleton(_arm(tmp_path), factors, mass=1.0)
    moved_before = MusclePaths(build_plant(other)).evaluate(np.zeros((1, 1))).lengths[0, 0]
    moved_after = MusclePaths(build_plant(moved)).evaluate(np.zeros((1, 1))).lengths[0, 0]
    assert moved.muscles[0].tendon_slack_length == pytest.approx(0.1 * moved_after / moved_before, rel=1e-12)
    assert moved.muscles[0].tendon_slack_length != pytest.approx(first.muscles[0].tendon_slack_length, rel=1e-3)
    assert again.muscles[0].tendon_slack_length == first.muscles[0].tendon_slack_length
    assert len(list((tmp_path / "cache" / "computed").glob("default_path_lengths-*.npy"))) == 2


def test_muscles_bad_input_is_one_line_and_writes_nothing(tmp_path):
    skeleton = _arm(tmp_path)
    skeleton.save(tmp_path / "model")
    time_s = np.linspace(0.0, 0.5, 51)
    write_kinematics(tmp_path / "kinematics.mot", skeleton, time_s, np.full((51, 1), 0.2))
    (tmp_path / "id").mkdir()
    Kinetics(skeleton, time_s + 1.0, np.ones((51, 1))).save(tmp_path / "id" / MOMENTS_FILE, skeleton.height)
    (tmp_path / "id" / "id_report.json").write_text(json.dumps(
        {"inputs": {"kinematics": str(tmp_path / "kinematics.mot"), "model": str(tmp_path / "model")}}))

    def cli(*args):
        done = subprocess.run([sys.executable, "-m", "drakecap.app.cli", "muscles", *args, "-o",
                               str(tmp_path / "out")], capture_output=True, text=True, cwd=tmp_path.parent)
        assert done.returncode == 2 and len(done.stderr.strip().splitlines()) == 1, done.stderr
        assert not (tmp_path / "out").exists()
        return done.stderr

    assert "does not match its kinematics" in cli(str(tmp_path / "id"))
    Kinetics(skeleton, time_s, np.ones((51, 1))).save(tmp_path / "id" / MOMENTS_FILE, skeleton.height)
    write_kinematics(tmp_path / "kinematics.mot", skeleton, time_s, np.full((51, 1), 2.2))
    assert "outside the model's range" in cli(str(tmp_path / "id"))
    _arm(tmp_path, muscles=False).save(tmp_path / "bare")
    assert "has no muscles" in cli(str(tmp_path / "id"), "--model", str(tmp_path / "bare"))
    assert "neither a drakecap dynamics nor a drakecap id folder" in cli(str(tmp_path))


def test_path_points_the_geometry_cannot_compute_are_refused(tmp_path):
    path = tmp_path / "arm.osim"
    path.write_text(ARM_OSIM.format(ground_wraps="", muscles=MUSCLE.format(a=A, b=B, l_opt=0.1, wraps="")
                                    .replace("<PathPoint name=\"insertion\"", "<MovingPathPoint name=\"insertion\"")
                                    .replace("</PathPoint>\n  </objects>", "</MovingPathPoint>\n  </objects>")))
    with pytest.raises(DrakecapError, match="MovingPathPoint insertion is not supported"):
        convert_osim(path)


def test_paths_and_curves_match_opensim(generic):
    """The shipped model at random poses: lengths and moment arms against OpenSim 4.6 (the
    gastrocnemii, whose two wrap objects meet an OpenSim cache, against its own path's
    points); the De Groote curves against OpenSim's DeGrooteFregly2016Muscle."""
    osim = pytest.importorskip("opensim")
    models = needs_shared("models/LaiUhlrich2022.osim")
    sp = build_plant(generic)
    names = [c.name for c in generic.coordinates]
    rng = np.random.default_rng(3)
    low, high = np.array([c.range for c in generic.coordinates]).T
    coordinates = (low + high) / 2 + 0.5 * (high - low) / 2 * rng.uniform(-1, 1, (6, len(names)))
    coordinates[:, [names.index(n) for n in ("pelvis_tx", "pelvis_ty", "pelvis_tz")]] = 0.0
    ours = MusclePaths(sp).evaluate(coordinates)
    model = osim.Model(str(models))
    state = model.initSystem()
    handles = [model.getCoordinateSet().get(n) for n in names]
    legs = [i for i, n in enumerate(names) if n.startswith(("hip", "knee", "ankle", "subtalar"))]
    for k, values in enumerate(coordinates):
        for handle, value in zip(handles, values):
            handle.setValue(state, float(value), False)
        model.assemble(state)
        model.realizePosition(state)
        for j, muscle in enumerate(generic.muscles):
            theirs = model.getMuscles().get(muscle.name)
            if len(muscle.wraps) < 2:
                assert ours.lengths[k, j] == pytest.approx(theirs.getLength(state), abs=1e-4), muscle.name
            for i in legs:
                assert ours.moment_arms[k, j, i] == pytest.approx(theirs.computeMomentArm(state, handles[i]),
                                                                   abs=2e-3), (muscle.name, names[i])
    x = np.linspace(0.3, 1.7, 15)
    dgf = osim.DeGrooteFregly2016Muscle()
    np.testing.assert_allclose(active_force_length(x), [dgf.calcActiveForceLengthMultiplier(v) for v in x],
                               atol=1e-12)
    np.testing.assert_allclose(passive_force_length(x), [dgf.calcPassiveForceMultiplier(v) for v in x],
                               atol=1e-12)
    v = np.linspace(-0.9, 0.9, 13)
    np.testing.assert_allclose(force_velocity(v), [dgf.calcForceVelocityMultiplier(s) for s in v], atol=1e-12)


def test_the_tendon_curve_and_its_inverse_are_opensims():
    osim = pytest.importorskip("opensim")
    dgf = osim.DeGrooteFregly2016Muscle()
    x = np.linspace(1.0, 1.06, 13)
    np.testing.assert_allclose(tendon_force_length(x), [dgf.calcTendonForceMultiplier(v) for v in x], atol=1e-12)
    muscle = Muscle("m", 1000.0, 0.05, 0.25, 0.2, [])
    force = np.array([[0.0, 100.0, 1000.0, 2500.0]])
    np.testing.assert_allclose(tendon_force_length(1.0 + tendon_stretch([muscle] * 4, force) / 0.25),
                               [[0.0, 0.1, 1.0, 2.5]], atol=1e-12)
    assert tendon_stretch([muscle], np.array([[1000.0]]))[0, 0] == pytest.approx(0.049 * 0.25, rel=1e-9)


def test_a_compliant_tendon_settles_where_opensim_equilibrates_its_muscle():
    """One DeGrooteFregly2016Muscle with a compliant tendon, static, at fixed activations and
    lengths: the force where tendon_stretch and fiber_state agree is OpenSim's tendon force."""
    osim = pytest.importorskip("opensim")
    model = osim.Model()
    body = osim.Body("block", 1.0, osim.Vec3(0), osim.Inertia(0.01))
    model.addBody(body)
    joint = osim.SliderJoint("slide", model.getGround(), body)
    model.addJoint(joint)
    dgf = osim.DeGrooteFregly2016Muscle()
    dgf.setName("m")
    for setter, value in (("set_max_isometric_force", 1000.0), ("set_optimal_fiber_length", 0.05),
                          ("set_tendon_slack_length", 0.25), ("set_pennation_angle_at_optimal", 0.2)):
        getattr(dgf, setter)(value)
    dgf.set_ignore_tendon_compliance(False)
    dgf.addNewPathPoint("origin", model.getGround(), osim.Vec3(0))
    dgf.addNewPathPoint("insertion", body, osim.Vec3(0))
    model.addForce(dgf)
    state = model.initSystem()
    muscle = Muscle("m", 1000.0, 0.05, 0.25, 0.2, [PathPoint("ground", [0.0, 0.0, 0.0])])
    for length in (0.29, 0.30, 0.31):
        for activation in (0.2, 0.6, 1.0):
            joint.getCoordinate().setValue(state, length)
            dgf.setActivation(state, activation)
            model.equilibrateMuscles(state)
            model.realizeDynamics(state)
            theirs = dgf.getTendonForce(state)
            force = np.zeros((1, 1))
            for _ in range(200):
                fibers = fiber_state([muscle], np.array([[length]]), np.zeros((1, 1)), tendon_stretch([muscle], force))
                force = 0.5 * force + 0.5 * (activation * fibers.active + fibers.passive)
            assert force[0, 0] == pytest.approx(theirs, rel=1e-4, abs=1e-3), (length, activation)


def test_compliant_tendons_settle_and_unknown_names_are_one_line(tmp_path):
    """The one-muscle arm with its tendon compliant: the stretch reported is the one its forces
    give, and the fibre is shorter than with a rigid tendon; a muscle the model lacks is refused."""
    skeleton, _, _ = _arm_id_folder(tmp_path, lambda t: np.full_like(t, 0.6 * 1000.0))
    rigid = run_muscles(tmp_path / "id", tmp_path / "rigid", quiet=True)
    config = tmp_path / "compliant.yaml"
    config.write_text("muscles:\n  compliant_tendons: [flexor]\n")
    compliant = run_muscles(tmp_path / "id", tmp_path / "compliant", config_path=config, quiet=True)
    tendons = compliant.report["tendons"]
    assert tendons["compliant"] == ["flexor"] and tendons["converged"] and tendons["iterations"] > 1
    stretch = tendon_stretch(skeleton.muscles, compliant.forces)
    assert tendons["peak_stretch_mm"]["flexor"] == pytest.approx(1e3 * stretch.max(), abs=0.15)
    assert 1e3 * stretch.max() > 1.0
    shorter = np.subtract(rigid.report["fiber_length_range"]["flexor"], compliant.report["fiber_length_range"]["flexor"])
    assert (shorter > 0.01).all()
    config.write_text("muscles:\n  compliant_tendons: [soleus]\n")
    with pytest.raises(DrakecapError, match="compliant_tendons: no muscle 'soleus'"):
        run_muscles(tmp_path / "id", tmp_path / "bad", config_path=config, quiet=True)
    assert not (tmp_path / "bad").exists()
