"""The sequence least-squares solver (solvers/least_squares.py) on small problems made here."""

import numpy as np
import pytest
import torch

from drakecap.solvers.block_tridiagonal import BlockTridiagonalCholesky
from drakecap.solvers.least_squares import LeastSquares, Linearized, solve

T = 12


def _arm_problem() -> LeastSquares:
    """A two-link planar arm per frame (two angles) reaching for noisy targets from a
    common base (a global, with a pull of its own), its elbow's speed smoothed between
    frames: per-frame, neighbouring-frame, mixed and global-only blocks, all nonlinear."""
    generator = torch.Generator().manual_seed(0)
    t = torch.linspace(0, 1, T, dtype=torch.float64)
    true = torch.stack([0.5 + t, 1.0 - 0.5 * t], 1)
    lengths = (0.4, 0.3)

    def reach(angles, base):
        a, b = angles[:, 0], angles[:, 0] + angles[:, 1]
        elbow = torch.stack([lengths[0] * torch.cos(a), lengths[0] * torch.sin(a)], 1) + base
        hand = elbow + torch.stack([lengths[1] * torch.cos(b), lengths[1] * torch.sin(b)], 1)
        return elbow, hand

    base = torch.tensor([0.1, -0.2], dtype=torch.float64)
    target = reach(true, base)[1] + 0.01 * torch.randn(T, 2, generator=generator, dtype=torch.float64)

    def residuals(X, g):
        elbow, hand = reach(X, g)
        return {"reach": (hand - target, 1), "smooth": (elbow[1:] - elbow[:-1], 2),
                "base": (g - torch.tensor([0.0, 0.0], dtype=g.dtype), 0)}

    start = torch.zeros(T, 2, dtype=torch.float64)
    return LeastSquares(residuals, {"reach": 1.0, "smooth": 0.3, "base": 0.01}, start,
                        torch.zeros(2, dtype=torch.float64))


def test_gauss_newton_reaches_the_lbfgs_optimum():
    problem = _arm_problem()
    gauss_newton = solve(problem, "gauss-newton", max_iterations=100, tolerance=1e-14)
    lbfgs = solve(problem, "lbfgs", max_iterations=5000, tolerance=1e-16)
    assert gauss_newton.converged
    assert gauss_newton.iterations < 40
    assert gauss_newton.cost == pytest.approx(lbfgs.cost, rel=1e-6)
    torch.testing.assert_close(gauss_newton.frames, lbfgs.frames, atol=1e-4, rtol=0)
    torch.testing.assert_close(gauss_newton.globals, lbfgs.globals, atol=1e-4, rtol=0)


def test_given_derivatives_are_used_as_given():
    """With `linearize`, the solver takes the problem's own derivatives: the forward-mode
    ones, given back, solve as the solver's own do; zero ones leave it where it started."""
    from drakecap.solvers.least_squares import _ForwardMode

    problem = _arm_problem()
    plain = solve(problem, "gauss-newton", max_iterations=100, tolerance=1e-12)
    forward = _ForwardMode(problem, problem.frames, problem.globals)

    def zero(X, g):
        blocks = forward(X, g)
        return {k: Linearized(b.r, b.span, None if b.J_X is None else 0 * b.J_X, b.columns, 0 * b.J_g)
                for k, b in blocks.items()}

    given = solve(LeastSquares(problem.residuals, problem.weights, problem.frames, problem.globals, forward),
                  "gauss-newton", max_iterations=100, tolerance=1e-12)
    stuck = solve(LeastSquares(problem.residuals, problem.weights, problem.frames, problem.globals, zero),
                  "gauss-newton", max_iterations=100, tolerance=1e-12)
    assert given.iterations == plain.iterations
    assert given.cost == pytest.approx(plain.cost, rel=1e-9)
    assert stuck.cost == pytest.approx(stuck.history[0], rel=1e-12)
    assert stuck.cost > 10 * plain.cost


def test_a_residual_that_no_unknown_moves_is_held():
    """An unknown that no residual moves (a hinge's unused axis) keeps its value."""
    def residuals(X, g):
        return {"fit": (X[:, :1] - 2.0, 1)}

    start = torch.zeros(4, 2, dtype=torch.float64)
    start[:, 1] = 0.7
    solution = solve(LeastSquares(residuals, {"fit": 1.0}, start, torch.zeros(0, dtype=torch.float64)))
    torch.testing.assert_close(solution.frames[:, 0], torch.full((4,), 2.0, dtype=torch.float64))
    torch.testing.assert_close(solution.frames[:, 1], torch.full((4,), 0.7, dtype=torch.float64))


def test_a_term_over_three_frames_is_solved_exactly():
    """A linear problem with a global: points pulled to noisy samples, their second
    differences to a constant (a parabola's) and an offset to a value: Gauss-Newton's steps,
    through the banded solve, reach the least-squares answer, which torch's lstsq gives from
    the whole matrix, in a few iterations (the damping's shrinking share aside)."""
    generator = torch.Generator().manual_seed(1)
    samples = torch.randn(T, 1, generator=generator, dtype=torch.float64)
    curvature = torch.tensor(-0.3, dtype=torch.float64)

    def residuals(X, g):
        return {"samples": (X - samples - g, 1), "curve": (X[2:] - 2 * X[1:-1] + X[:-2] - curvature, 3),
                "offset": (g - 0.2, 0)}

    problem = LeastSquares(residuals, {"samples": 1.0, "curve": 4.0, "offset": 1.0},
                           torch.zeros(T, 1, dtype=torch.float64), torch.zeros(1, dtype=torch.float64))
    solution = solve(problem, "gauss-newton", max_iterations=6, tolerance=1e-14)
    # The same residuals as one linear system in (X, g).
    rows, values = [], []
    for t in range(T):
        row = torch.zeros(T + 1, dtype=torch.float64)
        row[t], row[T] = 1.0, -1.0
        rows.append(row)
        values.append(samples[t, 0])
    for t in range(T - 2):
        row = torch.zeros(T + 1, dtype=torch.float64)
        row[t], row[t + 1], row[t + 2] = 2.0, -4.0, 2.0
        rows.append(row)
        values.append(2.0 * curvature)
    row = torch.zeros(T + 1, dtype=torch.float64)
    row[T] = 1.0
    rows.append(row)
    values.append(torch.tensor(0.2, dtype=torch.float64))
    answer = torch.linalg.lstsq(torch.stack(rows), torch.stack(values)[:, None]).solution[:, 0]
    torch.testing.assert_close(solution.frames[:, 0], answer[:T], atol=1e-7, rtol=0)
    torch.testing.assert_close(solution.globals, answer[T:], atol=1e-7, rtol=0)


def test_the_block_tridiagonal_factor_solves_the_whole_matrix():
    rng = np.random.default_rng(5)
    T, n = 7, 4
    D = np.stack([a @ a.T + n * np.eye(n) for a in rng.normal(size=(T, n, n))])
    U = rng.normal(size=(T - 1, n, n))
    whole = np.zeros((T * n, T * n))
    for t in range(T):
        whole[t * n:(t + 1) * n, t * n:(t + 1) * n] = D[t]
        if t < T - 1:
            whole[t * n:(t + 1) * n, (t + 1) * n:(t + 2) * n] = U[t]
            whole[(t + 1) * n:(t + 2) * n, t * n:(t + 1) * n] = U[t].T
    factor = BlockTridiagonalCholesky(D, U)
    for B in (rng.normal(size=(T, n)), rng.normal(size=(T, n, 3))):
        x = factor.solve(B)
        assert x.shape == B.shape
        np.testing.assert_allclose(x.reshape(T * n, -1), np.linalg.solve(whole, B.reshape(T * n, -1)), atol=1e-12)
    D[3] = -np.eye(n)
    with pytest.raises(np.linalg.LinAlgError, match="block 3"):
        BlockTridiagonalCholesky(D, U)
