"""Chapter 4, Algorithm 1: robust MPC with optimization-based constraint tightening.

The predicted state under model mismatch is split (4.3)-(4.5), (4.24) into the nominal
trajectory, terms linear in the uncertainty, and perturbation terms bounded offline. With
e_k = x_k - x̄_k and Φ(k, j) the product of the (possibly different) matrices A_Δ between stages,

    x_k = Ā x̄_{k-1} + B̄ u_{k-1} + Σ_{j<k} Ā^{k-1-j} (Δ_A x̄_j + Δ_B u_j + B̄ Δu_j)   [exact, linear]
          + w_{k-1} + Σ_{j<k-1} Φ(k, j+1) w_j                                          [t_w]
          + Σ_{j<k} (Φ(k, j+1) - Ā^{k-1-j}) (Δ_A x̄_j + Δ_B u_j + B̄ Δu_j)              [t_0: t_1, t_2, t_3]

Offline, per row i of F^x = diag(I ⊗ H^x, H_N^x) (a row at stage k touches one block row):

* t_0^i (4.27) = Σ_{d=1}^{k-1} max over products Φ of d vertex matrices of ||H_i (Φ - Ā^d)||_1;
  the maximum of a convex function over conv(products) is attained at a product of vertices, and
  the equality constraints among Δ_1, Δ_2, ... are relaxed as in the text;
* t_1 = t_0 max||Δ_A||_∞ (4.28), t_2 = t_0 max||Δ_B||_∞ (4.29), t_3 = t_0 ||B̄||_∞ (4.30);
* t_w^i (4.31) = Σ_{d=1}^{k-1} max_Φ ||H_i Φ||_1;
* t_δA, t_δB (4.12): max over Δ of ||F_i Ā_1 Δ||_1;
* or the binomial bounds (4.33)-(4.37): vertex products only up to a cut-off Ñ, and
  ||Φ - Ā^d||_∞ <= (||Ā|| + δ)^d - ||Ā||^d beyond.

The norm p of (4.10)-(4.12) is the ∞-norm (dual: the 1-norm of a row): the tightening is then
LP-representable and the QP stays a QP. Online, (4.14) is a QP in (ū, M, auxiliaries) for each
horizon N_t: (4.9a) dualized over the box or polytope W (Appendix 4.7.6), the norm terms of
(4.10) by epigraph variables, (4.13) dualized; N_t = 1 is the exact (4.9b)/(4.40) (the same
problem as Chapter 3's (3.6a)). Remark 4.1 (the text uses it in §4.5) replaces the bounds (4.12)
on the terms F_i Ā_1 Δ_A x̄ + F_i Ā_1 Δ_B ū by enumerating the uncertainty vertices.

``uncertainty``: the text's model (2.10) has constant unknown (A, B) — "time_invariant": each
vertex repeated N_t times along the horizon (Remark 4.1) and (4.12) over one Δ. "time_varying"
(vertex switching every step, as in the LPV Monte-Carlo) robustifies those terms stage by stage
(still not combinatorial: the terms are separable) and sums (4.12) over stages; t_0, t_w are
valid for both because the products Φ already range over all vertex sequences.
"""

from __future__ import annotations

import itertools
import time
from dataclasses import dataclass, field
from math import comb

import casadi as ca
import numpy as np

from .._validate import as_matrix, as_positive_int, as_psd
from ..errors import InvalidArgumentError, UnverifiedSetError
from ..sets import Polytope, maximal_robust_positive_invariant
from ..systems import LPVSystem
from ._common import check_set, stage_cost
from ._duality import RobustRows
from .bank import DeclarationBank
from .declaration import Declaration, DeclarationBuilder, quad
from .simple_lpv import one_step_vertex_mpc, terminal_cost_matrix

__all__ = ["TighteningBounds", "tightening_bounds", "optimized_tightening_mpc", "Algorithm1MPC",
           "algorithm1", "UNCERTAINTY_MODES"]

UNCERTAINTY_MODES = ("time_invariant", "time_varying")
_NORM = np.inf  # p of (4.10)-(4.12); rows use the dual 1-norm


@dataclass
class TighteningBounds:
    """Offline bounds for one horizon N̄: one entry per row of F^x (stage-ordered)."""

    N: int
    stage: np.ndarray  # stage k ∈ {1..N} of each row
    t0: np.ndarray
    t1: np.ndarray
    t2: np.ndarray
    t3: np.ndarray
    tw: np.ndarray
    tdA: np.ndarray
    tdB: np.ndarray
    method: str  # "vertex" (4.27)-(4.31) or "binomial" (4.33)-(4.37)
    cutoff: int | None
    uncertainty: str
    time_s: float
    info: dict = field(default_factory=dict)

    def to_dict(self) -> dict:
        """Plain-JSON form of the bounds."""
        return {"N": self.N, "method": self.method, "cutoff": self.cutoff, "uncertainty": self.uncertainty,
                "time_s": self.time_s, **{k: getattr(self, k).tolist()
                                          for k in ("t0", "t1", "t2", "t3", "tw", "tdA", "tdB")}}


def _row_blocks(X: Polytope, XN: Polytope, N: int):
    """The rows of F^x = diag(I_{N-1} ⊗ H^x, H_N^x), each with its block column dropped (a row
    touches only its own stage), and the stage k of each row."""
    H = [X.A] * (N - 1) + [XN.A]
    stages = np.concatenate([np.full(Hk.shape[0], k + 1) for k, Hk in enumerate(H)])
    return np.vstack(H), stages


def _vertex_products(mats: list[np.ndarray], d: int) -> np.ndarray:
    """All products of d matrices drawn (with repetition, in any order) from ``mats``, deduplicated."""
    out = [np.eye(mats[0].shape[0])]
    for _ in range(d):
        nxt = [M @ P for P in out for M in mats]
        out = list({np.round(P, 12).tobytes(): P for P in nxt}.values())
    return np.array(out)


def tightening_bounds(system: LPVSystem, X, terminal_set, *, N: int, cutoff: int | None = None,
                      uncertainty: str = "time_invariant") -> TighteningBounds:
    """Offline bounds t_w, t_1, t_2, t_3 (4.27)-(4.31) and t_δA, t_δB (4.12) for horizon N.

    ``cutoff`` = Ñ selects the binomial bounds (4.33)-(4.37): vertex products are enumerated for
    d < Ñ only (None: all, i.e. (4.27)-(4.31)). Costs n_a^d products per power d.
    """
    if not isinstance(system, LPVSystem):
        raise InvalidArgumentError(f"system must be an LPVSystem; got {type(system).__name__}")
    if uncertainty not in UNCERTAINTY_MODES:
        raise InvalidArgumentError(f"uncertainty {uncertainty!r} unknown; valid: {UNCERTAINTY_MODES}")
    N = as_positive_int(N, "N")
    if cutoff is not None:
        cutoff = as_positive_int(cutoff, "cutoff")
        if cutoff >= N:
            raise InvalidArgumentError(f"cutoff Ñ = {cutoff} must be < N = {N} (Ñ >= N is the vertex bound)")
    X = check_set(X, "X", system.nx)
    XN = check_set(terminal_set, "terminal_set", system.nx)
    t_start = time.perf_counter()
    Abar, Bbar = system.nominal.A, system.nominal.B
    F, stage = _row_blocks(X, XN, N)
    delta_A = max(np.linalg.norm(d, _NORM) for d in system.delta_A)
    delta_B = max(np.linalg.norm(d, _NORM) for d in system.delta_B)
    a_norm = np.linalg.norm(Abar, _NORM)
    exact_upto = N - 1 if cutoff is None else cutoff - 1  # d <= exact_upto by vertex enumeration
    A_vertices = [Abar + d for d in system.delta_A]
    Apow = [np.linalg.matrix_power(Abar, d) for d in range(N + 1)]
    beta0 = np.zeros((F.shape[0], N))  # per row and power d: max ||H_i (Φ - Ā^d)||_1
    betaw = np.zeros((F.shape[0], N))  # max ||H_i Φ||_1
    row_l1 = np.abs(F).sum(axis=1)
    for d in range(1, N):
        if d <= exact_upto:
            Phis = _vertex_products(A_vertices, d)  # (n_prod, nx, nx)
            HP = np.einsum("ij,pjk->pik", F, Phis)  # H_i Φ for every product
            betaw[:, d] = np.abs(HP).sum(axis=2).max(axis=0)
            beta0[:, d] = np.abs(HP - (F @ Apow[d])[None]).sum(axis=2).max(axis=0)
        else:  # (4.33)/(4.37): ||(X+Y)^d|| <= ||X^d|| + Σ_k C(d,k)||X||^{d-k}||Y||^k
            binom = sum(comb(d, k) * a_norm ** (d - k) * delta_A ** k for k in range(1, d + 1))
            beta0[:, d] = row_l1 * binom
            betaw[:, d] = row_l1 * (np.linalg.norm(Apow[d], _NORM) + binom)
    t0 = np.array([beta0[i, 1:stage[i]].sum() for i in range(F.shape[0])])
    tw = np.array([betaw[i, 1:stage[i]].sum() for i in range(F.shape[0])])

    def t_delta(parts):
        """(4.12): ||F_i Ā_1 Δ||_1 with Ā_1's block (k, j) = Ā^{k-1-j}; one Δ for the whole
        horizon (time-invariant) or the worst Δ at every stage (time-varying)."""
        out = np.zeros(F.shape[0])
        for i, (Hi, k) in enumerate(zip(F, stage)):
            per = np.array([[np.abs(Hi @ Apow[k - 1 - j] @ D).sum() for j in range(k)] for D in parts])
            out[i] = per.sum(axis=1).max() if uncertainty == "time_invariant" else per.max(axis=0).sum()
        return out

    # the affine form's Δs come from its joint vertices: taking (4.12) over each list separately
    # covers the joint set
    bounds = TighteningBounds(
        N=N, stage=stage, t0=t0, t1=t0 * delta_A, t2=t0 * delta_B, t3=t0 * np.linalg.norm(Bbar, _NORM),
        tw=tw, tdA=t_delta(system.delta_A), tdB=t_delta(system.delta_B), method="vertex" if cutoff is None else "binomial",
        cutoff=cutoff, uncertainty=uncertainty, time_s=0.0,
        info={"norm": "inf (rows: dual 1-norm)", "max_norm_delta_A": delta_A, "max_norm_delta_B": delta_B})
    bounds.time_s = time.perf_counter() - t_start
    return bounds


def _vertex_groups(system: LPVSystem):
    """Groups for Remark 4.1: independent Δ_A and Δ_B vertex sets (vertex form (2.13)), or the
    joint pairs (affine form (2.16)); the maximum of a sum over a product set is the sum of maxima."""
    if system.form == "vertex":
        zB = np.zeros((system.nx, system.nu))
        zA = np.zeros((system.nx, system.nx))
        return [[(dA, zB) for dA in system.delta_A], [(zA, dB) for dB in system.delta_B]]
    return [list(zip(system.delta_A, system.delta_B))]


def optimized_tightening_mpc(system: LPVSystem, W, X, U, *, N: int, Q, R, P, terminal_set,
                             bounds: TighteningBounds, remark_4_1: bool = True,
                             regularization: float = 1e-4) -> Declaration:
    """Problem (4.14) for a horizon N_t >= 2: (4.9a) with f_tight (4.10), (4.13), x̄_{t|t} = x_t.

    Variables: ū_0..ū_{N_t-1}, M_{k,j} (strictly block lower triangular, (2.28)), epigraph
    variables σ_x >= ||x̄||_∞, σ_u >= ||ū||_∞, σ_M >= ||M||_∞ and the dual auxiliaries. The
    nominal states are affine expressions of (x_t, ū) (the equality G_eq z = b_eq x_t eliminated).
    ``regularization`` adds ε‖·‖² on M and every auxiliary (feasible set unchanged), which makes
    the QP strictly convex for active-set solvers.
    """
    N_t = as_positive_int(N, "N")
    if N_t < 2:
        raise InvalidArgumentError("N_t = 1 is the exact problem (4.40): use one_step_vertex_mpc")
    if bounds.N != N_t:
        raise InvalidArgumentError(f"bounds are for N = {bounds.N}; expected N_t = {N_t}")
    X, U = check_set(X, "X", system.nx), check_set(U, "U", system.nu)
    W = check_set(W, "W", system.nx)
    XN = check_set(terminal_set, "terminal_set", system.nx)
    nx, nu = system.nx, system.nu
    Abar, Bbar = system.nominal.A, system.nominal.B
    w_max = float(max(np.abs(v).max() for v in W.vertices))  # ||w||_∞ <= w_max on W
    Apow = [np.linalg.matrix_power(Abar, d) for d in range(N_t + 1)]

    b = DeclarationBuilder(f"alg1_N{N_t}")
    x0, _ = b.initial_state(nx)
    hw = b.parameter("w_offsets", W.b, set_normals=W.A)
    hN = b.parameter("terminal_offsets", XN.b)
    us = [b.variable(f"ubar_{k}", nu) for k in range(N_t)]
    Ms = {(k, j): ca.reshape(b.variable(f"M_{k}_{j}", nu * nx), nu, nx) for k in range(1, N_t) for j in range(k)}
    xbar = [x0]
    for k in range(N_t):
        xbar.append(Abar @ xbar[-1] + Bbar @ us[k])
    aux = []  # epigraph and Remark 4.1 variables (regularized)

    def epigraph(name, exprs):
        """σ >= |e| for every entry of every expression."""
        sig = b.variable(name, 1, lb=0.0)
        aux.append(sig)
        for e in exprs:
            b.leq(e - sig, 0.0)
            b.leq(-e - sig, 0.0)
        return sig

    sig_x = epigraph("sigma_x", xbar[:N_t])  # ||x̄||_∞ over x̄_{t..t+N_t-1} (4.1)
    sig_u = epigraph("sigma_u", us)
    sig_M = b.variable("sigma_M", 1, lb=0.0)
    aux.append(sig_M)
    if Ms:  # ||M||_∞: the largest absolute row sum of the block matrix (2.28)
        absM = {kj: ca.reshape(b.variable(f"absM_{kj[0]}_{kj[1]}", nu * nx), nu, nx) for kj in Ms}
        aux.extend(ca.vec(a) for a in absM.values())
        for kj, M in Ms.items():
            b.leq(ca.vec(M - absM[kj]), 0.0)
            b.leq(ca.vec(-M - absM[kj]), 0.0)
        for k in range(1, N_t):
            b.leq(sum(ca.sum2(absM[(k, j)]) for j in range(k)) - sig_M, 0.0)

    F, _ = _row_blocks(X, XN, N_t)
    f_rhs = [X.b] * (N_t - 1) + [hN]
    mode = bounds.uncertainty
    groups = _vertex_groups(system)
    t = bounds
    if remark_4_1:
        c_x, c_u = t.t1, t.t2
    else:
        c_x, c_u = t.tdA + t.t1, t.tdB + t.t2
    c_M = (t.tdB + t.t2 + t.t3) * w_max  # (4.11) t_δ3, times w_max
    c_w = t.tw * w_max

    def vertex_terms(Hi, k, name):
        """Remark 4.1: max over the uncertainty vertices of H_i Σ_j Ā^{k-1-j} (Δ_A x̄_j + Δ_B ū_j).

        Time-invariant: one vertex for the whole horizon, so the maximum is enumerated as
        alternative rows (n_a n_b of them, no auxiliary variable: the QP keeps its size, which is
        what a dense active-set solver pays for). Time-varying: the terms separate by stage, each
        stage's maximum gets an epigraph variable (enumerating sequences would be combinatorial)."""
        def term(j, dA, dB):
            return ca.mtimes(ca.DM((Hi @ Apow[k - 1 - j])[None]), ca.DM(dA) @ xbar[j] + ca.DM(dB) @ us[j])

        if mode == "time_invariant":
            per_group = [[sum(term(j, dA, dB) for j in range(k)) for dA, dB in group] for group in groups]
            return [sum(combo) for combo in itertools.product(*per_group)]
        total = 0.0
        for g, group in enumerate(groups):
            for j in range(k):
                s = b.variable(f"{name}_g{g}_{j}", 1)
                aux.append(s)
                for dA, dB in group:
                    b.leq(term(j, dA, dB) - s, 0.0)
                total = total + s
        return total

    robust = RobustRows(b, W, hw)
    row = 0
    for k in range(1, N_t + 1):
        Hk = X.A if k < N_t else XN.A
        rows = range(row, row + Hk.shape[0])
        extra = []
        for i in rows:
            e = c_x[i] * sig_x + c_u[i] * sig_u + c_M[i] * sig_M + c_w[i]
            if remark_4_1:
                v = vertex_terms(F[i], k, f"s_{i}")
                e = [e + a for a in v] if isinstance(v, list) else e + v
            extra.append(e)
        # w-part of (4.9a): F^x (Ā_1 B̄ M + I) w, stage k: coefficient of w_j
        coeff = []
        for j in range(k):
            C = ca.SX(ca.DM(np.eye(nx))) if j == k - 1 else ca.SX.zeros(nx, nx)
            for l_ in range(j + 1, k):
                C = C + ca.mtimes(ca.DM(Apow[k - 1 - l_] @ Bbar), Ms[(l_, j)])
            coeff.append((j, C))
        robust.add(Hk, f_rhs[k - 1], xbar[k], coeff, extra=extra)
        row += Hk.shape[0]
    b.leq(X.A @ x0, X.b)  # x_t ∈ X
    b.leq(U.A @ us[0], U.b)
    for k in range(1, N_t):  # (4.13)
        robust.add(U.A, U.b, us[k], [(j, Ms[(k, j)]) for j in range(k)])

    for k in range(N_t):
        b.cost += stage_cost(xbar[k], us[k], Q, R)
    b.cost += quad(xbar[N_t], P)
    if regularization > 0:
        for v in list(Ms.values()) + aux + robust.duals:
            b.cost += regularization * ca.sumsqr(v)
    b.outputs["u0"] = us[0]
    b.outputs["v"] = ca.vertcat(*us)
    b.outputs["M"] = ca.vertcat(*[ca.vec(M) for M in Ms.values()]) if Ms else ca.SX(0, 1)
    return b.build({"formulation": "Algorithm 1 (4.14), optimization-based tightening (4.9a)-(4.13)",
                    "N": N_t, "remark_4_1": remark_4_1, "uncertainty": mode, "norm": "inf",
                    "bounds": bounds.method, "w_max": w_max,
                    "regularization": regularization, "w_representation": robust.representation},
                   policy_blocks=sorted(Ms))


def horizon_4_8(t: int, N: int) -> int:
    """The shrinking-horizon rule (4.8): N_t = N - t for t <= N - 2, else 1."""
    return N - t if t <= N - 2 else 1


@dataclass
class Algorithm1MPC:
    """The (4.14) declarations for N_t = 1..N (index N_t - 1) and the offline data they share."""

    declarations: list
    bounds: dict  # N_t -> TighteningBounds (N_t >= 2)
    terminal_set: Polytope
    K: np.ndarray
    P: np.ndarray  # terminal weight (3.15)
    N: int
    info: dict

    @property
    def bank(self):
        """The declarations as a DeclarationBank (selection: the shrinking horizon (4.8))."""
        return DeclarationBank(self.declarations, selection="shrinking horizon (4.8)")

    def horizon(self, t: int) -> int:
        """N_t of the shrinking-horizon rule (4.8)."""
        return horizon_4_8(t, self.N)

    @property
    def offline_time_s(self) -> dict:
        return {"terminal_set": self.info.get("terminal_set_time_s", 0.0),
                **{f"bounds_N{n}": b.time_s for n, b in self.bounds.items()}}


def algorithm1(system: LPVSystem, K, W, X, U, *, N: int, Q, R, P=None, terminal_set=None,
               cutoff: int | None = None, remark_4_1: bool = True, uncertainty: str = "time_invariant",
               max_iter: int = 200) -> Algorithm1MPC:
    """Declare Algorithm 1's problem (4.14) for every horizon N_t ∈ {1..N} once.

    Stage weights Q, R; terminal weight P. Terminal set: the maximal RPI set (3.5) under u = K x
    (§3.2.2); P solves (3.15) with
    equality (Assumption 3.4; the text leaves it unspecified). Bounds: (4.27)-(4.31), or
    (4.33)-(4.37) with ``cutoff`` Ñ. See the module docstring for ``uncertainty``.
    """
    if not isinstance(system, LPVSystem):
        raise InvalidArgumentError(f"system must be an LPVSystem; got {type(system).__name__}")
    N = as_positive_int(N, "N")
    K = as_matrix(K, "K", rows=system.nu, cols=system.nx)
    Q, R = as_psd(Q, "Q", system.nx), as_psd(R, "R", system.nu)
    W = check_set(W, "W", system.nx)
    X, U = check_set(X, "X", system.nx), check_set(U, "U", system.nu)
    nominal = system.nominal
    P = terminal_cost_matrix(nominal.A + nominal.B @ K, Q, R, K) if P is None else as_psd(P, "P", system.nx)
    info = {}
    if terminal_set is None:
        t0 = time.perf_counter()
        res = maximal_robust_positive_invariant(system, K, X=X, U=U, W=W, max_iter=max_iter)
        if not res.is_invariant:
            raise UnverifiedSetError("the LPV maximal RPI terminal set (3.5) did not converge to a verified set")
        terminal_set = res.set
        info["terminal_set_time_s"] = time.perf_counter() - t0
        info["terminal_set"] = {"iterations": res.iterations, "verified_invariant": res.is_invariant}
    XN = check_set(terminal_set, "terminal_set", system.nx)
    decls = [one_step_vertex_mpc(system, W, X, U, Q=Q, R=R, P=P, terminal_set=XN)]  # (4.40) = (3.6a)
    bounds = {}
    for Nt in range(2, N + 1):
        c = cutoff if (cutoff is not None and cutoff < Nt) else None
        bounds[Nt] = tightening_bounds(system, X, XN, N=Nt, cutoff=c, uncertainty=uncertainty)
        decls.append(optimized_tightening_mpc(system, W, X, U, N=Nt, Q=Q, R=R, P=P, terminal_set=XN, bounds=bounds[Nt],
                                              remark_4_1=remark_4_1))
    info.update({"P": "solves (3.15) with equality", "norm": "inf", "remark_4_1": remark_4_1,
                 "uncertainty": uncertainty, "bounds": "binomial (4.33)-(4.37)" if cutoff else "vertex (4.27)-(4.31)",
                 "cutoff": cutoff})
    return Algorithm1MPC(decls, bounds, XN, K, P, N, info)
