"""Samples of an L_d-Lipschitz uncertainty d(x) and the sets they imply (Chapter 5, §5.3).

* ``qc_matrix``: Q_L^d(x_i) of Prop. 5.1; every graph point (x, d(x)) satisfies
  [x; d; 1]' Q_L^d(x_i) [x; d; 1] <= 0 (Cor. 5.1, Lemma 5.1).
* ``LipschitzData``: the measured pairs (x_i, d(x_i)). ``add`` refuses a sample that no
  L_d-Lipschitz function can produce together with the stored ones (``InconsistentDataError``: the
  constant is too small); ``range_contains`` tests d ∈ D(x) (5.6), an intersection of balls;
  ``nearest`` picks a data budget (any subset of the data still gives a valid, looser bound).
* ``EllipseBound``: an ellipse {d : (d - p)' Σ^-1 (d - p) <= 1} from the SDP (5.10), and its
  polytopic outer bound (5.11): the axis-aligned bounding box, whose sides are the ellipse's
  extents along the axes.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .._validate import as_matrix, as_vector
from ..errors import DimensionError, InconsistentDataError, InvalidArgumentError
from ..sets import Box, Polytope

__all__ = ["qc_matrix", "point_qc_matrix", "LipschitzData", "EllipseBound", "box_ellipse"]


def qc_matrix(x_i, d_i, L: float) -> np.ndarray:
    """Q_L^d(x_i) of Prop. 5.1, (2n+1) x (2n+1), acting on [x; d; 1]."""
    x_i, d_i = np.asarray(x_i, float), np.asarray(d_i, float)
    n = len(x_i)
    L2 = float(L) ** 2
    Q = np.zeros((2 * n + 1, 2 * n + 1))
    Q[:n, :n] = -L2 * np.eye(n)
    Q[n:2 * n, n:2 * n] = np.eye(n)
    Q[:n, -1] = Q[-1, :n] = L2 * x_i
    Q[n:2 * n, -1] = Q[-1, n:2 * n] = -d_i
    Q[-1, -1] = -L2 * x_i @ x_i + d_i @ d_i
    return Q


def point_qc_matrix(x, x_i, d_i, L: float) -> np.ndarray:
    """Q_L^d(x_i) restricted to x: (n+1) x (n+1) on [d; 1], i.e. ||d - d_i||² <= L²||x - x_i||²."""
    d_i = np.asarray(d_i, float)
    n = len(d_i)
    Q = np.zeros((n + 1, n + 1))
    Q[:n, :n] = np.eye(n)
    Q[:n, -1] = Q[-1, :n] = -d_i
    Q[-1, -1] = d_i @ d_i - float(L) ** 2 * float(np.sum((np.asarray(x, float) - np.asarray(x_i, float)) ** 2))
    return Q


class LipschitzData:
    """The measured pairs (x_i, d(x_i) = x_{i+1} - A x_i - B u_i) of an L_d-Lipschitz d."""

    def __init__(self, n: int, L: float, tol: float = 1e-9):
        if not (np.isfinite(L) and L > 0):
            raise InvalidArgumentError(f"L = {L}: the Lipschitz constant must be positive and finite")
        self.n, self.L, self.tol = int(n), float(L), float(tol)
        self.X = np.zeros((0, self.n))
        self.D = np.zeros((0, self.n))

    def __len__(self) -> int:
        return len(self.X)

    def add(self, x, d) -> None:
        """Store a sample; InconsistentDataError if ||d - d_i|| > L ||x - x_i|| for a stored i."""
        x, d = as_vector(x, "x", self.n), as_vector(d, "d", self.n)
        if len(self.X):
            gap = np.linalg.norm(self.D - d, axis=1) - self.L * np.linalg.norm(self.X - x, axis=1)
            i = int(np.argmax(gap))
            if gap[i] > self.tol * (1.0 + np.linalg.norm(d)):
                raise InconsistentDataError(
                    f"sample d({x.round(4).tolist()}) is {gap[i]:.3g} farther from d(x_{i}) than L_d = {self.L} allows: "
                    "the Lipschitz constant is too small (or the model (A, B) is wrong)")
        self.X = np.vstack([self.X, x])
        self.D = np.vstack([self.D, d])

    def extend(self, X, D) -> None:
        """``add`` every row."""
        for x, d in zip(as_matrix(X, "X", cols=self.n), as_matrix(D, "D", cols=self.n)):
            self.add(x, d)

    def range_contains(self, x, d, tol: float = 1e-9) -> bool:
        """d ∈ D(x) of (5.6): inside every ball B(d_i, L ||x - x_i||)."""
        x, d = as_vector(x, "x", self.n), as_vector(d, "d", self.n)
        r = self.L * np.linalg.norm(self.X - x, axis=1)
        return bool(np.all(np.linalg.norm(self.D - d, axis=1) <= r + tol))

    def nearest(self, center, budget: int | None) -> np.ndarray:
        """Indices of the ``budget`` samples nearest to ``center`` (all of them for None)."""
        if budget is None or budget >= len(self.X):
            return np.arange(len(self.X))
        dist = np.linalg.norm(self.X - as_vector(center, "center", self.n), axis=1)
        return np.argsort(dist, kind="stable")[:budget]


@dataclass(frozen=True)
class EllipseBound:
    """E^d = {d : (d - p)' Σ^{-1} (d - p) <= 1} (5.8) with Σ = (q^d)^{-1}, from (5.10)."""

    center: np.ndarray
    shape: np.ndarray  # Σ

    def contains(self, d, tol: float = 1e-7) -> bool:
        """d ∈ E^d."""
        e = np.asarray(d, float) - self.center
        return bool(e @ np.linalg.solve(self.shape, e) <= 1.0 + tol)

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """(5.11): the axis-aligned bounding box p ± sqrt(diag Σ) (the tightest box around E^d)."""
        r = np.sqrt(np.maximum(np.diag(self.shape), 0.0))
        return self.center - r, self.center + r

    def box(self) -> Polytope:
        """``bounds`` as a Box."""
        return Box(*self.bounds())

    @property
    def trace(self) -> float:
        """trace(Σ): the SDP's objective (the sum of the squared semi-axes)."""
        return float(np.trace(self.shape))


def box_ellipse(lo, hi) -> tuple[np.ndarray, np.ndarray]:
    """(center, q) of the minimum-volume ellipsoid {x : (x - c)' q (x - c) <= 1} around a box:
    semi-axes sqrt(n) times the half-widths."""
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    if lo.shape != hi.shape or np.any(hi < lo):
        raise DimensionError("box_ellipse: lower and upper bounds must match and satisfy lo <= hi")
    c, r = (lo + hi) / 2, np.maximum((hi - lo) / 2, 1e-9)
    return c, np.diag(1.0 / (len(c) * r ** 2))
