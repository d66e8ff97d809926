"""Nominal MPC (no robustness): the reference point for the robust formulations."""

from __future__ import annotations

from ..sets import maximal_positive_invariant
from ._common import check_lti, check_set, check_weights, stage_cost
from .declaration import Declaration, DeclarationBuilder, quad

__all__ = ["nominal_mpc"]


def nominal_mpc(system, X, U, *, N: int, Q, R, P=None, terminal_set=None, K=None) -> Declaration:
    """min Σ ℓ(x_k, u_k) + x_N' P x_N s.t. x+ = A x + B u, x_k ∈ X, u_k ∈ U, x_N ∈ X_N.

    The terminal set defaults to the maximal positive invariant set under the LQR gain.
    Parameters: the measured state (``x_meas``).
    """
    system = check_lti(system)
    N, Q, R, P = check_weights(system, N, Q, R, P)
    X, U = check_set(X, "X", system.nx), check_set(U, "U", system.nu)
    if terminal_set is None:
        K = system.lqr(Q, R)[0] if K is None else K
        terminal_set = maximal_positive_invariant(system, K, X=X, U=U).set
    XN = check_set(terminal_set, "terminal_set", system.nx)

    b = DeclarationBuilder("nominal_mpc")
    x, _ = b.initial_state(system.nx)
    us = []
    for k in range(N):
        u = b.variable(f"u_{k}", system.nu)
        us.append(u)
        b.leq(X.A @ x, X.b)
        b.leq(U.A @ u, U.b)
        b.cost += stage_cost(x, u, Q, R)
        x = system.A @ x + system.B @ u
    b.leq(XN.A @ x, XN.b)
    b.cost += quad(x, P)
    b.outputs["u0"] = us[0]
    b.outputs["u"] = _stack(us)
    return b.build({"formulation": "nominal MPC", "N": N, "terminal_cost": "LQR Riccati matrix P"}, horizon=N)


def _stack(parts):
    import casadi as ca

    return ca.vertcat(*parts)
