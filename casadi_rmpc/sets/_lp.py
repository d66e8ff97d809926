"""Small LP helpers on scipy's HiGHS: support functions, feasibility, Chebyshev balls."""

from __future__ import annotations

import numpy as np
from scipy.optimize import linprog

from ..errors import BackendError
from ._symmetry import rows_up_to_sign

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


#: the largest gap between the certified upper bound and a feasible point's value (and the largest
#: infeasibility of that point) that ``PolyhedronLP`` accepts before re-solving from scratch; the
#: value returned is the upper bound, so a decision on it errs only towards keeping a row
_DUAL_GAP = 1e-8
#: how far ``PolyhedronLP``'s own bounding box is moved out beyond its sides' dual values (relative)
_BOX_SLACK = 1e-6


def chain_order(D: np.ndarray) -> np.ndarray:
    """A permutation of the rows of D that visits each next the most aligned unvisited row (a greedy
    nearest-neighbour chain on the unit directions), so that each warm-started LP starts from the
    basis of a nearby direction: on a 20-state invariant set (1608 rows) it cut the dual simplex
    iterations per direction from 24 to about 7. O(m^2 n) flops, no m x m matrix."""
    m = len(D)
    if m <= 2:
        return np.arange(m)
    U = D / np.maximum(np.linalg.norm(D, axis=1, keepdims=True), 1e-300)
    order = np.empty(m, int)
    left = np.ones(m, bool)
    cur = 0
    for k in range(m):
        order[k] = cur
        left[cur] = False
        if k == m - 1:
            break
        score = U @ U[cur]
        score[~left] = -np.inf
        cur = int(np.argmax(score))
    return order


class PolyhedronLP:
    """One HiGHS model of {x : A x <= b}, kept between solves, for batches of support functions.

    It holds the LP dual: h(d) = max{d'x : A x <= b} = min{b'λ : A'λ = d, λ >= 0}. A new
    direction changes only the dual's right-hand side, so the previous basis stays dual feasible
    and the dual simplex continues from it; its basis has n rows, not m. Measured on a 12-state
    invariant set (1566 rows): 0.95 ms per direction against 2.8 ms for the warm primal and more
    for a fresh ``linprog``. Rows can be relaxed for one solve (their cost b_i changes) or dropped
    for good (λ_i fixed at 0), which is what redundancy removal does row after row, and appended
    (new columns), which is what constraint generation does block after block.

    ``maximize(d)`` returns max d'x (an upper bound certified to ``_DUAL_GAP``): +inf when
    unbounded along d, -inf when the set is empty. ``box``: a box known to hold the set.
    """

    def __init__(self, A: np.ndarray, b: np.ndarray, box: tuple | None = None):
        import highspy
        from scipy.sparse import csc_matrix

        self._hs = highspy
        #: a box around the set, for the certified bounds (``_certified_value``); found when needed.
        #: It stays valid when rows are added or relaxed by at most what the caller knows.
        self.box = box
        #: the set is centrally symmetric (``_symmetry``): a batch needs one LP per direction pair.
        #: The caller that knows it sets it (``Polytope._lp_model``, constraint generation).
        self.symmetric = False
        self.fallbacks = 0
        self.point: np.ndarray | None = None
        m, n = A.shape
        self.n = n
        self._A = np.array(A, float)
        self._b = np.array(b, float)
        self._dropped = np.zeros(m, bool)
        h = highspy.Highs()
        h.setOptionValue("output_flag", False)
        h.setOptionValue("simplex_strategy", 1)  # dual simplex: a new right-hand side keeps dual feasibility
        # no scaling: the rows are unit normals already, and rescaling at every run doubled the dual
        # simplex iterations from a warm basis (24 against 48 per direction on a 20-state set); the
        # certified bound below guards the accuracy either way
        h.setOptionValue("simplex_scale_strategy", 0)
        h.setOptionValue("primal_feasibility_tolerance", 1e-10)
        h.setOptionValue("dual_feasibility_tolerance", 1e-10)
        inf = highspy.kHighsInf
        lp = highspy.HighsLp()
        lp.num_col_, lp.num_row_ = m, n
        lp.col_cost_ = self._b.copy()
        lp.col_lower_, lp.col_upper_ = np.zeros(m), np.full(m, inf)
        lp.row_lower_, lp.row_upper_ = np.zeros(n), np.zeros(n)
        M = csc_matrix(self._A.T)
        lp.a_matrix_.format_ = highspy.MatrixFormat.kColwise
        lp.a_matrix_.start_, lp.a_matrix_.index_, lp.a_matrix_.value_ = M.indptr, M.indices, M.data
        h.passModel(lp)
        self._h = h
        self._rows = np.arange(n, dtype=np.int32)
        self._inf = inf

    def maximize(self, d: np.ndarray) -> float:
        """max d'x; ``self.point`` is then a maximizer (feasible to rounding), or None when the
        answer came from the fallback."""
        h, hs = self._h, self._hs
        d = np.asarray(d, float)
        h.changeRowsBounds(self.n, self._rows, d, d)
        h.run()
        keep = ~self._dropped
        if h.getModelStatus() == hs.HighsModelStatus.kOptimal:
            value = self._certified_value(d, keep)
            if value is not None:
                return value
        # not optimal (no λ: unbounded along d; an unbounded dual: the set is empty), or the
        # bounds did not meet: the primal LP on the current rows decides, from scratch
        self.fallbacks += 1
        self.point = None
        return support_lp(self._A[keep], self._b[keep], d)

    def _certified_value(self, d: np.ndarray, keep: np.ndarray) -> float | None:
        """An upper bound of max d'x that holds whatever the solver's rounding, when it is within
        ``_DUAL_GAP`` of a feasible point's value; else None. With λ >= 0 and residual r = d - A'λ,
        max d'x = max (A'λ + r)'x <= b'λ + h_B(r) over a box B around the set (no exact λ needed:
        near-parallel rows make λ large, and a 1e-10 residual moved b'λ by 3e-7 on a 20-state set).
        The row duals are the primal maximizer x, feasible to rounding: d'x is a lower bound."""
        sol = self._h.getSolution()
        lam = np.maximum(np.asarray(sol.col_value)[keep], 0.0)
        A, b = self._A[keep], self._b[keep]
        r = d - A.T @ lam
        lo, hi = self._box()
        if not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi))):
            return None  # no box holds an unbounded set: the primal LP decides
        upper = float(b @ lam + np.maximum(r * lo, r * hi).sum())
        x = np.asarray(sol.row_dual)
        if float((A @ x - b).max(initial=-np.inf)) > _DUAL_GAP or not np.isfinite(upper):
            return None
        if upper - float(d @ x) > _DUAL_GAP * max(1.0, abs(upper)):
            return None
        self.point = x
        return upper

    def _box(self) -> tuple[np.ndarray, np.ndarray]:
        """A box around the set (given, or 2n LPs once; +-inf where it is unbounded)."""
        if self.box is None:
            hi = np.array([self._box_side(e) for e in np.eye(self.n)])
            lo = -np.array([self._box_side(-e) for e in np.eye(self.n)])
            self.box = (lo, hi)
        return self.box

    def _box_side(self, e: np.ndarray) -> float:
        """max e'x for a box side, on this warm model: the dual value b'λ (λ >= 0 with A'λ = e to
        the solver's rounding) moved out by ``_BOX_SLACK`` relative, which holds the rounding of
        λ (1e-10 on a residual against sets within 1e4 of the origin); a from-scratch primal LP
        where the dual is not optimal (unbounded sides, empty sets) or its gap is open. A warm solve
        per side instead of a fresh LP (8 ms each on a 20-state set of 1608 rows): the 20-state
        maximal PI set went from 9.6 to 8.0 s."""
        h, keep = self._h, ~self._dropped
        h.changeRowsBounds(self.n, self._rows, e, e)
        h.run()
        if h.getModelStatus() == self._hs.HighsModelStatus.kOptimal:
            sol = h.getSolution()
            lam = np.maximum(np.asarray(sol.col_value)[keep], 0.0)
            upper = float(self._b[keep] @ lam)
            x = np.asarray(sol.row_dual)
            feasible = float((self._A[keep] @ x - self._b[keep]).max(initial=-np.inf)) <= _DUAL_GAP
            if feasible and np.isfinite(upper) and upper - float(e @ x) <= _DUAL_GAP * max(1.0, abs(upper)):
                return upper + _BOX_SLACK * max(1.0, abs(upper))
        self.fallbacks += 1
        return support_lp(self._A[keep], self._b[keep], e)

    def maximize_feasible(self) -> bool:
        """Whether the current rows admit a point."""
        keep = ~self._dropped
        return infeasibility_margin(self._A[keep], self._b[keep]) <= 1e-9

    def support(self, D: np.ndarray) -> np.ndarray:
        """max d'x for every row d of D, warm-started one after another (in ``chain_order``)."""
        return self.support_points(D)[0]

    def support_points(self, D: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(max d'x, a maximizer) for every row d of D, in ``chain_order``; a maximizer the
        fallback did not give is a row of NaN. On a symmetric set (``symmetric``) a direction and
        its exact negative share one LP: h(-d) = h(d), the maximizer negated."""
        D = np.atleast_2d(D)
        if self.symmetric and len(D) > 1:
            reps, idx, sign = rows_up_to_sign(D)
            if len(reps) < len(D):
                values, points = self._support_points(D[reps])
                return values[idx], points[idx] * sign[:, None]
        return self._support_points(D)

    def _support_points(self, D: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        out, points = np.empty(len(D)), np.full((len(D), self.n), np.nan)
        for i in chain_order(D):
            out[i] = self.maximize(D[i])
            if self.point is not None:
                points[i] = self.point
        return out, points

    def add_rows(self, A: np.ndarray, b: np.ndarray) -> None:
        """Append rows A x <= b (their indices follow the existing rows)."""
        from scipy.sparse import csc_matrix

        A, b = np.atleast_2d(np.asarray(A, float)), np.asarray(b, float)
        M = csc_matrix(A.T)
        k = A.shape[0]
        self._h.addCols(k, b, np.zeros(k), np.full(k, self._inf), M.nnz, M.indptr[:-1].astype(np.int32),
                        M.indices.astype(np.int32), M.data)
        self._A = np.vstack([self._A, A])
        self._b = np.concatenate([self._b, b])
        self._dropped = np.concatenate([self._dropped, np.zeros(k, bool)])

    def set_row_bound(self, i: int, upper: float) -> None:
        """Row i becomes a_i'x <= upper (+inf drops it)."""
        i = int(i)
        if not np.isfinite(upper):
            self._dropped[i] = True
            self._h.changeColBounds(i, 0.0, 0.0)
            return
        self._dropped[i] = False
        self._h.changeColBounds(i, 0.0, self._inf)
        self._h.changeColCost(i, float(upper))

    def row_is_redundant(self, i: int, a_i: np.ndarray, tol: float) -> bool:
        """Row i is implied by the other current rows: max a_i'x over them stays <= b_i + tol.
        The row is relaxed by 1 (not removed) so that the LP stays bounded along a_i."""
        b_i = float(self._b[i])
        self.set_row_bound(i, b_i + 1.0)
        self._b[i] = b_i + 1.0  # what the primal fallback sees during this solve
        redundant = self.maximize(a_i) <= b_i + tol
        self._b[i] = b_i
        self.set_row_bound(i, np.inf if redundant else b_i)
        return redundant
