"""The tracking optimal-control problem: a dynamically consistent motion, with
compliant foot contact and no residual forces, that follows measured kinematics.

Problem (described apart from its solver, as OpenSim Moco does), on K knots
t_k with spacing h; unknowns per knot z_k = [x_k, xd_k, xdd_k, u_k]:
    min  1/2 sum_k h ( w_q |s (x_k - x*_k)|^2 + w_v |xd_k - xd*_k|^2
                       + w_a |xdd_k - xdd*_k|^2 + w_u |u_k|^2
                       + w_c (j_k . (xdd_k - xdd*_k))^2 )
    s.t. dynamics_k:  G^T tau(x_k, xd_k, xdd_k, F_contact) - B u_k = 0   (every knot)
         links_k:     x_{k+1} - x_k = h/2 (xd_k + xd_{k+1}),
                      xd_{k+1} - xd_k = h/2 (xdd_k + xdd_{k+1})      (implicit trapezoid)
with s scaling translations so that 1 cm weighs as 1 deg, j_k the row that
maps coordinate accelerations to the centre of mass's vertical one at the
reference's pose x*_k (the velocity-product part cancels to first order), so
that the w_c term tracks the reference's m (g + a_z), which is the total
vertical ground force (the pelvis has no residuals), and B putting
torques on every coordinate but the pelvis' six, whose residual forces are
thereby held at zero (a hard constraint). Each constraint touches its own
knot's variables (links: two neighbours') only.

Solvers (`SolverOptions.solver`):
- "gauss-newton" (default): an SQP whose Hessian is the cost's, which is
  exact (the cost is a sum of squares of linear terms), with the
  constraints' curvature dropped; each step solves the KKT system by
  eliminating the unknowns (the cost's Hessian is block diagonal in the
  knots), the multipliers' block-tridiagonal system by block Cholesky; an l1 merit
  line search (residuals only, in double) and a proximal term that grows
  when the step is cut. Measured by benchmarks/dynamics_labvalidation.py on
  2 cores: one squat (2 s, 0.1 s padding) 11 iterations, 13 s; one rise
  (0.9 s) 10 iterations, 6 s; walking1 (1.2 s) 18 iterations, 24 s.
- "ipopt": the same transcription as a Drake MathematicalProgram
  (`mathematical_program`: per-knot constraints with AutoDiff gradients from
  the same Jacobians) solved by Drake's IpoptSolver, which only has a
  limited-memory Hessian. It solves a box resting on four spheres
  (tests/test_dynamics.py) to the Gauss-Newton answer; on the skeleton the
  measured probes took 0.25-0.4 s per iteration and did not converge after
  1000 iterations on a squat. Hence not the default.
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass, field

import numpy as np

from drakecap.constants import GRAVITY
from drakecap.errors import DrakecapError
from drakecap.models.plant import SkeletonPlant
from drakecap.models.skeleton import ContactModel
from drakecap.solvers.block_tridiagonal import BlockTridiagonalCholesky
from drakecap.solvers.contact import sphere_force
from drakecap.solvers.knot_dynamics import KnotDynamics

TRANSLATION_SCALE = np.deg2rad(1.0) / 0.01     # 1 cm of pelvis translation counts as 1 deg


@dataclass
class TrackingWeights:
    """Cost weights: coordinates per rad^2, speeds per (rad/s)^2,
    accelerations per (rad/s^2)^2, effort per (Nm)^2, the centre of mass's
    vertical acceleration per (m/s^2)^2; all per second."""

    coordinates: float = 1e4
    speeds: float = 10.0
    accelerations: float = 1e-2
    effort: float = 1e-2
    com_vertical_acceleration: float = 0.0
    # Multipliers of the three tracking weights by coordinate name; the mtp
    # joints, locked in IK, are left nearly free so the toes can bend.
    coordinate_factors: dict[str, float] = field(
        default_factory=lambda: {"mtp_angle_r": 1e-2, "mtp_angle_l": 1e-2})


@dataclass
class TrackingProblem:
    """What to solve: the plant, the reference on the knots, the contact."""

    sp: SkeletonPlant
    time: np.ndarray                 # (K,) s, evenly spaced
    x_ref: np.ndarray                # (K, N) coordinates (rad, m)
    xd_ref: np.ndarray               # (K, N)
    xdd_ref: np.ndarray              # (K, N)
    contact: ContactModel
    weights: TrackingWeights = field(default_factory=TrackingWeights)
    unactuated: tuple[str, ...] = ("pelvis_tilt", "pelvis_list", "pelvis_rotation",
                                   "pelvis_tx", "pelvis_ty", "pelvis_tz")


@dataclass
class SolverOptions:
    solver: str = "gauss-newton"
    max_iterations: int = 60         # in all, the continuation's stages included
    tolerance: float = 1e-4          # on the constraint violation, dynamics in body weights
    progress: object = None          # callable(iteration, violation) for a progress bar
    # Continuation, where solving at once fails within half the iterations:
    # from the reference again, with residual actuators on the pelvis at
    # these costs (per N^2 or (Nm)^2 per s, rising), each stage from the
    # last one's answer, then without. A video's reference can ask the
    # pelvis for a body weight of force (sliding, bobbing feet); solved at
    # once, the first steps can jump to far-off flights (seen: a body sunk
    # 35 cm into the floor, rising too fast for any force).
    residual_weights: tuple[float, ...] = (1e-4, 1e-2, 1.0)
    stage_iterations: int = 10       # most iterations per relaxed stage
    direct_first: bool = True        # False: straight to the continuation


@dataclass
class DynamicsSolution:
    """x, xd, xdd: (K, N); u: (K, Na) Nm on `actuated` coordinates; sphere
    forces f_W (K, S, 3) N at p_WC (K, S, 3) m; residual (K, N) N or Nm."""

    time: np.ndarray
    x: np.ndarray
    xd: np.ndarray
    xdd: np.ndarray
    u: np.ndarray
    actuated: np.ndarray
    f_W: np.ndarray
    p_WC: np.ndarray
    residual: np.ndarray
    converged: bool
    iterations: int
    wall_time_s: float
    history: list[dict] = field(default_factory=list)


class Transcription:
    """The problem on its knots: variable layout, cost, constraints.

    With `residual_weight` (per N^2 or (Nm)^2 per s) the unactuated
    coordinates get residual actuators at that cost: a relaxed problem that
    the solver's continuation passes through on its way to the real one."""

    def __init__(self, problem: TrackingProblem, residual_weight: float | None = None):
        self.problem = problem
        self.residual_weight = residual_weight
        sp = problem.sp
        self.n = n = len(sp.coordinate_names)
        self.actuated = np.array([i for i, name in enumerate(sp.coordinate_names)
                                  if residual_weight is not None or name not in problem.unactuated],
                                 dtype=int)
        self.na = len(self.actuated)
        self.m = 3 * n + self.na
        self.K = len(problem.time)
        steps = np.diff(problem.time)
        if self.K < 3 or np.ptp(steps) > 1e-6 * steps.mean():
            raise DrakecapError("the dynamics needs at least 3 evenly spaced knots")
        self.h = float(steps.mean())
        self.knot = KnotDynamics(sp, problem.contact, self.actuated)
        self.dynamics_scale = 1.0 / (sp.skeleton.mass * GRAVITY)
        w = problem.weights
        scale = np.array([TRANSLATION_SCALE if c.kind == "translational" else 1.0
                          for c in sp.skeleton.coordinates])
        factor = np.sqrt([w.coordinate_factors.get(name, 1.0) for name in sp.coordinate_names])
        effort = np.array([residual_weight if sp.coordinate_names[i] in problem.unactuated
                           else w.effort for i in self.actuated])
        self.w = np.concatenate([np.sqrt(w.coordinates) * scale * factor,
                                 np.sqrt(w.speeds) * factor, np.sqrt(w.accelerations) * factor,
                                 np.sqrt(effort)])
        self.z_ref = np.hstack([problem.x_ref, problem.xd_ref, problem.xdd_ref,
                                np.zeros((self.K, self.na))]).ravel()
        # (K, n) sqrt(h w_c) j_k on each knot's accelerations; None without the term.
        self.com_rows = (np.sqrt(self.h * w.com_vertical_acceleration) * _com_vertical_rows(sp, problem.x_ref)
                         if w.com_vertical_acceleration > 0 else None)

    def _com_terms(self, z) -> np.ndarray:
        """(K,) the centre-of-mass rows' residuals."""
        dxdd = (z - self.z_ref).reshape(self.K, self.m)[:, 2 * self.n:3 * self.n]
        return np.einsum("kn,kn->k", self.com_rows, dxdd)

    # --- layout ------------------------------------------------------------------

    def split(self, z: np.ndarray):
        Z = z.reshape(self.K, self.m)
        n = self.n
        return Z[:, :n], Z[:, n:2 * n], Z[:, 2 * n:3 * n], Z[:, 3 * n:]

    # --- cost --------------------------------------------------------------------

    def cost(self, z):
        r = np.sqrt(self.h) * np.tile(self.w, self.K) * (z - self.z_ref)
        if self.com_rows is not None:
            r = np.concatenate([r, self._com_terms(z)])
        return 0.5 * float(r @ r)

    def cost_gradient_hessian(self, z):
        """The gradient (K m,) and the Hessian's diagonal (K m,); the centre-of-mass rows add
        a rank-one block per knot on its accelerations (`_StepSystem` puts them in)."""
        H = self.h * np.tile(self.w, self.K) ** 2
        g = H * (z - self.z_ref)
        if self.com_rows is not None:
            G = g.reshape(self.K, self.m)
            G[:, 2 * self.n:3 * self.n] += self._com_terms(z)[:, None] * self.com_rows
        return g, H

    # --- constraints -------------------------------------------------------------

    def evaluate_knots(self, z, jacobian: bool = True):
        x, xd, xdd, u = self.split(z)
        return [self.knot.evaluate(x[k], xd[k], xdd[k], u[k], jacobian) for k in range(self.K)]

    def links(self, z):
        """(K-1, 2N): the trapezoidal links, divided by h (units of speed)."""
        x, xd, xdd, _ = self.split(z)
        position = (x[1:] - x[:-1]) / self.h - 0.5 * (xd[1:] + xd[:-1])
        speed = (xd[1:] - xd[:-1]) / self.h - 0.5 * (xdd[1:] + xdd[:-1])
        return np.hstack([position, speed])

    def violation(self, knots, z) -> np.ndarray:
        dynamics = np.concatenate([o.residual for o in knots]) * self.dynamics_scale
        return np.concatenate([dynamics, self.links(z).ravel()])


def solve(problem: TrackingProblem, options: SolverOptions | None = None) -> DynamicsSolution:
    """Solves the tracking problem from the reference as initial guess."""
    options = options or SolverOptions()
    backends = {"gauss-newton": _gauss_newton_sqp, "ipopt": _ipopt}
    if options.solver not in backends:
        raise DrakecapError(f"unknown dynamics solver {options.solver!r} (gauss-newton, ipopt)")
    start = time.perf_counter()
    history = []

    def run(weight, motion, budget):
        transcription = Transcription(problem, weight)
        z, converged, _, stage_history = backends[options.solver](
            transcription, initial_guess(transcription, motion),
            dataclasses.replace(options, max_iterations=budget))
        for entry in stage_history:
            entry["residual_weight"] = weight
        history.extend(stage_history)
        return transcription, z, converged

    def left():
        return options.max_iterations - len(history)

    stages = options.residual_weights
    converged = False
    if options.direct_first or not stages:
        budget = options.max_iterations // 2 if stages else options.max_iterations
        if budget > 0:
            transcription, z, converged = run(None, None, budget)
    if not converged and stages:
        motion = None
        for weight in stages:
            if left() < 2:                          # the last iteration is the real problem's
                break
            relaxed, z, _ = run(weight, motion, min(options.stage_iterations, left() - 1))
            motion = relaxed.split(z)[:3]
        transcription, z, converged = run(None, motion, max(left(), 1))
    iterations = len(history) if options.solver == "gauss-newton" else -1
    wall = time.perf_counter() - start
    knots = transcription.evaluate_knots(z)
    x, xd, xdd, u = transcription.split(z)
    return DynamicsSolution(
        time=problem.time, x=x.copy(), xd=xd.copy(), xdd=xdd.copy(), u=u.copy(),
        actuated=transcription.actuated,
        f_W=np.array([o.f_W for o in knots]), p_WC=np.array([o.p_WC for o in knots]),
        residual=np.array([o.residual for o in knots]), converged=converged,
        iterations=iterations, wall_time_s=wall, history=history)


def _com_vertical_rows(sp: SkeletonPlant, x: np.ndarray) -> np.ndarray:
    """(K, N) d(a_z)/d(xdd) of the centre of mass at each pose x (K, N): the vertical row of its
    velocity Jacobian in W through the coordinates' couplings."""
    from pydrake.multibody.tree import JacobianWrtVariable

    plant = sp.plant
    context = plant.CreateDefaultContext()
    W = plant.world_frame()
    rows = np.empty_like(x)
    for k, values in enumerate(x):
        plant.SetPositions(context, sp.q_from_coordinates(values))
        J = plant.CalcJacobianCenterOfMassTranslationalVelocity(context, JacobianWrtVariable.kV, W, W)
        rows[k] = J[2] @ sp.coupling_jacobian(values)
    return rows


def lift_toes(sp: SkeletonPlant, x: np.ndarray, allowed_depth: float = 0.005) -> np.ndarray:
    """Reference coordinates (K, N) with the mtp angles that keep the toe
    spheres at most `allowed_depth` (m) in the floor: IK holds mtp at 0, and
    a rigid foot pivoting on its toes would push them deep into the floor."""
    plant, skeleton = sp.plant, sp.skeleton
    context = plant.CreateDefaultContext()
    W = plant.world_frame()
    x = x.copy()
    for coordinate in skeleton.coordinates:
        if not coordinate.name.startswith("mtp_angle"):
            continue
        i = sp.coordinate_names.index(coordinate.name)
        toes = next(j.child for j in skeleton.joints
                    if any(m.coordinate == coordinate.name for m in j.motions))
        spheres = [s for s in skeleton.contact.spheres if s.body == toes]
        if not spheres:
            continue
        angles = np.linspace(*coordinate.range, 61)
        for k in range(len(x)):
            scores = []
            for angle in angles:
                x[k, i] = angle
                plant.SetPositions(context, sp.q_from_coordinates(x[k]))
                lowest = min(plant.CalcPointsPositions(context, sp.body_frame(s.body),
                                                       np.array(s.p_BS), W)[2, 0] - s.radius
                             for s in spheres)
                scores.append(max(0.0, -lowest - allowed_depth) ** 2 + 1e-6 * angle ** 2)
            x[k, i] = angles[int(np.argmin(scores))]
    return x


def settle_on_floor(sp: SkeletonPlant, contact: ContactModel, time_s: np.ndarray, x: np.ndarray,
                    xd: np.ndarray, vertical: str = "pelvis_ty",
                    search_m: float = 0.1) -> tuple[np.ndarray, float]:
    """Reference coordinates (K, N) raised or lowered as a whole so that the
    spheres' vertical force, summed over the window, is the one the centre of
    mass needs: m (g T + change of its vertical speed). The spheres carry the
    body at about a centimetre of depth, finer than a video's floor estimate
    (or markers' soft tissue) places the feet; a reference that floats asks
    the pelvis for forces it does not have. `vertical` names the coordinate
    that translates the whole body along z. Returns (x, offset in m)."""
    plant = sp.plant
    context = plant.CreateDefaultContext()
    W = plant.world_frame()
    vertical = sp.coordinate_names.index(vertical)
    spheres = [(sp.body_frame(s.body), np.array(s.p_BS, dtype=float), s.radius)
               for s in contact.spheres]
    trapezoid = np.diff(time_s)

    def integral(values):
        return float(0.5 * (trapezoid * (values[1:] + values[:-1])).sum())

    def com_vertical_speed(k):
        G = sp.coupling_jacobian(x[k])
        plant.SetPositionsAndVelocities(context, np.concatenate([sp.q_from_coordinates(x[k]),
                                                                 G @ xd[k]]))
        return plant.CalcCenterOfMassTranslationalVelocityInWorld(context)[2]

    needed = sp.skeleton.mass * (GRAVITY * (time_s[-1] - time_s[0])
                                 + com_vertical_speed(len(x) - 1) - com_vertical_speed(0))

    def impulse(offset):
        forces = np.zeros(len(x))
        for k in range(len(x)):
            shifted = x[k].copy()
            shifted[vertical] += offset
            G = sp.coupling_jacobian(shifted)
            plant.SetPositionsAndVelocities(context, np.concatenate(
                [sp.q_from_coordinates(shifted), G @ xd[k]]))
            for frame, p_BS, radius in spheres:
                p_WS = plant.CalcPointsPositions(context, frame, p_BS, W)[:, 0]
                v_WS = frame.CalcSpatialVelocityInWorld(context).Shift(
                    frame.CalcPoseInWorld(context).rotation().multiply(p_BS)).translational()
                forces[k] += sphere_force(p_WS, v_WS, radius, contact)[0][2]
        return integral(forces)

    low, high = -search_m, search_m                 # impulse falls as the body rises
    if impulse(high) > needed or impulse(low) < needed:
        raise DrakecapError("no height of the body lets the feet carry its weight: are both feet "
                            "far from the floor (or deep in it) throughout the window?")
    for _ in range(20):                             # bisection: 0.2 m / 2^20 = 0.2 um
        middle = 0.5 * (low + high)
        if impulse(middle) > needed:
            low = middle
        else:
            high = middle
    offset = 0.5 * (low + high)
    x = x.copy()
    x[:, vertical] += offset
    return x, offset


def initial_guess(t: Transcription, motion: tuple | None = None) -> np.ndarray:
    """A motion (x, xd, xdd), by default the reference, with torques from its
    inverse dynamics under the contact model: what is left on unactuated
    rows is what the solver must remove."""
    z = t.z_ref.copy()
    x, xd, xdd, u = t.split(z)
    if motion is not None:
        x[:], xd[:], xdd[:] = motion
    for k in range(t.K):
        u[k] = t.knot.evaluate(x[k], xd[k], xdd[k], np.zeros(t.na), jacobian=False).residual[t.actuated]
    return z


def _link_jacobians(t: Transcription) -> tuple[np.ndarray, np.ndarray]:
    """d links_k / d z_k and d links_k / d z_{k+1} (constant: the links are
    linear); rows: positions, then speeds."""
    n = t.n
    I, O, Ou = np.eye(n), np.zeros((n, n)), np.zeros((n, t.na))
    A_this = np.block([[-I / t.h, -0.5 * I, O, Ou], [O, -I / t.h, -0.5 * I, Ou]])
    A_next = np.block([[I / t.h, -0.5 * I, O, Ou], [O, I / t.h, -0.5 * I, Ou]])
    return A_this, A_next


class _StepSystem:
    """The step's KKT system [[H, A^T], [A, -e I]] [dz; y] = [-g; -c], with H the cost's
    Hessian and A the constraints' Jacobian, solved by eliminating dz. H is block diagonal in
    the knots (a diagonal, plus the centre-of-mass term's rank-one block on the accelerations),
    so S = A H^-1 A^T + e I is block tridiagonal in the knots' constraint rows (knot k's
    dynamics, then its links to knot k+1), factored once by block Cholesky and used for the
    step and its second-order correction. A sparse LU of the whole KKT matrix in its knot order
    (the same elimination, H's pivots first) took 3-4x as long. e = 1e-12 keeps S definite."""

    def __init__(self, t: Transcription, knots, hessian: np.ndarray, regularisation: float):
        n, m, K = t.n, t.m, t.K
        self.t = t
        self.d_inv = 1.0 / (hessian.reshape(K, m) + regularisation)                    # (K, m)
        self.d_inv_u = None
        if t.com_rows is not None:
            # H_k = D + u u^T: H_k^-1 = D^-1 - (D^-1 u)(D^-1 u)^T / (1 + u^T D^-1 u) (Sherman-Morrison).
            u = np.zeros((K, m))
            u[:, 2 * n:3 * n] = t.com_rows
            self.d_inv_u = u * self.d_inv
            self.u_scale = 1.0 / (1.0 + np.einsum("km,km->k", u, self.d_inv_u))
        A_this, A_next = _link_jacobians(t)
        # Knot k's rows: P_k on z_k, Q on z_{k+1}; the last knot has no links, and its link rows
        # are zero with S's diagonal 1 there (their multipliers are 0).
        self.P = np.zeros((K, 3 * n, m))
        for k, knot in enumerate(knots):
            self.P[k, :n] = knot.jacobian * t.dynamics_scale
        self.P[:-1, n:] = A_this
        self.Q = np.zeros((3 * n, m))
        self.Q[n:] = A_next
        HP = self._h_inv(self.P.transpose(0, 2, 1))                                   # (K, m, 3n)
        HQ = self._h_inv(np.broadcast_to(self.Q.T, (K, m, 3 * n)))
        D = self.P @ HP + 1e-12 * np.eye(3 * n)
        D[:-1] += self.Q @ HQ[1:]
        D[-1, n:, n:] = np.eye(2 * n)
        self.factor = BlockTridiagonalCholesky(D, (self.Q @ HP[1:]))

    def _h_inv(self, X: np.ndarray) -> np.ndarray:
        """H_k^-1 X_k for X (K, m, ...)."""
        shape = (len(X), -1) + (1,) * (X.ndim - 2)
        out = self.d_inv.reshape(shape) * X
        if self.d_inv_u is not None:
            along = np.einsum("km,km...->k...", self.d_inv_u, X) * self.u_scale.reshape((-1,) + (1,) * (X.ndim - 2))
            out -= self.d_inv_u.reshape(shape) * along[:, None]
        return out

    def solve(self, g: np.ndarray, c: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(dz (K m,), the multipliers (K n + (K-1) 2n,)) for the cost's gradient g and the
        violation c (`Transcription.violation`'s order)."""
        t = self.t
        n, m, K = t.n, t.m, t.K
        Hg = self._h_inv(g.reshape(K, m))
        rows = np.zeros((K, 3 * n))
        rows[:, :n] = c[:K * n].reshape(K, n)
        rows[:-1, n:] = c[K * n:].reshape(K - 1, 2 * n)
        rhs = rows - np.einsum("krm,km->kr", self.P, Hg)
        rhs[:-1] -= Hg[1:] @ self.Q.T
        y = self.factor.solve(rhs)                                                    # (K, 3n)
        force = g.reshape(K, m) + np.einsum("krm,kr->km", self.P, y)
        force[1:] += y[:-1] @ self.Q
        dz = -self._h_inv(force).ravel()
        return dz, np.concatenate([y[:, :n].ravel(), y[:-1, n:].ravel()])


def _gauss_newton_sqp(t: Transcription, z: np.ndarray, options: SolverOptions):
    knots = t.evaluate_knots(z)
    merit_weight = 1.0
    history = []
    # A proximal term (Levenberg-Marquardt style) stands in for the dropped
    # constraint curvature: raised when the line search cuts the step,
    # lowered when full steps are taken.
    proximal = 1e-6
    for iteration in range(1, options.max_iterations + 1):
        c = t.violation(knots, z)
        g, H = t.cost_gradient_hessian(z)
        system = _StepSystem(t, knots, H, proximal)
        dz, multipliers = system.solve(g, c)
        merit_weight = max(merit_weight, 1.1 * np.abs(multipliers).max())
        merit = t.cost(z) + merit_weight * np.abs(c).sum()
        slope = g @ dz - merit_weight * np.abs(c).sum()

        def merit_at(z_try):
            c_try = t.violation(t.evaluate_knots(z_try, jacobian=False), z_try)
            return t.cost(z_try) + merit_weight * np.abs(c_try).sum(), c_try

        step, corrected = 1.0, False
        z_try = z + dz
        merit_try, c_try = merit_at(z_try)
        if merit_try > merit + 1e-4 * slope:
            # Second-order correction: the full step's own constraint error,
            # projected out with the same factorisation. Without it the l1
            # merit rejects good full steps near the answer (the Maratos
            # effect: measured, full and 1/16 steps alternating for 40
            # iterations at 5e-4 violation on a video's gait cycle).
            z_soc = z_try + system.solve(np.zeros_like(g), c_try)[0]
            merit_soc, c_soc = merit_at(z_soc)
            if merit_soc <= merit + 1e-4 * slope:
                z_try, c_try, merit_try, corrected = z_soc, c_soc, merit_soc, True
        while merit_try > merit + 1e-4 * step * slope and step >= 1e-3:
            step *= 0.5
            z_try = z + step * dz
            merit_try, c_try = merit_at(z_try)
        z_previous, z = z, z_try
        knots = t.evaluate_knots(z)
        proximal = max(proximal / 10.0, 1e-8) if step == 1.0 else min(proximal * 10.0, 1e2)
        violation = float(np.abs(c_try).max())
        step_size = float(np.abs(z_try - z_previous).max())
        cost = t.cost(z)
        history.append({"iteration": iteration, "violation": violation, "step": step,
                        "corrected": corrected, "step_size": step_size, "cost": cost})
        if options.progress is not None:
            options.progress(iteration, violation)
        # Against the last three: near the answer full and cut steps can
        # alternate, the cost see-sawing by 1e-3 while feasible to 1e-6.
        recent = [h["cost"] for h in history[-4:-1]]
        cost_change = abs(min(recent) - cost) / max(cost, 1e-12) if recent else 1.0
        if violation < options.tolerance and (step_size < 1e-4 or cost_change < 1e-3):
            return z, True, iteration, history
    return z, False, options.max_iterations, history


def mathematical_program(t: Transcription):
    """The transcription as a Drake MathematicalProgram: per-knot quadratic
    costs, per-knot dynamics constraints (AutoDiff gradients from the knot's
    Jacobian) and linear trapezoidal links. -> (prog, Z) with Z (K, m) the
    decision variables in `Transcription.split` layout."""
    from pydrake.autodiffutils import ExtractGradient, ExtractValue, InitializeAutoDiff
    from pydrake.solvers import MathematicalProgram

    prog = MathematicalProgram()
    n, m, K = t.n, t.m, t.K
    # One block per knot, so the program's decision vector is knot-major like z.
    Z = np.array([prog.NewContinuousVariables(m, f"z{k}") for k in range(K)])
    links = np.hstack(_link_jacobians(t))

    def dynamics(z):
        value = ExtractValue(z).ravel() if z.dtype == object else z
        output = t.knot.evaluate(value[:n], value[n:2 * n], value[2 * n:3 * n], value[3 * n:])
        if z.dtype != object:
            return output.residual * t.dynamics_scale
        return InitializeAutoDiff(output.residual * t.dynamics_scale,
                                  output.jacobian * t.dynamics_scale @ ExtractGradient(z)).ravel()

    for k in range(K):
        Q = np.diag(0.5 * t.h * t.w ** 2)
        if t.com_rows is not None:
            Q[2 * n:3 * n, 2 * n:3 * n] += 0.5 * np.outer(t.com_rows[k], t.com_rows[k])
        prog.AddQuadraticErrorCost(Q, t.z_ref[k * m:(k + 1) * m], Z[k])
        binding = prog.AddConstraint(dynamics, np.zeros(n), np.zeros(n), Z[k])
        binding.evaluator().set_description(f"dynamics[k={k}]")
        if k < K - 1:
            link = prog.AddLinearEqualityConstraint(links, np.zeros(2 * n),
                                                    np.concatenate([Z[k], Z[k + 1]]))
            link.evaluator().set_description(f"links[k={k}]")
    return prog, Z


def _ipopt(t: Transcription, z: np.ndarray, options: SolverOptions):
    from pydrake.solvers import IpoptSolver, SolverOptions as DrakeOptions

    prog, Z = mathematical_program(t)
    solver_options = DrakeOptions()
    solver_options.SetOption(IpoptSolver().solver_id(), "max_iter", options.max_iterations)
    solver_options.SetOption(IpoptSolver().solver_id(), "tol", options.tolerance)
    result = IpoptSolver().Solve(prog, z, solver_options)
    z = result.GetSolution(Z).ravel()
    # Drake does not report IPOPT's iteration count; -1 says so.
    return z, bool(result.is_success()), -1, [
        {"solver": "ipopt", "status": str(result.get_solution_result())}]
