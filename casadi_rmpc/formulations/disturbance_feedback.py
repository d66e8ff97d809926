"""Disturbance-feedback robust MPC [54, 55], problem (2.29), policy (2.27)-(2.28).

Every robust constraint is replaced by its LP dual stage by stage, exactly as in Example 2.2
((2.33)-(2.38)); see ``_duality.RobustRows``. h_w is a parameter (``w_offsets``): a learned
support (Ch. 7) updates the QP without rebuilding it.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from .._validate import as_positive_int
from ..errors import ComputationTooLargeError, InvalidArgumentError
from ._common import check_lti, check_set, check_weights, stage_cost, terminal_set_for
from ._duality import RobustRows, box_row_indices, opposite_pairs
from .declaration import Declaration, DeclarationBuilder, quad

__all__ = ["disturbance_feedback_mpc", "policy_prediction", "policy_cost_and_outputs", "predicted_variables",
           "DF_MAX_VARIABLES"]

#: a disturbance-feedback QP predicted to have more variables is refused before it is declared:
#: its gains M and dual auxiliaries grow like N^2 n_x (n_x + n_u) (about 1.5e4 at n_x = 12, N = 10,
#: where a sparse interior point needs seconds per solve)
DF_MAX_VARIABLES = 60_000


def predicted_variables(nx: int, nu: int, N: int, W, X, U, XN) -> int:
    """The variables ``disturbance_feedback_mpc`` will declare: v and M, plus per robust row and
    disturbance stage either an |a| auxiliary of n_x entries shared by a row and its opposite (box
    W; none where the coefficient is the constant identity) or an LP dual of W's row count.
    ``XN=None`` leaves the terminal rows out (a lower bound, known before the terminal set is)."""
    box = box_row_indices(W) is not None
    count = (lambda S: len(opposite_pairs(S.A))) if box else (lambda S: S.n_constraints)
    aux = nx if box else W.n_constraints
    const = 1 if box else 0  # stage j = k - 1 enters a state row through the identity
    cx = count(X) if X is not None else 0
    n = N * nu + nu * nx * N * (N - 1) // 2
    n += aux * sum(cx * (k - const) + count(U) * k for k in range(1, N))
    return n + (aux * count(XN) * (N - const) if XN is not None else 0)


def policy_cost_and_outputs(b, xbar, vs, Ms, Q, R, P, duals, regularization: float) -> None:
    """The nominal cost Σ ℓ(x̄_k, v_k) + x̄_N' P x̄_N, the regularization ε(‖M‖² + ‖λ‖²) that makes
    a disturbance-feedback QP strictly convex without changing its feasible set, and the outputs
    u0, v, M, on builder ``b``."""
    for k in range(len(vs)):
        b.cost += stage_cost(xbar[k], vs[k], Q, R)
    b.cost += quad(xbar[len(vs)], P)
    if regularization > 0:
        for M in Ms.values():
            b.cost += regularization * ca.sumsqr(M)
        for lam in duals:
            b.cost += regularization * ca.sumsqr(lam)
    b.outputs["u0"] = vs[0]
    b.outputs["v"] = ca.vertcat(*vs)
    b.outputs["M"] = ca.vertcat(*[ca.vec(M) for M in Ms.values()]) if Ms else ca.SX(0, 1)


def policy_prediction(b, A, B, x0, N: int):
    """The policy (2.27)-(2.28) and the nominal prediction it implies, declared on builder ``b``.

    Returns (v, M, x̄, D): the inputs v_k, the strictly block lower-triangular gains M_{k,j}
    (0 <= j < k <= N-1), the nominal states x̄_0..x̄_N (x̄_0 = x0) and ``D(k, j)``, the affine
    dependence of x_k on the disturbance of stage j: x_k = x̄_k + Σ_{j<k} D(k, j) w_j with
    D(k, j) = A^{k-1-j} + Σ_{i=j+1}^{k-1} A^{k-1-i} B M_{i,j}.
    """
    nx, nu = A.shape[0], B.shape[1]
    vs = [b.variable(f"v_{k}", nu) for k in range(N)]
    Ms = {(k, j): ca.reshape(b.variable(f"M_{k}_{j}", nu * nx), nu, nx) for k in range(1, N) for j in range(k)}
    xbar = [x0]
    for k in range(N):
        xbar.append(A @ xbar[-1] + B @ vs[k])
    Apow = [np.linalg.matrix_power(A, i) for i in range(N + 1)]

    def D(k, j):
        out = ca.SX(ca.DM(Apow[k - 1 - j]))
        for i in range(j + 1, k):
            out = out + ca.mtimes(ca.DM(Apow[k - 1 - i] @ B), Ms[(i, j)])
        return out

    return vs, Ms, xbar, D


def _refuse_above(size: int, max_variables: int, nx: int, N: int, what: str) -> None:
    if size > max_variables:
        raise ComputationTooLargeError(
            f"disturbance_feedback_mpc: about {size} variables predicted at n_x = {nx}, N = {N} ({what}; the gains "
            f"and duals grow like N^2 n_x (n_x + n_u)), above max_variables = {max_variables}: for a box W solve the same problem by "
            "Riccati recursions (solvers.RiccatiDFSolver, compiled: codegen.compile_df_riccati), or lower N, use the "
            "rigid or shrinking tube, or raise max_variables")


def disturbance_feedback_mpc(system, K, W, X, U, *, N: int, Q, R, P=None, terminal_set=None,
                             regularization: float = 1e-4, x_ref=None, verify_terminal_set: bool = True,
                             max_variables: int = DF_MAX_VARIABLES) -> Declaration:
    """Problem (2.29) with the LP-duality reformulation of Example 2.2.

    X may be None (no state constraints along the horizon, as in Example 2.2). The terminal set
    defaults to the maximal RPI set under u = K x (K = LQR gain); terminal cost x̄' P x̄ with P the
    LQR Riccati matrix; a given terminal set is checked robust positively invariant under u = K x
    (in X, K X_N ⊆ U) unless ``verify_terminal_set`` is False. The cost (nominal, (2.29)) does not involve M or the multipliers, so its
    Hessian is only semidefinite: ``regularization`` adds ε(‖M‖² + ‖λ‖²) (ε = 1e-4 by default),
    which leaves the feasible set — hence the ROA and the robustness — unchanged and makes the QP
    strictly convex for active-set solvers (daqp, qrqp). Parameters: the measured state, ``w_offsets``, ``terminal_offsets``, ``x_ref``.

    The QP grows like N^2 n_x (n_x + n_u): a problem predicted (``predicted_variables``) above
    ``max_variables`` is refused with ComputationTooLargeError before anything is declared.
    """
    system = check_lti(system)
    N, Q, R, P = check_weights(system, N, Q, R, P)
    W = check_set(W, "W", system.nx)
    X = check_set(X, "X", system.nx, allow_none=True)
    U = check_set(U, "U", system.nu)
    if terminal_set is None and X is None:
        raise InvalidArgumentError("terminal_set is required when X is None")
    K = system.lqr(Q, R)[0] if K is None else K
    max_variables = as_positive_int(max_variables, "max_variables")
    _refuse_above(predicted_variables(system.nx, system.nu, N, W, X, U, None), max_variables, system.nx, N,
                  "before the terminal rows")
    XN, terminal_info = terminal_set_for(system, K, W, X, U, terminal_set, verify=verify_terminal_set,
                                         where="disturbance_feedback_mpc")
    _refuse_above(predicted_variables(system.nx, system.nu, N, W, X, U, XN), max_variables, system.nx, N,
                  f"with the terminal set's {XN.n_constraints} rows")
    nx = system.nx
    A, B = system.A, system.B

    b = DeclarationBuilder("disturbance_feedback_mpc")
    x0, _ = b.initial_state(nx)
    hw = b.parameter("w_offsets", W.b, set_normals=W.A)
    hN = b.parameter("terminal_offsets", XN.b)
    xr = b.parameter("x_ref", np.zeros(nx) if x_ref is None else np.ravel(x_ref))
    vs, Ms, xbar, D = policy_prediction(b, A, B, x0, N)

    robust = RobustRows(b, W, hw)
    robust_rows = robust.add

    if X is not None:
        b.leq(X.A @ x0, X.b)  # x_0 ∈ X
        for k in range(1, N):
            robust_rows(X.A, X.b, xbar[k], [(j, D(k, j)) for j in range(k)])
    robust_rows(XN.A, hN, xbar[N], [(j, D(N, j)) for j in range(N)])
    b.leq(U.A @ vs[0], U.b)  # u_0 = v_0 is not a policy (x_t is measured)
    for k in range(1, N):
        robust_rows(U.A, U.b, vs[k], [(j, Ms[(k, j)]) for j in range(k)])

    policy_cost_and_outputs(b, [x - xr for x in xbar], vs, Ms, Q, R, P, robust.duals, regularization)
    return b.build({"formulation": "disturbance feedback MPC (2.29), dual form of Example 2.2",
                    "N": N, "terminal_cost": "LQR Riccati matrix P",
                    "terminal_set": terminal_info + " (LQR K if K is None)",
                    "regularization": regularization,
                    "w_representation": robust.representation,
                    "dual_blocks": len(robust.duals)}, policy_blocks=sorted(Ms), horizon=N)

