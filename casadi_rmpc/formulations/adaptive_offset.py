"""Chapter 6, Algorithm 4: robust adaptive MPC for x+ = A x + B u + E θ_t + w (6.1).

The tractable problem (6.15): the disturbance-feedback policy (6.14) on d_k = w_k + E θ_k, the
nominal prediction with θ̄ = 0, every state, input and terminal row robust over w_k ∈ W and over
the predicted Feasible Parameter Sets θ_k ∈ Θ_{k|t} (6.12), the terminal set (6.16).

The Appendix dualizes over the stacked set of w + E θ (6.27). W and Θ_{k|t} are independent, so
the worst case splits exactly: h_{W ⊕ EΘ}(a) = h_W(a) + h_Θ(E'a). W is dualized by ``RobustRows``
and Θ_{k|t} by ``ParametricSupport``. Θ_{k|t} is a polytope {T θ <= c_k} with fixed normals T and
offsets c_k as parameters (``theta_offsets``, one row per stage), so a learned set is a parameter
update of this one declaration. The growing sets of (6.7) fit too: T is then the current rows
and the declaration is rebuilt when their number changes (what the text's form costs).
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from .._validate import as_matrix
from ..errors import EmptySetError, InvalidArgumentError
from ..sets import as_polytope, maximal_robust_positive_invariant
from ._common import check_gain, check_lti, check_set, check_weights
from ._duality import ParametricSupport, RobustRows, abs_bound, opposite_pairs
from .declaration import Declaration, DeclarationBuilder
from .disturbance_feedback import policy_cost_and_outputs, policy_prediction
from .simple_lpv import terminal_cost_matrix

__all__ = ["offset_terminal_set", "offset_adaptive_mpc"]


def offset_terminal_set(system, K, W, E, Omega, X, U, max_iter: int = 200):
    """X_N of (6.16): the maximal RPI set of x+ = (A + BK) x + w + E θ for all w ∈ W, θ ∈ Ω,
    inside {x : (x, Kx) ∈ Z}. Raises EmptySetError when no such set exists (W ⊕ EΩ too large
    for this K)."""
    d_set = W + as_polytope(Omega, "Omega").affine_map(as_matrix(E, "E"))
    try:
        return maximal_robust_positive_invariant(system, K, X=X, U=U, W=d_set, max_iter=max_iter).set
    except EmptySetError as exc:
        raise EmptySetError(f"(6.16) is empty: no RPI set under this K for w ∈ W, θ ∈ Ω inside X ({exc})") from None


def offset_adaptive_mpc(system, K, W, X, U, *, E, Omega, N: int, Q, R, P=None, theta_normals=None,
                        terminal_set=None, regularization: float = 1e-3) -> Declaration:
    """Problem (6.15) with the dual reformulation (6.27), declared once.

    ``theta_normals``: the normals T of the predicted parameter sets Θ_{k|t} = {T θ <= c_k}
    (default: the box [I; -I]); ``theta_offsets`` (N x rows(T), stage-major) is a parameter,
    defaulting to Ω's offsets on T. Terminal set: (6.16) under u = K x; terminal cost: the
    Lyapunov solution of Assumption 6.4 with equality. Stage cost ℓ = x̄'Q x̄ + v'R v
    (Assumption 6.3; the text's P, R). ``regularization`` as in ``disturbance_feedback_mpc``.
    """
    system = check_lti(system)
    N, Q, R, _ = check_weights(system, N, Q, R, np.eye(system.nx))
    K = check_gain(system, K)
    W = check_set(W, "W", system.nx)
    X, U = check_set(X, "X", system.nx), check_set(U, "U", system.nu)
    E = as_matrix(E, "E", rows=system.nx)
    Omega = check_set(Omega, "Omega", E.shape[1])
    p = E.shape[1]
    T = np.vstack([np.eye(p), -np.eye(p)]) if theta_normals is None else as_matrix(theta_normals, "theta_normals", cols=p)
    if not np.all(np.isfinite(Omega.support(T))):
        raise InvalidArgumentError("Omega is unbounded along a parameter-set normal")
    A, B = system.A, system.B
    P = terminal_cost_matrix(A + B @ K, Q, R, K) if P is None else check_weights(system, N, Q, R, P)[3]
    XN = offset_terminal_set(system, K, W, E, Omega, X, U) if terminal_set is None else \
        check_set(terminal_set, "terminal_set", system.nx)

    b = DeclarationBuilder("offset_adaptive_mpc")
    x0, _ = b.initial_state(system.nx)
    hw = b.parameter("w_offsets", W.b, set_normals=W.A)
    c = b.parameter("theta_offsets", np.tile(Omega.support(T), N))
    hN = b.parameter("terminal_offsets", XN.b)
    vs, Ms, xbar, D = policy_prediction(b, A, B, x0, N)
    robust = RobustRows(b, W, hw)
    theta = [ParametricSupport(b, T, c[k * len(T):(k + 1) * len(T)], f"theta{k}") for k in range(N)]
    # W and Θ_{j|t} boxes with E diagonal: W ⊕ EΘ_{j|t} is one box (centre m_W + E m_j, radius
    # r_W + |E| r_j), so one |a| auxiliary per row pair and stage serves both worst cases
    merged = robust.box is not None and theta[0].box is not None and E.shape[0] == p and \
        np.allclose(E, np.diag(np.diag(E)))
    aux = []

    def merged_rows(H, h, nominal, coeff):
        for r, s in opposite_pairs(H):
            lhs_r = ca.mtimes(ca.DM(H[r:r + 1]), nominal)
            lhs_s = -lhs_r
            for j, Cj in coeff:
                a = ca.mtimes(ca.SX(Cj).T, ca.DM(H[r]))
                abs_a = abs_bound(b, a, f"d_abs_{len(aux)}", aux)
                centre = robust.center + ca.mtimes(ca.DM(E), theta[j].center)
                radius = robust.radius + ca.mtimes(ca.DM(np.abs(E)), theta[j].radius)
                lhs_r = lhs_r + ca.dot(centre, a) + ca.dot(radius, abs_a)
                lhs_s = lhs_s - ca.dot(centre, a) + ca.dot(radius, abs_a)
            b.leq(lhs_r - h[r], 0.0)
            if s is not None:
                b.leq(lhs_s - h[s], 0.0)

    def split_rows(H, h, nominal, coeff):
        """H (nominal + Σ_j C_j (w_j + E θ_j)) <= h for all w_j ∈ W, θ_j ∈ Θ_{j|t}."""
        H = np.asarray(H, float)
        extra = [0.0] * H.shape[0]
        for r, s in opposite_pairs(H):
            up = dn = 0.0
            for j, Cj in coeff:  # worst case of θ_j: h_Θ(E' C_j' H_r) and its opposite
                a = ca.mtimes(ca.DM(E.T), ca.mtimes(ca.SX(Cj).T, ca.DM(H[r])))
                hu, hd = theta[j].pair(a)
                up, dn = up + hu, dn + hd
            extra[r] = up
            if s is not None:
                extra[s] = dn
        robust.add(H, h, nominal, coeff, extra)

    rows = merged_rows if merged else split_rows

    b.leq(X.A @ x0, X.b)  # x_t ∈ X (measured)
    for k in range(1, N):
        rows(X.A, X.b, xbar[k], [(j, D(k, j)) for j in range(k)])
    rows(XN.A, hN, xbar[N], [(j, D(N, j)) for j in range(N)])
    b.leq(U.A @ vs[0], U.b)  # (6.17): u_t = v_t
    for k in range(1, N):
        rows(U.A, U.b, vs[k], [(j, Ms[(k, j)]) for j in range(k)])

    duals = aux + robust.duals + [d for s in theta for d in s.duals]
    policy_cost_and_outputs(b, xbar, vs, Ms, Q, R, P, duals, regularization)
    return b.build({"formulation": "robust adaptive MPC (6.15), dual form (6.27)", "N": N,
                    "theta_normals": T.tolist(), "theta_rows": len(T),
                    "theta_representation": ("box, merged with W (one closed-form dual)" if merged else
                                             "box (closed-form dual)" if theta[0].box is not None else "H-polytope (LP dual)"),
                    "terminal_set": "given" if terminal_set is not None else "(6.16): maximal RPI for W ⊕ EΩ under u = Kx",
                    "terminal_cost": "Assumption 6.4 with equality", "regularization": regularization,
                    "dual_blocks": len(duals)}, policy_blocks=sorted(Ms))
