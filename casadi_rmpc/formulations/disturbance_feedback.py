"""Disturbance-feedback robust MPC [54, 55], problem (2.29), policy (2.27)-(2.28).

Every robust constraint c_i(x_0, v) + Σ_j a_ij(M)^T w_j <= b_i for all w_j ∈ W = {H_w w <= h_w}
is replaced by its LP dual, exactly as in Example 2.2 ((2.33)-(2.38)), stage by stage:

    c_i + Σ_j h_w^T λ_ij <= b_i,   H_w^T λ_ij = a_ij(M),   λ_ij >= 0.

Because W^N is a product set the dual splits per stage j, which keeps the QP small; for a box W
the dual has the closed form c^T a + r^T |a| and opposite rows share one |a| auxiliary, and stages
whose coefficient does not depend on M need no auxiliary at all. h_w is a parameter
(``w_offsets``): a learned support (Ch. 7) updates the QP without rebuilding it.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from .._validate import as_positive_int
from ..sets import maximal_robust_positive_invariant
from ._common import check_lti, check_set, check_weights, stage_cost
from .declaration import DeclarationBuilder, QPDeclaration, quad

__all__ = ["disturbance_feedback_mpc"]


def disturbance_feedback_mpc(system, W, X, U, N: int, Q, R, P=None, terminal_set=None, K=None,
                             regularization: float = 1e-4, x_ref=None) -> QPDeclaration:
    """Problem (2.29) with the LP-duality reformulation of Example 2.2.

    X may be None (no state constraints along the horizon, as in Example 2.2). The terminal set
    defaults to the maximal RPI set under u = K x (K = LQR gain); terminal cost x̄' P x̄ with P the
    LQR Riccati matrix. The cost (nominal, (2.29)) does not involve M or the multipliers, so its
    Hessian is only semidefinite: ``regularization`` adds ε(‖M‖² + ‖λ‖²) (ε = 1e-4 by default),
    which leaves the feasible set — hence the ROA and the robustness — unchanged and makes the QP
    strictly convex for active-set solvers (daqp, qrqp). Parameters: ``x0``, ``w_offsets``.
    """
    system = check_lti(system)
    N, Q, R, P = check_weights(system, N, Q, R, P)
    W = check_set(W, "W", system.nx)
    X = check_set(X, "X", system.nx, allow_none=True)
    U = check_set(U, "U", system.nu)
    if terminal_set is None:
        if X is None:
            raise ValueError("terminal_set is required when X is None")
        K = system.lqr(Q, R)[0] if K is None else K
        terminal_set = maximal_robust_positive_invariant(system, K, X, U, W).set
    XN = check_set(terminal_set, "terminal_set", system.nx)
    N = as_positive_int(N, "N")
    nx, nu = system.nx, system.nu
    A, B = system.A, system.B
    Hw = W.A
    nhw = Hw.shape[0]

    b = DeclarationBuilder("disturbance_feedback_mpc")
    x0, _ = b.initial_state(nx)
    hw = b.parameter("w_offsets", W.b)
    hN = b.parameter("terminal_offsets", XN.b)
    xr = b.parameter("x_ref", np.zeros(nx) if x_ref is None else np.ravel(x_ref))
    vs = [b.variable(f"v_{k}", nu) for k in range(N)]
    # M_{k,j} for 0 <= j < k <= N-1: strictly block lower triangular (2.28)
    Ms = {(k, j): ca.reshape(b.variable(f"M_{k}_{j}", nu * nx), nu, nx) for k in range(1, N) for j in range(k)}

    # Nominal prediction and the affine dependence of x_k on each w_j:
    # x_k = xbar_k + Σ_{j<k} D_kj w_j with D_kj = A^{k-1-j} + Σ_{i=j+1}^{k-1} A^{k-1-i} B M_ij.
    xbar = [x0]
    for k in range(N):
        xbar.append(A @ xbar[-1] + B @ vs[k])
    Apow = [np.linalg.matrix_power(A, i) for i in range(N + 1)]

    def D(k, j):
        out = ca.SX(ca.DM(Apow[k - 1 - j]))
        for i in range(j + 1, k):
            out = out + ca.mtimes(ca.DM(Apow[k - 1 - i] @ B), Ms[(i, j)])
        return out

    duals = []
    box = _box_template(W)
    if box is not None:  # W = {c - r <= w <= c + r}: h_W(a) = c^T a + r^T |a|
        h_up, h_lo = hw[box[0].tolist()], hw[box[1].tolist()]
        center, radius = (h_up - h_lo) / 2, (h_up + h_lo) / 2

    def robust_rows(H, h, nominal, coeff):
        """H (nominal + Σ_j C_j w_j) <= h for all w ∈ W^N, one dual block per (row, stage).

        ``h`` may be numeric or an SX parameter vector."""
        if box is None:
            for r in range(H.shape[0]):
                lhs = ca.mtimes(ca.DM(H[r:r + 1]), nominal)
                for _, Cj in coeff:
                    lam = b.variable(f"lam_{len(duals)}", nhw, lb=0.0)
                    duals.append(lam)
                    b.equal(ca.mtimes(ca.DM(Hw.T), lam) - ca.mtimes(Cj.T, ca.DM(H[r])))
                    lhs = lhs + ca.dot(hw, lam)
                b.leq(lhs - h[r], 0.0)
            return
        # Box W: the dual of each (row, stage) is |a| (Example 2.2's λ^u - λ^l = a), and a row and
        # its opposite (H_s = -H_r) share it, so one auxiliary t >= |a| serves both.
        for r, s_ in _opposite_pairs(H):
            lhs_r = ca.mtimes(ca.DM(H[r:r + 1]), nominal)
            lhs_s = -lhs_r
            for _, Cj in coeff:
                a = ca.mtimes(Cj.T, ca.DM(H[r]))
                if a.is_constant():
                    abs_a = ca.DM(np.abs(np.asarray(ca.evalf(a)).ravel()))
                else:
                    abs_a = b.variable(f"t_{len(duals)}", nx)  # t >= |a| implies t >= 0
                    duals.append(abs_a)
                    b.leq(a - abs_a, 0.0)
                    b.leq(-a - abs_a, 0.0)
                lhs_r = lhs_r + ca.dot(center, a) + ca.dot(radius, abs_a)
                lhs_s = lhs_s - ca.dot(center, a) + ca.dot(radius, abs_a)
            b.leq(lhs_r - h[r], 0.0)
            if s_ is not None:
                b.leq(lhs_s - h[s_], 0.0)

    if X is not None:
        b.leq(X.A @ x0, X.b)  # x_0 ∈ X
        for k in range(1, N):
            robust_rows(X.A, X.b, xbar[k], [(j, D(k, j)) for j in range(k)])
    robust_rows(XN.A, hN, xbar[N], [(j, D(N, j)) for j in range(N)])
    b.leq(U.A @ vs[0], U.b)  # u_0 = v_0 is not a policy (x_t is measured)
    for k in range(1, N):
        robust_rows(U.A, U.b, vs[k], [(j, Ms[(k, j)]) for j in range(k)])

    for k in range(N):
        b.cost += stage_cost(xbar[k] - xr, vs[k], Q, R)
    b.cost += quad(xbar[N] - xr, P)
    if regularization > 0:
        for M in Ms.values():
            b.cost += regularization * ca.sumsqr(M)
        for lam in duals:
            b.cost += regularization * ca.sumsqr(lam)
    b.outputs["u0"] = vs[0]
    b.outputs["v"] = ca.vertcat(*vs)
    b.outputs["M"] = ca.vertcat(*[ca.vec(M) for M in Ms.values()]) if Ms else ca.SX(0, 1)
    return b.build({"formulation": "disturbance feedback MPC (2.29), dual form of Example 2.2",
                    "N": N, "terminal_cost": "LQR Riccati matrix P",
                    "terminal_set": "maximal RPI under u = Kx (LQR K)" if K is not None else "given",
                    "regularization": regularization, "M_blocks": sorted(Ms),
                    "w_representation": "box (closed-form dual)" if box is not None else "H-polytope (LP dual)",
                    "dual_blocks": len(duals)})


def _box_template(W):
    """Indices (upper rows, lower rows) if W's normals are exactly +e_i and -e_i, else None."""
    n = W.dim
    if W.n_constraints != 2 * n:
        return None
    up, lo = [], []
    for i in range(n):
        e = np.eye(n)[i]
        iu = np.flatnonzero(np.all(np.abs(W.A - e) < 1e-12, axis=1))
        il = np.flatnonzero(np.all(np.abs(W.A + e) < 1e-12, axis=1))
        if len(iu) != 1 or len(il) != 1:
            return None
        up.append(int(iu[0]))
        lo.append(int(il[0]))
    return np.array(up), np.array(lo)


def _opposite_pairs(H):
    """Pairs (r, s) of rows with H_s = -H_r; unmatched rows as (r, None)."""
    used, pairs = set(), []
    for r in range(H.shape[0]):
        if r in used:
            continue
        match = [s for s in range(r + 1, H.shape[0]) if s not in used and np.allclose(H[s], -H[r], atol=1e-12)]
        s = match[0] if match else None
        used.update({r} | ({s} if s is not None else set()))
        pairs.append((r, s))
    return pairs
