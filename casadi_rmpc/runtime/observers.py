"""Observers: measurements -> the state estimate the controller sees (output feedback)."""

from __future__ import annotations

import numpy as np

from .._validate import as_matrix, as_vector
from ..errors import UnstableSystemError
from ..systems.lti import spectral_radius

__all__ = ["LuenbergerObserver"]


class LuenbergerObserver:
    """x̂⁺ = A x̂ + B u + L (y⁺ - C (A x̂ + B u)) for an LTISystem with output matrix C.

    The predictor-corrector form: the innovation uses the measurement after the input was
    applied. Raises UnstableSystemError unless the error dynamics (I - L C) A are Schur.
    ``x0_hat`` is the initial estimate (default: the least-squares state of the first y)."""

    def __init__(self, system, L, x0_hat=None):
        self.system = system
        self.L = as_matrix(L, "L", rows=system.nx, cols=system.C.shape[0])
        E = (np.eye(system.nx) - self.L @ system.C) @ system.A
        rho = spectral_radius(E)
        if rho >= 1:
            raise UnstableSystemError(f"L: the estimation error dynamics (I - L C) A have spectral radius {rho:.4g} >= 1")
        self._x0 = None if x0_hat is None else as_vector(x0_hat, "x0_hat", system.nx)
        self.x_hat = None

    def reset(self, y0) -> np.ndarray:
        """The first estimate: ``x0_hat`` if given, else C⁺ y0."""
        y0 = as_vector(y0, "y0", self.system.C.shape[0])
        self.x_hat = self._x0.copy() if self._x0 is not None else np.linalg.pinv(self.system.C) @ y0
        return self.x_hat.copy()

    def update(self, y, u_prev) -> np.ndarray:
        """Predict with the applied input, correct with the new measurement."""
        s = self.system
        pred = s.A @ self.x_hat + s.B @ np.atleast_1d(np.asarray(u_prev, float))
        self.x_hat = pred + self.L @ (as_vector(y, "y", s.C.shape[0]) - s.C @ pred)
        return self.x_hat.copy()
