"""H <-> V conversion. Full-dimensional bounded sets go through qhull, everything else
(points, lower-dimensional sets, unbounded polyhedra) through pycddlib's double description.

Why not cdd for everything: in floating-point mode cdd merges near-collinear vertices of
Minkowski sums with many terms (seen on the mRPI set of P-2.25: 9 vertices instead of 62, and a
set that is no longer invariant). qhull's hull of the same points is exact to rounding.
"""

from __future__ import annotations

import numpy as np

from ..errors import BackendError

try:  # pycddlib 2.x API
    import cdd as _cdd

    HAVE_CDD = hasattr(_cdd, "Matrix")
except ImportError:  # pragma: no cover - exercised only without pycddlib
    _cdd = None
    HAVE_CDD = False


def h_to_v(A: np.ndarray, b: np.ndarray, full_dim_bounded: bool = False):
    """Vertices, rays (incl. both directions of lines) of {x : A x <= b}. Assumes non-empty."""
    if full_dim_bounded and A.shape[1] >= 2:
        try:
            return _h_to_v_qhull(A, b), np.zeros((0, A.shape[1]))
        except BackendError:
            pass
    if HAVE_CDD:
        try:
            mat = _cdd.Matrix(np.hstack([b[:, None], -A]).tolist(), number_type="float")
            mat.rep_type = _cdd.RepType.INEQUALITY
            gen = _cdd.Polyhedron(mat).get_generators()
            rows = np.array(list(gen), dtype=float).reshape(-1, A.shape[1] + 1)
            lines = set(gen.lin_set)
            verts = [r[1:] for r in rows if abs(r[0] - 1.0) < 1e-12]
            rays = []
            for i, r in enumerate(rows):
                if abs(r[0]) < 1e-12:
                    rays.append(r[1:])
                    if i in lines:
                        rays.append(-r[1:])
            return (np.array(verts).reshape(-1, A.shape[1]), np.array(rays).reshape(-1, A.shape[1]))
        except RuntimeError as exc:
            raise BackendError(f"cdd failed to enumerate vertices: {exc}") from exc
    return _h_to_v_qhull(A, b), np.zeros((0, A.shape[1]))


def v_to_h(V: np.ndarray):
    """Irredundant (A, b, extreme points or None) of conv(V).

    Equalities appear as two opposite inequalities.
    """
    n = V.shape[1]
    if n >= 2 and len(V) > n and np.linalg.matrix_rank(V - V.mean(axis=0), tol=1e-9) == n:
        return _v_to_h_qhull(V)
    if HAVE_CDD:
        try:
            mat = _cdd.Matrix(np.hstack([np.ones((V.shape[0], 1)), V]).tolist(), number_type="float")
            mat.rep_type = _cdd.RepType.GENERATOR
            ineq = _cdd.Polyhedron(mat).get_inequalities()
            ineq.canonicalize()
            return (*_cdd_hrep(ineq, n), None)
        except RuntimeError as exc:
            raise BackendError(f"cdd failed to compute the facets: {exc}") from exc
    return _v_to_h_qhull(V)


def canonicalize(A: np.ndarray, b: np.ndarray):
    """Remove redundant rows with cdd; returns (A, b) or None if cdd is unavailable/failed."""
    if not HAVE_CDD:
        return None
    n = A.shape[1]
    try:
        mat = _cdd.Matrix(np.hstack([b[:, None], -A]).tolist(), number_type="float")
        mat.rep_type = _cdd.RepType.INEQUALITY
        mat.canonicalize()
    except RuntimeError:
        return None
    return _cdd_hrep(mat, n)


def _cdd_hrep(mat, n: int):
    """(A, b) of a cdd H-matrix [b, -A]; linearity rows become two inequalities. A row 0 <= c is
    dropped when true and kept (as 0 <= c) when false, so an empty set stays visibly empty."""
    rows = np.array(list(mat), dtype=float).reshape(-1, n + 1)
    lin = set(mat.lin_set)
    A_rows, b_rows = [], []
    for i, r in enumerate(rows):
        a, c = -r[1:], r[0]
        if np.linalg.norm(a) < 1e-14:
            if c < 0:
                A_rows.append(np.zeros(n))
                b_rows.append(c)
            continue
        A_rows.append(a)
        b_rows.append(c)
        if i in lin:
            A_rows.append(-a)
            b_rows.append(-c)
    return np.array(A_rows).reshape(-1, n), np.array(b_rows)


def _h_to_v_qhull(A, b):
    from scipy.spatial import HalfspaceIntersection

    from ._lp import chebyshev_ball

    ball = chebyshev_ball(A, b)
    if ball is None or ball[1] <= 1e-9:
        raise BackendError("qhull fallback needs a full-dimensional set (install pycddlib)")
    from scipy.spatial import ConvexHull

    hs = HalfspaceIntersection(np.hstack([A, -b[:, None]]), ball[0])
    pts = hs.intersections
    return pts[ConvexHull(pts).vertices]


def _v_to_h_qhull(V):
    from scipy.spatial import ConvexHull, QhullError

    try:
        hull = ConvexHull(V)
    except QhullError as exc:
        raise BackendError("qhull fallback needs a full-dimensional set (install pycddlib)") from exc
    # qhull triangulates facets in 3-D and up: merge coplanar pieces by their rounded equation.
    eq = np.unique(np.round(hull.equations, 10), axis=0, return_index=True)[1]
    eqs = hull.equations[np.sort(eq)]
    return eqs[:, :-1], -eqs[:, -1], V[hull.vertices]
