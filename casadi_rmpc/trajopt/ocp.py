"""An optimal control problem over a horizon, independent of how it is transcribed.

``OCP`` holds the continuous-time model, horizon N and step dt, costs, bounds, path and terminal
constraints, problem parameters and extra decision variables (e.g. a free final time of a
ballistic phase). Costs and constraints are callables that receive CasADi symbols, so the same
OCP becomes a multiple-shooting or a collocation NLP without touching the model. The initial state
is always the parameter ``x_init``: a new initial state re-solves the same NLP.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .._validate import as_duration, as_positive_int, as_vector
from ..errors import InvalidArgumentError
from ..systems.nonlinear import NonlinearSystem

__all__ = ["OCP"]


@dataclass(frozen=True, eq=False)
class OCP:
    """min Σ_k stage_cost(x_k, u_k, P) + terminal_cost(x_N, P, E)  s.t. the dynamics, bounds,
    path_constraints(x_k, u_k, P) and terminal_constraints(x_N, P, E), x_0 = x_init.

    P maps parameter names (``x_init`` and ``parameters``) to SX symbols; E maps the names of
    ``extra_variables`` (name -> (size, lb, ub, init)) to SX variables. Constraint callables
    return a list of (expr, lb, ub). ``x_bounds`` and ``u_bounds`` are (lower, upper) pairs.
    """

    system: NonlinearSystem
    N: int
    dt: float
    stage_cost: object = None
    terminal_cost: object = None
    x_bounds: tuple | None = None
    u_bounds: tuple | None = None
    path_constraints: object = None
    terminal_constraints: object = None
    parameters: dict = field(default_factory=dict)
    extra_variables: dict = field(default_factory=dict)
    name: str = "ocp"

    def __post_init__(self):
        if not isinstance(self.system, NonlinearSystem):
            raise InvalidArgumentError(f"system must be a NonlinearSystem; got {type(self.system).__name__}")
        object.__setattr__(self, "N", as_positive_int(self.N, "N"))
        object.__setattr__(self, "dt", as_duration(self.dt, "dt"))
        for name, n in (("x_bounds", self.system.nx), ("u_bounds", self.system.nu)):
            b = getattr(self, name)
            if b is None:
                b = (-np.inf * np.ones(n), np.inf * np.ones(n))
            lo, hi = (as_vector(v, f"{name}[{i}]", n, allow_inf=True) for i, v in enumerate(b))
            if np.any(lo > hi):
                raise InvalidArgumentError(f"{name}: lower > upper at index {int(np.argmax(lo > hi))}")
            object.__setattr__(self, name, (lo, hi))
        if "x_init" in self.parameters:
            raise InvalidArgumentError("parameters: 'x_init' is the initial-state parameter of every OCP")
        for name, spec in self.extra_variables.items():
            if len(spec) != 4:
                raise InvalidArgumentError(f"extra_variables[{name!r}] must be (size, lb, ub, init)")

    @property
    def horizon_s(self) -> float:
        """N dt in seconds."""
        return self.N * self.dt
