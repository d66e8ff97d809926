"""Redundancy removal of {x : A x <= b} by LPs only, in any dimension (no vertex enumeration).

Three cheap filters decide most rows before any LP about a single row is solved:

1. equal normals: of rows with the same unit normal only the smallest offset can matter;
2. the bounding box (2n LPs): a row whose maximum over the box is below its offset is strictly
   inactive on the set, hence implied by the others (a strictly inactive row can be dropped: a
   point it alone excludes would join the set by a segment crossing the row inside the set);
3. ray shooting from the Chebyshev centre: the row a ray leaves the set through, when no other row
   ties, holds a facet, so it is kept.

On a centrally symmetric set a row and its exact negative share every verdict, so the rows still
undecided get one LP per pair (``_symmetry``): a row redundant in {A x <= b} has its twin
redundant by x -> -x, and the two can go together (the certificate of one needs not the other
when the origin is inside, b >= 0).

The rows still undecided get one warm-started LP each, in a chain of neighbouring directions
(``chain_order``): row i is redundant iff max a_i'x over the
other current rows (row i relaxed) stays <= b_i + tol. A row found redundant is dropped at once, so
of two rows that imply each other exactly one stays.
"""

from __future__ import annotations

import numpy as np

from ._lp import PolyhedronLP, chain_order, chebyshev_ball, support_lp
from ._symmetry import twins

#: random rays shot per row in the facet filter (their cost is O(rays x rows x n) flops)
RAYS_PER_ROW = 4


def irredundant_rows(A: np.ndarray, b: np.ndarray, tol: float, witnesses: np.ndarray | None = None) -> np.ndarray:
    """Indices (ascending) of rows not implied by the others, for unit-norm rows of a non-empty set.
    ``witnesses``: points outside the set (rows of NaN are ignored); a ray from the centre towards
    each is shot as well, then from interior points near each undecided row (constraint generation
    passes the LP maximizers each added row cut off: on a 20-state tube set of 3664 facets the
    removal went from 43.7 to 6.6 s)."""
    m, n = A.shape
    if m == 0:
        return np.zeros(0, int)
    alive = _smallest_of_equal_normals(A, b)
    decided = np.zeros(m, bool)
    decided[~alive] = True
    twin = twins(A, b)  # a symmetric set: a row and its twin share every verdict (``_symmetry``)
    lp = PolyhedronLP(A, b)
    lp.symmetric = twin is not None
    for i in np.flatnonzero(~alive):
        lp.set_row_bound(i, np.inf)
    ball = chebyshev_ball(A, b)
    if ball is not None and ball[1] > 1e-9:
        h = lp.support(np.vstack([np.eye(n), -np.eye(n)]))  # one batch: a symmetric set's box exactly so
        lo, hi = -h[n:], h[:n]
        if np.all(np.isfinite(lo)) and np.all(np.isfinite(hi)):
            lp.box = (lo, hi)  # for the certified LP bounds: dropping implied rows keeps the set
            box_max = np.maximum(A * hi, A * lo).sum(axis=1)
            inactive = alive & (box_max < b - tol)
            for i in np.flatnonzero(inactive):
                lp.set_row_bound(i, np.inf)
            alive &= ~inactive
            decided |= inactive
        has = None if witnesses is None else np.all(np.isfinite(witnesses), axis=1)
        targets = None if witnesses is None else witnesses[has] - ball[0]
        decided |= _facets_hit_by_rays(A, b, ball[0], alive, targets)
        if witnesses is not None and np.any(has & ~decided):
            decided |= _facets_hit_near_witnesses(A, b, ball[0], alive, ~decided & has, witnesses)
    if twin is not None:
        decided |= decided[twin]
    undecided = np.flatnonzero(~decided)
    if twin is not None:  # one LP per pair; a redundant row's twin is implied by the same rows negated
        undecided = undecided[undecided < twin[undecided]]
    for i in undecided[chain_order(A[undecided])]:  # neighbouring directions: short warm starts
        if lp.row_is_redundant(i, A[i], tol):
            alive[i] = False
            if twin is not None:
                alive[twin[i]] = False
                lp.set_row_bound(twin[i], np.inf)
    return np.flatnonzero(alive)


def _smallest_of_equal_normals(A: np.ndarray, b: np.ndarray) -> np.ndarray:
    """A mask keeping, of rows with equal normals (to 1e-12), the first with the smallest offset."""
    keys = np.round(A, 12)
    _, group = np.unique(keys, axis=0, return_inverse=True)
    group = group.ravel()
    order = np.lexsort((np.arange(len(b)), b, group))  # by group, then offset, then position
    first = np.ones(len(b), bool)
    first[1:] = group[order[1:]] != group[order[:-1]]
    keep = np.zeros(len(b), bool)
    keep[order[first]] = True
    return keep


def _facets_hit_by_rays(A: np.ndarray, b: np.ndarray, centre: np.ndarray, alive: np.ndarray,
                        targets: np.ndarray | None = None) -> np.ndarray:
    """Rows (a mask) through which a ray from the interior ``centre`` leaves the set with no tie:
    each holds a facet. Rays: every row's own normal, ``RAYS_PER_ROW`` random ones per row and the
    directions ``targets`` given."""
    idx = np.flatnonzero(alive)
    Aa, slack = A[idx], b[idx] - A[idx] @ centre
    rng = np.random.default_rng(0)  # a fixed stream: the result does not depend on it, only the LP count
    D = np.vstack([Aa, rng.standard_normal((RAYS_PER_ROW * len(idx), A.shape[1]))]
                  + ([] if targets is None else [targets]))
    hit = np.zeros(len(b), bool)
    for chunk in np.array_split(D, max(1, len(D) // 2000)):
        hit[idx[_clear_exits(_exit_times(slack, chunk @ Aa.T))]] = True
    return hit


def _exit_times(slack: np.ndarray, rate: np.ndarray) -> np.ndarray:
    """t at which each ray (a row of ``rate``: its direction against every row) reaches each row,
    inf where it moves away from the row; ``slack``: b - A x at the rays' origin(s)."""
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(rate > 1e-12, slack / rate, np.inf)


def _clear_exits(t: np.ndarray) -> np.ndarray:
    """The row each ray leaves through first, for the rays whose first exit has no tie."""
    if t.shape[1] < 2:
        return np.zeros(int(np.isfinite(t[:, 0]).sum()), int)
    two = np.partition(t, 1, axis=1)[:, :2]
    clear = np.isfinite(two[:, 0]) & (two[:, 1] > two[:, 0] * (1 + 1e-7) + 1e-12)
    return np.argmin(t[clear], axis=1)


#: interior points a ray towards an unhit row's witness starts from (``_facets_hit_near_witnesses``)
NEAR_POINTS = 8


def _facets_hit_near_witnesses(A, b, centre, alive, rows, witnesses) -> np.ndarray:
    """More facets, still without an LP, for the ``rows`` whose witness w_i (a point only row i and
    rows added after it cut off) a ray from the centre did not reach through row i: rays towards
    w_i from the interior points nearest row i's hyperplane. The interior points are where the
    rays towards all witnesses leave the set, pulled 0.1 % back towards the centre; a ray that
    leaves through one row with no tie certifies that row's facet."""
    idx = np.flatnonzero(alive)
    Aa, ba = A[idx], b[idx]
    W = witnesses[np.all(np.isfinite(witnesses), axis=1)]
    D = W - centre
    t_exit = _exit_times(ba - Aa @ centre, D @ Aa.T).min(axis=1)
    ok = np.isfinite(t_exit)
    Q = centre + 0.999 * t_exit[ok, None] * D[ok]  # interior points near the boundary
    hit = np.zeros(len(b), bool)
    if len(Q) == 0:
        return hit
    for i in np.flatnonzero(rows):
        if hit[i]:
            continue
        slack = b[i] - Q @ A[i]
        near = Q[np.argsort(np.where(slack > 0, slack, np.inf))[:NEAR_POINTS]]
        hit[idx[_clear_exits(_exit_times(ba - near @ Aa.T, (witnesses[i] - near) @ Aa.T))]] = True
    return hit


def lp_irredundant_indices(A: np.ndarray, b: np.ndarray, tol: float) -> np.ndarray:
    """The rows of {A x <= b} kept by one LP each, in order: row i goes when maximizing a_i'x over
    the kept rows and row i relaxed by 1 stays within b_i + tol (a small set's exact fallback)."""
    keep = np.ones(len(b), bool)
    for i in range(len(b)):
        keep[i] = False
        if support_lp(np.vstack([A[keep], A[i]]), np.append(b[keep], b[i] + 1.0), A[i]) > b[i] + tol:
            keep[i] = True
    return np.flatnonzero(keep)
