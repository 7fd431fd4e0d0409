"""Symmetric positive definite block-tridiagonal systems, by block Cholesky: the refinement's
Gauss-Newton normal equations (frames) and the dynamics' KKT steps (knots) share it.

The matrix has diagonal blocks D (T, n, n) and the blocks above them U (T-1, n, n). Factored
block by block in LAPACK on NumPy's arrays: Torch's per-call cost made the loop take 1.2-1.4x as
long at the refinement's sizes (n = 40, 80-800 frames). Every product goes through SciPy's BLAS,
none through NumPy's: they are two OpenBLAS libraries, each with its own threads, and alternating
between them block by block made the factorisation 15-30x slower wherever they have more than one
thread (0.02 -> 0.6 s for the dynamics' 60 knots).
"""

from __future__ import annotations

import numpy as np
from scipy.linalg.blas import dgemm
from scipy.linalg.lapack import dpotrf, dpotrs


class BlockTridiagonalCholesky:
    """The factor of [[D_0, U_0, ...], [U_0^T, D_1, U_1, ...], ...], to solve for any number of
    right-hand sides."""

    def __init__(self, D: np.ndarray, U: np.ndarray):
        self.U = U
        self.factors, self.W = [], []                   # W_t = S_t^-1 U_t, S_t the eliminated block
        for t in range(len(D)):
            if t == 0:
                S = D[0]
            else:
                self.W.append(dpotrs(self.factors[t - 1], U[t - 1], lower=1)[0])
                S = dgemm(-1.0, U[t - 1], self.W[-1], 1.0, D[t], trans_a=1)
            factor, info = dpotrf(S, lower=1, clean=0)
            if info:
                raise np.linalg.LinAlgError(f"block {t} of the block-tridiagonal matrix is not positive definite")
            self.factors.append(factor)

    def solve(self, B: np.ndarray) -> np.ndarray:
        """B (T, n) or (T, n, k) -> the solution, shaped as B."""
        shape = B.shape
        B = B.reshape(len(B), B.shape[1], -1)
        T = len(self.factors)
        Y = [B[0]]
        for t in range(1, T):
            Y.append(dgemm(-1.0, self.W[t - 1], Y[t - 1], 1.0, B[t], trans_a=1))
        x = [None] * T
        x[-1] = dpotrs(self.factors[-1], Y[-1], lower=1)[0]
        for t in range(T - 2, -1, -1):
            x[t] = dpotrs(self.factors[t], dgemm(-1.0, self.U[t], x[t + 1], 1.0, Y[t]), lower=1)[0]
        return np.stack(x).reshape(shape)
