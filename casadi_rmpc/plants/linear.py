"""LinearPlant: x+ = A x + B u + w with disturbance samplers over a polytopic W (and, for LPV
models, a model switched among the vertex realizations)."""

from __future__ import annotations

import numpy as np

from .._validate import as_matrix, as_rng, as_vector
from ..errors import BackendError, DimensionError, InvalidArgumentError, PlantError
from ..sets import as_polytope
from ..sets.polytope import VERTEX_MAX_DIM

__all__ = ["LinearPlant", "OffsetPlant", "SAMPLERS"]

SAMPLERS = ("uniform", "vertex", "worst_case", "zero", "replay")


class LinearPlant:
    """A simulated linear plant.

    ``sampler``:

      * ``"uniform"``   — w uniform in W (rejection sampling in W's bounding box);
      * ``"vertex"``    — w a uniformly chosen vertex of W at every step;
      * ``"worst_case"``— per-constraint worst case: w maximizes the row of the state constraint
        set X that is closest to active at the next nominal state (pushes toward the boundary);
      * ``"zero"``      — no disturbance;
      * ``"replay"``    — the given ``disturbances`` (T x nx, each in W), in order, one per step
        (a recorded sequence, or the same sequence for two controllers); a PlantError after T steps.

    ``models``: optional list of (A_j, B_j); one is drawn at every step (``model_switching=True``)
    or the first one is used throughout.
    """

    def __init__(self, system, W, sampler: str = "uniform", seed: int = 0, X=None, models=None,
                 model_switching: bool = False, disturbances=None):
        if disturbances is not None:
            sampler = "replay"
        if sampler not in SAMPLERS:
            raise InvalidArgumentError(f"sampler {sampler!r} unknown; valid: {SAMPLERS}")
        self.system = system
        self.W = as_polytope(W, "W")
        if self.W.dim != system.nx:
            raise DimensionError(f"W has dimension {self.W.dim}; expected nx = {system.nx}")
        self.sampler = sampler
        self.rng = as_rng(seed)
        self.X = None if X is None else as_polytope(X, "X")
        if sampler == "worst_case" and self.X is None:
            raise InvalidArgumentError("the worst_case sampler needs the state constraint set X")
        self.models = list(models) if models is not None else [(system.A, system.B)]
        self.model_switching = model_switching
        # W's vertices where they are few (the same random stream as ever); above VERTEX_MAX_DIM a
        # box W is sampled in closed form (its 2^n vertices are never listed), another polytope is refused
        self._box = self.W.box_bounds() if self.W.dim > VERTEX_MAX_DIM else None
        self._Wv = self.W.vertices if self._box is None and sampler in ("vertex", "worst_case") else None
        self._lo, self._hi = self._box if self._box is not None else self.W.bounds()
        self.x = None
        self._replay, self._k = None, 0
        if sampler == "replay":
            if disturbances is None:
                raise InvalidArgumentError("the replay sampler needs the disturbances to replay")
            D = as_matrix(disturbances, "disturbances", cols=system.nx)
            outside = ~self.W.contains(D, tol=1e-9)
            if outside.any():
                raise InvalidArgumentError(f"disturbances: row {int(np.argmax(outside))} lies outside W")
            self._replay = D

    @property
    def nx(self) -> int:
        return self.system.nx

    dt = None  # a discrete-time model: one step per control step

    def state(self) -> np.ndarray:
        """The true state."""
        return self.x.copy()

    def reset(self, x0) -> np.ndarray:
        """Set the state to x0 and return it (a replayed sequence starts again)."""
        self.x = as_vector(x0, "x0", self.nx).copy()
        self._k = 0
        return self.x.copy()

    def sample_w(self, x_next_nominal: np.ndarray) -> np.ndarray:
        """One disturbance from the plant's sampler (the worst case needs the next nominal state)."""
        if self.sampler == "zero":
            return np.zeros(self.nx)
        if self.sampler == "replay":
            if self._k >= len(self._replay):
                raise PlantError(f"the replayed disturbance sequence has {len(self._replay)} steps; step {self._k} asked")
            self._k += 1
            return self._replay[self._k - 1].copy()
        if self.sampler == "vertex":
            if self._box is not None:
                return np.where(self.rng.integers(2, size=self.nx) == 1, self._hi, self._lo)
            return self._Wv[self.rng.integers(len(self._Wv))].copy()
        if self.sampler == "uniform":
            if self._box is not None:
                return self.rng.uniform(self._lo, self._hi)
            for _ in range(1000):
                w = self.rng.uniform(self._lo, self._hi)
                if self.W.contains(w):
                    return w
            raise BackendError("rejection sampling of W failed: W fills less than 0.1% of its bounding box")
        slack = self.X.b - self.X.A @ x_next_nominal
        row = self.X.A[int(np.argmin(slack))]
        if self._box is not None:
            return np.where(row > 0, self._hi, self._lo)
        return self._Wv[int(np.argmax(self._Wv @ row))].copy()

    def step(self, u) -> np.ndarray:
        """x+ = A_j x + B_j u + w for the drawn model j and disturbance w; a u of the wrong size
        raises DimensionError and a non-finite u NonFiniteError (never a NaN state)."""
        if self.x is None:
            raise InvalidArgumentError("LinearPlant.step: reset(x0) first")
        u = as_vector(np.atleast_1d(np.asarray(u, float)), "u", self.system.nu)
        j = self.rng.integers(len(self.models)) if self.model_switching else 0
        A, B = self.models[j]
        nominal = A @ self.x + B @ u
        self.x = nominal + self.sample_w(nominal)
        return self.x.copy()


class OffsetPlant(LinearPlant):
    """x+ = A x + B u + E θ_t + w (6.1) with a true offset θ_t that moves by ``rate(t)`` per step
    (a constant vector or a callable t -> Δθ_{t+1}). ``theta`` is the current true offset, and
    ``theta_history`` every offset applied since ``reset``."""

    def __init__(self, system, W, E, theta0, rate, sampler: str = "uniform", seed: int = 0, X=None):
        super().__init__(system, W, sampler=sampler, seed=seed, X=X)
        self.E = np.asarray(E, float)
        if self.E.ndim != 2 or self.E.shape[0] != system.nx:
            raise DimensionError(f"E must have {system.nx} rows; got shape {self.E.shape}")
        self.theta0 = as_vector(theta0, "theta0", self.E.shape[1])
        self.rate = rate if callable(rate) else (lambda t, r=as_vector(rate, "rate", self.E.shape[1]): r)
        self.theta = self.theta0.copy()
        self.theta_history: list[np.ndarray] = []
        self._t = 0

    def reset(self, x0) -> np.ndarray:
        """State x0, offset θ_0, time 0."""
        self.theta, self.theta_history, self._t = self.theta0.copy(), [self.theta0.copy()], 0
        return super().reset(x0)

    def step(self, u) -> np.ndarray:
        """x+ = A x + B u + E θ_t + w, then θ_{t+1} = θ_t + Δθ_{t+1} (u checked as in LinearPlant)."""
        u = as_vector(np.atleast_1d(np.asarray(u, float)), "u", self.system.nu)
        nominal = self.system.A @ self.x + self.system.B @ u + self.E @ self.theta
        self.x = nominal + self.sample_w(nominal)
        self._t += 1
        self.theta = self.theta + as_vector(self.rate(self._t), "rate", self.E.shape[1])
        self.theta_history.append(self.theta.copy())
        return self.x.copy()
