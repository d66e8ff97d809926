"""Multi-stage (scenario-tree) robust NMPC of an OCP whose model parameters are uncertain.

The uncertain parameters p of ``ocp.system`` (ẋ = f(x, u, p)) take one of ``realizations``
(rows: n_b values of p, e.g. the combinations of each parameter's nominal, upper and lower value)
at every stage of the robust horizon R; after it the branch's value is kept (Lucia, Finkler,
Engell 2013, and do-mpc's multi-stage MPC). The tree has n_b^min(k, R) nodes at stage k and
n_b^R scenarios:

* a node's state x and input u are one set of decision variables, shared by every scenario
  through it: inputs are non-anticipative by construction, and x_0 (the measurement) and u_0 (the
  input applied) are the root's;
* the child of a node by branch j is x⁺ = F(x, u, p_j), F the OCP's discretization (RK4 or
  Euler, one step of ``ocp.dt``; a ``"discrete"`` method takes ``ocp.system``'s right-hand side
  as the map itself);
* the cost is Σ over nodes of the node's probability (the product of its branches'
  ``probabilities``, default uniform) times the stage cost at it, plus the leaves' terminal
  costs weighted the same way;
* ``input_rate_weight`` (R_Δ, per input) adds (u_k - u_{k-1})' diag(R_Δ) (u_k - u_{k-1}) per
  node, weighted by its probability, u_{-1} being the parameter ``u_prev`` (the input applied last);
* ``soft_constraints``: (g, upper, penalty) rows g(x_k) <= upper + ε at the nodes of stages
  0..N-1 (x_N carries the terminal cost only), ε >= 0 one slack per node and row, penalty · ε in
  the cost: weighted by the node's probability (``soft_weight="probability"``), or counted once
  per branch leaving the node (``"per_branch"``, do-mpc's convention).

The declaration is an NLP with the MPC interface (measured state ``x_meas``, applied input
``u0``, warm start as the previous solution), solved by ``NLPSolver`` (IPOPT) or compiled, and run
in the loop by ``runtime.NMPCController``; ``MultiStageLayout`` says where each node sits.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import casadi as ca
import numpy as np

from .._validate import as_positive_int, as_vector
from ..errors import DimensionError, InvalidArgumentError
from ..formulations.declaration import Declaration, DeclarationBuilder
from .ocp import OCP

__all__ = ["ScenarioTree", "MultiStageLayout", "multistage_mpc", "scenario_tree", "realization_grid", "MULTISTAGE_METHODS"]

MULTISTAGE_METHODS = ("rk4", "euler", "discrete")


@dataclass(frozen=True)
class ScenarioTree:
    """n_b realizations of p (rows), branching at stages 0..R-1 of an N-stage horizon."""

    realizations: np.ndarray
    probabilities: np.ndarray
    robust_horizon: int
    N: int

    @property
    def branches(self) -> int:
        """n_b: the realizations each node of the robust horizon branches into."""
        return len(self.realizations)

    @property
    def scenarios(self) -> int:
        """Leaves of the tree: n_b^R."""
        return self.branches ** self.robust_horizon

    def nodes(self, k: int) -> list[tuple]:
        """The nodes at stage k, each named by its branch history (length min(k, R))."""
        return list(itertools.product(range(self.branches), repeat=min(k, self.robust_horizon)))

    def probability(self, node: tuple) -> float:
        """The product of the node's branch probabilities (1 at the root)."""
        return float(np.prod([self.probabilities[j] for j in node])) if node else 1.0

    def child(self, node: tuple, j: int) -> tuple:
        """The node one stage on by branch j (the history stops growing after R)."""
        return node + (j,) if len(node) < self.robust_horizon else node

    def parameter(self, node: tuple, j: int) -> np.ndarray:
        """p on the transition from ``node`` along branch j: its own realization inside the robust
        horizon, the history's last one after it."""
        return self.realizations[j if len(node) < self.robust_horizon else node[-1]]


def scenario_tree(realizations, robust_horizon: int, N: int, probabilities=None) -> ScenarioTree:
    """A checked ``ScenarioTree`` (typed errors for empty, non-finite or inconsistent input)."""
    R = np.atleast_2d(np.asarray(realizations, float))
    if R.size == 0 or R.shape[0] == 0:
        raise InvalidArgumentError("realizations: a scenario tree needs at least one realization of p")
    if not np.all(np.isfinite(R)):
        raise InvalidArgumentError("realizations hold NaN or Inf")
    robust_horizon = as_positive_int(robust_horizon, "robust_horizon")
    N = as_positive_int(N, "N")
    if robust_horizon > N:
        raise InvalidArgumentError(f"robust_horizon = {robust_horizon} is longer than the horizon N = {N}")
    if probabilities is None:
        w = np.full(len(R), 1.0 / len(R))
    else:
        w = as_vector(probabilities, "probabilities", len(R))
        if np.any(w < 0) or not np.isclose(w.sum(), 1.0):
            raise InvalidArgumentError(f"probabilities must be >= 0 and sum to 1; got {w.tolist()}")
    return ScenarioTree(R, w, robust_horizon, N)


@dataclass(frozen=True)
class MultiStageLayout:
    """The declaration and, per stage k, {node: indices of its x (or u) in z}."""

    declaration: Declaration
    tree: ScenarioTree
    x_index: list
    u_index: list
    ocp: OCP

    @property
    def variables(self) -> int:
        """The decision variables of the tree's NLP."""
        return self.declaration.n_z


def multistage_mpc(ocp: OCP, realizations, *, robust_horizon: int = 1, probabilities=None,
                   input_rate_weight=None, soft_constraints=(), soft_weight: str = "probability",
                   method: str = "rk4", x_guess=None) -> MultiStageLayout:
    """The multi-stage NMPC of the module docstring for ``ocp`` (its stage and terminal costs,
    bounds and parameters; the initial state is the measurement). ``x_guess``: every node's
    state in the declaration's initial guess (default: the middle of x's finite bounds, else 0)."""
    if not isinstance(ocp, OCP):
        raise InvalidArgumentError(f"multistage_mpc needs an OCP; got {type(ocp).__name__}")
    sys_ = ocp.system
    if sys_.n_p == 0:
        raise InvalidArgumentError("multistage_mpc: the OCP's system has no parameters p to be uncertain")
    realizations = np.atleast_2d(np.asarray(realizations, float))
    if realizations.ndim != 2 or realizations.shape[1] != sys_.n_p:
        raise DimensionError(f"realizations have {realizations.shape[-1]} columns; the system has n_p = {sys_.n_p}")
    tree = scenario_tree(realizations, robust_horizon, ocp.N, probabilities)
    if method not in MULTISTAGE_METHODS:
        raise InvalidArgumentError(f"method {method!r} unknown; valid: {MULTISTAGE_METHODS}")
    if ocp.path_constraints or ocp.terminal_constraints or ocp.extra_variables or ocp.point_costs:
        raise InvalidArgumentError("multistage_mpc takes the OCP's costs, bounds and parameters; path or terminal "
                                   "constraints go in soft_constraints (or are not supported yet)")
    nx, nu, N = sys_.nx, sys_.nu, ocp.N
    if method == "discrete":  # the system's right-hand side is the map x⁺ = f(x, u, p) itself
        F = sys_.f
    else:
        F = sys_.discretize(ocp.dt, method)
    if soft_weight not in ("probability", "per_branch"):
        raise InvalidArgumentError(f"soft_weight {soft_weight!r} unknown; valid: 'probability', 'per_branch'")
    R_rate = None if input_rate_weight is None else np.diag(as_vector(input_rate_weight, "input_rate_weight", nu))
    soft = [(fn, float(ub), float(w)) for fn, ub, w in soft_constraints]
    xlo, xhi = ocp.x_bounds
    ulo, uhi = ocp.u_bounds
    if x_guess is None:
        x_guess = np.where(np.isfinite(xlo) & np.isfinite(xhi), 0.5 * (xlo + xhi),
                           np.where(np.isfinite(xlo), xlo, np.where(np.isfinite(xhi), xhi, 0.0)))
    x_guess = as_vector(x_guess, "x_guess", nx)

    b = DeclarationBuilder(f"{ocp.name}_multistage", kind="nlp")
    x0, x_meas = b.initial_state(nx)
    x0lo, x0hi = (xlo, xhi) if ocp.bound_initial_state else (-np.inf, np.inf)
    b.bound_variable("x_0", x0lo, x0hi)
    P = {"x_init": x_meas, **{name: b.parameter(name, default) for name, default in ocp.parameters.items()}}
    u_prev = b.parameter("u_prev", np.zeros(nu)) if R_rate is not None else None

    xs, us_prev = {(): x0}, {}
    x_index, u_index = [{(): _index(b, "x_0")}], []
    for k in range(N):
        us, x_next, u_ix, x_ix = {}, {}, {}, {}
        for node in tree.nodes(k):
            tag = "_".join(map(str, node)) or "r"
            u = b.variable(f"u_{k}_{tag}", nu, ulo, uhi)
            us[node], u_ix[node] = u, _index(b, f"u_{k}_{tag}")
            weight = tree.probability(node)
            if ocp.stage_cost is not None:
                b.cost += weight * ocp.stage_cost(xs[node], u, P)
            if R_rate is not None:
                parent = us_prev.get(node[:min(k - 1, tree.robust_horizon)], u_prev)  # u_{-1} = u_prev at k = 0
                du = u - parent
                b.cost += weight * ca.mtimes([du.T, ca.DM(R_rate), du])
            count = weight if soft_weight == "probability" else (tree.branches if k < tree.robust_horizon else 1)
            for i, (fn, ub, pen) in enumerate(soft):  # on x_0 too: a measurement beyond g's bound stays feasible
                eps = b.variable(f"eps_{k}_{tag}_{i}", 1, 0.0, np.inf)
                b.leq(fn(xs[node]) - eps, ub)
                b.cost += count * pen * eps
        for node in tree.nodes(k):
            for j in range(tree.branches):
                child = tree.child(node, j)
                if child in x_next:  # past the robust horizon: one branch continues the node
                    continue
                name = f"x_{k + 1}_{'_'.join(map(str, child)) or 'r'}"
                xc = b.variable(name, nx, xlo, xhi, init=x_guess)
                b.equal(xc - F(xs[node], us[node], ca.DM(tree.parameter(node, j))))
                x_next[child], x_ix[child] = xc, _index(b, name)
        us_prev, xs = us, x_next
        u_index.append(u_ix)
        x_index.append(x_ix)
    for node, x in xs.items():  # the leaves
        if ocp.terminal_cost is not None:
            b.cost += tree.probability(node) * ocp.terminal_cost(x, P, {})
    b.outputs["u0"] = b.decision_vector[u_index[0][()].tolist()]
    b.outputs["u"] = ca.vertcat(*[b.decision_vector[u_index[k][next(iter(u_index[k]))].tolist()] for k in range(N)])
    info = {"ocp": ocp.name, "N": N, "dt": ocp.dt, "formulation": "multi-stage NMPC (scenario tree)",
            "robust_horizon": tree.robust_horizon, "branches": tree.branches, "scenarios": tree.scenarios,
            "method": method, **ocp.info}
    decl = b.build(info, shift=np.arange(b.n_variables))  # warm start: the previous solution as it is
    return MultiStageLayout(decl, tree, x_index, u_index, ocp)


def _index(b: DeclarationBuilder, name: str) -> np.ndarray:
    sl = b.variable_slices[name]
    return np.arange(sl.start, sl.stop)


def realization_grid(values: dict, order) -> np.ndarray:
    """Every combination of per-parameter values (do-mpc's ``set_uncertainty_values``): one row
    per element of the Cartesian product of ``values[name]`` over ``order`` (the first parameter
    varying slowest; with each list's nominal first, the first row is the nominal)."""
    lists = []
    for name in order:
        if name not in values:
            raise InvalidArgumentError(f"realization_grid: no values for parameter {name!r}")
        v = as_vector(np.ravel(values[name]), name)
        if v.size == 0:
            raise InvalidArgumentError(f"realization_grid: parameter {name!r} has no values")
        lists.append(v)
    return np.array(list(itertools.product(*lists)), float)
