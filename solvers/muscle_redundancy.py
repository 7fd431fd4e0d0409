"""The muscle redundancy problem: activations that reproduce given joint moments.

Problem (described apart from its solver), on K knots t_k with weights w_k (trapezoid);
unknowns per knot: activations a_k (M,) and reserve controls e_k (C,) of the C
muscle-actuated coordinates:

    min  sum_k w_k ( c_a |a_k|^2 + c_r |e_k|^2 )                     goals "activations", "reserves"
    s.t. moments_k:    R_k^T (a_k * F_active,k + F_passive,k) + e_k r_opt = tau_k    (every knot)
         activation_k: f(a_{k+1}) <= (a_{k+1} - a_k) / (t_{k+1} - t_k) <= g(a_{k+1})
                       g(a) = (1 - a) / (tau_a s(a)),  f(a) = -a s(a) / tau_d,  s(a) = 0.5 + 1.5 a
         bounds:       a_min <= a_k <= 1

with R_k (M, C) the moment arms, F_active/F_passive the rigid-tendon forces
(models/muscle_model.py), tau_k the joint moments, and the bounds the fastest fall and rise of
De Groote et al. (2016)'s activation dynamics (backward Euler). Each constraint touches its
own knot's variables (activation: two neighbours').

Solver: the moments are linear in the unknowns and the cost is quadratic, so without the
activation dynamics this is one convex QP (static optimisation, every knot apart), which
Clarabel (interior point, shipped with Drake) solves in a fraction of a second. The rate
bounds are curves in a_{k+1} (the rise convex, the fall concave); each QP takes them as lines:
first with the factor s held at the last solution's (a constant activation always meets
those, so the QP is feasible), then, once few bounds are still broken, as their tangents at
the last solution (inside the curves, and Newton's convergence). Far from the answer two
tangents can cross (about a static-optimisation answer that jumps between knots); a QP that
is infeasible so is solved again with the held factor. And most bounds are never active,
while all of them in one QP make each of its iterations 15x dearer (the KKT system's fill):
they are added as the solutions break them, static optimisation first, a broken bound
bringing in that muscle's bounds over three knots either side. The iterations end where no
bound is broken and the cost moves by less than 1e-4 of itself.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sparse
from pydrake.solvers import ClarabelSolver, MathematicalProgram
from scipy.ndimage import binary_dilation

from drakecap.errors import DrakecapError
from drakecap.models.muscle_model import activation_rate_bounds

_NEIGHBOURS = 3         # knots on each side of a broken rate bound brought into the QP
_COST_TOLERANCE = 1e-4  # relative change of the cost between the last two QPs, at convergence
_SETTLED = 0.02         # broken bounds (a share of them all) below which the tangents take over


@dataclass
class RedundancyGoals:
    """Cost weights (per s): squared activations, squared reserve controls."""

    activations: float = 1.0
    reserves: float = 1.0


@dataclass
class RedundancyProblem:
    """What to solve. time (K,) s; moment_arms (K, M, C) m; active, passive (K, M) N along
    the tendon (active at full activation); moments (K, C) Nm; reserve_optimal (Nm per unit
    control); activation_s, deactivation_s: De Groote's time constants (s); dynamics: False
    solves every knot apart (static optimisation)."""

    time: np.ndarray
    moment_arms: np.ndarray
    active: np.ndarray
    passive: np.ndarray
    moments: np.ndarray
    goals: RedundancyGoals
    min_activation: float = 0.01
    reserve_optimal: float = 1.0
    activation_s: float = 0.015
    deactivation_s: float = 0.060
    dynamics: bool = True


@dataclass
class RedundancySolution:
    """activations (K, M); forces (K, M) N along the tendon; reserves (K, C) Nm; qps: the
    QPs solved; converged: the last met the tolerance; wall_time_s; rate_rows (2, K-1, M):
    the rate bounds the last QP held (rise, fall), for a warm start."""

    activations: np.ndarray
    forces: np.ndarray
    reserves: np.ndarray
    qps: int
    converged: bool
    wall_time_s: float
    rate_rows: np.ndarray


def solve_redundancy(problem: RedundancyProblem, max_qps: int = 20, tolerance: float = 1e-3,
                     progress=None, warm: RedundancySolution | None = None) -> RedundancySolution:
    """Solves `problem`. The iterations end where no rate bound is broken by more than
    `tolerance` (in activation, over one knot interval) and the cost changed by less than
    1e-4 of itself. `progress(1)` is called after each QP. `warm`: the solution of a nearby
    problem (the same knots and muscles), whose bounds and activations start this one."""
    begin = time.perf_counter()
    K, M, _ = problem.moment_arms.shape
    rows = np.zeros((2, max(K - 1, 0), M), bool)         # rate bounds in the QP: rise, fall
    solver = ClarabelSolver()
    activations, cost, tangents = np.full((K, M), problem.min_activation), np.inf, False
    if warm is not None:
        rows, activations, tangents = warm.rate_rows.copy(), warm.activations, warm.converged
    converged = not problem.dynamics
    for qps in range(1, (max_qps if problem.dynamics else 1) + 1):
        bounds = _linear_bounds(problem, activations, tangents)
        prog, a, e = _program(problem, rows, bounds)
        result = solver.Solve(prog)
        if not result.is_success() and tangents:
            # Tangents far from the answer may cross; the held factor cannot.
            tangents = False
            prog, a, e = _program(problem, rows, _linear_bounds(problem, activations, False))
            result = solver.Solve(prog)
        if not result.is_success():
            raise DrakecapError(f"the muscle problem has no solution ({result.get_solution_result()}): "
                                "are the moments finite and the muscles' lengths valid?")
        activations = result.GetSolution(a).reshape(K, M)
        previous_cost, cost = cost, result.get_optimal_cost()
        if progress is not None:
            progress(1)
        if not problem.dynamics:
            break
        broken = _broken_rates(problem, activations, tolerance)
        # A bound added alone moves the jump to the next knot; so a broken bound brings in
        # both of that muscle's bounds over the knots around it.
        rows |= binary_dilation(broken.any(axis=0), structure=np.ones((2 * _NEIGHBOURS + 1, 1), bool))[None]
        if not broken.any() and abs(cost - previous_cost) <= _COST_TOLERANCE * abs(cost):
            converged = True
            break
        # Once the bounds that matter are in, their tangents converge in a few QPs where the held
        # factor creeps.
        tangents = broken.sum() <= _SETTLED * rows.size
    activations = np.clip(activations, problem.min_activation, 1.0)
    reserves = result.GetSolution(e).reshape(K, -1) * problem.reserve_optimal
    forces = activations * problem.active + problem.passive
    return RedundancySolution(activations, forces, reserves, qps, converged, time.perf_counter() - begin, rows)


def _linear_bounds(problem: RedundancyProblem, a0: np.ndarray, tangents: bool):
    """The rate bounds as lines in a_{k+1}, rate <= r0 + r1 a and rate >= f0 + f1 a, each
    (K-1, M): the curves' tangents at a0, or (held factor) s(a0) in place of s(a)."""
    a0 = a0[1:]
    rise, rise_slope, fall, fall_slope = activation_rate_bounds(a0, problem.activation_s, problem.deactivation_s)
    if tangents:
        return rise - rise_slope * a0, rise_slope, fall - fall_slope * a0, fall_slope
    s = 0.5 + 1.5 * a0
    return 1.0 / (problem.activation_s * s), -1.0 / (problem.activation_s * s), 0.0 * a0, -s / problem.deactivation_s


def _program(problem: RedundancyProblem, rows: np.ndarray, bounds):
    """The QP with the rate bounds `rows` (2, K-1, M) marks, as the lines `bounds`."""
    K, M, C = problem.moment_arms.shape
    prog = MathematicalProgram()
    a = prog.NewContinuousVariables(K, M, "a")
    e = prog.NewContinuousVariables(K, C, "e")
    h = _trapezoid_weights(problem.time)
    for k in range(K):
        prog.AddQuadraticCost(np.diag(np.r_[np.full(M, 2 * h[k] * problem.goals.activations),
                                            np.full(C, 2 * h[k] * problem.goals.reserves)]),
                              np.zeros(M + C), np.r_[a[k], e[k]], is_convex=True)
        R = problem.moment_arms[k]
        A = np.hstack([R.T * problem.active[k], problem.reserve_optimal * np.eye(C)])
        prog.AddLinearEqualityConstraint(A, problem.moments[k] - R.T @ problem.passive[k], np.r_[a[k], e[k]])
    prog.AddBoundingBoxConstraint(problem.min_activation, 1.0, a)
    r0, r1, f0, f1 = bounds
    for k in np.flatnonzero(rows.any(axis=(0, 2))):
        dt = problem.time[k + 1] - problem.time[k]
        # (a_{k+1} - a_k)/dt <= r0 + r1 a_{k+1}  and  >= f0 + f1 a_{k+1}, on [a_k[m], a_{k+1}[m]]
        # for the muscles m marked.
        for side, offset, slope in ((0, r0[k], r1[k]), (1, f0[k], f1[k])):
            m = np.flatnonzero(rows[side, k])
            if not len(m):
                continue
            A = sparse.hstack([sparse.diags(np.full(len(m), -1.0 / dt)), sparse.diags(1.0 / dt - slope[m])]).tocsc()
            infinite = np.full(len(m), np.inf)
            prog.AddLinearConstraint(A, -infinite if side == 0 else offset[m], offset[m] if side == 0 else infinite,
                                     np.r_[a[k, m], a[k + 1, m]])
    return prog, a, e


def _broken_rates(problem: RedundancyProblem, a: np.ndarray, tolerance: float) -> np.ndarray:
    """(2, K-1, M): where the rise or the fall of `a` breaks De Groote's bound by more than
    `tolerance` over the interval."""
    dt = np.diff(problem.time)[:, None]
    rise, _, fall, _ = activation_rate_bounds(a[1:], problem.activation_s, problem.deactivation_s)
    change = np.diff(a, axis=0)
    return np.stack([change - dt * rise > tolerance, change - dt * fall < -tolerance])


def _trapezoid_weights(t: np.ndarray) -> np.ndarray:
    if len(t) < 2:
        return np.ones(len(t))
    dt = np.diff(t)
    return np.r_[dt[0] / 2, (dt[:-1] + dt[1:]) / 2, dt[-1] / 2]
