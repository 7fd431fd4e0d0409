"""The tracking problem with compliant contact: cases whose answers are known."""

import dataclasses
from types import SimpleNamespace

import numpy as np
import pytest

from drakecap.errors import DrakecapError
from drakecap.activities.measures import stance_peaks
from drakecap.models.skeleton import ContactModel, ContactSphere
from drakecap.solvers.contact import sphere_force
from drakecap.solvers.dynamics import (
    SolverOptions, TrackingProblem, TrackingWeights, Transcription, _link_jacobians, _StepSystem,
    mathematical_program, settle_on_floor, solve)
from drakecap.models.plant import R_WG_matrix
from drakecap.solvers.knot_dynamics import CLEAR_OF_FLOOR_M, KnotDynamics
from test_inverse_dynamics import G, _box_model


@pytest.fixture(scope="module")
def box_on_spheres(tmp_path_factory):
    """The 10 kg box, unactuated, on four 2 cm spheres at its bottom corners."""
    sp = _box_model(tmp_path_factory.mktemp("box"))
    sp.skeleton.contact = ContactModel(spheres=[
        ContactSphere(f"c{i}", "box", [sx * 0.1, -0.1, sz * 0.1], 0.02)
        for i, (sx, sz) in enumerate([(1, 1), (1, -1), (-1, 1), (-1, -1)])])
    return sp


def _resting_problem(sp, knots=11):
    time = np.linspace(0.0, 0.1, knots)
    x = np.zeros((knots, 6))
    x[:, sp.coordinate_names.index("ty")] = 0.1 + 0.02 - 0.004      # spheres 4 mm into the floor
    return TrackingProblem(sp, time, x, np.zeros_like(x), np.zeros_like(x), sp.skeleton.contact,
                           TrackingWeights(accelerations=1e2), unactuated=tuple(sp.coordinate_names))


@pytest.mark.parametrize("direct_first", [True, False], ids=["direct", "through-relaxed-stages"])
def test_a_resting_box_is_held_by_its_weight_with_no_residual(box_on_spheres, direct_first):
    options = SolverOptions(direct_first=direct_first)
    solution = solve(_resting_problem(box_on_spheres), options)
    stages = [h["residual_weight"] for h in solution.history]
    assert solution.converged and solution.iterations == len(stages)
    assert stages[-1] is None                                        # ends on the real problem
    if direct_first:
        assert solution.iterations < 10 and set(stages) == {None}
    else:
        assert set(stages) == {*options.residual_weights, None}
    vertical = solution.f_W[:, :, 2].sum(axis=1)
    np.testing.assert_allclose(vertical, 10 * G, rtol=1e-4)
    assert np.abs(solution.residual).max() < 1e-3                   # N: 1e-5 body weights
    assert np.abs(solution.f_W[:, :, :2]).max() < 1e-3                # no friction at rest


def test_a_box_held_still_in_the_air_falls_freely_instead(box_on_spheres):
    """A reference that hovers 1 m up, far from the floor, asks for a force
    nothing can give (no spheres touch, no residuals allowed): the solution
    falls at g on every knot, as close to the reference as a fall can be."""
    sp = box_on_spheres
    K = 11
    time = np.linspace(0.0, 0.2, K)
    x = np.zeros((K, 6))
    ty = sp.coordinate_names.index("ty")
    x[:, ty] = 1.0
    problem = TrackingProblem(sp, time, x, np.zeros_like(x), np.zeros_like(x), sp.skeleton.contact,
                              TrackingWeights(accelerations=1e2), unactuated=tuple(sp.coordinate_names))
    solution = solve(problem)
    assert solution.converged
    np.testing.assert_allclose(solution.xdd[:, ty], -G, atol=1e-6)
    others = [i for i in range(6) if i != ty]
    assert np.abs(solution.xdd[:, others]).max() < 1e-6
    assert np.abs(solution.f_W).max() < 1e-9 and np.abs(solution.residual).max() < 1e-6
    # The best fit of a fall to a still reference: thrown up, at rest mid-window, about it on average.
    fall = solution.x[:, ty]
    assert solution.xd[0, ty] > 0.5 and abs(solution.xd[K // 2, ty]) < 1e-3
    assert fall[0] == pytest.approx(fall[-1], abs=1e-6) and abs(fall.mean() - 1.0) < 1e-3


def test_the_centre_of_mass_term_pulls_its_vertical_acceleration_to_the_reference(box_on_spheres):
    """A box at rest on its spheres, its reference asking for 3 m/s^2 upwards (a total vertical
    force of 1.3 body weights) that its still positions deny: without the term the box rises
    a little and settles back, near its still positions; with it, it pushes off twice as hard
    before the positions call it back."""
    problem = dataclasses.replace(_resting_problem(box_on_spheres), weights=TrackingWeights())
    ty = box_on_spheres.coordinate_names.index("ty")
    problem.xdd_ref[:, ty] = 3.0
    still = solve(problem)
    pulled = solve(dataclasses.replace(problem, weights=dataclasses.replace(
        problem.weights, com_vertical_acceleration=1e4)))
    assert still.converged and pulled.converged
    assert abs(still.xdd[:, ty].mean()) < 0.3
    assert pulled.xdd[:, ty].max() > 1.8 * still.xdd[:, ty].max()
    # The total vertical force is m (g + a): the spheres push harder, past 1.2 body weights.
    assert pulled.f_W[:, :, 2].sum(axis=1).max() > 1.2 * 10 * G > still.f_W[:, :, 2].sum(axis=1).max()


def test_the_centre_of_mass_rows_give_the_cost_its_gradient(box_on_spheres):
    problem = _resting_problem(box_on_spheres, knots=4)
    problem = dataclasses.replace(problem, weights=dataclasses.replace(problem.weights,
                                                                       com_vertical_acceleration=50.0))
    t = Transcription(problem)
    rng = np.random.default_rng(0)
    z = t.z_ref + rng.normal(0, 0.1, t.z_ref.shape)
    g, _ = t.cost_gradient_hessian(z)
    step = 1e-6
    numeric = [(t.cost(z + step * e) - t.cost(z - step * e)) / (2 * step) for e in np.eye(len(z))]
    np.testing.assert_allclose(g, numeric, rtol=1e-5, atol=1e-7)


def test_the_centre_of_mass_row_is_the_boxs_vertical_translation(box_on_spheres):
    """The box's centre of mass rises one for one with its vertical translation (OpenSim's ty,
    the world's z) and with nothing else, in any pose."""
    from drakecap.solvers.dynamics import _com_vertical_rows

    sp = box_on_spheres
    poses = np.random.default_rng(2).uniform(-0.5, 0.5, (3, 6))
    expected = np.zeros(6)
    expected[sp.coordinate_names.index("ty")] = 1.0
    np.testing.assert_allclose(_com_vertical_rows(sp, poses), np.tile(expected, (3, 1)), atol=1e-12)


def test_ipopt_solves_the_same_program(box_on_spheres):
    """The MathematicalProgram handed to IPOPT has the Gauss-Newton solution
    as a feasible point with the same cost, and IPOPT finds it too."""
    problem = _resting_problem(box_on_spheres, knots=5)
    solution = solve(problem)
    transcription = Transcription(problem)
    prog, Z = mathematical_program(transcription)
    z = np.hstack([solution.x, solution.xd, solution.xdd, solution.u]).ravel()
    for binding in prog.GetAllConstraints():
        values = prog.EvalBinding(binding, z)
        assert np.abs(values - binding.evaluator().lower_bound()).max() < 1e-5
    costs = sum(prog.EvalBinding(b, z)[0] for b in prog.GetAllCosts())
    assert costs == pytest.approx(transcription.cost(z), rel=1e-9)
    by_ipopt = solve(problem, SolverOptions(solver="ipopt", max_iterations=300))
    assert by_ipopt.converged
    np.testing.assert_allclose(by_ipopt.x, solution.x, atol=1e-5)


def test_knot_jacobian_matches_finite_differences(generic_plant):
    contact = generic_plant.skeleton.contact
    actuated = np.array([i for i, n in enumerate(generic_plant.coordinate_names)
                         if not n.startswith("pelvis")])
    knot = KnotDynamics(generic_plant, contact, actuated)
    n = len(generic_plant.coordinate_names)
    rng = np.random.default_rng(0)
    x = generic_plant.default_coordinates() + rng.normal(0, 0.1, n)
    x[generic_plant.coordinate_names.index("knee_angle_r")] = 0.6   # on the knee splines
    x[generic_plant.coordinate_names.index("pelvis_ty")] = 0.93     # feet in the floor
    z = np.concatenate([x, rng.normal(0, 0.5, n), rng.normal(0, 1, n), rng.normal(0, 5, len(actuated))])

    def residual(z):
        return knot.evaluate(z[:n], z[n:2 * n], z[2 * n:3 * n], z[3 * n:]).residual

    analytic = knot.evaluate(z[:n], z[n:2 * n], z[2 * n:3 * n], z[3 * n:])
    assert analytic.f_W[:, 2].max() > 100                           # some spheres are loaded
    numeric = np.column_stack([(residual(z + e) - residual(z - e)) / 2e-6
                               for e in np.eye(len(z)) * 1e-6])
    np.testing.assert_allclose(analytic.jacobian, numeric, atol=1e-4 * np.abs(numeric).max())


def test_sphere_force_is_hertzian_and_vanishes_off_the_floor(generic):
    contact = generic.contact
    still = np.zeros(3)
    above, _ = sphere_force(np.array([0, 0, 0.05]), still, 0.032, contact)
    assert np.abs(above).max() < 1e-2                              # the smoothing's few mN
    f1, p1 = sphere_force(np.array([0, 0, 0.032 - 0.02]), still, 0.032, contact)
    f2, _ = sphere_force(np.array([0, 0, 0.032 - 0.04]), still, 0.032, contact)
    # Hertz, depth^(3/2), once the depth is well past the smoothing constant.
    assert f2[2] / f1[2] == pytest.approx(2 ** 1.5, rel=0.02)
    assert p1[2] == pytest.approx(-0.01)                           # halfway into the floor
    sliding, _ = sphere_force(np.array([0, 0, 0.028]), np.array([1.0, 0, 0]), 0.032, contact)
    assert sliding[0] < 0 and abs(sliding[0]) == pytest.approx(
        sliding[2] * (contact.dynamic_friction + contact.viscous_friction), rel=0.05)


def test_a_sphere_the_knots_skip_exerts_nothing_worth_computing(generic):
    """The knots skip spheres CLEAR_OF_FLOOR_M above the floor: there, even three times as
    stiff (jumps) and falling at 5 m/s, the smoothed force is under 1e-8 N."""
    contact = dataclasses.replace(generic.contact, stiffness=3 * generic.contact.stiffness)
    r = 0.032
    f, _ = sphere_force(np.array([0, 0, r + CLEAR_OF_FLOOR_M]), np.array([2.0, 0.0, -5.0]), r, contact)
    assert np.abs(f).max() < 1e-8
    nearer, _ = sphere_force(np.array([0, 0, r + 0.01]), np.array([2.0, 0.0, -5.0]), r, contact)
    assert np.abs(nearer).max() > 1e-3                             # the skip is not a centimetre from the floor


def test_uneven_knots_are_rejected(box_on_spheres):
    problem = _resting_problem(box_on_spheres)
    problem.time = problem.time ** 2
    with pytest.raises(DrakecapError, match="evenly spaced"):
        solve(problem, SolverOptions())


def test_a_hovering_reference_is_lowered_until_the_spheres_carry_the_weight(box_on_spheres):
    sp = box_on_spheres
    K = 11
    time = np.linspace(0.0, 0.1, K)
    x = np.zeros((K, 6))
    x[:, sp.coordinate_names.index("ty")] = 0.1 + 0.02 + 0.005          # spheres 5 mm above the floor
    lowered, offset = settle_on_floor(sp, sp.skeleton.contact, time, x, np.zeros_like(x), vertical="ty")
    knot = KnotDynamics(sp, sp.skeleton.contact, np.arange(6))
    vertical = [knot.evaluate(q, np.zeros(6), np.zeros(6), np.zeros(6), jacobian=False).f_W[:, 2].sum()
                for q in lowered]
    np.testing.assert_allclose(vertical, 10 * G, rtol=1e-4)
    assert -0.02 < offset < -0.005                                      # now a few mm into the floor
    with pytest.raises(DrakecapError, match="carry its weight"):
        x[:, sp.coordinate_names.index("ty")] = 1.0                     # 88 cm up: out of reach
        settle_on_floor(sp, sp.skeleton.contact, time, x, np.zeros_like(x), vertical="ty")


def test_a_sphere_rolling_on_the_floor_does_not_slip(box_on_spheres):
    """Friction acts against the slip of the body's point at the contact, not of the sphere's
    centre (OpenSim's SmoothSphereHalfSpaceForce): the box resting 4 mm in the floor, turning
    about its lowest corner's contact point, feels no friction there; the centre of that
    sphere moves at the turn rate times its height above the contact, which taken for the slip
    would rub."""
    sp = box_on_spheres
    names = sp.coordinate_names
    x = np.zeros(6)
    x[names.index("ty")] = 0.1 + 0.02 - 0.004
    knot = KnotDynamics(sp, sp.skeleton.contact, np.arange(6))
    rest = knot.evaluate(x, np.zeros(6), np.zeros(6), np.zeros(6), jacobian=False)
    contact = rest.p_WC[0]
    # Turning about OpenSim's x axis (the world's x) at 2 rad/s through that contact point: the
    # box's origin moves at omega x (origin - contact).
    omega = np.array([2.0, 0.0, 0.0])
    p_origin = R_WG_matrix @ x[[names.index("tx"), names.index("ty"), names.index("tz")]]
    v_origin = np.cross(omega, p_origin - contact)
    xd = np.zeros(6)
    xd[names.index("rx")] = omega[0]
    xd[[names.index("tx"), names.index("ty"), names.index("tz")]] = v_origin @ R_WG_matrix     # W -> G
    turning = knot.evaluate(x, xd, np.zeros(6), np.zeros(6), jacobian=False)
    normal = turning.f_W[0, 2]
    assert normal > 10.0 and np.hypot(*turning.f_W[0, :2]) < 1e-6 * normal
    # Its centre moves at 2 rad/s times 1.8 cm: taken for the slip, it would rub.
    centre = contact + np.array([0.0, 0.0, 0.5 * (0.02 + 0.004)])
    rubbing, _ = sphere_force(centre, np.cross(omega, centre - contact), 0.02, sp.skeleton.contact)
    assert np.hypot(*rubbing[:2]) > 0.1 * rubbing[2]


def test_stance_peaks_come_from_a_stance_the_window_holds_whole():
    """A gait window cuts one stance at its start and holds the next whole:
    the peaks are the whole one's; with none whole, the longest cut one,
    flagged, and not a brief touch of the swinging foot."""
    t = np.linspace(0.0, 1.0, 101)
    kam = np.zeros(101)
    kam[5], kam[50], kam[80] = 9.0, 2.0, 3.0     # the cut stance's value is no first peak
    force = np.zeros(101)
    force[:20], force[40:90] = 500.0, 600.0
    peaks = stance_peaks(kam, force, t)
    assert (peaks["first_peak"], peaks["second_peak"]) == (2.0, 3.0)
    assert peaks["whole_stance"] and peaks["stance_s"] == pytest.approx([0.4, 0.89])
    force[:] = 0.0
    force[:30], force[90:], force[50:54] = 500.0, 500.0, 100.0     # and a 0.03 s touch
    kam[52] = 7.0
    peaks = stance_peaks(kam, force, t)
    assert not peaks["whole_stance"] and peaks["stance_s"] == pytest.approx([0.0, 0.29])
    assert peaks["first_peak"] == 9.0
    # A gait cycle from a heel strike: the stance begins in the padding
    # before the window, so the padded span holds it whole...
    force[:] = 0.0
    force[15:60] = 500.0
    peaks = stance_peaks(kam, force, t, window=(0.3, 1.0), unloaded_s=0.1)
    assert peaks["whole_stance"] and peaks["stance_s"] == pytest.approx([0.15, 0.59])
    # ...but not where the foot is unloaded for less than that swing before it.
    force[:] = 0.0
    force[3:60] = 500.0
    assert not stance_peaks(kam, force, t, window=(0.3, 1.0), unloaded_s=0.1)["whole_stance"]
    assert stance_peaks(kam, force, t, window=(0.3, 1.0))["whole_stance"]


def test_a_small_coordinate_factor_lets_the_contact_set_that_coordinate(box_on_spheres):
    """A box at rest on its four spheres, its tilt about a horizontal axis driven by a torque
    (as a foot's by the ankle's), its reference tilted 5 deg (into the floor on one side, off
    it on the other): tracked at full weight the torque holds it near the tilt; with the
    tilt's factor at 0.1 (walking's ankles) and 0.01 it lies nearer the flat pose its
    spheres give it, with less torque."""
    tilt = box_on_spheres.coordinate_names.index("rz")
    problem = dataclasses.replace(_resting_problem(box_on_spheres), unactuated=tuple(
        name for name in box_on_spheres.coordinate_names if name != "rz"))
    problem.x_ref[:, tilt] = np.radians(5.0)
    tilts, torques = [], []
    for factor in (1.0, 0.1, 0.01):
        solution = solve(dataclasses.replace(problem, weights=dataclasses.replace(
            problem.weights, coordinate_factors={"rz": factor})))
        assert solution.converged
        tilts.append(np.degrees(np.abs(solution.x[:, tilt]).mean()))
        torques.append(np.abs(solution.u).mean())
    assert tilts[0] > 4.5                                             # held near the reference
    assert tilts[0] - 0.3 > tilts[1] > tilts[2] + 2.0 and tilts[2] < 1.5
    assert torques[0] > torques[1] > torques[2]


@pytest.mark.parametrize("centre_of_mass_term", [False, True])
def test_the_step_system_solves_the_whole_kkt_system(centre_of_mass_term):
    # The step's system, solved by eliminating the unknowns, against the whole KKT matrix
    # [[H, A^T], [A, -1e-12 I]] solved densely, on a transcription's shapes.
    rng = np.random.default_rng(3)
    n, na, K = 5, 3, 6
    m = 3 * n + na
    t = SimpleNamespace(n=n, m=m, K=K, na=na, h=0.02, dynamics_scale=0.7,
                        com_rows=rng.normal(size=(K, n)) if centre_of_mass_term else None)
    knots = [SimpleNamespace(jacobian=rng.normal(size=(n, m))) for _ in range(K)]
    hessian, regularisation = rng.uniform(0.1, 2.0, size=K * m), 1e-3
    g, c = rng.normal(size=K * m), rng.normal(size=K * n + (K - 1) * 2 * n)
    H = np.diag(hessian + regularisation)
    A = np.zeros((len(c), K * m))
    A_this, A_next = _link_jacobians(t)
    for k in range(K):
        z = slice(k * m, (k + 1) * m)
        if centre_of_mass_term:
            u = np.zeros(m)
            u[2 * n:3 * n] = t.com_rows[k]
            H[z, z] += np.outer(u, u)
        A[k * n:(k + 1) * n, z] = knots[k].jacobian * t.dynamics_scale
        if k < K - 1:
            links = slice(K * n + 2 * n * k, K * n + 2 * n * (k + 1))
            A[links, z], A[links, k * m + m:k * m + 2 * m] = A_this, A_next
    whole = np.linalg.solve(np.block([[H, A.T], [A, -1e-12 * np.eye(len(c))]]), -np.concatenate([g, c]))
    dz, multipliers = _StepSystem(t, knots, hessian, regularisation).solve(g, c)
    np.testing.assert_allclose(dz, whole[:K * m], atol=1e-11)
    np.testing.assert_allclose(multipliers, whole[K * m:], atol=1e-11)
