"""Output-feedback tube MPC on a shrinking horizon (§9.3.2, following [46]): sets (9.9)-(9.11),
the initial estimate (9.14) and problem (9.12).

Observer ê⁺ = Aê + Bu + L(y - ê), policy u = ū + K(ê - ē). Two errors, each kept in a robust
invariant set: the estimation error δe^est = e - ê in R^est, the mRPI set of (9.10)
δ⁺ = (A - L)δ + w - Lv, and the control error δe^con = ê - ē in R^con, the mRPI set of (9.11)
δ⁺ = (A + BK)δ + Lδ^est + Lv with δ^est ∈ R^est. Both use the learned noise support V̂(n).

Problem (9.12) at time t over the remaining horizon N_r = T - t is declared **once**, for the
whole task, with horizon T: stages k < N_r carry ē_k ∈ Ē(n), stages k >= N_r carry ē_k = 0
(the terminal condition ē_{N_r} = 0, after which ū_k = 0 is forced by the dynamics and the
cost of those stages vanishes: exactly (9.12) for N_r). Which stages are free is a parameter
(the per-stage offsets ``stage_offsets``, zero for pinned stages), and so are the offsets of
Ē(n), Ū(n) and R^con(n) on fixed normals: a new t or a new V̂(n) is a parameter update, never a
new solver. Only a new *shape* (normals) of the sets needs a new declaration; with box E, U and
V̂ and diagonal K and L (the catch of Ch. 9) every set is a box and that never happens.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from ..errors import EmptySetError, InvalidArgumentError
from ..sets import Polytope, minimal_rpi_outer
from ..systems import LTISystem
from ..systems.lti import spectral_radius
from ._common import check_gain, check_lti, check_set, check_weights, stage_cost
from .declaration import Declaration, DeclarationBuilder, quad

__all__ = ["OutputFeedbackTubeSets", "output_feedback_tube_sets", "initial_estimate",
           "output_feedback_tube_mpc", "stage_offsets"]


@dataclass
class OutputFeedbackTubeSets:
    """R^est (9.10), R^con (9.11), Ē = E ⊖ (R^est ⊕ R^con) (9.9a), Ū = U ⊖ K R^con (9.9b)."""

    R_est: Polytope
    R_con: Polytope
    E_bar: Polytope
    U_bar: Polytope
    info: dict = field(default_factory=dict)

    @property
    def feasible(self) -> bool:
        """Both tightened sets are non-empty (else Def. 9.1's (P2) at t = 0)."""
        return not (self.E_bar.is_empty or self.U_bar.is_empty)


def _mrpi(A_cl: np.ndarray, D: Polytope, epsilon: float):
    """mRPI outer ε-approximation of δ⁺ = A_cl δ + d, d ∈ D (Raković et al. 2005)."""
    n = A_cl.shape[0]
    res = minimal_rpi_outer(LTISystem(A_cl, np.zeros((n, 1))), np.zeros((1, n)), D, epsilon=epsilon, max_iter=5000)
    if not res.is_invariant:
        raise EmptySetError("the mRPI approximation could not be verified invariant")
    return res


def _canonical(P: Polytope) -> Polytope:
    """Without redundant rows; a box in ``Box`` row order, so that the sets of every V̂(n) share
    their normals row by row (their offsets are solver parameters)."""
    P = P.remove_redundancy()
    B = P.bounding_box()
    return B if B.issubset(P, tol=1e-9) else P


def output_feedback_tube_sets(system, K, L, E, U, V, W=None, *, epsilon: float = 1e-4) -> OutputFeedbackTubeSets:
    """The sets of §9.3.2 for observer gain L, feedback gain K, state set E, input set U, noise
    support V (the learned V̂(n)) and model uncertainty W (None: none, as in (9.18)).

    The sets are the mRPI outer ε-approximations (ε in the ∞-norm); they are kept on their own
    normals (for boxes: exact boxes)."""
    system = check_lti(system)
    n = system.nx
    K = check_gain(system, K)
    L = np.atleast_2d(np.asarray(L, float))
    if L.shape != (n, n):
        raise InvalidArgumentError(f"L must be {n} x {n} (y = e + v); got {L.shape}")
    A_est = system.A - L
    rho = spectral_radius(A_est)
    if rho >= 1:
        raise InvalidArgumentError(f"L: A - L has spectral radius {rho:.4g} >= 1 (the observer must be Schur)")
    E, U = check_set(E, "E", n), check_set(U, "U", system.nu)
    V = check_set(V, "V", n)
    W = check_set(W, "W", n, allow_none=True)
    d_est = V.affine_map(-L)  # (9.10): w - L v
    if W is not None:
        d_est = d_est.minkowski_sum(W)
    est = _mrpi(A_est, d_est, epsilon)
    R_est = _canonical(est.set)
    d_con = R_est.minkowski_sum(V).affine_map(L)  # (9.11): L δ^est + L v
    con = _mrpi(system.A + system.B @ K, d_con, epsilon)
    R_con = _canonical(con.set)
    # P ⊖ S on P's own rows is exactly {H x <= h - h_S(H)}: Ē and Ū keep E's and U's normals for
    # every V̂(n) (possibly empty: then b is inconsistent, and ``feasible`` says so)
    E_bar = Polytope(E.A, E.b - R_est.support(E.A) - R_con.support(E.A))
    U_bar = Polytope(U.A, U.b - R_con.affine_map(K).support(U.A))
    info = {"R_est": {"terms": est.iterations, "alpha": est.info.get("alpha")},
            "R_con": {"terms": con.iterations, "alpha": con.info.get("alpha")}, "epsilon": epsilon}
    return OutputFeedbackTubeSets(R_est, R_con, E_bar, U_bar, info)


def initial_estimate(R_est: Polytope, E_init: Polytope, preferred=None) -> np.ndarray:
    """(9.14): an initial observer state ê_0 with e_0 - ê_0 ∈ R^est for every e_0 ∈ E_init.

    As printed, (9.14) reads ê_0 ∈ -(R^est ⊖ E): with E the whole state set this is empty for any
    useful R^est. The set that makes the statement work is the set of initial errors E_tr:
    e_0 - ê_0 ∈ R^est for all e_0 ∈ E_tr  ⟺  -ê_0 ∈ R^est ⊖ E_tr  ⟺  ê_0 ∈ -(R^est ⊖ E_tr).
    Of that set we take the point nearest ``preferred`` (default the origin) in the 1-norm (for a
    box: per axis), the one that leaves (9.12) the most room. Raises EmptySetError if the set is empty (E_tr does not
    fit in a translate of R^est: then no a-priori estimate bounds the initial error)."""
    S = R_est.pontryagin_difference(E_init)
    if S.is_empty:
        raise EmptySetError("(9.14): R^est ⊖ E_tr is empty (the initial-error set is larger than R^est)")
    S = S.affine_map(-np.eye(S.dim))
    c = np.zeros(S.dim) if preferred is None else np.asarray(preferred, float)
    from scipy.optimize import linprog

    # min Σ s  s.t.  A x <= b,  -s <= x - c <= s
    n = S.dim
    I = np.eye(n)
    A_ub = np.vstack([np.hstack([S.A, np.zeros((S.n_constraints, n))]), np.hstack([I, -I]), np.hstack([-I, -I])])
    b_ub = np.concatenate([S.b, c, -c])
    res = linprog(np.r_[np.zeros(n), np.ones(n)], A_ub=A_ub, b_ub=b_ub, bounds=[(None, None)] * (2 * n),
                  method="highs")
    if res.status != 0:
        raise EmptySetError(f"(9.14): no initial estimate found ({res.message})")
    return res.x[:n]


def stage_offsets(sets: OutputFeedbackTubeSets, T: int, remaining: int, state_set=None) -> np.ndarray:
    """The ``stage_offsets`` parameter for remaining horizon N_r: the offsets of the nominal
    state set (Ē, or ``state_set`` if given) for the stages k < N_r, zero (ē_k = 0) for k >= N_r."""
    if not 1 <= remaining <= T:
        raise InvalidArgumentError(f"remaining horizon {remaining} must be in 1..{T}")
    S = sets.E_bar if state_set is None else state_set
    h = np.zeros((T, S.n_constraints))
    h[:remaining] = S.b
    return h.ravel()


def output_feedback_tube_mpc(system, K, sets: OutputFeedbackTubeSets, *, T: int, Q, R, P=None) -> Declaration:
    """Problem (9.12) for the whole shrinking horizon (see the module docstring).

    Parameters: ``x_meas`` = ê_t, ``stage_offsets`` (T x rows of Ē, see ``stage_offsets``),
    ``input_offsets`` (Ū), ``tube_offsets`` (R^con). Decision variables ē_t and ū_0..ū_{T-1};
    output ``u0`` is (9.13), u = ū_0 + K(ê_t - ē_0). The terminal cost Q(ē_T) of (9.12) is
    ē_T' P ē_T with P the LQR matrix (zero on the terminal constraint ē_T = 0; kept so that the
    declaration is a QP with a definite Hessian in ē)."""
    system = check_lti(system)
    T, Q, R, P = check_weights(system, T, Q, R, P)
    K = check_gain(system, K)
    if not sets.feasible:
        raise EmptySetError("(9.9): Ē(n) or Ū(n) is empty; (9.12) has no solution for this V̂(n)")
    Eb, Ub, Rc = sets.E_bar, sets.U_bar, sets.R_con
    b = DeclarationBuilder("output_feedback_tube_mpc")
    e_hat, _ = b.initial_state(system.nx)
    hE = b.parameter("stage_offsets", np.tile(Eb.b, T))
    hU = b.parameter("input_offsets", Ub.b, set_normals=Ub.A)
    hR = b.parameter("tube_offsets", Rc.b, set_normals=Rc.A)
    m = Eb.n_constraints
    e = b.variable("ebar_0", system.nx)
    b.leq(Rc.A @ (e_hat - e) - hR, 0.0)  # ê_t - ē_t ∈ R^con(n)
    e0, us, es = e, [], [e]
    for k in range(T):
        u = b.variable(f"ubar_{k}", system.nu)
        us.append(u)
        b.leq(Eb.A @ e - hE[k * m:(k + 1) * m], 0.0)  # ē_k ∈ Ē(n), or ē_k = 0 after the horizon
        b.leq(Ub.A @ u - hU, 0.0)  # ū_k ∈ Ū(n)
        b.cost += stage_cost(e, u, Q, R)
        e = system.A @ e + system.B @ u
        es.append(e)
    b.equal(e)  # ē_T = 0
    b.cost += quad(e, P)
    b.outputs["u0"] = us[0] + K @ (e_hat - e0)  # (9.13)
    b.outputs["ebar"] = ca.vertcat(*es)
    b.outputs["ubar"] = ca.vertcat(*us)
    return b.build({"formulation": "output-feedback tube MPC (9.12), shrinking horizon [46]", "T": T,
                    "K": K.tolist(), "stage_cost": "ē'Qē + ū'Rū", "terminal": "ē_T = 0",
                    "shrinking": "stages k >= N_r pinned to ē_k = 0 through stage_offsets", **sets.info})
