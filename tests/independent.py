"""Independent checks used by the tests: they never call casadi_rmpc's own set code."""

import numpy as np
from scipy.optimize import linprog


def lp_support(A, b, d):
    """max d^T x s.t. A x <= b with scipy's HiGHS, +inf if unbounded, -inf if infeasible."""
    res = linprog(-np.asarray(d, float), A_ub=A, b_ub=b, bounds=[(None, None)] * A.shape[1], method="highs")
    if res.status == 3:
        return np.inf
    if res.status == 2:
        return -np.inf
    assert res.status == 0, res.message
    return -res.fun


def vertex_support(V, d):
    return float(np.max(np.asarray(V) @ np.asarray(d)))
