"""Continuous-time nonlinear models ẋ = f(x, u, p) as CasADi expressions, their discretization and
linearization.

* ``NonlinearSystem(x, u, xdot, p=None)`` holds the symbolic model; ``f`` is its CasADi Function.
* ``discretize(dt, method)``: explicit Euler x⁺ = x + dt f(x, u) (the text's (9.2)-(9.3)) or the
  classical 4th-order Runge-Kutta step, optionally over ``substeps`` sub-intervals; a CasADi
  Function (x, u, p) -> x⁺ that a transcription calls symbolically and a simulator numerically.
* ``linearize(x, u, dt=...)``: the discrete-time Jacobians at a point as an ``LTISystem``
  (x⁺ ≈ A x + B u about the point, i.e. for deviations); ``linearize_along`` does it along a
  trajectory (what time-varying LQR needs).
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from .._validate import as_duration, as_vector
from ..errors import DimensionError, InvalidArgumentError, NonFiniteError
from .lti import LTISystem

__all__ = ["NonlinearSystem", "DISCRETIZATIONS"]

DISCRETIZATIONS = ("euler", "rk4")


class NonlinearSystem:
    """ẋ = f(x, u, p): ``x``, ``u``, ``p`` are SX column symbols, ``xdot`` an SX expression of them.

    ``p_default`` are the parameter values used when none are given (checked finite). Raises
    DimensionError for shapes that do not match and InvalidArgumentError for free symbols.
    """

    def __init__(self, x, u, xdot, p=None, p_default=None, name: str = "model", state_names=None):
        for what, v in (("x", x), ("u", u)):
            if not isinstance(v, ca.SX) or v.shape[1] != 1 or not v.is_symbolic():
                raise InvalidArgumentError(f"{what} must be an SX column of symbols")
        p = ca.SX(0, 1) if p is None else p
        xdot = ca.SX(xdot)
        if xdot.shape != x.shape:
            raise DimensionError(f"xdot has shape {xdot.shape}; expected {x.shape} (one derivative per state)")
        try:
            self.f = ca.Function(f"{name}_f", [x, u, p], [xdot], ["x", "u", "p"], ["xdot"])
        except RuntimeError:
            raise InvalidArgumentError(f"{name}: xdot uses symbols other than x, u and p") from None
        self.x, self.u, self.p, self.xdot = x, u, p, xdot
        self.name = name
        self.p_default = np.zeros(p.shape[0]) if p_default is None else as_vector(p_default, "p_default", p.shape[0])
        if not np.all(np.isfinite(self.p_default)):
            raise NonFiniteError(f"{name}: p_default contains NaN or Inf")
        self.state_names = list(state_names) if state_names is not None else [f"x{i}" for i in range(self.nx)]

    @property
    def nx(self) -> int:
        return self.x.shape[0]

    @property
    def nu(self) -> int:
        return self.u.shape[0]

    @property
    def n_p(self) -> int:
        return self.p.shape[0]

    def discretize(self, dt: float, method: str = "rk4", substeps: int = 1) -> ca.Function:
        """x⁺ = F(x, u, p) over one step ``dt`` (Euler or RK4, ``substeps`` sub-intervals)."""
        if method not in DISCRETIZATIONS:
            raise InvalidArgumentError(f"method {method!r} unknown; valid: {DISCRETIZATIONS}")
        dt = as_duration(dt, "dt")
        if not (isinstance(substeps, int) and substeps >= 1):
            raise InvalidArgumentError(f"substeps must be a positive integer; got {substeps!r}")
        h = dt / substeps
        xk = self.x
        for _ in range(substeps):
            if method == "euler":
                xk = xk + h * self.f(xk, self.u, self.p)
            else:
                k1 = self.f(xk, self.u, self.p)
                k2 = self.f(xk + h / 2 * k1, self.u, self.p)
                k3 = self.f(xk + h / 2 * k2, self.u, self.p)
                k4 = self.f(xk + h * k3, self.u, self.p)
                xk = xk + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        return ca.Function(f"{self.name}_{method}", [self.x, self.u, self.p], [xk], ["x", "u", "p"], ["x_next"])

    def _point(self, x, u, p):
        x = as_vector(x, "x", self.nx)
        u = as_vector(u, "u", self.nu)
        p = self.p_default if p is None else as_vector(p, "p", self.n_p)
        return x, u, p

    def derivative(self, x, u, p=None) -> np.ndarray:
        """f(x, u, p) at a point."""
        x, u, p = self._point(x, u, p)
        return np.asarray(self.f(x, u, p), float).ravel()

    def _jacobians(self, dt, method) -> ca.Function:
        """(x, u, p) -> (∂F/∂x, ∂F/∂u) for F = f (dt None) or its discretization; built once per (dt, method)."""
        cache = self.__dict__.setdefault("_jacobian_cache", {})
        if (dt, method) not in cache:
            expr = self.xdot if dt is None else self.discretize(dt, method)(self.x, self.u, self.p)
            cache[(dt, method)] = ca.Function("jacobians", [self.x, self.u, self.p],
                                              [ca.jacobian(expr, self.x), ca.jacobian(expr, self.u)])
        return cache[(dt, method)]

    def linearize(self, x, u, p=None, *, dt: float | None = None, method: str = "rk4") -> LTISystem:
        """Jacobians at (x, u): continuous-time (A = ∂f/∂x, B = ∂f/∂u) if ``dt`` is None, else those
        of the discretization with step ``dt`` (an LTISystem with that ``dt``)."""
        x, u, p = self._point(x, u, p)
        A, B = (np.asarray(m, float) for m in self._jacobians(dt, method)(x, u, p))
        return LTISystem(A, B, dt=dt)

    def linearize_along(self, xs, us, p=None, *, dt: float, method: str = "rk4") -> list[LTISystem]:
        """Discrete-time linearizations at (x_i, u_i), i = 0..len(us) - 1."""
        xs, us = np.atleast_2d(xs), np.atleast_2d(us)
        if len(xs) < len(us):
            raise DimensionError(f"xs has {len(xs)} states for {len(us)} inputs")
        return [self.linearize(x, u, p, dt=dt, method=method) for x, u in zip(xs, us)]

    def simulate(self, x0, us, dt: float, p=None, method: str = "rk4", substeps: int = 1) -> np.ndarray:
        """The states x_0..x_N under the inputs u_0..u_{N-1} (numerical, for checks and guesses)."""
        step = self.discretize(dt, method, substeps)
        p = self.p_default if p is None else as_vector(p, "p", self.n_p)
        xs = [as_vector(x0, "x0", self.nx)]
        for u in np.atleast_2d(us):
            xs.append(np.asarray(step(xs[-1], as_vector(u, "u", self.nu), p), float).ravel())
        return np.array(xs)
