"""The muscle redundancy problem: activations that reproduce given joint moments.

Problem (described apart from its solver), on K knots t_k with weights h_k (trapezoid);
unknowns per knot: activations a_k (M,) and reserve controls e_k (C,) of the C
muscle-actuated coordinates:

    min  sum_k h_k ( w_a |a_k|^2 + w_r |e_k|^2 )                     goals "activations", "reserves"
    s.t. moments_k:    R_k^T (a_k * F_active,k + F_passive,k) + e_k r_opt = tau_k    (every knot)
         activation_k: -a_{k+1} s / tau_d <= (a_{k+1} - a_k) / (t_{k+1} - t_k)
                                            <= (1 - a_{k+1}) / (tau_a s),  s = 0.5 + 1.5 a_{k+1}
         bounds:       a_min <= a_k <= 1

with R_k (M, C) the moment arms, F_active/F_passive the rigid-tendon forces
(models/muscle_model.py), tau_k the joint moments, and the bounds the fastest fall and rise of
De Groote et al. (2016)'s activation dynamics (backward Euler). Each constraint touches its
own knot's variables (activation: two neighbours').

Solver: the moments are linear in the unknowns and the cost is quadratic, so without the
activation dynamics this is one convex QP (static optimisation, every knot apart), which
Clarabel (interior point, shipped with Drake) solves in a fraction of a second. The rate
bounds are linear in a but for their time-constant factor s(a), which is held at the last
solution's; and most of them are never active, while all of them in one QP make each of its
iterations 15x dearer (the KKT system's fill). So they are added as the solutions break
them: static optimisation first, then the broken bounds (with s from that solution) and a
new QP, until no bound is broken and the activations stop moving (1e-3), where the bounds
are De Groote's exactly. Holding s keeps every QP feasible (a constant activation always
is), which linearising the bounds' curvature would not: about a static-optimisation
solution that jumps between knots their tangents cross.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sparse
from pydrake.solvers import ClarabelSolver, MathematicalProgram
from scipy.ndimage import binary_dilation

from drakecap.errors import DrakecapError
from drakecap.models.muscle_model import activation_time_factor

_NEIGHBOURS = 3         # knots on each side of a broken rate bound brought into the QP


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
    QPs solved; converged: the last met the tolerance; wall_time_s."""

    activations: np.ndarray
    forces: np.ndarray
    reserves: np.ndarray
    qps: int
    converged: bool
    wall_time_s: float


def solve_redundancy(problem: RedundancyProblem, max_qps: int = 20, tolerance: float = 1e-3) -> RedundancySolution:
    """Solves `problem`; `tolerance` (in activation) ends the iterations: the activations
    moved less and no rate bound is broken by more (over one knot interval)."""
    begin = time.perf_counter()
    K, M, _ = problem.moment_arms.shape
    rows = np.zeros((2, max(K - 1, 0), M), bool)         # rate bounds in the QP: rise, fall
    s = activation_time_factor(np.full((K, M), problem.min_activation))
    solver = ClarabelSolver()
    activations = None
    converged = not problem.dynamics
    for qps in range(1, (max_qps if problem.dynamics else 1) + 1):
        prog, a, e = _program(problem, rows, s)
        result = solver.Solve(prog)
        if not result.is_success():
            raise DrakecapError(f"the muscle problem has no solution ({result.get_solution_result()}): "
                                "are the moments finite and the muscles' lengths valid?")
        previous, activations = activations, result.GetSolution(a).reshape(K, M)
        if not problem.dynamics:
            break
        s = activation_time_factor(activations)
        broken = _broken_rates(problem, activations, s, tolerance)
        # A bound added alone moves the jump to the next knot; so a broken bound brings in
        # both of that muscle's bounds over the knots around it.
        rows |= binary_dilation(broken.any(axis=0), structure=np.ones((2 * _NEIGHBOURS + 1, 1), bool))[None]
        moved = np.inf if previous is None else np.abs(activations - previous).max()
        if not broken.any() and moved < tolerance:
            converged = True
            break
    activations = np.clip(activations, problem.min_activation, 1.0)
    reserves = result.GetSolution(e).reshape(K, -1) * problem.reserve_optimal
    forces = activations * problem.active + problem.passive
    return RedundancySolution(activations, forces, reserves, qps, converged, time.perf_counter() - begin)


def _program(problem: RedundancyProblem, rows: np.ndarray, s: np.ndarray):
    """The QP with the rate bounds `rows` (2, K-1, M) marks, their factor s (K, M) held."""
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
    rise, fall = _rates(problem, s)
    for k in np.flatnonzero(rows.any(axis=(0, 2))):
        dt = problem.time[k + 1] - problem.time[k]
        # (a_{k+1} - a_k)/dt <= (1 - a_{k+1}) rise  and  (a_{k+1} - a_k)/dt >= -a_{k+1} fall,
        # on [a_k[m], a_{k+1}[m]] for the muscles m marked.
        for side, slope, low, high in ((0, rise[k], None, rise[k]), (1, fall[k], 0.0, None)):
            m = np.flatnonzero(rows[side, k])
            if not len(m):
                continue
            n = len(m)
            A = sparse.hstack([sparse.diags(np.full(n, -1.0 / dt)), sparse.diags(1.0 / dt + slope[m])]).tocsc()
            lb = np.full(n, -np.inf) if low is None else np.full(n, low)
            ub = np.full(n, np.inf) if high is None else high[m]
            prog.AddLinearConstraint(A, lb, ub, np.r_[a[k, m], a[k + 1, m]])
    return prog, a, e


def _rates(problem: RedundancyProblem, s: np.ndarray):
    """The fastest rise's factor 1/(tau_a s) and the fastest fall's s/tau_d, (K-1, M), at
    each interval's end knot."""
    return 1.0 / (problem.activation_s * s[1:]), s[1:] / problem.deactivation_s


def _broken_rates(problem: RedundancyProblem, a: np.ndarray, s: np.ndarray, tolerance: float) -> np.ndarray:
    """(2, K-1, M): where the rise or the fall of `a` breaks its bound by more than
    `tolerance` over the interval."""
    dt = np.diff(problem.time)[:, None]
    rise, fall = _rates(problem, s)
    change = np.diff(a, axis=0)
    return np.stack([change - dt * (1.0 - a[1:]) * rise > tolerance,
                     change + dt * a[1:] * fall < -tolerance])


def _trapezoid_weights(t: np.ndarray) -> np.ndarray:
    if len(t) < 2:
        return np.ones(len(t))
    dt = np.diff(t)
    return np.r_[dt[0] / 2, (dt[:-1] + dt[1:]) / 2, dt[-1] / 2]
