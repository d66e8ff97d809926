"""LinearPlant: x+ = A x + B u + w with disturbance samplers over a polytopic W (and, for LPV
models, a model switched among the vertex realizations)."""

from __future__ import annotations

import numpy as np

from .._validate import as_vector
from ..errors import BackendError, DimensionError, InvalidArgumentError
from ..sets import as_polytope

__all__ = ["LinearPlant", "SAMPLERS"]

SAMPLERS = ("uniform", "vertex", "worst_case", "zero")


class LinearPlant:
    """A simulated linear plant.

    sampler:
      * ``"uniform"``   — w uniform in W (rejection sampling in W's bounding box);
      * ``"vertex"``    — w a uniformly chosen vertex of W at every step;
      * ``"worst_case"``— per-constraint worst case: w maximizes the row of the state constraint
        set X that is closest to active at the next nominal state (pushes toward the boundary);
      * ``"zero"``      — no disturbance.
    ``models``: optional list of (A_j, B_j); one is drawn at every step (``model_switching=True``)
    or the first one is used throughout.
    """

    def __init__(self, system, W, sampler: str = "uniform", seed: int = 0, X=None, models=None,
                 model_switching: bool = False):
        if sampler not in SAMPLERS:
            raise InvalidArgumentError(f"sampler {sampler!r} unknown; valid: {SAMPLERS}")
        self.system = system
        self.W = as_polytope(W, "W")
        if self.W.dim != system.nx:
            raise DimensionError(f"W has dimension {self.W.dim}; expected nx = {system.nx}")
        self.sampler = sampler
        self.rng = np.random.default_rng(seed)
        self.X = None if X is None else as_polytope(X, "X")
        if sampler == "worst_case" and self.X is None:
            raise InvalidArgumentError("the worst_case sampler needs the state constraint set X")
        self.models = list(models) if models is not None else [(system.A, system.B)]
        self.model_switching = model_switching
        self._Wv = self.W.vertices
        self._lo, self._hi = self._Wv.min(axis=0), self._Wv.max(axis=0)
        self.x = None

    @property
    def nx(self) -> int:
        return self.system.nx

    dt = None  # a discrete-time model: one step per control step

    def state(self) -> np.ndarray:
        """The true state."""
        return self.x.copy()

    def reset(self, x0) -> np.ndarray:
        """Set the state to x0 and return it."""
        self.x = as_vector(x0, "x0", self.nx).copy()
        return self.x.copy()

    def sample_w(self, x_next_nominal: np.ndarray) -> np.ndarray:
        """One disturbance from the plant's sampler (the worst case needs the next nominal state)."""
        if self.sampler == "zero":
            return np.zeros(self.nx)
        if self.sampler == "vertex":
            return self._Wv[self.rng.integers(len(self._Wv))].copy()
        if self.sampler == "uniform":
            for _ in range(1000):
                w = self.rng.uniform(self._lo, self._hi)
                if self.W.contains(w):
                    return w
            raise BackendError("rejection sampling of W failed: W fills less than 0.1% of its bounding box")
        slack = self.X.b - self.X.A @ x_next_nominal
        row = self.X.A[int(np.argmin(slack))]
        return self._Wv[int(np.argmax(self._Wv @ row))].copy()

    def step(self, u) -> np.ndarray:
        """x+ = A_j x + B_j u + w for the drawn model j and disturbance w."""
        u = np.atleast_1d(np.asarray(u, float))
        j = self.rng.integers(len(self.models)) if self.model_switching else 0
        A, B = self.models[j]
        nominal = A @ self.x + B @ u
        self.x = nominal + self.sample_w(nominal)
        return self.x.copy()
