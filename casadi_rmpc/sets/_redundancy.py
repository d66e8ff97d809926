"""Redundancy removal of {x : A x <= b} by LPs only, in any dimension (no vertex enumeration).

Three cheap filters decide most rows before any LP about a single row is solved:

1. equal normals: of rows with the same unit normal only the smallest offset can matter;
2. the bounding box (2n LPs): a row whose maximum over the box is below its offset is strictly
   inactive on the set, hence implied by the others (a strictly inactive row can be dropped: a
   point it alone excludes would join the set by a segment crossing the row inside the set);
3. ray shooting from the Chebyshev centre: the row a ray leaves the set through, when no other row
   ties, holds a facet, so it is kept.

The rows still undecided get one warm-started LP each: row i is redundant iff max a_i'x over the
other current rows (row i relaxed) stays <= b_i + tol. A row found redundant is dropped at once, so
of two rows that imply each other exactly one stays.
"""

from __future__ import annotations

import numpy as np

from ._lp import PolyhedronLP, chebyshev_ball, support_lp

#: random rays shot per row in the facet filter (their cost is O(rays x rows x n) flops)
RAYS_PER_ROW = 4


def irredundant_rows(A: np.ndarray, b: np.ndarray, tol: float) -> np.ndarray:
    """Indices (ascending) of rows not implied by the others, for unit-norm rows of a non-empty set."""
    m, n = A.shape
    if m == 0:
        return np.zeros(0, int)
    alive = _smallest_of_equal_normals(A, b)
    decided = np.zeros(m, bool)
    decided[~alive] = True
    lp = PolyhedronLP(A, b)
    for i in np.flatnonzero(~alive):
        lp.set_row_bound(i, np.inf)
    ball = chebyshev_ball(A, b)
    if ball is not None and ball[1] > 1e-9:
        lo, hi = -lp.support(-np.eye(n)), lp.support(np.eye(n))
        if np.all(np.isfinite(lo)) and np.all(np.isfinite(hi)):
            lp.box = (lo, hi)  # for the certified LP bounds: dropping implied rows keeps the set
            box_max = np.maximum(A * hi, A * lo).sum(axis=1)
            inactive = alive & (box_max < b - tol)
            for i in np.flatnonzero(inactive):
                lp.set_row_bound(i, np.inf)
            alive &= ~inactive
            decided |= inactive
        decided |= _facets_hit_by_rays(A, b, ball[0], alive)
    for i in np.flatnonzero(~decided):
        if lp.row_is_redundant(i, A[i], tol):
            alive[i] = False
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


def _facets_hit_by_rays(A: np.ndarray, b: np.ndarray, centre: np.ndarray, alive: np.ndarray) -> np.ndarray:
    """Rows (a mask) through which a ray from the interior ``centre`` leaves the set with no tie:
    each holds a facet. Rays: every row's own normal and ``RAYS_PER_ROW`` random ones per row."""
    idx = np.flatnonzero(alive)
    Aa, slack = A[idx], b[idx] - A[idx] @ centre
    rng = np.random.default_rng(0)  # a fixed stream: the result does not depend on it, only the LP count
    D = np.vstack([Aa, rng.standard_normal((RAYS_PER_ROW * len(idx), A.shape[1]))])
    hit = np.zeros(len(b), bool)
    for chunk in np.array_split(D, max(1, len(D) // 2000)):
        rate = chunk @ Aa.T  # (rays, rows)
        with np.errstate(divide="ignore", invalid="ignore"):
            t = np.where(rate > 1e-12, slack / rate, np.inf)
        if t.shape[1] < 2:
            hit[idx[np.isfinite(t[:, 0])]] = True
            continue
        two = np.partition(t, 1, axis=1)[:, :2]
        clear = np.isfinite(two[:, 0]) & (two[:, 1] > two[:, 0] * (1 + 1e-7) + 1e-12)
        hit[idx[np.argmin(t[clear], axis=1)]] = True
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
