"""An optimal control problem over a horizon, independent of how it is transcribed.

``OCP`` holds the continuous-time model, horizon N and step dt, costs, bounds, path and terminal
constraints, problem parameters and extra decision variables (e.g. a free final time of a
ballistic phase). Costs and constraints are callables that receive CasADi symbols, so the same
OCP becomes a multiple-shooting or a collocation NLP without touching the model. The initial state
is always the parameter ``x_init``: a new initial state re-solves the same NLP.

The same OCP is a receding-horizon controller: ``OCP.to_mpc()`` declares it with the measured
state as the parameter ``x_meas`` and a typed ``MPCInterface`` (``casadi_rmpc.formulations.declaration``), built by ``trajopt.transcription``.

Convention at k = 0 (shared with the linear formulations, which constrain x_0 ∈ X): ``x_bounds``
hold for x_0 .. x_N, so an initial or measured state outside them makes the problem infeasible.
``bound_initial_state=False`` exempts x_0 (say so in results where it matters). Path constraints
hold at k = 0 .. N-1; the terminal set ``terminal_set`` (a Polytope, A x_N <= b) and the terminal
equality ``terminal_state`` (x_N = value) are first-class, besides ``terminal_constraints``.

Stage costs are ``stage_cost(x_k, u_k, P)`` (k = 0 .. N-1) by default; ``stage_cost_state="next"``
gives ``stage_cost(x_{k+1}, u_k, P)``, the convention of MPCs that penalize the predicted states
x_1 .. x_N only (the leader MPC (10.19)). A ``PointCost`` is a sum of one smooth penalty over points
attached to the state (a rod's sample points near an obstacle cloud, say), at x_1 .. x_N; its
gradient and Hessian are declared by their structure (``Declaration.cost_gradient`` and
``cost_hessian``, see ``PointCost``).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from .._validate import as_duration, as_positive_int, as_vector
from ..errors import DimensionError, InvalidArgumentError
from ..sets import Polytope, as_polytope
from ..systems.nonlinear import NonlinearSystem

__all__ = ["OCP", "PointCost"]

STAGE_COST_STATES = ("current", "next")


@dataclass(frozen=True, eq=False)
class PointCost:
    """Σ_{k=1..N} Σ_i φ(p_i(x_k), P[parameters]...): a penalty φ on the points p_i(x) of a state.

    ``points(x, P)`` returns the points (SX vectors of one size n) of state x; ``penalty`` is a
    CasADi Function of the point and the OCP parameters named in ``parameters``, returning a scalar, e.g. a sum over an obstacle
    cloud held in a parameter; ``derivatives`` is a Function of the same inputs returning its
    gradient g (n) and Hessian G (n x n) in p, derived from ``penalty`` by AD when None. The
    transcription then declares ∇²f = ∇²(the other costs) + Σ_{k,i} (J' G J + Σ_r g_r ∇²p_r),
    J = ∂p_i/∂z, which is exact and holds φ's derivatives once instead of one reverse-over-forward
    sweep through the dynamics for every point. A penalty kept as a call node (``never_inline``)
    appears once in generated C."""

    points: object
    penalty: ca.Function
    parameters: tuple = ()
    derivatives: ca.Function | None = None

    def __post_init__(self):
        if not callable(self.points):
            raise InvalidArgumentError("PointCost.points must be a callable (x, P) -> list of points")
        if not isinstance(self.penalty, ca.Function) or self.penalty.n_out() != 1 \
                or self.penalty.n_in() != 1 + len(self.parameters):
            raise InvalidArgumentError("PointCost.penalty must be a CasADi Function (p, *parameters) -> scalar "
                                       f"with {1 + len(self.parameters)} inputs")
        object.__setattr__(self, "parameters", tuple(self.parameters))
        if self.derivatives is None:
            object.__setattr__(self, "derivatives", _derivatives_by_ad(self.penalty))
        elif not isinstance(self.derivatives, ca.Function) or self.derivatives.n_out() != 2:
            raise InvalidArgumentError("PointCost.derivatives must be a CasADi Function returning (g, G)")

    def derivative_terms(self, point, z, args) -> tuple:
        """(J' g, J' G J + Σ_r g_r ∇²p_r) for one point: its gradient and Hessian terms in z (SX
        expressions of z), from one evaluation of ``derivatives``."""
        g, G = self.derivatives(point, *args)
        n = point.shape[0]
        G = ca.reshape(G, n, n)
        J = ca.jacobian(point, z)
        gsym = ca.SX.sym("g", n)
        return ca.mtimes(J.T, g), ca.mtimes([J.T, G, J]) + ca.substitute(ca.hessian(ca.dot(gsym, point), z)[0], gsym, g)


def _derivatives_by_ad(penalty: ca.Function) -> ca.Function:
    """(g, G) of a penalty Function in its first input, by CasADi's AD (SX functions expanded)."""
    ins = [ca.MX.sym(penalty.name_in(i), penalty.sparsity_in(i)) for i in range(penalty.n_in())]
    e = penalty(*ins)
    g, G = ca.gradient(e, ins[0]), ca.hessian(e, ins[0])[0]
    f = ca.Function(f"{penalty.name()}_derivatives", ins, [g, G])
    return f.expand() if penalty.is_a("SXFunction") else f


@dataclass(frozen=True, eq=False)
class OCP:
    """min Σ_k stage_cost(x_k, u_k, P) + terminal_cost(x_N, P, E)  s.t. the dynamics, bounds,
    path_constraints(x_k, u_k, P) (or (x_k, u_k, P, k): the stage index for constraints that
    change along the horizon) and terminal_constraints(x_N, P, E), x_0 = x_init.

    P maps parameter names (``x_init`` and ``parameters``) to SX symbols; E maps the names of
    ``extra_variables`` (name -> (size, lb, ub, init)) to SX variables. Constraint callables
    return a list of (expr, lb, ub). ``x_bounds`` and ``u_bounds`` are (lower, upper) pairs;
    ``terminal_set`` (a Polytope in x), ``terminal_state`` (x_N = value) and ``bound_initial_state``
    follow the module docstring's convention.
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
    terminal_set: Polytope | None = None
    terminal_state: np.ndarray | None = None
    bound_initial_state: bool = True
    stage_cost_state: str = "current"
    point_costs: tuple = ()
    #: entries added to the declaration's ``info`` (what results.json reports about the problem)
    info: dict = field(default_factory=dict)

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
        for name in ("stage_cost", "terminal_cost", "path_constraints", "terminal_constraints"):
            fn = getattr(self, name)
            if fn is not None and not callable(fn):
                raise InvalidArgumentError(f"{name} must be a function (see OCP's docstring for its arguments) or None; "
                                           f"got {type(fn).__name__}")
        for name, spec in self.extra_variables.items():
            if len(spec) != 4:
                raise InvalidArgumentError(f"extra_variables[{name!r}] must be (size, lb, ub, init)")
        nx = self.system.nx
        if self.terminal_set is not None:
            Xf = as_polytope(self.terminal_set, "terminal_set")
            if Xf.dim != nx:
                raise DimensionError(f"terminal_set lives in R^{Xf.dim}; the state has nx = {nx}")
            object.__setattr__(self, "terminal_set", Xf)
        if self.terminal_state is not None:
            object.__setattr__(self, "terminal_state", as_vector(self.terminal_state, "terminal_state", nx))
        object.__setattr__(self, "bound_initial_state", bool(self.bound_initial_state))
        if self.stage_cost_state not in STAGE_COST_STATES:
            raise InvalidArgumentError(f"stage_cost_state {self.stage_cost_state!r} unknown; valid: {STAGE_COST_STATES}")
        object.__setattr__(self, "point_costs", tuple(self.point_costs))
        for pc in self.point_costs:
            if not isinstance(pc, PointCost):
                raise InvalidArgumentError(f"point_costs must hold PointCost; got {type(pc).__name__}")
            missing = [n for n in pc.parameters if n not in self.parameters]
            if missing:
                raise InvalidArgumentError(f"a PointCost uses parameters {missing} that the OCP does not declare")

    @property
    def horizon_s(self) -> float:
        """N dt in seconds."""
        return self.N * self.dt

    def to_mpc(self, transcription=None):
        """The receding-horizon NLP of this OCP: its ``TrajectoryLayout`` whose declaration has the
        measured state as parameter ``x_meas``, x_0 pinned to it, the applied input as output
        ``u0`` and the one-stage shift of its decision vector as the warm start
        (``MPCInterface.shift``). Multiple shooting with RK4 unless ``transcription`` is given."""
        from .transcription import transcribe

        return transcribe(self, transcription, mpc=True)
