"""Predictive safety filters (Wabersich & Zeilinger 2018): the smallest change to a proposed input
that keeps the system certifiably safe, robust on the shrinking tube (2.20) when a disturbance set
W is given.

    min_v  || u_0 - u_L ||²_R,   u_k = K x̄_k + v_k,  x̄_{k+1} = (A + BK) x̄_k + B v_k,  x̄_0 = x,
    s.t.   x̄_k ∈ X ⊖ F_k,  u_k ∈ U ⊖ K F_k  (k = 0..N-1),  x̄_N ∈ X_N ⊖ F_N,

with F_k = ⊕_{i<k} (A + BK)^i W (F_k = {0} without W), X_N the maximal robust positively
invariant set of u = Kx in {x ∈ X : Kx ∈ U}, and u_L the parameter ``u_learn`` (the input of any
policy: learned, hand-made, random). This is (2.20) with the cost replaced by the distance to
u_L, so (2.20)'s recursive feasibility carries over: the shifted plan is feasible at the next
step for every w ∈ W, and from a feasible start every applied input u_0 keeps x in X and u in U.
A proposal that some feasible plan starts with is returned unchanged (the optimum is u_0 = u_L).

``form="explicit"`` is the same filter with the horizon folded into a set: the admissible first
inputs of the predictive filter (nominal) are exactly {u ∈ U : A x + B u ∈ C_{N-1}}, C_k the
k-step controllable sets to X_N with the input free (``sets.controllable_sets``), so the QP has
the input alone and is strictly convex; robustly, {u ∈ U : A x + B u ∈ C_{N-1} ⊖ W} admits every
closed-loop policy, not only the tube's u = K x̄ + v, so its safe set C_N contains the tube
filter's. Computing C_k needs vertex enumeration: meant for small state dimensions.

The tightened sets keep the facet normals of X, U and X_N (few, well-scaled rows; a rigid tube's
mRPI set E has hundreds of nearly parallel facets here, which left DAQP and HiGHS failing at
states the theory keeps feasible). Only u_0 enters the cost, so the Hessian is singular along the
rest of the plan: the declaration says so (``Declaration.semidefinite_cost``) and the QP solvers use
DAQP's proximal-point iterations (exact to round-off at the tolerances of ``solvers.qp``), whose
"infeasible" is confirmed by the HiGHS fallback.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from .._validate import as_positive_int
from ..errors import EmptySetError, InvalidArgumentError
from ..sets import Box, Polytope, controllable_sets
from ._common import check_gain, check_lti, check_set, terminal_set_for
from .declaration import Declaration, DeclarationBuilder
from .shrinking_tube import shrinking_tube_offsets

__all__ = ["safety_filter", "inner_sets", "FORMS", "MARGIN"]


FORMS = ("predictive", "explicit")


#: how far inside X and U the filter keeps its plans (distance to each facet): a QP solver's answer
#: satisfies its rows only to its own tolerance (DAQP: 1e-6), so an input on the boundary of the
#: filter's sets could leave the true X by that much; the margin absorbs it (seen without it: one
#: state 1e-9-tolerance violation in 30 000 filtered steps of the pendulum)
MARGIN = 1e-6


def inner_sets(X, U, margin: float = MARGIN):
    """X and U moved inward by ``margin`` (the distance to each facet): the sets the filter's
    own sets are computed in."""
    if not (0.0 <= float(margin) < 1e-2):
        raise InvalidArgumentError(f"safety filter: margin = {margin} must lie in [0, 1e-2)")
    return tuple(Polytope(S.A, S.b - float(margin) * np.linalg.norm(S.A, axis=1)) for S in (X, U))


def safety_filter(system, X, U, *, N: int, K, W=None, R=None, terminal_set=None, form: str = "predictive",
                  margin: float = MARGIN) -> Declaration:
    """The predictive safety filter of the module docstring as a QP declaration.

    Parameters: the measured state and ``u_learn`` (the proposed input). Outputs: ``u0`` (the
    certified input) and ``v``. ``R``: the weight of the modification (default I).
    ``terminal_set``: X_N given by the caller (checked robust positively invariant under u = Kx
    with W, inside X, K X_N inside U; the default computes the maximal one). ``margin``: every
    set is computed for X and U moved inward by this distance (``MARGIN``), so a solver's
    tolerance cannot take the applied input or the next state outside the true X, U."""
    system = check_lti(system)
    N = as_positive_int(N, "N")
    K = check_gain(system, K)
    X, U = check_set(X, "X", system.nx), check_set(U, "U", system.nu)
    margin = float(margin)
    X, U = inner_sets(X, U, margin)
    W_used = Box(np.zeros(system.nx), np.zeros(system.nx)) if W is None else check_set(W, "W", system.nx)
    R = np.eye(system.nu) if R is None else np.atleast_2d(np.asarray(R, float))
    XN, terminal_info = terminal_set_for(system, K, W_used, X, U, terminal_set, where="safety_filter")
    if XN.is_empty:
        raise EmptySetError("safety filter: the terminal set is empty (W does not fit in X, U under u = Kx)")
    if form not in FORMS:
        raise InvalidArgumentError(f"safety filter: form {form!r} unknown; valid: {FORMS}")
    if form == "explicit":
        return _explicit(system, X, U, N, K, W, W_used, R, XN, terminal_info, margin)
    off = shrinking_tube_offsets(system, K, W_used, X, U, terminal_set=XN, N=N)
    sx, su = X.n_constraints, U.n_constraints
    Acl = system.A + system.B @ K

    b = DeclarationBuilder("safety_filter" if W is None else "robust_safety_filter")
    x0, _ = b.initial_state(system.nx)
    u_learn = b.parameter("u_learn", np.zeros(system.nu))
    x, vs = x0, []
    for k in range(N):
        v = b.variable(f"v_{k}", system.nu)
        vs.append(v)
        b.leq(X.A @ x, off["state_offsets"][k * sx:(k + 1) * sx])  # (2.20c)
        b.leq(U.A @ (K @ x + v), off["input_offsets"][k * su:(k + 1) * su])  # (2.20d)
        x = Acl @ x + system.B @ v  # (2.20b)
    b.leq(XN.A @ x, off["terminal_offsets"])  # (2.20e)
    u0 = K @ x0 + vs[0]
    du = u0 - u_learn
    b.cost += ca.dot(du, ca.mtimes(R, du))
    b.outputs["u0"] = u0
    b.outputs["v"] = ca.vertcat(*vs)
    return b.build({"formulation": "predictive safety filter" + ("" if W is None else " on the shrinking tube (2.20)"),
                    "N": N, "K": K.tolist(), "terminal_set": terminal_info,
                    "terminal_set_facets": XN.n_constraints, "margin": margin}, semidefinite_cost=True,
                   horizon=N, gain=K, proposal_parameter="u_learn")


def _explicit(system, X, U, N, K, W, W_used, R, XN, terminal_info, margin) -> Declaration:
    C = controllable_sets(system, target=XN, X=X, U=U, N=N - 1, W=W)
    nxt = C[-1] if W is None else C[-1].pontryagin_difference(W_used)
    if nxt.is_empty:
        raise EmptySetError("safety filter: the controllable set C_{N-1} ⊖ W is empty")
    b = DeclarationBuilder("explicit_safety_filter" if W is None else "explicit_robust_safety_filter")
    x0, _ = b.initial_state(system.nx)
    u_learn = b.parameter("u_learn", np.zeros(system.nu))
    u = b.variable("u_0", system.nu)
    b.leq(X.A @ x0, X.b)  # with the next row: feasible exactly on C_N
    b.leq(U.A @ u, U.b)
    b.leq(nxt.A @ (system.A @ x0 + system.B @ u), nxt.b)
    du = u - u_learn
    b.cost += ca.dot(du, ca.mtimes(R, du))
    b.outputs["u0"] = u
    return b.build({"formulation": "explicit safety filter: A x + B u in C_{N-1}" + ("" if W is None else " ⊖ W"),
                    "N": N, "K": K.tolist(), "terminal_set": terminal_info, "next_state_set_facets": nxt.n_constraints,
                    "safe_set": "C_N, the N-step controllable set to X_N with the input free", "margin": margin},
                   horizon=N, gain=K, proposal_parameter="u_learn")
