"""Chapter 3: a simple robust MPC for LPV systems, with an adaptive horizon.

* Net-additive uncertainty w̃ = Δ_A x + Δ_B u + w bounded by w̃_max (2.57), over the vertices of
  P_A, P_B, X, U and W, in a chosen vector norm (∞ by default: W̃ is then a box, whose dual is
  closed-form in the disturbance-feedback QP).
* Policy (3.3): disturbance feedback on w̃ with the nominal model (Ā, B̄).
* Terminal set (3.5): the maximal RPI set of the LPV closed loop under u = K x (exact uncertainty).
* N_t = 1: (3.6a) robustified exactly over every vertex pair (A_j, B_j) and W; (3.7).
  N_t >= 2: (3.6b) with the net-additive set W̃; (3.7).
* (3.8) is declared once for every N_t ∈ {1..N}; (3.9)-(3.10) pick the cheapest feasible one.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg

from .._validate import as_matrix, as_positive_int, as_psd
from ..errors import InvalidArgumentError, UnstableSystemError, UnverifiedSetError
from ..sets import Box, Polytope, maximal_robust_positive_invariant
from ..systems import LPVSystem
from ..systems.lti import spectral_radius
from ._common import check_set, stage_cost
from .bank import DeclarationBank
from .declaration import DeclarationBuilder, QPDeclaration, quad
from .disturbance_feedback import disturbance_feedback_mpc

__all__ = ["net_additive_bound", "terminal_cost_matrix", "one_step_vertex_mpc", "SimpleRobustMPC",
           "simple_robust_mpc"]

_NORMS = {"inf": (np.inf, np.inf), "1": (1, 1), "2": (2, 2)}


def net_additive_bound(system: LPVSystem, W, X, U, norm: str = "inf") -> float:
    """w̃_max of (2.57c): max over vertices of ||Δ_A||_p ||x||_max + ||Δ_B||_p ||u||_max + ||w||_max.

    Norms of a convex set are maximized at its vertices, and the induced norms are convex in Δ,
    so evaluating at the vertex matrices and set vertices is exact for (2.57c).
    """
    if norm not in _NORMS:
        raise InvalidArgumentError(f"norm {norm!r} unknown; valid: {sorted(_NORMS)}")
    p_vec, p_mat = _NORMS[norm]
    xmax = max(np.linalg.norm(v, p_vec) for v in X.vertices)
    umax = max(np.linalg.norm(v, p_vec) for v in U.vertices)
    wmax = max(np.linalg.norm(v, p_vec) for v in W.vertices)
    dA = max(np.linalg.norm(d, p_mat) for d in system.delta_A)
    dB = max(np.linalg.norm(d, p_mat) for d in system.delta_B)
    return float(dA * xmax + dB * umax + wmax)


def terminal_cost_matrix(A_cl: np.ndarray, Q: np.ndarray, R: np.ndarray, K: np.ndarray) -> np.ndarray:
    """The terminal weight P solving A_cl' P A_cl - P + (Q + K' R K) = 0: (3.15) with equality."""
    rho = spectral_radius(A_cl)
    if rho >= 1:
        raise UnstableSystemError(f"K: Ā + B̄K has spectral radius {rho:.4g} >= 1; (3.15) has no solution")
    return scipy.linalg.solve_discrete_lyapunov(A_cl.T, Q + K.T @ R @ K)


def one_step_vertex_mpc(system: LPVSystem, W, X, U, *, Q, R, P, terminal_set) -> QPDeclaration:
    """(3.8) with N_t = 1: (3.6a) for every vertex pair (A_j, B_j) and all w ∈ W, (3.7), x_t ∈ X."""
    b = DeclarationBuilder("simple_rmpc_N1")
    x0, _ = b.initial_state(system.nx)
    u = b.variable("u_0", system.nu)
    XN = terminal_set
    hN = b.parameter("terminal_offsets", XN.b)
    hW = W.support(XN.A)
    b.leq(X.A @ x0, X.b)
    b.leq(U.A @ u, U.b)  # (3.7)
    for A, B in system.vertex_pairs:  # (3.6a): exact over the vertices, affine in (x, u)
        b.leq(XN.A @ (A @ x0 + B @ u) + hW - hN, 0.0)
    xbar1 = system.nominal.A @ x0 + system.nominal.B @ u
    b.cost += stage_cost(x0, u, Q, R) + quad(xbar1, P)
    b.outputs["u0"] = u
    b.outputs["v"] = u
    return b.build({"formulation": "Ch. 3 simple robust MPC, N_t = 1 (3.6a)", "N": 1})


@dataclass
class SimpleRobustMPC:
    """The bank of (3.8) declarations for N_t = 1..N and the offline data they share."""

    declarations: list  # index N_t - 1
    terminal_set: Polytope
    w_tilde_max: float
    norm: str
    K: np.ndarray
    P: np.ndarray  # terminal weight (3.15)
    info: dict

    @property
    def bank(self):
        """The declarations as a DeclarationBank (selection: the cheapest feasible horizon, (3.9))."""
        return DeclarationBank(self.declarations, selection="cheapest feasible horizon (3.9)")


def simple_robust_mpc(system: LPVSystem, K, W, X, U, *, N: int, Q, R, P=None, norm: str = "inf",
                      terminal_set=None, max_iter: int = 200) -> SimpleRobustMPC:
    """Declare (3.8) for every horizon N_t ∈ {1..N} (Chapter 3).

    Q, R: stage weights of ℓ(x, u) = x'Qx + u'Ru; the terminal weight P defaults to the solution of (3.15) with
    equality; the terminal set defaults to the maximal RPI set (3.5) of the LPV closed loop.
    Only the ∞-norm gives a box W̃ (the form the disturbance-feedback QP dualizes in closed form);
    other norms are rejected until their dual cones are implemented.
    """
    if not isinstance(system, LPVSystem):
        raise InvalidArgumentError(f"system must be an LPVSystem; got {type(system).__name__}")
    if norm != "inf":
        raise InvalidArgumentError(f"norm {norm!r}: only 'inf' is implemented (a box W̃)")
    N = as_positive_int(N, "N")
    K = as_matrix(K, "K", rows=system.nu, cols=system.nx)
    Q = as_psd(Q, "Q", system.nx)
    R = as_psd(R, "R", system.nu)
    W = check_set(W, "W", system.nx)
    X, U = check_set(X, "X", system.nx), check_set(U, "U", system.nu)
    nominal = system.nominal
    A_cl = nominal.A + nominal.B @ K
    P = terminal_cost_matrix(A_cl, Q, R, K) if P is None else as_psd(P, "P", system.nx)
    info = {}
    if terminal_set is None:
        res = maximal_robust_positive_invariant(system, K, X=X, U=U, W=W, max_iter=max_iter)
        if not res.is_invariant:
            raise UnverifiedSetError("the LPV maximal RPI terminal set (3.5) did not converge to a verified set")
        terminal_set = res.set
        info["terminal_set"] = {"iterations": res.iterations, "verified_invariant": res.is_invariant}
    XN = check_set(terminal_set, "terminal_set", system.nx)
    w_tilde = net_additive_bound(system, W, X, U, norm)
    W_tilde = Box(-w_tilde * np.ones(system.nx), w_tilde * np.ones(system.nx))
    decls = [one_step_vertex_mpc(system, W, X, U, Q=Q, R=R, P=P, terminal_set=XN)]
    for Nt in range(2, N + 1):
        d = disturbance_feedback_mpc(nominal, None, W_tilde, X, U, N=Nt, Q=Q, R=R, P=P, terminal_set=XN)
        decls.append(d)
    info.update({"w_tilde_max": w_tilde, "norm": norm, "P": "solves (3.15) with equality"})
    return SimpleRobustMPC(decls, XN, w_tilde, norm, K, P, info)
