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

import casadi as ca
import numpy as np
import scipy.linalg

from .._validate import as_matrix, as_positive_int, as_psd
from ..errors import InvalidArgumentError, UnstableSystemError, UnverifiedSetError
from ..sets import Box, Polytope, is_robust_invariant, maximal_robust_positive_invariant
from ..systems import LPVSystem
from ..systems.lti import spectral_radius
from ._common import check_set, stage_cost
from .bank import DeclarationBank
from .declaration import Declaration, DeclarationBuilder, quad
from .disturbance_feedback import disturbance_feedback_mpc

__all__ = ["net_additive_bound", "net_additive_bound_of", "terminal_cost_matrix", "one_step_vertex_mpc", "vertex_vector", "SimpleRobustMPC",
           "simple_robust_mpc"]

_NORMS = {"inf": (np.inf, np.inf), "1": (1, 1), "2": (2, 2)}


def net_additive_bound(system: LPVSystem, W, X, U, norm: str = "inf") -> float:
    """w̃_max of (2.57c): max over vertices of ||Δ_A||_p ||x||_max + ||Δ_B||_p ||u||_max + ||w||_max.

    Norms of a convex set are maximized at its vertices, and the induced norms are convex in Δ,
    so evaluating at the vertex matrices and set vertices is exact for (2.57c).
    """
    return net_additive_bound_of(system.delta_A, system.delta_B, W, X, U, norm)


def net_additive_bound_of(delta_A, delta_B, W, X, U, norm: str = "inf") -> float:
    """(2.57c) from vertex perturbations given as arrays (k, nx, nx) and (k, nx, nu), e.g. those
    of a learned parameter set (§6.7), without building an LPVSystem."""
    if norm not in _NORMS:
        raise InvalidArgumentError(f"norm {norm!r} unknown; valid: {sorted(_NORMS)}")
    p_vec, p_mat = _NORMS[norm]
    xmax, umax, wmax = (float(np.linalg.norm(S.vertices, p_vec, axis=1).max()) for S in (X, U, W))
    dA, dB = (float(np.linalg.norm(np.asarray(d, float), p_mat, axis=(1, 2)).max()) for d in (delta_A, delta_B))
    return dA * xmax + dB * umax + wmax


def terminal_cost_matrix(A_cl: np.ndarray, Q: np.ndarray, R: np.ndarray, K: np.ndarray) -> np.ndarray:
    """The terminal weight P solving A_cl' P A_cl - P + (Q + K' R K) = 0: (3.15) with equality."""
    rho = spectral_radius(A_cl)
    if rho >= 1:
        raise UnstableSystemError(f"K: Ā + B̄K has spectral radius {rho:.4g} >= 1; (3.15) has no solution")
    return scipy.linalg.solve_discrete_lyapunov(A_cl.T, Q + K.T @ R @ K)


def one_step_vertex_mpc(system: LPVSystem, W, X, U, *, Q, R, P, terminal_set, learned_vertices: int | None = None) -> Declaration:
    """(3.8) with N_t = 1: (3.6a) for every vertex pair (A_j, B_j) and all w ∈ W, (3.7), x_t ∈ X.

    ``learned_vertices``: declare that many vertex pairs as the parameter ``vertex_models``
    (stacked [vec(A_j); vec(B_j)], column-major), so a learned parameter set (§6.7) updates them
    without a rebuild; its default repeats the system's pairs to fill the count."""
    b = DeclarationBuilder("simple_rmpc_N1")
    x0, _ = b.initial_state(system.nx)
    u = b.variable("u_0", system.nu)
    XN = terminal_set
    hN = b.parameter("terminal_offsets", XN.b)
    hW = W.support(XN.A)
    b.leq(X.A @ x0, X.b)
    b.leq(U.A @ u, U.b)  # (3.7)
    pairs = system.vertex_pairs
    if learned_vertices is not None:
        nx, nu = system.nx, system.nu
        n_v = as_positive_int(learned_vertices, "learned_vertices")
        default = [pairs[i % len(pairs)] for i in range(n_v)]
        vm = b.parameter("vertex_models", vertex_vector(default))
        size = nx * nx + nx * nu
        pairs = [(ca.reshape(vm[i * size:i * size + nx * nx], nx, nx), ca.reshape(vm[i * size + nx * nx:(i + 1) * size], nx, nu))
                 for i in range(n_v)]
    for A, B in pairs:  # (3.6a): exact over the vertices, affine in (x, u)
        b.leq(ca.mtimes(ca.DM(XN.A), ca.mtimes(A, x0) + ca.mtimes(B, u)) + hW - hN, 0.0)
    xbar1 = system.nominal.A @ x0 + system.nominal.B @ u
    b.cost += stage_cost(x0, u, Q, R) + quad(xbar1, P)
    b.outputs["u0"] = u
    b.outputs["v"] = u
    return b.build({"formulation": "Ch. 3 simple robust MPC, N_t = 1 (3.6a)", "N": 1,
                    "vertex_models": "parameter" if learned_vertices is not None else "constant"})


def vertex_vector(pairs) -> np.ndarray:
    """The ``vertex_models`` parameter of ``one_step_vertex_mpc``: [vec(A_j); vec(B_j)] per pair
    (column-major, CasADi's reshape order)."""
    A = np.asarray([a for a, _ in pairs], float)
    B = np.asarray([b for _, b in pairs], float)
    return np.concatenate([A.transpose(0, 2, 1).reshape(len(A), -1), B.transpose(0, 2, 1).reshape(len(B), -1)], axis=1).ravel()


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
                      terminal_set=None, max_iter: int = 200, learned_vertices: int | None = None,
                      verify_terminal_set: bool = True) -> SimpleRobustMPC:
    """Declare (3.8) for every horizon N_t ∈ {1..N} (Chapter 3).

    Q, R: stage weights of ℓ(x, u) = x'Qx + u'Ru; the terminal weight P defaults to the solution of (3.15) with
    equality; the terminal set defaults to the maximal RPI set (3.5) of the LPV closed loop, and a
    given one is checked against (3.5) unless ``verify_terminal_set`` is False.
    Only the ∞-norm gives a box W̃ (the form the disturbance-feedback QP dualizes in closed form);
    other norms are rejected until their dual cones are implemented.

    ``learned_vertices`` (§6.7): the N_t = 1 problem takes that many vertex pairs as a parameter
    (``vertex_models``) and the N_t >= 2 problems take w̃_max through ``w_offsets``, so a learned
    parameter set re-parameterizes the whole bank without a rebuild.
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
    elif verify_terminal_set:  # a given X_N must satisfy (3.5) as the computed one does
        if not is_robust_invariant(terminal_set, system, K=K, W=W, X=X, U=U):
            raise UnverifiedSetError("simple_robust_mpc: the given terminal_set does not satisfy (3.5) (robust "
                                     "invariance of the LPV closed loop under u = Kx with W, inside X, K X_N inside U); "
                                     "pass verify_terminal_set=False to use it anyway")
        info["terminal_set"] = {"given": True, "verified_invariant": True}
    else:
        info["terminal_set"] = {"given": True, "verified_invariant": None, "checked": False}
    XN = check_set(terminal_set, "terminal_set", system.nx)
    w_tilde = net_additive_bound(system, W, X, U, norm)
    W_tilde = Box(-w_tilde * np.ones(system.nx), w_tilde * np.ones(system.nx))
    decls = [one_step_vertex_mpc(system, W, X, U, Q=Q, R=R, P=P, terminal_set=XN, learned_vertices=learned_vertices)]
    for Nt in range(2, N + 1):
        # X_N is (3.5)'s set, checked above for the LPV model (not for the nominal's LQR gain)
        d = disturbance_feedback_mpc(nominal, None, W_tilde, X, U, N=Nt, Q=Q, R=R, P=P, terminal_set=XN,
                                     verify_terminal_set=False)
        decls.append(d)
    info.update({"w_tilde_max": w_tilde, "norm": norm, "P": "solves (3.15) with equality"})
    return SimpleRobustMPC(decls, XN, w_tilde, norm, K, P, info)
