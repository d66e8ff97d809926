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


class PolyhedronLP:
    """One HiGHS model of {x : A x <= b}, kept between solves: the directions of a batch change only
    the objective, so each LP starts from the previous basis (about 3x faster than a fresh
    ``linprog`` at 12 states and hundreds of rows). Rows can be relaxed for one solve or dropped for
    good, which is what redundancy removal does row after row.

    ``maximize(d)`` returns max d^T x (+inf when unbounded, -inf when empty).
    """

    def __init__(self, A: np.ndarray, b: np.ndarray):
        import highspy
        from scipy.sparse import csc_matrix

        self._hs = highspy
        m, n = A.shape
        self.n = n
        self._b = np.array(b, float)
        h = highspy.Highs()
        h.setOptionValue("output_flag", False)
        # Between solves only the objective changes (or rows are relaxed): the previous basis stays
        # primal feasible, so the primal simplex continues from it (1.5x faster than the dual here)
        h.setOptionValue("simplex_strategy", 4)
        inf = highspy.kHighsInf
        lp = highspy.HighsLp()
        lp.num_col_, lp.num_row_ = n, m
        lp.col_cost_ = np.zeros(n)
        lp.col_lower_, lp.col_upper_ = np.full(n, -inf), np.full(n, inf)
        lp.row_lower_, lp.row_upper_ = np.full(m, -inf), self._b.copy()
        M = csc_matrix(A)
        lp.a_matrix_.format_ = highspy.MatrixFormat.kColwise
        lp.a_matrix_.start_, lp.a_matrix_.index_, lp.a_matrix_.value_ = M.indptr, M.indices, M.data
        lp.sense_ = highspy.ObjSense.kMaximize
        h.passModel(lp)
        self._h = h
        self._cols = np.arange(n, dtype=np.int32)
        self._inf = inf

    def maximize(self, d: np.ndarray) -> float:
        h, hs = self._h, self._hs
        h.changeColsCost(self.n, self._cols, np.asarray(d, float))
        h.run()
        status = h.getModelStatus()
        if status == hs.HighsModelStatus.kOptimal:
            return float(h.getInfo().objective_function_value)
        if status == hs.HighsModelStatus.kUnbounded:
            return np.inf
        if status == hs.HighsModelStatus.kInfeasible:
            return -np.inf
        # kUnboundedOrInfeasible and numerical trouble: a cold solve decides
        h.clearSolver()
        h.run()
        status = h.getModelStatus()
        if status == hs.HighsModelStatus.kOptimal:
            return float(h.getInfo().objective_function_value)
        if status in (hs.HighsModelStatus.kUnbounded, hs.HighsModelStatus.kUnboundedOrInfeasible):
            return np.inf if self.maximize_feasible() else -np.inf
        if status == hs.HighsModelStatus.kInfeasible:
            return -np.inf
        raise BackendError(f"support LP failed: HiGHS status {h.modelStatusToString(status)}")

    def maximize_feasible(self) -> bool:
        """Whether the current rows admit a point (a zero objective decides)."""
        h = self._h
        saved = np.array(h.getLp().col_cost_)
        h.changeColsCost(self.n, self._cols, np.zeros(self.n))
        h.run()
        ok = h.getModelStatus() == self._hs.HighsModelStatus.kOptimal
        h.changeColsCost(self.n, self._cols, saved)
        return ok

    def add_rows(self, A: np.ndarray, b: np.ndarray) -> None:
        """Append rows A x <= b (their indices follow the existing rows)."""
        from scipy.sparse import csr_matrix

        M = csr_matrix(np.atleast_2d(A))
        self._h.addRows(M.shape[0], np.full(M.shape[0], -self._inf), np.asarray(b, float), M.nnz,
                        M.indptr[:-1].astype(np.int32), M.indices.astype(np.int32), M.data)
        self._b = np.concatenate([self._b, np.asarray(b, float)])

    def support(self, D: np.ndarray) -> np.ndarray:
        """max d^T x for every row d of D, warm-started one after another."""
        return np.array([self.maximize(d) for d in np.atleast_2d(D)])

    def set_row_bound(self, i: int, upper: float) -> None:
        """Row i becomes a_i^T x <= upper (+inf drops it)."""
        self._h.changeRowBounds(int(i), -self._inf, self._inf if not np.isfinite(upper) else float(upper))

    def row_is_redundant(self, i: int, a_i: np.ndarray, tol: float) -> bool:
        """Row i is implied by the other current rows: max a_i^T x over them stays <= b_i + tol.
        The row is relaxed by 1 (not removed) so that the LP stays bounded along a_i."""
        self.set_row_bound(i, self._b[i] + 1.0)
        redundant = self.maximize(a_i) <= self._b[i] + tol
        self.set_row_bound(i, np.inf if redundant else self._b[i])
        return redundant
