"""Activities: telling them apart from the image motion, their windows, and the jump's
outcomes and flight phases on motions whose answers are known."""

import numpy as np
import pytest

from drakecap.activities import ACTIVITIES, detect_activity
from drakecap.activities.base import Simulated
from drakecap.activities.jump import jump_outcomes
from drakecap.activities.measures import flight_phases
from drakecap.constants import GRAVITY
from drakecap.io.layout import ProcessFolder
from helpers import needs_shared, synthetic_box_drop, synthetic_phone, synthetic_walk

JUMP_RATE = 60.0


@pytest.fixture(scope="module")
def body():
    from drakecap.body.model import BodyModel

    return BodyModel()


@pytest.fixture(scope="module")
def box_drop(body):
    return synthetic_box_drop(body, 1.7, rate=JUMP_RATE)


def _as_jump_rate(keypoints):
    keypoints.times = np.arange(len(keypoints.times)) / JUMP_RATE
    return keypoints


def test_a_box_drop_is_a_jump_and_a_walk_is_not(body, box_drop, tmp_path):
    _, _, _, points = box_drop
    keypoints, _ = synthetic_phone(body, points, np.random.default_rng(0))
    _as_jump_rate(keypoints).save(tmp_path / "drop.npz")
    activity, evidence = detect_activity(tmp_path / "drop.npz", None)
    assert activity.name == "jump", evidence
    _, _, walk = synthetic_walk(body, 90, 1.7)
    keypoints, _ = synthetic_phone(body, walk, np.random.default_rng(0))
    keypoints.save(tmp_path / "walk.npz")
    assert detect_activity(tmp_path / "walk.npz", None)[0].name == "walking"
    assert detect_activity(tmp_path / "walk.npz", "jump") == (ACTIVITIES["jump"], "given with --activity")


def test_flight_phases_are_where_the_body_falls_freely(box_drop):
    times, phases, joints, _ = box_drop
    found = flight_phases(times, joints[:, 0, 2])
    assert len(found) == 2
    # The low-pass blurs the impacts: each phase is found inside itself, within 0.1 s of its ends.
    for (start, end), name in zip(found, ("drop", "flight")):
        assert phases[name][0] - 0.02 <= start <= phases[name][0] + 0.1
        assert phases[name][1] - 0.1 <= end <= phases[name][1] + 0.02
    assert flight_phases(times, np.full_like(times, 0.93)) == []


def test_the_jump_window_runs_from_before_the_first_landing_past_the_next(box_drop, tmp_path):
    times, phases, joints, _ = box_drop
    folder = ProcessFolder(tmp_path)
    folder.refined.parent.mkdir(parents=True)
    np.savez(folder.refined, times=times, root_position=joints[:, 0])
    [(start, end)] = ACTIVITIES["jump"].windows(folder)
    assert phases["drop"][0] < start < phases["contact"][0] - 0.1
    assert phases["flight"][1] < end <= phases["flight"][1] + 0.15


def _landing(sp, rate=200.0):
    """A landing at 0.2 s (right 2.0 BW at 0.25 s, left 1.5 BW at 0.26 s), the body lowest at
    0.45 s, off at 0.7 s, a
    0.4 s flight on a parabola and the next landing: the plant's coordinates and feet."""
    t = np.arange(0, 1.3, 1 / rate)
    weight = sp.skeleton.mass * GRAVITY
    names = sp.coordinate_names
    x = np.tile(sp.default_coordinates(), (len(t), 1))
    # The body sinks to its lowest at 0.45 s, rises, and leaves the floor.
    contact = (t >= 0.2) & (t < 0.7)
    x[:, names.index("pelvis_ty")] = 0.95 - 0.15 * np.where(contact, np.sin(np.pi * (t - 0.2) / 0.5), 0.0)
    flight = (t >= 0.7) & (t < 1.1)
    v0 = GRAVITY * 0.4 / 2
    tau = t[flight] - 0.7
    x[flight, names.index("pelvis_ty")] = 0.95 + v0 * tau - GRAVITY * tau ** 2 / 2
    knee = np.where((t >= 0.2) & (t < 0.7), 0.3 + 0.9 * np.sin(np.pi * np.clip(t - 0.2, 0, 0.5) / 0.5), 0.3)
    x[:, names.index("knee_angle_r")] = knee
    x[:, names.index("knee_angle_l")] = knee
    xd = np.gradient(x, t, axis=0)
    feet = {}
    for side, peak, at in (("r", 2.0, 0.25), ("l", 1.5, 0.26)):
        force = np.zeros((len(t), 3))
        rise = np.clip((t - 0.2) / (at - 0.2), 0, 1)
        force[contact, 2] = weight * np.where(t[contact] < at + 1e-9, peak * rise[contact], 0.5)
        force[t >= 1.1, 2] = 0.5 * weight
        feet[side] = (force, np.zeros((len(t), 3)), np.zeros(len(t)))
    return Simulated(sp, t, x, xd, feet, moments=None)


def test_jump_outcomes_from_a_known_landing(generic_plant):
    found = jump_outcomes(_landing(generic_plant))
    assert found["contact_time_s"] == pytest.approx(0.5, abs=0.011)
    assert found["flight_time_s"] == pytest.approx(0.4, abs=0.011)
    assert found["jump_height_flight_m"] == pytest.approx(GRAVITY * 0.4 ** 2 / 8, rel=0.06)
    # The centre of mass leaves at the pelvis's take-off speed (the pose is held in flight).
    assert found["jump_height_com_m"] == pytest.approx(GRAVITY * 0.4 ** 2 / 8, rel=0.06)
    assert found["reactive_strength_index_m_per_s"] == pytest.approx(found["jump_height_flight_m"] / 0.5, rel=0.03)
    assert found["landing_peak_vertical_grf_bw"] == pytest.approx({"r": 2.0, "l": 1.5}, abs=1e-6)
    assert found["landing_force_asymmetry_pct"] == pytest.approx(25.0)
    # From the first knot loaded past 20 N (0.005 s after the touch) to the peak.
    assert found["landing_loading_rate_bw_per_s"]["r"] == pytest.approx(2.0 / 0.045, rel=0.02)
    assert found["knee_flexion_initial_contact_deg"]["r"] == pytest.approx(np.degrees(0.3 + 0.9 * np.sin(np.pi * 0.01)), abs=0.1)
    assert found["knee_flexion_peak_deg"]["l"] == pytest.approx(np.degrees(1.2), abs=0.5)
    # The feet's centres of pressure are under the heels: abduction moments of a body weight's
    # tenth of a metre at most.
    assert all(0.0 <= abs(found["knee_abduction_moment_peak_Nm"][side]) < 0.3 * generic_plant.skeleton.mass * GRAVITY
               for side in ("r", "l"))
    # A foot that has left the floor before the other, its smoothed force a hair below zero and
    # its centre of pressure undefined (a force over nearly nothing), gives no moment.
    for far in (1e7, -1e7):
        sim = _landing(generic_plant)
        force, cop, free = sim.feet["l"]
        leaving = (sim.time >= 0.65) & (sim.time < 0.7)
        force[leaving, 2], cop[leaving, :2] = -0.02, far
        force[leaving, :2] = 0.01
        assert found["knee_abduction_moment_peak_Nm"]["l"] == pytest.approx(
            jump_outcomes(sim)["knee_abduction_moment_peak_Nm"]["l"])


def _markers_keypoints(trial: str, path):
    """The lab trial's markers as a side camera 4 m away would see the keypoints that
    detection reads (shoulders, hips, ankles), at the markers' rate."""
    from drakecap.io.keypoints_file import Keypoints
    from drakecap.io.opensim_files import R_GW, read_trc

    markers = read_trc(needs_shared("mocap", "labvalidation_subject4", "MarkerData", f"{trial}.trc"))
    p = {name: markers.p_GM[:, i] @ R_GW for i, name in enumerate(markers.names)}
    T = len(markers.time)
    points = np.zeros((T, 33, 3))
    for index, names in ((11, ["L_Shoulder"]), (12, ["R_Shoulder"]), (23, ["L.ASIS", "L.PSIS"]),
                         (24, ["r.ASIS", "r.PSIS"]), (27, ["L_ankle"]), (28, ["r_ankle"])):
        points[:, index] = np.mean([p[n] for n in names], axis=0)
    centre = np.nanmean(points[:, 23], axis=0)
    # Image u along the lab's x, v down; depth 4 m along y.
    depth = 4.0 + centre[1] - points[..., 1]
    uv = np.stack([points[..., 0] - centre[0], 1.0 - points[..., 2]], axis=-1) / depth[..., None] * 1500 + 540
    pixels = np.concatenate([uv, np.zeros((T, 33, 1)), np.ones((T, 33, 2))], axis=2)
    used = [11, 12, 23, 24, 27, 28]
    box = np.column_stack([uv[:, used, 0].min(1), uv[:, used, 1].min(1), uv[:, used, 0].max(1),
                           uv[:, used, 1].max(1)])
    Keypoints(markers.time, np.arange(T), pixels, np.zeros((T, 33, 4)), box, np.ones(T),
              np.ones(T, bool), np.zeros(T, np.int8)).save(path)
    return path


@pytest.mark.parametrize("trial, expected", [("DJ1", "jump"), ("DJAsym1", "jump"), ("walking1", "walking")])
def test_the_lab_drop_jumps_are_jumps(trial, expected, tmp_path):
    activity, evidence = detect_activity(_markers_keypoints(trial, tmp_path / "k.npz"), None)
    assert activity.name == expected, evidence


@pytest.fixture(scope="module")
def refined_drops(body, box_drop, tmp_path_factory):
    """The box drop seen by one phone at 60 fps, refined as a jump and as a jump without the
    ballistic term: {name: (refined.npz, report)}."""
    import dataclasses
    from importlib import resources

    import yaml

    from drakecap.refine import run_refine

    folder = tmp_path_factory.mktemp("drop")
    _, _, _, points = box_drop
    keypoints, camera = synthetic_phone(body, points, np.random.default_rng(1))
    _as_jump_rate(keypoints).save(folder / "keypoints.npz")
    dataclasses.replace(camera, R_CW=None, p_CW=None).save(folder / "camera.yaml")
    # The jump's own settings but for the ballistic term.
    settings = yaml.safe_load(resources.files("drakecap.configs").joinpath("jump.yaml").read_text())
    settings["refine"]["stage2"]["ballistic"] = 0.0
    without = folder / "no_ballistic.yaml"
    without.write_text(yaml.safe_dump(settings))
    found = {}
    for name, options in (("jump", {"activity": "jump"}), ("no ballistic", {"config_path": without})):
        result = run_refine(folder / "keypoints.npz", folder / "camera.yaml", 1.7, folder / name.replace(" ", "_"),
                            progress=False, **options)
        found[name] = (np.load(folder / name.replace(" ", "_") / "refined.npz"), result.report)
    return found


def test_a_box_drop_stands_on_two_levels_with_the_floor_the_lower(box_drop, refined_drops):
    times, phases, joints, _ = box_drop
    refined, report = refined_drops["jump"]
    floor, box = report["contact_levels_m"]
    assert box - floor == pytest.approx(0.3, abs=0.05)
    # On the floor, the pelvis stands as high above it as the truth's; on the box, 0.3 m higher.
    z = refined["root_position"][:, 2]
    for name, level in (("stand", 0.0), ("box", 0.3)):
        a, b = phases[name]
        inside = (times > a + 0.1) & (times < b - 0.1)
        assert np.median(z[inside]) == pytest.approx(np.median(joints[inside, 0, 2]), abs=0.04), name


def test_the_ballistic_term_pulls_a_flight_onto_a_parabola(box_drop, refined_drops):
    from drakecap.body.fit import centre_of_mass_weights
    from drakecap.body.model import BodyModel

    times, phases, _, _ = box_drop
    weights = centre_of_mass_weights(BodyModel().joint_names).numpy()
    a, b = phases["flight"]
    inside = (times > a + 0.05) & (times < b - 0.05)
    misfit = {}
    for name, (refined, _) in refined_drops.items():
        centre = np.einsum("j,tjc->tc", weights, refined["joints"])[:, 2]
        acceleration = np.gradient(np.gradient(centre, times), times)
        misfit[name] = float(np.sqrt(np.mean((acceleration[inside] + GRAVITY) ** 2)))
    assert misfit["jump"] < 0.7 * misfit["no ballistic"], misfit
