"""Ellipsoids {x : x' Q^{-1} x <= 1}, with the linear feedback that makes them invariant."""

from __future__ import annotations

from dataclasses import dataclass, field
from math import gamma, pi

import numpy as np

from .._validate import as_psd

__all__ = ["Ellipsoid"]


@dataclass(frozen=True, eq=False)
class Ellipsoid:
    """{x : x' Q^{-1} x <= 1} (Q positive definite) with its feedback u = K x (or None)."""

    Q: np.ndarray
    K: np.ndarray | None = None
    info: dict = field(default_factory=dict)

    def __post_init__(self):
        object.__setattr__(self, "Q", as_psd(self.Q, "Q", np.shape(self.Q)[0]))

    @property
    def dim(self) -> int:
        return self.Q.shape[0]

    @property
    def area(self) -> float:
        """Volume (area in 2-D) of the ellipsoid."""
        n = self.dim
        return float(pi ** (n / 2) / gamma(n / 2 + 1) * np.sqrt(max(np.linalg.det(self.Q), 0.0)))

    def contains(self, x, tol: float = 1e-9) -> np.ndarray:
        """Row-wise membership of the points ``x``."""
        x = np.atleast_2d(x)
        Qi = np.linalg.inv(self.Q)
        return np.einsum("ij,jk,ik->i", x, Qi, x) <= 1.0 + tol

    def support(self, d) -> np.ndarray:
        """h(d) = sqrt(d' Q d), row-wise."""
        d = np.atleast_2d(d)
        return np.sqrt(np.einsum("ij,jk,ik->i", d, self.Q, d))

    def boundary(self, n: int = 200) -> np.ndarray:
        """Points on the boundary (2-D)."""
        L = np.linalg.cholesky(self.Q)
        t = np.linspace(0, 2 * np.pi, n)
        return (L @ np.vstack([np.cos(t), np.sin(t)])).T
