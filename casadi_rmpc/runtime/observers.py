"""Observers: measurements -> the state estimate the controller sees (output feedback)."""

from __future__ import annotations

import numpy as np

from .._validate import as_matrix, as_vector
from ..errors import InvalidArgumentError, UnstableSystemError
from ..systems.lti import spectral_radius

__all__ = ["LuenbergerObserver"]


class LuenbergerObserver:
    """A Luenberger observer for an LTISystem with output matrix C, in one of two forms.

    - ``"predictor_corrector"`` (default): x̂⁺ = A x̂ + B u + L (y⁺ - C (A x̂ + B u)), the
      innovation uses the measurement taken after the input was applied; error dynamics (I - LC)A.
    - ``"prediction"`` (§9.3.2, [46]): x̂⁺ = A x̂ + B u + L (y - C x̂), the innovation uses the
      measurement of the step the input was computed at; error dynamics A - LC. The estimate the
      controller sees at step t then depends on y_0..y_{t-1} only.

    Raises UnstableSystemError unless the error dynamics are Schur. ``x0_hat`` is the initial
    estimate (default: the least-squares state of the first y); (9.14) chooses it a priori."""

    FORMS = ("predictor_corrector", "prediction")

    def __init__(self, system, L, x0_hat=None, form: str = "predictor_corrector"):
        if form not in self.FORMS:
            raise InvalidArgumentError(f"form {form!r} unknown; valid: {', '.join(self.FORMS)}")
        self.system, self.form = system, form
        self.L = as_matrix(L, "L", rows=system.nx, cols=system.C.shape[0])
        E = (system.A - self.L @ system.C if form == "prediction"
             else (np.eye(system.nx) - self.L @ system.C) @ system.A)
        rho = spectral_radius(E)
        if rho >= 1:
            raise UnstableSystemError(f"L: the estimation error dynamics ({form}) have spectral radius {rho:.4g} >= 1")
        self._x0 = None if x0_hat is None else as_vector(x0_hat, "x0_hat", system.nx)
        self.x_hat, self._y_prev = None, None

    def reset(self, y0) -> np.ndarray:
        """The first estimate: ``x0_hat`` if given, else C⁺ y0."""
        y0 = as_vector(y0, "y0", self.system.C.shape[0])
        self.x_hat = self._x0.copy() if self._x0 is not None else np.linalg.pinv(self.system.C) @ y0
        self._y_prev = y0
        return self.x_hat.copy()

    def update(self, y, u_prev) -> np.ndarray:
        """The estimate for the next step, after input ``u_prev`` and the new measurement ``y``."""
        s = self.system
        y = as_vector(y, "y", s.C.shape[0])
        pred = s.A @ self.x_hat + s.B @ np.atleast_1d(np.asarray(u_prev, float))
        if self.form == "prediction":
            self.x_hat = pred + self.L @ (self._y_prev - s.C @ self.x_hat)
        else:
            self.x_hat = pred + self.L @ (y - s.C @ pred)
        self._y_prev = y
        return self.x_hat.copy()
