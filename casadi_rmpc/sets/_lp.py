"""Small LP helpers on scipy's HiGHS: support functions, feasibility, Chebyshev balls."""

from __future__ import annotations

import numpy as np
from scipy.optimize import linprog

from ..errors import BackendError

_OPTS = {"presolve": True}


def support_lp(A: np.ndarray, b: np.ndarray, d: np.ndarray) -> float:
    """max d^T x s.t. A x <= b. Returns +inf if unbounded, -inf if infeasible."""
    n = A.shape[1]
    res = linprog(-d, A_ub=A, b_ub=b, bounds=[(None, None)] * n, method="highs", options=_OPTS)
    if res.status == 0:
        return float(-res.fun)
    if res.status == 3:
        return np.inf
    if res.status == 2:
        return -np.inf
    raise BackendError(f"support LP failed: {res.message}")


def infeasibility_margin(A: np.ndarray, b: np.ndarray) -> float:
    """min s s.t. A x <= b + s, s >= -1. Positive iff {A x <= b} is empty."""
    m, n = A.shape
    c = np.zeros(n + 1)
    c[-1] = 1.0
    A_ub = np.hstack([A, -np.ones((m, 1))])
    bounds = [(None, None)] * n + [(-1.0, None)]
    res = linprog(c, A_ub=A_ub, b_ub=b, bounds=bounds, method="highs", options=_OPTS)
    if res.status != 0:
        raise BackendError(f"feasibility LP failed: {res.message}")
    return float(res.x[-1])


def chebyshev_ball(A: np.ndarray, b: np.ndarray, radius_cap: float = 1e9):
    """max r s.t. A_i x + ||A_i|| r <= b_i, 0 <= r <= radius_cap. Returns (x, r) or None if empty."""
    m, n = A.shape
    norms = np.linalg.norm(A, axis=1)
    c = np.zeros(n + 1)
    c[-1] = -1.0
    A_ub = np.hstack([A, norms[:, None]])
    bounds = [(None, None)] * n + [(0.0, radius_cap)]
    res = linprog(c, A_ub=A_ub, b_ub=b, bounds=bounds, method="highs", options=_OPTS)
    if res.status == 2:
        return None
    if res.status != 0:
        raise BackendError(f"Chebyshev LP failed: {res.message}")
    return res.x[:n], float(res.x[-1])
