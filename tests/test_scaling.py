import numpy as np
import pytest

from drakecap.errors import DrakecapError
from drakecap.models.plant import build_plant
from drakecap.solvers.scaling import FOOT_LEVELLERS, measured_factors, scale_skeleton, scale_to_subject
from helpers import synthetic_markers

# One factor per measurement group, as the Scale set-up assigns them.
TRUE = {"foot": 1.08, "tibia": 1.05, "femur": 0.95, "pelvis": 1.12, "torso": 0.94,
        "humerus": 1.04, "radius": 0.93}


GROUP = {"talus": "foot", "calcn": "foot", "toes": "foot", "patella": "femur",
         "ulna": "radius", "hand": "radius"}


def _true_factors(skeleton):
    factors = {}
    for body in skeleton.bodies:
        segment = body.name[:-2] if body.name[-2:] in ("_r", "_l") else body.name
        factors[body.name] = [TRUE[GROUP.get(segment, segment)]] * 3
    return factors


def test_recovers_known_scale_factors_from_a_synthetic_static_trial(generic):
    truth = _true_factors(generic)
    subject = scale_skeleton(generic, truth, mass=70.0)
    sp = build_plant(subject)
    static = synthetic_markers(sp, np.tile(sp.default_coordinates(), (5, 1)))
    factors, _ = measured_factors(generic, static.names, static.p_GM, fallback=1.0)
    for body, true in truth.items():
        # Pairs that cross a joint mix two segments' factors: within 2.5 %.
        np.testing.assert_allclose(factors[body], true, rtol=0.025, err_msg=body)
    # Pairs within one segment (hip centre to knee) are exact.
    np.testing.assert_allclose(factors["femur_r"], truth["femur_r"], rtol=1e-6)


def test_scaling_keeps_the_mass_distribution_and_stretches_inertia(generic):
    factors = {b.name: [1.1, 1.2, 0.9] for b in generic.bodies}
    scaled = scale_skeleton(generic, factors, mass=60.0)
    assert scaled.mass == pytest.approx(60.0)
    ratios = [s.mass / g.mass for s, g in zip(scaled.bodies, generic.bodies)]
    np.testing.assert_allclose(ratios, 60.0 / generic.mass)
    uniform = scale_skeleton(generic, {b.name: [1.1] * 3 for b in generic.bodies}, mass=generic.mass)
    femur, femur0 = uniform.body("femur_r"), generic.body("femur_r")
    np.testing.assert_allclose(femur.inertia, np.array(femur0.inertia) * 1.1 ** 2)
    np.testing.assert_allclose(femur.p_BBcm, np.array(femur0.p_BBcm) * 1.1)


def test_height_and_mass_alone_scale_uniformly(generic):
    scaled, report = scale_to_subject(generic, mass=80.0, height=1.87)
    assert scaled.height == pytest.approx(1.87)
    assert all(f == pytest.approx([1.87 / 1.70] * 3) for f in report.factors.values())
    knee = next(j for j in scaled.joints if j.name == "walker_knee_r")
    knee0 = next(j for j in generic.joints if j.name == "walker_knee_r")
    np.testing.assert_allclose(knee.X_PF.translation, np.array(knee0.X_PF.translation) * 1.1)


def test_marker_placement_moves_markers_to_where_they_were_seen(generic):
    sp = build_plant(generic)
    static = synthetic_markers(sp, np.tile(sp.default_coordinates(), (3, 1)))
    shifted = static.p_GM.copy()
    shifted[:, static.index("r_thigh1")] += [0.0, 0.0, 0.02]       # 2 cm off the generic spot
    scaled, report = scale_to_subject(generic, mass=generic.mass, height=generic.height,
                                      static_names=static.names, static_p_GM=shifted,
                                      static_time=static.time)
    placed = build_plant(scaled)
    q_static = np.array([report.static_coordinates[n] for n in placed.coordinate_names])
    p = placed.marker_positions(q_static[None], ["r_thigh1"])[0, 0]
    np.testing.assert_allclose(p, shifted[0, static.index("r_thigh1")], atol=1e-9)


def _soles(skeleton, coordinates: dict) -> dict:
    """Per foot, the lowest points' heights (m) of its contact spheres in the pose `coordinates`."""
    sp = build_plant(skeleton)
    context = sp.plant.CreateDefaultContext()
    sp.plant.SetPositions(context, sp.q_from_coordinates(np.array([coordinates[n] for n in sp.coordinate_names])))
    return {side: np.array([sp.plant.CalcPointsPositions(context, sp.body_frame(s.body), np.array(s.p_BS),
                                                         sp.plant.world_frame())[2, 0] - s.radius
                            for s in skeleton.contact.spheres if s.body.endswith(f"_{side}")])
            for side in "rl"}


def _lowest_sphere(skeleton, coordinates: dict) -> float:
    return min(heights.min() for heights in _soles(skeleton, coordinates).values())


def test_a_static_trial_on_the_floor_puts_the_models_feet_there(generic):
    """Markers seen 3 cm higher than the model carries them (the video template's
    foot markers sit lower on the foot): told the static stands on z = 0, scaling
    stands the model's lowest contact sphere on it and places the markers from there."""
    assert generic.contact.spheres
    sp = build_plant(generic)
    static = synthetic_markers(sp, np.tile(sp.default_coordinates(), (3, 1)))
    raised = static.p_GM + [0.0, 0.03, 0.0]                          # G is y up
    kwargs = dict(mass=generic.mass, height=generic.height, static_names=static.names,
                  static_p_GM=raised, static_time=static.time)
    plain, report = scale_to_subject(generic, **kwargs)
    on_floor, report_on_floor = scale_to_subject(generic, feet_on_floor=True, **kwargs)
    assert _lowest_sphere(on_floor, report_on_floor.static_coordinates) == pytest.approx(0.0, abs=1e-9)
    default = dict(zip(sp.coordinate_names, sp.default_coordinates()))
    assert _lowest_sphere(plain, report.static_coordinates) == pytest.approx(
        _lowest_sphere(generic, default) + 0.03, abs=2e-3)                # as seen: 3 cm up
    placed = build_plant(on_floor)
    q = np.array([report_on_floor.static_coordinates[n] for n in placed.coordinate_names])
    p = placed.marker_positions(q[None], ["r_calc"])[0, 0]
    np.testing.assert_allclose(p, raised[0, static.index("r_calc")], atol=1e-9)


def test_a_static_trial_on_the_floor_stands_the_model_on_flat_soles(generic):
    """The video's rest pose stands on flat feet: told so, scaling levels each foot's spheres
    on the floor with its ankle and subtalar joints; the markers as seen, every other
    coordinate of the static pose unchanged."""
    sp = build_plant(generic)
    static = synthetic_markers(sp, np.tile(sp.default_coordinates(), (3, 1)))
    kwargs = dict(mass=generic.mass, height=generic.height, static_names=static.names,
                  static_p_GM=static.p_GM, static_time=static.time)
    plain, report = scale_to_subject(generic, **kwargs)
    on_floor, report_on_floor = scale_to_subject(generic, feet_on_floor=True, **kwargs)
    as_seen, levelled = (_soles(*pair) for pair in ((plain, report.static_coordinates),
                                                    (on_floor, report_on_floor.static_coordinates)))
    for side in "rl":
        # Six spheres on two bodies are not coplanar: level to a millimetre or two.
        assert np.ptp(levelled[side]) < min(0.002, 0.2 * np.ptp(as_seen[side])), side
        assert levelled[side].min() == pytest.approx(0.0, abs=5e-4)      # both feet down
    assert _lowest_sphere(on_floor, report_on_floor.static_coordinates) == pytest.approx(0.0, abs=1e-9)
    levellers = {f"{name}_{side}" for name in FOOT_LEVELLERS for side in "rl"}
    for name, value in report.static_coordinates.items():
        if name not in levellers and name != "pelvis_ty":
            assert report_on_floor.static_coordinates[name] == pytest.approx(value, abs=1e-9), name
    placed = build_plant(on_floor)
    q = np.array([report_on_floor.static_coordinates[n] for n in placed.coordinate_names])
    np.testing.assert_allclose(placed.marker_positions(q[None], ["L_toe"])[0, 0],
                               static.p_GM[0, static.index("L_toe")], atol=1e-9)


@pytest.mark.parametrize("mass, height, message", [(5.0, 1.7, "mass"), (70.0, 3.1, "height")])
def test_impossible_subjects_are_rejected(generic, mass, height, message):
    with pytest.raises(DrakecapError, match=message):
        scale_to_subject(generic, mass=mass, height=height)
