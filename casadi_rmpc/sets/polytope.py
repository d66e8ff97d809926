"""Convex polyhedra in H-representation {x : A x <= b}, with a lazily computed V-representation.

All operations of the text's §2.4 and Ch. 5 that the robust MPC layers need: affine image and
preimage, Minkowski sum (Def. 2.15), Pontryagin difference (Def. 2.16), intersection, convex hull,
support function, containment, equality, emptiness, boundedness, volume, Chebyshev center and
redundancy removal. Degenerate inputs (empty, a point, lower-dimensional, unbounded) give a
correct answer or a typed error, never a silent wrong one.

LP first, vertices last. Above ``VERTEX_METHODS_MAX_DIM`` (2, where plots live) every operation
that decides something (redundancy, emptiness, containment, equality, supports, bounding boxes,
invariance) runs on the H-representation by LPs (HiGHS, warm-started over a batch), so its cost is
polynomial in the dimension and the number of rows. Vertices are computed only when asked for
(``vertices``, ``volume``, ``minkowski_sum``, ``convex_hull``, a singular ``affine_map``), and above
``VERTEX_MAX_DIM`` that is refused with ``ComputationTooLargeError`` naming the LP-based way: a
polytope in R^12 can have astronomically many vertices. A box keeps its closed forms in any
dimension (support c'd + r'|d|, bounds, volume; its 2^n vertices while 2^n <= ``MAX_BOX_VERTICES``).
"""

from __future__ import annotations

import numpy as np

from .._validate import as_bounds, as_matrix, as_vector
from ..errors import (
    ComputationTooLargeError,
    DimensionError,
    EmptySetError,
    InvalidArgumentError,
    MissingDependencyError,
    UnboundedSetError,
)
from . import _backend
from ._lp import chebyshev_ball, infeasibility_margin
from ._symmetry import twins

__all__ = ["Polytope", "Box", "as_polytope", "as_bounded_polytope", "convex_hull", "irredundant_indices",
           "MAX_MINKOWSKI_POINTS", "VERTEX_METHODS_MAX_DIM", "VERTEX_MAX_DIM", "MAX_BOX_VERTICES"]

#: Absolute tolerance of set comparisons (containment, redundancy, emptiness).
TOL = 1e-9
#: the most vertex sums ``minkowski_sum`` forms before taking their hull (2e6 in R^3: 48 MB)
MAX_MINKOWSKI_POINTS = 2_000_000
#: up to this dimension internal operations may use vertices (exact and cheap in the plane)
VERTEX_METHODS_MAX_DIM = 2
#: above this dimension ``vertices`` (and what needs them) is refused for a general polytope
VERTEX_MAX_DIM = 6
#: the most vertices a box lists (2^n of them)
MAX_BOX_VERTICES = 2 ** 16


class Polytope:
    """{x : A x <= b}. Rows are stored normalized to unit 2-norm.

    Construct from an H-representation ``Polytope(A, b)``, from points with
    ``Polytope.from_vertices(V)``, or as a box with ``Box(lower, upper)``. Operators:
    ``P + Q`` Minkowski sum (or translation by a vector), ``P - Q`` Pontryagin difference,
    ``M @ P`` linear image, ``P & Q`` intersection, ``s * P`` scaling, ``x in P`` point test.
    """

    __array_priority__ = 100  # so that ndarray @ Polytope defers to __rmatmul__

    def __init__(self, A, b, *, _vertices: np.ndarray | None = None, _normalized: bool = False):
        A = as_matrix(A, "A")
        b = as_vector(b, "b", A.shape[0])
        if A.shape[1] == 0:
            raise DimensionError("A has 0 columns; a polytope needs dimension >= 1")
        if not _normalized:
            A, b = _normalize(A, b)
        self._A, self._b = A, b
        self._vertices = _vertices
        self._empty: bool | None = None if _vertices is None else len(_vertices) == 0
        self._bounded: bool | None = None if _vertices is None else True
        self._box: tuple[np.ndarray, np.ndarray] | None = None  # (lo, hi) when built as a box
        self._lp = None  # a PolyhedronLP of the rows, built on first use (not pickled)

    def __getstate__(self):
        state = self.__dict__.copy()
        state["_lp"] = None  # a HiGHS model does not pickle; it is rebuilt on first use
        return state

    def _lp_model(self):
        from ._lp import PolyhedronLP

        if self._lp is None:
            self._lp = PolyhedronLP(self._A, self._b)
            self._lp.symmetric = twins(self._A, self._b) is not None
        return self._lp

    # ----------------------------------------------------------------- constructors
    @classmethod
    def from_vertices(cls, V) -> "Polytope":
        """The convex hull of the rows of ``V`` (exact, via cdd)."""
        V = as_matrix(V, "V")
        if V.shape[0] == 0:
            raise EmptySetError("V has no points; use Polytope.empty(n) for the empty set")
        V = np.unique(V, axis=0)
        A, b, extreme = _backend.v_to_h(V)
        P = cls(A, b)
        if extreme is None:  # lower-dimensional: cdd enumerates the extreme points exactly
            extreme, _ = _backend.h_to_v(P.A, P.b)
            extreme = extreme if len(extreme) else V
        P._vertices, P._empty, P._bounded = extreme, False, True
        return P

    @classmethod
    def empty(cls, n: int) -> "Polytope":
        P = cls(np.zeros((1, n)), np.array([-1.0]), _normalized=True)
        P._empty, P._bounded, P._vertices = True, True, np.zeros((0, n))
        return P

    # ----------------------------------------------------------------- representation
    @property
    def A(self) -> np.ndarray:
        return self._A

    @property
    def b(self) -> np.ndarray:
        return self._b

    @property
    def dim(self) -> int:
        return self._A.shape[1]

    @property
    def n_constraints(self) -> int:
        return self._A.shape[0]

    @property
    def vertices(self) -> np.ndarray:
        """Vertices (one per row). Raises UnboundedSetError for unbounded polyhedra, and
        ComputationTooLargeError above ``VERTEX_MAX_DIM`` (boxes: above 2^n = ``MAX_BOX_VERTICES``)."""
        if self._vertices is None:
            if self.is_empty:
                self._vertices = np.zeros((0, self.dim))
            elif self._box is not None:
                self._vertices = _box_vertices(*self._box)
            else:
                _refuse_vertices(self.dim, "vertices")
                V, R = _backend.h_to_v(self._A, self._b, self._full_dim_bounded())
                if len(R) or len(V) == 0:
                    self._bounded = False
                    raise UnboundedSetError("the polyhedron is unbounded; it has no vertex representation")
                self._vertices = V
                self._bounded = True
        elif self._bounded is False:
            raise UnboundedSetError("the polyhedron is unbounded; it has no vertex representation")
        return self._vertices

    def box_bounds(self) -> tuple[np.ndarray, np.ndarray] | None:
        """(lo, hi) when the set is an axis-aligned box (built by ``Box`` or with rows exactly
        ±e_i, one each), else None: what samplers and closed forms use in any dimension."""
        if self._box is None and self._A.shape[0] == 2 * self.dim:
            n, A = self.dim, self._A
            pos = [np.flatnonzero(np.all(np.abs(A - e) < 1e-12, axis=1)) for e in np.eye(n)]
            neg = [np.flatnonzero(np.all(np.abs(A + e) < 1e-12, axis=1)) for e in np.eye(n)]
            if all(len(i) == 1 for i in pos + neg):
                hi = np.array([self._b[i[0]] for i in pos])
                lo = -np.array([self._b[i[0]] for i in neg])
                if np.all(lo <= hi):
                    self._box = (lo, hi)
        return None if self._box is None else (self._box[0].copy(), self._box[1].copy())

    def to_dict(self) -> dict:
        """JSON export {"A": [[...]], "b": [...]} (H-representation, A x <= b)."""
        return {"A": self._A.tolist(), "b": self._b.tolist()}

    @classmethod
    def from_dict(cls, d: dict) -> "Polytope":
        """The inverse of ``to_dict``: {"A": [[...]], "b": [...]}."""
        if not isinstance(d, dict):
            raise InvalidArgumentError(f"a polytope dict must be a dict with keys 'A' and 'b'; got {type(d).__name__}")
        missing = [k for k in ("A", "b") if k not in d]
        if missing:
            raise InvalidArgumentError(f"polytope dict lacks {missing}: expected {{'A': [[...]], 'b': [...]}} (A x <= b)")
        return cls(d["A"], d["b"])

    def to_pytope(self):
        """Return a ``pytope.Polytope`` (requires the unmaintained pytope package)."""
        try:
            import pytope
        except ImportError as exc:
            raise MissingDependencyError("to_pytope() needs the 'pytope' package (pip install pytope)") from exc
        return pytope.Polytope(A=self._A, b=self._b)

    def __repr__(self) -> str:
        return f"Polytope(dim={self.dim}, constraints={self.n_constraints})"

    # ----------------------------------------------------------------- predicates
    @property
    def is_empty(self) -> bool:
        if self._empty is None:
            self._empty = infeasibility_margin(self._A, self._b) > TOL
        return self._empty

    @property
    def is_bounded(self) -> bool:
        """Bounded iff the support is finite along ±e_i (the recession cone is {0})."""
        if self._bounded is None:
            if self.is_empty:
                self._bounded = True
            else:
                E = np.vstack([np.eye(self.dim), -np.eye(self.dim)])
                self._bounded = bool(np.all(np.isfinite(self.support(E))))
        return self._bounded

    def contains(self, x, tol: float = TOL):
        """Point containment. ``x`` of shape (n,) gives a bool, (k, n) gives k bools."""
        if isinstance(x, (str, bytes)):
            raise InvalidArgumentError(f"x must be a point (numbers); got {type(x).__name__} {x!r}")
        try:
            X = np.asarray(x, float)
        except (TypeError, ValueError):
            raise InvalidArgumentError(f"x must be a point (numbers); got {type(x).__name__}") from None
        single = X.ndim == 1
        X = as_matrix(X.reshape(1, -1) if single else X, "x", cols=self.dim)
        inside = np.all(X @ self._A.T <= self._b + tol, axis=1)
        return bool(inside[0]) if single else inside

    def __contains__(self, x) -> bool:
        return bool(self.contains(x))

    def issubset(self, other: "Polytope", tol: float = TOL) -> bool:
        """self ⊆ other, tested by the support function of self on other's facet normals."""
        other = as_polytope(other, "other")
        _same_dim(self, other)
        if self.is_empty:
            return True
        if other.n_constraints == 0:
            return True
        return bool(np.all(self.support(other._A) <= other._b + tol))

    def issuperset(self, other: "Polytope", tol: float = TOL) -> bool:
        """Q ⊆ P."""
        return as_polytope(other, "other").issubset(self, tol)

    def equals(self, other: "Polytope", tol: float = TOL) -> bool:
        """Set equality: containment both ways."""
        return self.issubset(other, tol) and self.issuperset(other, tol)

    # ----------------------------------------------------------------- scalar functions
    def support(self, d) -> np.ndarray | float:
        """h_P(d) = max_{x in P} d^T x. ``d`` (n,) gives a float; (k, n) gives k values.

        +inf where unbounded in that direction; -inf for every direction of an empty set.
        """
        D = np.asarray(d, float)
        single = D.ndim == 1
        D = as_matrix(D.reshape(1, -1) if single else D, "d", cols=self.dim)
        if self.is_empty:
            out = np.full(D.shape[0], -np.inf)
        elif self._box is not None:
            lo, hi = self._box
            out = D @ ((hi + lo) / 2) + np.abs(D) @ ((hi - lo) / 2)
        elif self._vertices is not None and self._bounded:
            out = (D @ self._vertices.T).max(axis=1)
        elif (self.dim <= VERTEX_METHODS_MAX_DIM and self._vertices is None and D.shape[0] > 2 * self.dim
              and self.is_bounded):
            # many directions in the plane: one vertex enumeration is cheaper than one LP per direction
            out = (D @ self.vertices.T).max(axis=1)
        else:
            out = self._lp_model().support(D)
        return float(out[0]) if single else out

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """(lo, hi): the smallest box lo <= x <= hi holding the set: the vertices' extremes when
        bounded, else the support in ±e_i (±inf where unbounded). Raises EmptySetError for an
        empty set, which has no box."""
        if self.is_empty:
            raise EmptySetError("an empty polytope has no bounding box")
        if self._box is not None:
            return self._box[0].copy(), self._box[1].copy()
        if self.is_bounded and (self._vertices is not None or self.dim <= VERTEX_METHODS_MAX_DIM):
            V = self.vertices
            return V.min(axis=0), V.max(axis=0)
        I = np.eye(self.dim)
        h = self.support(np.vstack([I, -I]))
        return -h[self.dim:], h[: self.dim]

    def bounding_box(self) -> "Polytope":
        """The smallest box holding the set (see ``bounds``) as a Polytope."""
        return Box(*self.bounds())

    def volume(self) -> float:
        """Lebesgue measure in R^n (0 for lower-dimensional sets)."""
        if self._box is not None:
            return float(np.prod(self._box[1] - self._box[0])) if not self.is_empty else 0.0
        if self.dim > VERTEX_MAX_DIM:
            _refuse_vertices(self.dim, "volume")
        V = self._bounded_vertices("volume")
        if len(V) == 0:
            return 0.0
        if self.dim == 1:
            return float(V.max() - V.min())
        if np.linalg.matrix_rank(V - V[0], tol=1e-10) < self.dim:
            return 0.0
        from scipy.spatial import ConvexHull

        return float(ConvexHull(V).volume)

    def chebyshev_center(self) -> tuple[np.ndarray, float]:
        """Center and radius of the largest Euclidean ball inside the set."""
        ball = chebyshev_ball(self._A, self._b)
        if ball is None or self.is_empty:
            raise EmptySetError("the Chebyshev center of an empty set is undefined")
        if ball[1] >= 1e9 * 0.999:
            raise UnboundedSetError("the set contains arbitrarily large balls")
        return ball

    # ----------------------------------------------------------------- operations
    def remove_redundancy(self, witnesses=None) -> "Polytope":
        """An equal polytope without redundant rows: in the plane by the vertices (cdd
        canonicalization, LP fallback), above it by LPs only (``sets._redundancy``).
        ``witnesses`` (above the plane): points outside the set, one per row or NaN, that let rays
        certify facets without an LP (``_redundancy.irredundant_rows``)."""
        if self.is_empty:
            return Polytope.empty(self.dim)
        if self.dim > VERTEX_METHODS_MAX_DIM:
            keep = irredundant_indices(self._A, self._b, witnesses)
            P = Polytope(self._A[keep], self._b[keep], _normalized=True)
            P._vertices, P._empty, P._bounded, P._box = self._vertices, False, self._bounded, self._box
            return P
        if self.dim >= 2 and self._full_dim_bounded():
            keep = irredundant_indices(self._A, self._b)
            out = self._A[keep], self._b[keep]
        else:
            out = _backend.canonicalize(self._A, self._b)
            if out is None:
                from ._redundancy import lp_irredundant_indices

                keep = lp_irredundant_indices(self._A, self._b, TOL)
                out = self._A[keep], self._b[keep]
        P = Polytope(*out)
        P._vertices, P._empty, P._bounded = self._vertices, False, self._bounded
        return P

    def intersect(self, other: "Polytope") -> "Polytope":
        """P ∩ Q (redundant rows removed)."""
        other = as_polytope(other, "other")
        _same_dim(self, other)
        return Polytope(np.vstack([self._A, other._A]), np.concatenate([self._b, other._b]),
                        _normalized=True).remove_redundancy()

    def affine_map(self, M, t=None) -> "Polytope":
        """{M x + t : x in P}. Exact: H-rep for invertible M, vertices otherwise."""
        M = as_matrix(M, "M", cols=self.dim)
        t = np.zeros(M.shape[0]) if t is None else as_vector(t, "t", M.shape[0])
        if self.is_empty:
            return Polytope.empty(M.shape[0])
        if M.shape[0] == M.shape[1] and np.linalg.cond(M) < 1e10:
            Minv = np.linalg.inv(M)
            A = self._A @ Minv
            P = Polytope(A, self._b + A @ t)
            if self._vertices is not None and self._bounded:
                P._vertices, P._empty, P._bounded = self._vertices @ M.T + t, False, True
            return P
        V = self._bounded_vertices("affine_map with a singular or non-square M")
        return Polytope.from_vertices(V @ M.T + t)

    def preimage(self, M, t=None) -> "Polytope":
        """{x : M x + t in P} (always exact in H-representation)."""
        M = as_matrix(M, "M", rows=self.dim)
        t = np.zeros(self.dim) if t is None else as_vector(t, "t", self.dim)
        return Polytope(self._A @ M, self._b - self._A @ t)

    def translate(self, t) -> "Polytope":
        """P + t."""
        t = as_vector(t, "t", self.dim)
        P = Polytope(self._A, self._b + self._A @ t, _normalized=True)
        if self._vertices is not None and self._bounded:
            P._vertices, P._empty, P._bounded = self._vertices + t, self._empty, True
        if self._box is not None:
            P._box, P._empty, P._bounded = (self._box[0] + t, self._box[1] + t), self._empty, True
        return P

    def scale(self, s: float) -> "Polytope":
        """{s x : x in P} for s > 0."""
        if not np.isfinite(s) or s <= 0:
            raise InvalidArgumentError(f"scale factor must be a positive finite number; got {s}")
        P = Polytope(self._A, self._b * s, _normalized=True)
        if self._vertices is not None and self._bounded:
            P._vertices, P._empty, P._bounded = self._vertices * s, self._empty, True
        if self._box is not None:
            P._box, P._empty, P._bounded = (self._box[0] * s, self._box[1] * s), self._empty, True
        return P

    def minkowski_sum(self, other: "Polytope") -> "Polytope":
        """P ⊕ Q (Def. 2.15) of two bounded polytopes, by the hull of vertex sums."""
        other = as_polytope(other, "other")
        _same_dim(self, other)
        if self.is_empty or other.is_empty:
            return Polytope.empty(self.dim)
        V = self._bounded_vertices("minkowski_sum")
        W = other._bounded_vertices("minkowski_sum")
        if len(V) * len(W) > MAX_MINKOWSKI_POINTS:  # refused before the |V| |W| x n array is allocated
            raise ComputationTooLargeError(
                f"minkowski_sum: {len(V)} x {len(W)} vertex sums in R^{self.dim} exceed MAX_MINKOWSKI_POINTS = "
                f"{MAX_MINKOWSKI_POINTS} ({len(V) * len(W) * self.dim * 8 / 2 ** 30:.1f} GiB of candidates); "
                "simplify the operands (fewer terms, a coarser tolerance)")
        sums = (V[:, None, :] + W[None, :, :]).reshape(-1, self.dim)
        return Polytope.from_vertices(sums)

    def pontryagin_difference(self, other: "Polytope") -> "Polytope":
        """P ⊖ Q = {x : x + q in P for all q in Q} (Def. 2.16) = {x : A x <= b - h_Q(A)}.

        Q must be non-empty and bounded; P may be unbounded. The result may be empty.
        """
        other = as_polytope(other, "other")
        _same_dim(self, other)
        if other.is_empty:
            raise EmptySetError("pontryagin_difference: the subtrahend Q is empty")
        h = other.support(self._A)
        if not np.all(np.isfinite(h)):
            raise UnboundedSetError("pontryagin_difference: the subtrahend Q is unbounded")
        return self.tighten(h)

    def tighten(self, h) -> "Polytope":
        """{x : A x <= b - h}: P ⊖ Q given only Q's support h = h_Q(A) on P's own normals, e.g. a
        sum of linear images of W (``sets.disturbance_support``) or K E (h_E(K' A)), which need not
        be formed as sets. Redundant rows removed; the result may be empty."""
        h = as_vector(h, "h", self.n_constraints)
        P = Polytope(self._A, self._b - h, _normalized=True)
        return Polytope.empty(self.dim) if P.is_empty else P.remove_redundancy()

    def plot(self, ax=None, **kwargs):
        """Fill a 2-D polytope on a matplotlib axis; returns the axis."""
        from ..plotting import plot_polytope

        return plot_polytope(self, ax=ax, **kwargs)

    # ----------------------------------------------------------------- operators
    def __add__(self, other):
        if isinstance(other, Polytope):
            return self.minkowski_sum(other)
        return self.translate(_offset(other, self.dim, "+"))

    __radd__ = __add__

    def __sub__(self, other):
        if isinstance(other, Polytope):
            return self.pontryagin_difference(other)
        return self.translate(-_offset(other, self.dim, "-"))

    def __and__(self, other):
        return self.intersect(other)

    def __rmatmul__(self, M):
        return self.affine_map(M)

    def __mul__(self, s):
        return self.scale(float(s))

    __rmul__ = __mul__

    # ----------------------------------------------------------------- helpers
    def _full_dim_bounded(self) -> bool:
        if not self.is_bounded:
            return False
        ball = chebyshev_ball(self._A, self._b)
        return ball is not None and ball[1] > 1e-7

    def _bounded_vertices(self, what: str) -> np.ndarray:
        if not self.is_bounded:
            raise UnboundedSetError(f"{what} needs a bounded set; this polyhedron is unbounded")
        if self._vertices is None and self._box is None:
            _refuse_vertices(self.dim, what)
        return self.vertices


def Box(lower, upper) -> Polytope:
    """The axis-aligned box {x : lower <= x <= upper}."""
    lo, hi = as_bounds(lower, upper, "Box")
    n = lo.shape[0]
    A = np.vstack([np.eye(n), -np.eye(n)])
    P = Polytope(A, np.concatenate([hi, -lo]), _normalized=True)
    P._empty, P._bounded, P._box = False, True, (lo.copy(), hi.copy())
    return P


def _box_vertices(lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    n = len(lo)
    if 2 ** n > MAX_BOX_VERTICES:
        raise ComputationTooLargeError(
            f"a box in R^{n} has 2^{n} vertices (more than MAX_BOX_VERTICES = {MAX_BOX_VERTICES}); its support "
            "function, bounds and point test are closed forms: use those (or sample corners with random signs)")
    grid = np.array(np.meshgrid(*[[l, h] for l, h in zip(lo, hi)], indexing="ij")).reshape(n, -1).T
    return np.unique(grid, axis=0)


def _refuse_vertices(dim: int, what: str) -> None:
    """Vertex enumeration above ``VERTEX_MAX_DIM`` is refused before it starts."""
    if dim > VERTEX_MAX_DIM:
        raise ComputationTooLargeError(
            f"{what} of a polytope in R^{dim} needs its vertices, which are refused above VERTEX_MAX_DIM = "
            f"{VERTEX_MAX_DIM} (their number can grow exponentially with the dimension). Work on the "
            "H-representation instead: support(d) and bounds() are LPs, contains / issubset / equals / "
            "is_empty are LP tests, pontryagin_difference and intersect stay exact, and a sum of linear images "
            "of W is available through its support function (sets.disturbance_support); or raise "
            "casadi_rmpc.sets.polytope.VERTEX_MAX_DIM if you know the set is small")


def convex_hull(*items) -> Polytope:
    """conv of points (arrays of rows) and/or bounded Polytopes."""
    pts = []
    for i, item in enumerate(items):
        if isinstance(item, Polytope):
            if not item.is_empty:
                pts.append(item._bounded_vertices("convex_hull"))
        else:
            pts.append(as_matrix(item, f"items[{i}]"))
    pts = [p for p in pts if len(p)]
    if not pts:
        raise EmptySetError("convex_hull of nothing")
    return Polytope.from_vertices(np.vstack(pts))


def as_bounded_polytope(obj, name: str, dim: int) -> Polytope:
    """``as_polytope``, then checks: dimension ``dim`` (DimensionError), non-empty (EmptySetError),
    bounded (UnboundedSetError). For sets a computation takes maxima over (W, Ω, ...)."""
    P = as_polytope(obj, name)
    if P.dim != dim:
        raise DimensionError(f"{name} has dimension {P.dim}; expected {dim}")
    if P.is_empty:
        raise EmptySetError(f"{name} is empty")
    if not P.is_bounded:
        raise UnboundedSetError(f"{name} is unbounded")
    return P


def as_polytope(obj, name: str = "set") -> Polytope:
    """Accept a Polytope, or any object with ``A`` and ``b`` (e.g. ``pytope.Polytope``)."""
    if isinstance(obj, Polytope):
        return obj
    A, b = getattr(obj, "A", None), getattr(obj, "b", None)
    if A is not None and b is not None and np.size(A):
        return Polytope(A, np.ravel(b))
    V = getattr(obj, "V", None)
    if V is not None and np.size(V):
        return Polytope.from_vertices(V)
    raise InvalidArgumentError(f"{name} must be a Polytope (or have A and b); got {type(obj).__name__}")


def _offset(t, dim: int, op: str) -> np.ndarray:
    """The vector of ``P + t`` / ``P - t``, with an error that names the operation."""
    try:
        v = np.asarray(t, float).ravel()
    except (TypeError, ValueError):
        raise InvalidArgumentError(f"P {op} t needs a polytope or a vector; got {type(t).__name__}") from None
    if v.size != dim:
        raise DimensionError(f"P {op} t: the offset has {v.size} entries; the polytope has dimension {dim} "
                             "(a scalar is not broadcast: give a vector)")
    return v


def _same_dim(P: Polytope, Q: Polytope) -> None:
    if P.dim != Q.dim:
        raise DimensionError(f"sets of different dimension: {P.dim} and {Q.dim}")


def _normalize(A: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Unit-norm rows; rows 0 <= b_i dropped when true, kept (as 0 <= -1) when false."""
    norms = np.linalg.norm(A, axis=1)
    zero = norms < 1e-13
    infeasible = bool(np.any(b[zero] < -TOL))
    A, b, norms = A[~zero], b[~zero], norms[~zero]
    A = A / norms[:, None]
    b = b / norms
    if infeasible:
        A = np.vstack([A, np.zeros((1, A.shape[1]))])
        b = np.append(b, -1.0)
    return A, b


def irredundant_indices(A, b, witnesses=None) -> np.ndarray:
    """Indices of the rows of {A x <= b} that are not implied by the others (same row order).

    In the plane, full-dimensional bounded sets: rows tight at >= n affinely independent vertices
    (the first of equal rows is kept); otherwise, and in every higher dimension, by LPs
    (``sets._redundancy``: of rows that imply each other one is kept).
    """
    P = Polytope(A, b)
    if P.is_empty:
        return np.zeros(0, int)
    A, b = P.A, P.b
    if P.dim > VERTEX_METHODS_MAX_DIM:
        from ._redundancy import irredundant_rows

        return irredundant_rows(A, b, TOL, witnesses)
    if P.dim >= 2 and P._full_dim_bounded():
        V = P.vertices
        n = P.dim
        scale = max(1.0, float(np.abs(V).max()))
        keep = []
        tight = (b[:, None] - A @ V.T) <= 1e-8 * scale
        for i in range(len(b)):
            T = V[tight[i]]
            if len(T) < n or np.linalg.matrix_rank(T - T[0], tol=1e-9 * scale) < n - 1:
                continue
            if keep and np.min(np.abs(A[keep] - A[i]).max(axis=1)) <= 1e-9:
                continue  # a duplicate of a kept row
            keep.append(i)
        return np.array(keep, int)
    from ._redundancy import lp_irredundant_indices

    return lp_irredundant_indices(A, b, TOL)
