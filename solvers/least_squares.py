"""Nonlinear least squares over a sequence of frames, with a second-order solve.

Problem (described apart from its solvers): unknowns x = (X, g), X (T, n) one row
per frame, g (G,) globals (a camera, a body's shape, a floor's height);
    min_x  sum_b  w_b |r_b(X, g)|^2
over named residual blocks r_b. A block's rows are indexed by an anchor frame t and
depend on frames t .. t + span - 1 only (span 1: its own frame, 2: it and the next,
0: no frame), and on any of the globals. So J^T J is block-tridiagonal in the frames,
bordered by the globals.

Solvers:
- "gauss-newton" (default): Levenberg-Marquardt. Each step factorises the frames'
  block-tridiagonal part of J^T J by block Cholesky and eliminates the globals through
  their Schur complement. The blocks' derivatives are the problem's own
  (`LeastSquares.linearize`: the refinement's come from the skeleton's analytic
  Jacobian) or else come from Torch's forward mode in a few batched passes: frames
  coloured by (t mod 2, unknown), so that one pass gives one column of every frame's
  block, and globals that move no row in common (found by probing each once) sharing
  one. The forward mode is exact but costs about ten evaluations per direction (0.6 s
  a step for 230 frames, against 0.1 s with the analytic Jacobian).
- "lbfgs": Torch's L-BFGS with a strong Wolfe line search on the same sum.
On the refinement's pose stage of the Sports2D demo (230 frames), 20 Gauss-Newton
iterations leave the objective at 11.6, 200 L-BFGS iterations at 37.1.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Callable

import numpy as np
import torch
from torch.func import jvp, vmap

from drakecap.solvers.block_tridiagonal import BlockTridiagonalCholesky

# residuals(X (T, n), g (G,)) -> {name: (r, span)}; r (T - span + 1, ...) for span >= 1, any shape for 0.
Residuals = Callable[[torch.Tensor, torch.Tensor], dict]
TANGENTS_PER_PASS = 128        # forward-mode directions evaluated together (memory ~ this x one evaluation)


@dataclass
class Linearized:
    """One block at a point: residuals r (A, m) (A anchor frames; 1 for span 0), their
    derivatives by the frames J_X (A, m, span, n) (frame t + d of anchor t in column d;
    None for span 0), and by the globals listed in `columns` (c,): J_g (A, m, c)."""

    r: torch.Tensor
    span: int
    J_X: torch.Tensor | None
    columns: torch.Tensor
    J_g: torch.Tensor


@dataclass
class LeastSquares:
    """The problem: residual blocks, their weights (a block weighted 0 is left out),
    the starting point (float64 tensors) and, optionally, `linearize(X, g)` -> {name:
    Linearized}, the blocks with their derivatives (else Torch's forward mode finds them)."""

    residuals: Residuals
    weights: dict
    frames: torch.Tensor
    globals: torch.Tensor
    linearize: Callable | None = None


@dataclass
class Solution:
    frames: torch.Tensor
    globals: torch.Tensor
    cost: float                         # sum of the weighted blocks at the answer
    iterations: int
    evaluations: int
    converged: bool
    wall_time_s: float
    history: list = field(default_factory=list)     # cost after each iteration


def weighted_cost(problem: LeastSquares, X: torch.Tensor, g: torch.Tensor) -> torch.Tensor:
    blocks = problem.residuals(X, g)
    return sum(problem.weights[k] * (r ** 2).sum() for k, (r, _) in blocks.items() if problem.weights[k])


def solve(problem: LeastSquares, solver: str = "gauss-newton", max_iterations: int = 100,
          tolerance: float = 1e-10, progress: Callable[[float], None] | None = None) -> Solution:
    """Minimises the problem from its starting point. `tolerance`: stop when an
    iteration lowers the cost by less than this fraction of it. `progress` is called
    with the cost after each iteration (each evaluation, for L-BFGS)."""
    if solver == "gauss-newton":
        return _levenberg_marquardt(problem, max_iterations, tolerance, progress)
    if solver == "lbfgs":
        return _lbfgs(problem, max_iterations, tolerance, progress)
    raise ValueError(f"unknown least-squares solver {solver!r}")


# -- Gauss-Newton (Levenberg-Marquardt) -------------------------------------------------------

class _ForwardMode:
    """The blocks' derivatives from Torch's forward mode, in as few directions as the
    structure allows: frame colours (t mod the longest span, unknown), and global colours, each a set
    of globals that move no row in common (found by probing each global once)."""

    def __init__(self, problem: LeastSquares, X, g):
        with torch.no_grad():
            blocks = problem.residuals(X, g)
        self.problem = problem
        self.names = [k for k in blocks if problem.weights[k]]
        self.spans = {k: blocks[k][1] for k in self.names}
        # Frames a block's span apart share no row: as many colours as the longest span.
        self.period = max(max(self.spans.values(), default=1), 1)
        T, n = X.shape
        self.T, self.n, self.G = T, n, g.numel()
        frame_tangents = torch.zeros(self.period, n, T, n, dtype=X.dtype)
        for residue in range(self.period):
            for k in range(n):
                frame_tangents[residue, k, residue::self.period, k] = 1.0
        self.frame_tangents = frame_tangents.reshape(self.period * n, T, n)
        self._colour_globals(X, g)

    def _colour_globals(self, X, g):
        eye = torch.eye(self.G, dtype=X.dtype)
        moved = self._directional(X, g, torch.zeros(self.G, *X.shape, dtype=X.dtype), eye)
        rows = {k: torch.stack([m[k] != 0 for m in moved]) if self.G else None for k in self.names}
        colours, taken = [], []                   # members of each colour; rows they move
        for j in range(self.G):
            mine = {k: rows[k][j] for k in self.names}
            for c, used in enumerate(taken):
                if not any((used[k] & mine[k]).any() for k in self.names):
                    colours[c].append(j)
                    for k in self.names:
                        used[k] |= mine[k]
                    break
            else:
                colours.append([j])
                taken.append({k: mine[k].clone() for k in self.names})
        self.global_tangents = torch.zeros(len(colours), self.G, dtype=X.dtype)
        # column[k][c]: for block k's rows, the global of colour c that moves it (-1: none).
        self.column = {k: [] for k in self.names}
        for c, members in enumerate(colours):
            self.global_tangents[c, members] = 1.0
            for k in self.names:
                column = torch.full(rows[k].shape[1:], -1, dtype=torch.long)
                for j in members:
                    column[rows[k][j]] = j
                self.column[k].append(column)

    def _directional(self, X, g, tangents_X, tangents_g) -> list[dict]:
        """Directional derivatives of the blocks along each (tangent_X, tangent_g)."""
        def blocks(X, g):
            values = self.problem.residuals(X, g)
            return tuple(values[k][0] for k in self.names)

        out = []
        for start in range(0, len(tangents_g), TANGENTS_PER_PASS):
            tX, tg = tangents_X[start:start + TANGENTS_PER_PASS], tangents_g[start:start + TANGENTS_PER_PASS]
            derivatives = vmap(lambda a, b: jvp(blocks, (X, g), (a, b))[1])(tX, tg)
            for i in range(len(tg)):
                out.append({k: derivatives[b][i] for b, k in enumerate(self.names)})
        return out

    def __call__(self, X, g) -> dict:
        T, n, G = self.T, self.n, self.G
        with torch.no_grad():
            values = self.problem.residuals(X, g)
        frame_passes = self._directional(X, g, self.frame_tangents,
                                         torch.zeros(len(self.frame_tangents), G, dtype=X.dtype))
        global_passes = self._directional(X, g, torch.zeros(len(self.global_tangents), T, n, dtype=X.dtype),
                                          self.global_tangents)
        blocks = {}
        for k in self.names:
            r, span = values[k]
            rows = r.reshape(r.shape[0], -1) if span else r.reshape(1, -1)              # (A, m)
            J_g = X.new_zeros(rows.shape + (G,))
            for c, column in enumerate(self.column[k]):
                column = column.reshape(rows.shape)
                hit = column >= 0
                J_g[hit, column[hit]] = global_passes[c][k].reshape(rows.shape)[hit]
            J_X = None
            if span:
                passes = torch.stack([torch.stack([p[k].reshape(rows.shape) for p in frame_passes[c * n:(c + 1) * n]],
                                                  -1) for c in range(self.period)])      # (period, A, m, n)
                t = torch.arange(rows.shape[0])
                J_X = torch.stack([passes[(t + d) % self.period, t] for d in range(span)], 2)
            blocks[k] = Linearized(rows, span, J_X, torch.arange(G), J_g)
        return blocks


def _normal_equations(problem, linearize, X, g):
    """J^T J and J^T r of the weighted residuals: diagonal frame blocks D (T, n, n), the
    blocks above them U, a list of (T-e, n, n) for the frames e = 1, 2, ... apart (as far
    as the longest span reaches), frames-globals C (T, n, G), globals-globals E (G, G);
    gradients b_X (T, n), b_g (G,); and the cost. Each product is added into its place
    by a batched multiply-add: on 800 frames a product's own (T, 2n, 2n) result, written
    into fresh memory and then scattered, took longer than the arithmetic."""
    T, n = X.shape
    G = g.numel()
    D = X.new_zeros(T, n, n)
    blocks = linearize(X, g)
    reach = max([b.span - 1 for name, b in blocks.items() if problem.weights[name]] + [1])
    U = [X.new_zeros(max(T - e, 0), n, n) for e in range(1, reach + 1)]
    C = X.new_zeros(T, n, G)
    E = X.new_zeros(G, G)
    b_X = X.new_zeros(T, n)
    b_g = X.new_zeros(G)
    cost = 0.0
    for name, block in blocks.items():
        w = problem.weights[name]
        if not w:
            continue
        r, span, cols = block.r.reshape(block.r.shape[0], -1), block.span, block.columns
        J_g = block.J_g.reshape(r.shape + (len(cols),))
        cost += w * float((r ** 2).sum())
        flat = J_g.reshape(r.numel(), len(cols))
        E[cols[:, None], cols] += w * flat.T @ flat
        b_g[cols] += w * flat.T @ r.reshape(-1)
        if not span:
            continue
        anchors = r.shape[0]
        # (A, n, m) per frame of the span: the frames' derivatives, transposed.
        J_T = [block.J_X.reshape(r.shape + (span, n))[:, :, d].transpose(1, 2) for d in range(span)]
        for d in range(span):
            D[d:d + anchors].baddbmm_(J_T[d], J_T[d].transpose(1, 2), alpha=w)
            b_X[d:d + anchors] += w * (J_T[d] @ r[..., None])[..., 0]
            if len(cols):
                C[d:d + anchors, :, cols] += w * J_T[d] @ J_g
        for first in range(span):
            for second in range(first + 1, span):
                U[second - first - 1][first:first + anchors].baddbmm_(J_T[first], J_T[second].transpose(1, 2),
                                                                     alpha=w)
    return cost, D, U, C, E, b_X, b_g


def _block_tridiagonal_solve(D, U, B):
    """Solves the symmetric positive definite block-tridiagonal system with diagonal
    blocks D (T, n, n) and the blocks above them U (T-1, n, n), for right-hand sides
    B (T, n, k)."""
    return torch.from_numpy(BlockTridiagonalCholesky(D.numpy(), U.numpy()).solve(B.numpy()))


def _block_banded_solve(D, U, B):
    """As `_block_tridiagonal_solve` with blocks further from the diagonal: U a list of the
    blocks (T-e, n, n) for frames e = 1, 2, ... apart. The matrix goes into LAPACK's banded
    storage (upper form) and its banded Cholesky factor solves all the right-hand sides."""
    from scipy.linalg import cho_solve_banded, cholesky_banded

    D, U, B = D.numpy(), [u.numpy() for u in U], B.numpy()
    T, n, k = B.shape
    upper = (len(U) + 1) * n - 1
    bands = np.zeros((upper + 1, T * n))
    i, j = np.meshgrid(np.arange(n), np.arange(n), indexing="ij")
    for e, blocks in enumerate([D] + U):
        for t, block in enumerate(blocks):
            rows, cols = t * n + i, (t + e) * n + j
            keep = rows <= cols                               # the upper triangle only
            bands[upper + rows[keep] - cols[keep], cols[keep]] = block[keep]
    factor = cholesky_banded(bands, lower=False)
    return torch.from_numpy(cho_solve_banded((factor, False), B.reshape(T * n, k)).reshape(T, n, k))


def _step(D, U, C, E, b_X, b_g, damping: float):
    """The Levenberg-Marquardt step: (J^T J + damping diag(J^T J)) dx = -J^T r, with the
    globals eliminated through their Schur complement. Unknowns that no residual
    moves (a hinge's unused axes) are held."""
    T, n, G = C.shape
    diag_X = torch.diagonal(D, dim1=-2, dim2=-1)
    diag_g = torch.diagonal(E)
    largest = max(float(diag_X.max()) if diag_X.numel() else 0.0, float(diag_g.max()) if G else 0.0, 1e-300)
    held_X, held_g = diag_X <= 1e-14 * largest, diag_g <= 1e-14 * largest
    D = D + torch.diag_embed(damping * diag_X + held_X.to(D.dtype))
    C = C * (~held_X)[..., None] * (~held_g)
    E = (E + torch.diag(damping * diag_g)) * (~held_g)[:, None] * (~held_g) + torch.diag(held_g.to(E.dtype))
    b_X, b_g = b_X * ~held_X, b_g * ~held_g
    # Unknowns held in every frame leave the frames' system (a sixth of the refinement's:
    # its hinges' unused axes); their steps are zero.
    kept = ~held_X.all(0) if T else torch.zeros(n, dtype=torch.bool)
    if not kept.any():
        return b_X.new_zeros(T, n), -torch.linalg.solve(E, b_g)
    if kept.all():
        return _schur_step(D, U, C, E, b_X, b_g)
    dX = b_X.new_zeros(T, n)
    dX[:, kept], dg = _schur_step(D[:, kept][:, :, kept], [u[:, kept][:, :, kept] for u in U], C[:, kept], E,
                                  b_X[:, kept], b_g)
    return dX, dg


def _schur_step(D, U, C, E, b_X, b_g):
    """The damped system's solution, the globals eliminated through their Schur complement."""
    G = C.shape[-1]
    right = torch.cat([b_X[..., None], C], -1)
    solved = _block_tridiagonal_solve(D, U[0], right) if len(U) == 1 else _block_banded_solve(D, U, right)
    z, Z = solved[..., 0], solved[..., 1:]                                          # (T, n, 1 + G)
    if G == 0:
        return -z, b_g
    schur = E - torch.einsum("tig,tih->gh", C, Z)
    dg = -torch.linalg.solve(schur, b_g - torch.einsum("tig,ti->g", C, z))
    dX = -(z + Z @ dg)
    return dX, dg


def _levenberg_marquardt(problem, max_iterations, tolerance, progress) -> Solution:
    start = time.perf_counter()
    X, g = problem.frames.detach().clone(), problem.globals.detach().clone()
    linearize = problem.linearize or _ForwardMode(problem, X, g)
    damping, growth = 1e-4, 2.0
    cost, *system = _normal_equations(problem, linearize, X, g)
    history, evaluations, converged, iterations = [cost], 1, False, 0
    while iterations < max_iterations:
        iterations += 1
        D, U, C, E, b_X, b_g = system
        dX, dg = _step(D, U, C, E, b_X, b_g, damping)
        # The decrease of |r|^2 that the linear model predicts (to first order in the damping).
        predicted = -float((b_X * dX).sum() + (b_g * dg).sum())
        with torch.no_grad():
            trial = float(weighted_cost(problem, X + dX, g + dg))
        evaluations += 1
        if trial < cost:
            ratio = (cost - trial) / max(predicted, 1e-300)
            damping *= max(1 / 3, 1 - (2 * ratio - 1) ** 3)
            growth = 2.0
            X, g = X + dX, g + dg
            lowered = cost - trial
            cost, *system = _normal_equations(problem, linearize, X, g)
            evaluations += 1
            history.append(cost)
            if progress:
                progress(cost)
            if lowered <= tolerance * cost:
                converged = True
                break
        else:
            damping *= growth
            growth *= 2.0
            if damping > 1e12:                # no step lowers the cost: a minimum to round-off
                converged = True
                break
    return Solution(X, g, cost, iterations, evaluations, converged, time.perf_counter() - start, history)


# -- L-BFGS ----------------------------------------------------------------------------------

def _lbfgs(problem, max_iterations, tolerance, progress) -> Solution:
    start = time.perf_counter()
    X = problem.frames.detach().clone().requires_grad_(True)
    g = problem.globals.detach().clone().requires_grad_(True)
    optimizer = torch.optim.LBFGS([X, g], max_iter=max_iterations, history_size=50,
                                  line_search_fn="strong_wolfe", tolerance_grad=1e-12,
                                  tolerance_change=tolerance)
    evaluations = 0

    def closure():
        nonlocal evaluations
        optimizer.zero_grad()
        loss = weighted_cost(problem, X, g)
        loss.backward()
        evaluations += 1
        if progress:
            progress(float(loss.detach()))
        return loss

    optimizer.step(closure)
    state = optimizer.state[optimizer._params[0]]
    iterations = int(state.get("n_iter", 0))
    with torch.no_grad():
        cost = float(weighted_cost(problem, X, g))
    return Solution(X.detach(), g.detach(), cost, iterations, evaluations, iterations < max_iterations,
                    time.perf_counter() - start)
