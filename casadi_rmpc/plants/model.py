"""ModelPlant: a ``NonlinearSystem``'s own discretization as a plant (an NMPC's nominal loop, a
peer's example run on its model)."""

from __future__ import annotations

import numpy as np

from .._validate import as_vector
from ..errors import PlantError

__all__ = ["ModelPlant", "MapPlant"]


class ModelPlant:
    """x⁺ = F(x, u) with F the ``method`` ("euler" or "rk4") discretization of ``system`` over
    ``dt``; one plant step per control step (``dt`` None for the loop); a non-finite state is a
    PlantError."""

    dt = None

    def __init__(self, system, dt: float, method: str = "rk4", substeps: int = 1):
        self.system = system
        self.F = system.discretize(dt, method, substeps)
        self.nx = system.nx
        self._x = None

    def reset(self, x0) -> np.ndarray:
        """Set the state."""
        self._x = as_vector(x0, "x0", self.nx).copy()
        return self._x

    def state(self) -> np.ndarray:
        """The current state."""
        return self._x

    def step(self, u) -> np.ndarray:
        """One step of the discretized model."""
        u = as_vector(np.atleast_1d(np.asarray(u, float)), "u", self.system.nu)
        x = np.asarray(self.F(self._x, u, self.system.p_default), float).ravel()
        if not np.all(np.isfinite(x)):
            raise PlantError(f"{self.system.name}: the model's state is not finite after u = {u}")
        self._x = x
        return x


class MapPlant:
    """x⁺ = f(x, u) for a Python map ``f`` (a discrete-time model given as a function, e.g. a
    linear part plus an unknown nonlinearity the controller learns); a non-finite state is a
    PlantError."""

    dt = None

    def __init__(self, f, nx: int):
        self.f, self.nx = f, int(nx)
        self._x = None

    def reset(self, x0) -> np.ndarray:
        """Set the state."""
        self._x = as_vector(x0, "x0", self.nx).copy()
        return self._x.copy()

    def state(self) -> np.ndarray:
        """The current state."""
        return self._x.copy()

    def step(self, u) -> np.ndarray:
        """One step of the map."""
        x = np.asarray(self.f(self._x, np.atleast_1d(np.asarray(u, float))), float).ravel()
        if x.shape != (self.nx,) or not np.all(np.isfinite(x)):
            raise PlantError(f"the map gave {x!r} after u = {u}")
        self._x = x
        return x.copy()
