"""Shrinking tube MPC [52], problem (2.20), policy u = K x + v (2.18)."""

from __future__ import annotations

import casadi as ca
import numpy as np

from ..sets import disturbance_support
from ._common import check_gain, check_lti, check_set, check_weights, stage_cost, terminal_set_for
from .declaration import Declaration, DeclarationBuilder, quad

__all__ = ["shrinking_tube_mpc", "shrinking_tube_offsets"]


def shrinking_tube_offsets(system, K, W, X, U, *, terminal_set, N: int) -> dict:
    """Right-hand sides of (2.20c)-(2.20e) for the fixed facet normals of X, U and X_N.

    With F_k = ⊕_{i<k} (A+BK)^i W (F_0 = {0}):
    state rows k = 0..N-1: h_x - h_{F_k}(H_x); input rows: h_u - h_{K F_k}(H_u);
    terminal rows: h_N - h_{F_N}(H_N). A learning layer recomputes these for a new W and passes
    them as parameters; the declaration is not rebuilt.
    The supports h_{F_k}(d) = Σ_{i<k} h_W((A+BK)^i' d) are sums of supports of W
    (``sets.disturbance_support``): no F_k is formed, so this is polynomial in the state dimension.
    """
    hx = disturbance_support(system, K, W, X.A, N=N - 1)
    hu = disturbance_support(system, K, W, U.A @ K, N=N - 1)
    hN = disturbance_support(system, K, W, terminal_set.A, N=N)[N] if terminal_set.n_constraints else np.zeros(0)
    return {"state_offsets": (X.b - hx).ravel(), "input_offsets": (U.b - hu).ravel(),
            "terminal_offsets": terminal_set.b - hN}


def shrinking_tube_mpc(system, K, W, X, U, *, N: int, Q, R, P=None, terminal_set=None,
                       verify_terminal_set: bool = True) -> Declaration:
    """Problem (2.20). Decision variables v_0..v_{N-1}; x̄_0 = x_t (2.20g).

    Choices where the text is open (recorded in ``info``):

    * the constraints (2.20c)-(2.20d) are imposed for k = 0..N-1 (the k = 0 rows are x_t ∈ X and
      K x_t + v_0 ∈ U, which the text's index set (2.20f) leaves out but the problem requires);
    * stage cost ℓ(x̄, ū) with ū = K x̄ + v, the input penalized in (2.25); terminal cost x̄' P x̄
      with P the LQR Riccati matrix, a Lyapunov function of x+ = (A+BK)x;
    * terminal set X_N: the maximal RPI set under u = Kx in {x ∈ X : Kx ∈ U} unless given; a given
      one is checked to be such a set (``_common.terminal_set_for``) unless ``verify_terminal_set``
      is False, and ``info["terminal_set"]`` says which.

    Parameters: the measured state (``x_meas``), ``state_offsets``, ``input_offsets``, ``terminal_offsets``.
    """
    system = check_lti(system)
    N, Q, R, P = check_weights(system, N, Q, R, P)
    K = check_gain(system, K)
    W = check_set(W, "W", system.nx)
    X, U = check_set(X, "X", system.nx), check_set(U, "U", system.nu)
    XN, terminal_info = terminal_set_for(system, K, W, X, U, terminal_set, verify=verify_terminal_set,
                                         where="shrinking_tube_mpc")
    offsets = shrinking_tube_offsets(system, K, W, X, U, terminal_set=XN, N=N)
    Acl = system.A + system.B @ K

    b = DeclarationBuilder("shrinking_tube_mpc")
    x0, _ = b.initial_state(system.nx)
    x = x0
    hx = b.parameter("state_offsets", offsets["state_offsets"])
    hu = b.parameter("input_offsets", offsets["input_offsets"])
    hN = b.parameter("terminal_offsets", offsets["terminal_offsets"])
    sx, su = X.n_constraints, U.n_constraints
    vs = []
    for k in range(N):
        v = b.variable(f"v_{k}", system.nu)
        vs.append(v)
        u = K @ x + v
        b.leq(X.A @ x - hx[k * sx:(k + 1) * sx], 0.0)  # (2.20c)
        b.leq(U.A @ u - hu[k * su:(k + 1) * su], 0.0)  # (2.20d)
        b.cost += stage_cost(x, u, Q, R)
        x = Acl @ x + system.B @ v  # (2.20b)
    b.leq(XN.A @ x - hN, 0.0)  # (2.20e)
    b.cost += quad(x, P)
    b.outputs["u0"] = K @ x0 + vs[0]
    b.outputs["v"] = ca.vertcat(*vs)
    return b.build({"formulation": "shrinking tube MPC (2.20)", "N": N, "K": K.tolist(),
                    "terminal_cost": "LQR Riccati matrix P", "terminal_set": terminal_info,
                    "stage_cost": "l(xbar, K xbar + v) as in (2.25)",
                    "constraint_index": "k = 0..N-1 for (2.20c-d)"}, horizon=N, gain=K)
