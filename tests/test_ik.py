import numpy as np
import pytest

from drakecap.errors import DrakecapError
from drakecap.solvers.ik import MarkerIK, marker_targets, solve_trial
from helpers import synthetic_markers, synthetic_motion


@pytest.fixture(scope="module")
def noisy_trial(generic, generic_plant):
    motion = synthetic_motion(generic, 40, seed=4)
    markers = synthetic_markers(generic_plant, motion, noise=0.002, seed=5)
    markers.p_GM[7, 3] = np.nan                   # a gap in one marker
    markers.p_GM[20:25, 10] = np.nan
    return motion, markers


def _angle_error(a, b):
    return np.abs((a - b + np.pi) % (2 * np.pi) - np.pi)


def test_ik_recovers_coordinates_exactly_from_clean_markers(generic, generic_plant):
    motion = synthetic_motion(generic, 10, seed=7)
    markers = synthetic_markers(generic_plant, motion)
    solution = solve_trial(generic_plant, marker_targets(generic_plant, markers.names,
                                                         markers.p_GM, markers.time))
    rotational = [i for i, c in enumerate(generic.coordinates) if c.kind == "rotational"
                  and not c.name.startswith(("pro_sup", "arm_rot"))]
    error = _angle_error(solution.coordinates, motion)
    assert np.rad2deg(error[:, rotational]).max() < 1e-3
    assert np.nanmax(solution.marker_error) < 1e-6


def test_ik_recovers_coordinates_from_noisy_forward_kinematics(generic, generic_plant, noisy_trial):
    """2 mm marker noise, one marker with gaps: pelvis and leg angles within
    1 deg on average and 4 deg at worst; pelvis position within 5 mm."""
    motion, markers = noisy_trial
    targets = marker_targets(generic_plant, markers.names, markers.p_GM, markers.time)
    solution = solve_trial(generic_plant, targets)
    names = solution.coordinate_names
    error = _angle_error(solution.coordinates, motion)
    legs = [i for i, n in enumerate(names) if n.split("_")[0] in ("hip", "knee", "ankle")
            or n in ("pelvis_tilt", "pelvis_list", "pelvis_rotation")]
    assert np.rad2deg(error[:, legs]).max() < 4.0
    assert np.rad2deg(error[:, legs]).mean() < 1.0
    translations = [names.index(n) for n in ("pelvis_tx", "pelvis_ty", "pelvis_tz")]
    assert np.abs(solution.coordinates - motion)[:, translations].max() < 0.005
    assert np.isnan(solution.marker_error[7, targets.names.index(markers.names[3])])
    assert np.nanmean(solution.marker_error) < 0.004


def test_gauss_newton_reaches_the_same_optimum_as_drake_snopt(generic_plant, noisy_trial):
    _, markers = noisy_trial
    targets = marker_targets(generic_plant, markers.names, markers.p_GM[:3], markers.time[:3])
    fast = solve_trial(generic_plant, targets, solver="gauss-newton")
    reference = solve_trial(generic_plant, targets, solver="snopt")
    np.testing.assert_allclose(fast.coordinates, reference.coordinates, atol=np.deg2rad(0.05))
    np.testing.assert_allclose(fast.marker_error, reference.marker_error, atol=1e-4)


def test_ik_respects_joint_limits_and_locked_coordinates(generic, generic_plant, noisy_trial):
    _, markers = noisy_trial
    p = markers.p_GM[:1].copy()
    knee = generic_plant.skeleton.marker("r_ankle")
    p[0, markers.index("r_ankle")] += [0.0, 0.3, 0.0]   # asks for a hyper-extended knee
    targets = marker_targets(generic_plant, markers.names, p, markers.time[:1])
    solution = solve_trial(generic_plant, targets)
    names = solution.coordinate_names
    for i, c in enumerate(generic.coordinates):
        assert c.range[0] - 1e-9 <= solution.coordinates[0, i] <= c.range[1] + 1e-9, c.name
    assert solution.coordinates[0, names.index("mtp_angle_r")] == 0.0
    assert knee.body == "tibia_r"


def test_too_few_shared_markers_is_a_clear_error(generic_plant, noisy_trial):
    _, markers = noisy_trial
    with pytest.raises(DrakecapError, match="shares 2 weighted markers"):
        marker_targets(generic_plant, ["C7", "r_knee", "nose"], markers.p_GM[:, :3], markers.time)


def test_first_frame_is_found_whatever_the_heading(generic, generic_plant):
    motion = synthetic_motion(generic, 1, seed=2)
    for heading in (0.0, 2.5, -2.0):
        motion[:, 2] = heading
        markers = synthetic_markers(generic_plant, motion)
        targets = marker_targets(generic_plant, markers.names, markers.p_GM, markers.time)
        solution = solve_trial(generic_plant, targets)
        assert np.nanmax(solution.marker_error) < 1e-4, heading


def test_a_marker_set_without_arm_markers_still_fits_the_legs(generic, generic_plant):
    """Coordinates no marker moves (here the arms) are held, not solved: their
    zero Jacobian columns used to stall the first frame at 100 evaluations
    with centimetres of error (a gait lab's lower-body marker set)."""
    motion = synthetic_motion(generic, 1, seed=3)
    markers = synthetic_markers(generic_plant, motion)
    arm_bodies = ("humerus", "ulna", "radius", "hand")
    keep = [j for j, m in enumerate(generic.markers) if not m.body.startswith(arm_bodies)]
    targets = marker_targets(generic_plant, [markers.names[j] for j in keep], markers.p_GM[:, keep],
                             markers.time)
    solution = solve_trial(generic_plant, targets)
    assert np.nanmax(solution.marker_error) < 1e-4
    assert solution.iterations[0] < 50
    arms = [i for i, c in enumerate(generic.coordinates) if c.name.startswith(("arm_", "elbow", "pro_sup"))]
    np.testing.assert_allclose(solution.coordinates[0, arms],
                               [generic.coordinates[i].default for i in arms], atol=1e-6)


def test_unknown_solver_is_rejected(generic_plant):
    with pytest.raises(DrakecapError, match="unknown IK solver"):
        MarkerIK(generic_plant, ["C7"], np.ones(1), solver="magic")


def test_each_frame_starts_where_the_motion_leads_and_a_gap_holds_the_pose(generic, generic_plant):
    # Every coordinate moving at a constant speed: from the third frame on, the last two
    # frames' motion leads each fit to its answer, which a start from the last pose alone
    # (a frame's whole motion away) does not.
    step = np.array([0.0 if c.locked_for_ik else 0.01 for c in generic.coordinates])
    motion = synthetic_motion(generic, 2, seed=3)[0] + np.arange(12)[:, None] * step
    markers = synthetic_markers(generic_plant, motion)
    markers.p_GM[6:8] = np.nan                        # two frames with no marker at all
    targets = marker_targets(generic_plant, markers.names, markers.p_GM, markers.time)
    solution = solve_trial(generic_plant, targets)
    assert solution.iterations[[2, 3, 4, 5, 10, 11]].max() <= 3
    assert solution.iterations[[6, 7]].tolist() == [0, 0]
    np.testing.assert_array_equal(solution.coordinates[6], solution.coordinates[5])
    np.testing.assert_array_equal(solution.coordinates[7], solution.coordinates[5])
    # The frame after the gap starts from the held pose, not from an extrapolation across it.
    assert solution.iterations[8] > solution.iterations[10]
    assert np.rad2deg(_angle_error(solution.coordinates, motion)[[0, 1, 2, 3, 4, 5, 8, 9, 10, 11]]).max() < 1e-3
