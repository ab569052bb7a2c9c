"""Exact linear solves of ``(I - gamma M) x = b`` for dense or sparse ``M`` (internal)."""

from __future__ import annotations

from typing import Any

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

__all__ = ["resolvent_solve"]


def resolvent_solve(M: Any, b: np.ndarray, gamma: float, transpose: bool = False) -> np.ndarray:
    """Solve ``(I - gamma M) x = b`` (or ``(I - gamma M)^T x = b``) directly.

    ``M`` is a dense ``(n, n)`` array or a sparse matrix with row sums at most 1, so
    ``I - gamma M`` is strictly diagonally dominant and non-singular for ``gamma < 1``. Dense
    systems use LAPACK (``numpy.linalg.solve``); sparse ones SuperLU (``scipy.sparse.linalg.splu``).
    ``b`` may be ``(n,)`` or ``(n, k)``. No iteration and no stopping tolerance are involved.
    """
    n = M.shape[0]
    if n == 0:
        return np.zeros(b.shape, dtype=np.float64)
    if sp.issparse(M):
        A = sp.identity(n, format="csc", dtype=np.float64) - gamma * sp.csc_matrix(M)
        if transpose:
            A = A.T.tocsc()
        lu = spla.splu(A)
        return lu.solve(np.asarray(b, dtype=np.float64))
    A = np.eye(n) - gamma * np.asarray(M)
    if transpose:
        A = A.T
    return np.linalg.solve(A, b)
