"""Disturbance feedback (2.29) on a box W by Riccati recursions: the structured solver for a
user's plant, where the dual QP of Example 2.2 has 10^3-10^4 variables.

Problem (2.29) with the policy (2.27)-(2.28) is, in the responses Φ_{k,j} of x_k to w_j
(Φ_{j+1,j} = I, Φ_{k+1,j} = A Φ_{k,j} + B M_{k,j}) and the nominal plan (x̄, ū):

    min  J(x̄, ū) + ε Σ ||M_{k,j}||²   s.t.  H x̄_k + τ_k(Φ) <= h  for every row of X, U, X_N,

with τ_k(Φ) = Σ_{j<k} (H Φ_{k,j} c + |H Φ_{k,j}| r) the exact worst case over the box
W = {c - r <= w <= c + r} (its support function, the ℓ1 form of ``_duality.RobustRows``). For a
fixed Φ this is the shrinking tube's QP (2.20) with τ as its offsets, so F(Φ) = V(τ(Φ)) + ε||M||²
is convex in Φ. The solver descends on F, as Fast SLS does for an ellipsoidal W (Leeman, Köhler,
Messerer, Lahr, Diehl, Zeilinger 2024), alternating

1. the nominal QP at the current tightening (declared once, compiled or interpreted): its value
   F, and the multipliers μ of the tightened rows from its KKT conditions on the active rows;
2. the Lagrangian's Φ-part, min_Φ Σ μ τ(Φ) + ε||M||², with a proximal term ρ/2 ||Φ - Φ_t||²,
   which splits into one LQ problem per column (j, m) of the responses (an n_x-state system
   started at e_m at stage j + 1); each |a| is majorized by a²/(2|a_t|) + |a_t|/2 at the current
   iterate (one reweighted Riccati recursion per column, all columns in one batch);
3. a line search on F along the segment to that point (F is convex, τ convex in Φ); ρ shrinks
   after a full step and grows after a short one (a trust region: the multipliers weigh only the
   rows active now, and a long step makes others infeasible). A warm solve starts from the ρ the
   previous one ended with (capped at ``rho``): the next state's problem is close to the last,
   and restarting the trust region at ρ = 1 every solve cost 10 descent steps per closed-loop
   solve on the 12-state chain where 2 reach the same F.

A fixed point satisfies the KKT conditions of (2.29) with ε||M||² (the dual QP of
``disturbance_feedback_mpc`` also carries ε||λ||² on its auxiliaries), hence is its optimum. Every iterate is
**robustly feasible**: its nominal QP is solved with the exact tightening of its own Φ, so its
policy keeps x in X and u in U for every w ∈ W^N. The first iterate is u = K x (the shrinking
tube, 2.20) or the previous solution shifted with K at the end (DF's recursive-feasibility
candidate), so the solver is feasible wherever the shrinking tube is and after every feasible
step; from a state where neither start is feasible it answers infeasible although (2.29) may not
be (``info["feasible_set"]``). The stopping rule (a relative decrease of F below ``tol`` or
``max_iterations``) bounds the time; the optimality it reached is what the exact QP is measured
against in the tests and in ``benchmarks/bench_df.py``. Measured on the chain of masses (N = 10,
``codegen.compile_df_riccati``, in closed loop, the full ``scale_chain_of_masses`` run): 0.46 /
0.62 / 0.93 / 3.2 ms median per solve at n_x = 4 / 8 / 12 / 20, against 41 / 617 / 2491 ms for the
exact QP (OSQP, PIQP; refused at 20 states). F is within 5e-4 relative of the exact QP's policy
on 52 of 53 cold states tried (median 1e-5) and 1.8 % above it on one: the descent is first order on a
nonsmooth F and can stall where the nominal QP's active set changes.

Above the last stage with an active row every column has the same weights (ρ I and (2ε + ρ) I),
so one Riccati recursion serves all columns there and only the linear terms are per column; the
C kernel does that (the same columns to rounding), the numpy reference recurses per column.

The inner loops run in numpy here; ``codegen.compile_df_riccati`` gives the same solver with its
nominal QP compiled and the loops in C (``kernel``; the same numbers to rounding).
"""

from __future__ import annotations

import time

import casadi as ca
import numpy as np

from .._validate import as_positive_int, as_vector
from ..errors import InvalidArgumentError
from ..sets._symmetry import rows_up_to_sign
from .solution import Solution, Status

__all__ = ["RiccatiDFSolver"]

#: the smallest |a| the majorizer divides by (an entry that is zero stays near zero)
_MAJORIZER_FLOOR = 1e-9


class RiccatiDFSolver:
    """``solve(x)`` -> Solution of (2.29) for the system, K, box W, X, U, X_N and weights of
    ``disturbance_feedback_mpc`` (see the module docstring; the terminal set defaults to the
    maximal RPI set under K, a given one is verified unless ``verify_terminal_set`` is False).
    ``nominal_solver(declaration)`` builds the solver of the nominal QP, built once here (default:
    the interpreted DAQP; ``codegen.compile_solver`` for the compiled one). ``max_iterations`` and
    ``tol`` (relative decrease of F) stop the descent; ``rho`` is the trust region's first weight
    (default: ``regularization``, the weight ε||M||² already puts on the same unknowns; from
    ρ = 1 a cold solve took 9.5 / 9.5 / 11 descent steps on the 4 / 8 / 12-state chain's cold
    states, from ε 3 / 3 / 7.5 with F as close to the exact QP's or closer).
    ``plan``: ``v`` (the nominal inputs ū_k, as DF's), ``M`` (as DF's output: M_{k,j} for
    1 <= k < N, j < k, each column-major), ``Phi`` (N+1, N, n_x, n_x) and ``Mu`` (N, N, n_u, n_x),
    the responses Φ_{k,j} and gains M_{k,j} as arrays."""

    def __init__(self, system, K, W, X, U, *, N: int, Q, R, P=None, terminal_set=None, regularization: float = 1e-4,
                 nominal_solver=None, max_iterations: int = 30, tol: float = 1e-6, rho: float | None = None, verify_terminal_set: bool = True):
        from ..formulations import shrinking_tube_mpc
        from ..formulations._common import check_gain, check_lti, check_set, check_weights, terminal_set_for
        from ..formulations._duality import box_row_indices

        system = check_lti(system)
        N, Q, R, P = check_weights(system, N, Q, R, P)
        K = check_gain(system, K)
        W = check_set(W, "W", system.nx)
        if box_row_indices(W) is None:
            raise InvalidArgumentError("RiccatiDFSolver needs a box W (rows ±e_i): its tightening is the ℓ1 form; "
                                       "use disturbance_feedback_mpc with QPSolver for a general polytope")
        X, U = check_set(X, "X", system.nx), check_set(U, "U", system.nu)
        XN, terminal_info = terminal_set_for(system, K, W, X, U, terminal_set, verify=verify_terminal_set,
                                             where="RiccatiDFSolver")
        if not regularization > 0:
            raise InvalidArgumentError(f"regularization must be positive (it makes each column's LQ problem "
                                       f"strictly convex); got {regularization!r}")
        self.max_iterations = as_positive_int(max_iterations, "max_iterations")
        self.tol = float(tol)
        self.rho = float(regularization if rho is None else rho)
        if not self.rho > 0:
            raise InvalidArgumentError(f"rho must be positive (the trust region's weight); got {rho!r}")
        self.A, self.B, self.K, self.N, self.eps = system.A, system.B, np.asarray(K, float), N, float(regularization)
        self.nx, self.nu = system.nx, system.nu
        self._eye_x, self._eye_u = np.eye(self.nx), np.eye(self.nu)
        up, lo = box_row_indices(W)
        hi, low = W.b[up], -W.b[lo]
        self.c, self.r = (hi + low) / 2, (hi - low) / 2
        self._centred = not np.any(self.c)  # W symmetric about 0: the tightening has no linear part
        self.Hx, self.hx, self.Hu, self.hu, self.HN, self.hN = X.A, X.b, U.A, U.b, XN.A, XN.b
        self.terminal_set = XN
        self._rows = {name: _family(H) for name, H in (("x", self.Hx), ("u", self.Hu), ("N", self.HN))}
        self.declaration = shrinking_tube_mpc(system, K, W, X, U, N=N, Q=Q, R=R, P=P, terminal_set=XN,
                                              verify_terminal_set=False)
        d = self.declaration
        if nominal_solver is None:
            from .qp import QPSolver

            nominal_solver = lambda decl: QPSolver(decl, "daqp")  # noqa: E731
        self.nominal = nominal_solver(d)
        # the multipliers come from the nominal answer's KKT conditions, so that any nominal solver
        # serves (the compiled warm DAQP returns no duals): ∇f + Σ_active μ_i ∇g_i = 0, μ >= 0. The
        # nominal QP's g and ∇f are affine in (z, p): their matrices are taken once.
        grad = ca.gradient(d.f, d.z)
        maps = ca.Function("nominal_kkt_maps", [d.z, d.p], [ca.jacobian(d.g, d.z), ca.jacobian(d.g, d.p), d.g,
                                                            ca.jacobian(grad, d.z), ca.jacobian(grad, d.p), grad])
        z0, p0 = np.zeros(d.n_z), np.zeros(d.n_p)
        from scipy.sparse import csr_matrix

        self._Gz, Gp, g0, Fz, Fp, f0 = (np.asarray(ca.DM(v)) for v in maps(z0, p0))
        self._Gp, self._Fz, self._Fp = csr_matrix(Gp), csr_matrix(Fz), csr_matrix(Fp)
        self._g0, self._f0 = g0.ravel(), f0.ravel()

        # an offset enters its row as -1: μ of the rows = (-∂g/∂offsets)' λ_g, a sparse product (stored transposed)
        self._offset_maps = {name: csr_matrix(-Gp[:, d.parameters[name][0]].T) for name in
                             ("state_offsets", "input_offsets", "terminal_offsets")}
        self._warm = None  # (Phi, Mu) of the last feasible solve
        self.majorizer_floor = _MAJORIZER_FLOOR
        #: the inner loops' implementation: None is numpy; ``codegen.compile_df_riccati`` sets the C one
        self.kernel = None
        self._gain = self._gain_responses()  # the first iterate of every cold solve (never modified)
        self.info = {"formulation": "disturbance feedback MPC (2.29) on a box W, by Riccati descent "
                                    "(casadi_rmpc.solvers.df_riccati)",
                     "terminal_set": terminal_info, "regularization": self.eps,
                     "feasible_set": "that of the shrinking tube (2.20) or the shifted previous solution; "
                                     "(2.29)'s own may be larger", "columns": N * self.nx}

    # ---- the responses and their tightening ---------------------------------------------------
    def _gain_responses(self):
        """Φ, M of u = K x: Φ_{k,j} = (A + BK)^{k-1-j}, M_{k,j} = K Φ_{k,j} (the shrinking tube)."""
        N, nx, nu = self.N, self.nx, self.nu
        Phi, Mu = np.zeros((N + 1, N, nx, nx)), np.zeros((N, N, nu, nx))
        Acl = self.A + self.B @ self.K
        for j in range(N):
            P = np.eye(nx)
            for k in range(j + 1, N + 1):
                Phi[k, j] = P
                if k < N:
                    Mu[k, j] = self.K @ P
                P = Acl @ P
        return Phi, Mu

    def responses_of(self, M):
        """(Φ, M) arrays of the gains ``M`` in the layout of the ``M`` output (DF's and this
        solver's: M_{k,j} for 1 <= k < N, j < k, each column-major), with Φ_{k+1,j} = A Φ_{k,j} + B M_{k,j}."""
        N, nx, nu = self.N, self.nx, self.nu
        M = as_vector(M, "M", nu * nx * N * (N - 1) // 2)
        Phi, Mu = np.zeros((N + 1, N, nx, nx)), np.zeros((N, N, nu, nx))
        i = 0
        for k in range(1, N):
            for j in range(k):
                Mu[k, j] = M[i:i + nu * nx].reshape(nx, nu).T
                i += nu * nx
        for j in range(N):
            P = np.eye(nx)
            for k in range(j + 1, N + 1):
                Phi[k, j] = P
                if k < N:
                    P = self.A @ P + self.B @ Mu[k, j]
        return Phi, Mu

    def value_at(self, x, M) -> float:
        """F at state ``x`` for the gains ``M`` (the ``M`` output's layout, e.g. the exact QP's):
        the nominal QP solved at their tightening, plus ε||M||²; inf where it is infeasible. What
        the descent's answers are measured against."""
        return self._value(as_vector(x, "x", self.nx), *self.responses_of(M))[1]

    def _shifted(self, Phi, Mu):
        """The previous solution one step on: Φ'_{k,j} = Φ_{k+1,j+1}, M'_{k,j} = M_{k+1,j+1}, and
        M'_{N-1,j} = K Φ'_{N-1,j} at the end (the terminal controller of DF's recursive feasibility)."""
        N = self.N
        P2, M2 = np.zeros_like(Phi), np.zeros_like(Mu)
        P2[1:N, :N - 1] = Phi[2:, 1:]
        M2[1:N - 1, :N - 1] = Mu[2:, 1:]
        for j in range(N - 1):
            M2[N - 1, j] = self.K @ P2[N - 1, j]
        P2[N, :N - 1] = np.einsum("ab,jbc->jac", self.A + self.B @ self.K, P2[N - 1, :N - 1])
        for k in range(1, N + 1):
            P2[k, k - 1] = np.eye(self.nx)
        return P2, M2

    def _offsets(self, Phi, Mu):
        """h - τ for the state, input and terminal rows (k = 0 untightened). Each family of rows is
        one matrix product with every response column side by side (one BLAS call, not N^2 small
        ones), over the rows up to sign: h_W(-G) = h_W(G) - 2 G c, so a row -h_i (a symmetric X, U
        or terminal set has them all) costs nothing more."""
        N, nx = self.N, self.nx
        mask = np.tril(np.ones((N, N)), -1)[None, :, :]  # j < k

        def tightening(rows, blocks):  # blocks (..., d, nx) -> Σ over the columns of h_W, per row and leading index
            U, idx, sign = rows
            lead, d = blocks.shape[:-2], blocks.shape[-2]
            G = (U @ np.moveaxis(blocks, -2, 0).reshape(d, -1)).reshape(-1, nx)
            t = (np.abs(G, out=np.empty_like(G)) @ self.r).reshape(U.shape[0], -1)
            if not self._centred:
                t = t[idx] + sign[:, None] * (G @ self.c).reshape(U.shape[0], -1)[idx]
            else:
                t = t[idx]
            return t.reshape((len(idx),) + lead)

        tx = (tightening(self._rows["x"], Phi[:N]) * mask).sum(axis=2).T
        tu = (tightening(self._rows["u"], Mu) * mask).sum(axis=2).T
        tN = tightening(self._rows["N"], Phi[N]).sum(axis=1)
        return {"state_offsets": (self.hx - tx).ravel(), "input_offsets": (self.hu - tu).ravel(),
                "terminal_offsets": self.hN - tN}

    def _value(self, x, Phi, Mu):
        """(nominal Solution, F, its parameter vector) at (Φ, M); F = inf where the nominal QP is not solved."""
        offsets = self.kernel.offsets(Phi, Mu) if self.kernel is not None else self._offsets(Phi, Mu)
        sol = self.nominal.solve(x, **offsets)
        F = sol.objective + self.eps * float(np.sum(Mu * Mu)) if sol.status is Status.OPTIMAL else np.inf
        return sol, F, (x, offsets)

    def _multipliers(self, sol, p):
        """λ_g on the rows active at the nominal answer (within 1e-7 of a bound, relative to the
        bound's scale: >= 0 at an upper bound, <= 0 at a lower one, free on an equality), by bounded
        least squares on ∇f + J_A' λ_A = 0; zero elsewhere."""
        from scipy.optimize import lsq_linear

        d = self.declaration
        pv, z = d.pack(p[0], **p[1]), np.asarray(sol.z, float)
        g = self._Gz @ z + self._Gp @ pv + self._g0
        grad = self._Fz @ z + self._Fp @ pv + self._f0
        Jg = self._Gz
        upper = np.isfinite(d.ubg) & ((d.ubg - g) <= 1e-7 * (1.0 + np.abs(d.ubg)))
        lower = np.isfinite(d.lbg) & ((g - d.lbg) <= 1e-7 * (1.0 + np.abs(d.lbg)))
        active = np.flatnonzero(upper | lower)
        lam = np.zeros(d.n_g)
        if active.size:
            JA = Jg[active].T
            sol_ls = np.linalg.lstsq(JA, -grad, rcond=None)[0]
            lo = np.where(lower[active], -np.inf, 0.0)
            hi = np.where(upper[active], np.inf, 0.0)
            if np.all(sol_ls >= lo - 1e-12) and np.all(sol_ls <= hi + 1e-12):
                lam[active] = sol_ls  # the usual case: the least-squares multipliers have the right signs
            else:  # degenerate: more active rows than the gradient needs; the signs by bounded least squares
                lam[active] = lsq_linear(JA, -grad, bounds=(lo, hi), method="bvls").x
        return lam

    def _row_multipliers(self, sol, p):
        """(μ_x (N, state rows), μ_u (N, input rows), μ_N): the multipliers of the tightened rows at
        the nominal answer ``sol`` of parameters ``p`` (``_multipliers`` mapped onto the offsets)."""
        lam = self._multipliers(sol, p)
        mu = {name: M @ lam for name, M in self._offset_maps.items()}
        return (np.maximum(mu["state_offsets"].reshape(self.N, -1), 0.0),
                np.maximum(mu["input_offsets"].reshape(self.N, -1), 0.0), np.maximum(mu["terminal_offsets"], 0.0))

    def _columns_step(self, Phi, Mu, mus, rho: float):
        """argmin of the majorized Σ μ τ(Φ) + ε||M||² + ρ/2 ||(Φ, M) - (Φ_t, M_t)||², every column
        (j, m) in one batch, for the row multipliers ``mus`` (``_row_multipliers``). The proximal
        term keeps the step where the rows the multipliers do not weigh (inactive at Φ_t) stay
        feasible; ρ is the descent's trust-region knob."""
        if self.kernel is not None:
            return self.kernel.columns(Phi, Mu, *mus, rho)
        return self.columns(Phi, Mu, *mus, rho)

    def columns(self, Phi, Mu, mux, muu, muN, rho: float):
        """The new (Φ, M) of the reweighted Riccati recursions for the multipliers ``mux`` (N, state
        rows), ``muu`` (N, input rows), ``muN`` (terminal rows), in numpy: the C kernel's contract
        (``codegen.df_kernel.RiccatiKernel.columns``) and its reference."""
        N, nx, nu, A, B = self.N, self.nx, self.nu, self.A, self.B
        # column (j, m) at index j * nx + m: at stage k only the columns of j < k exist, the first k nx
        rN, cN = np.tile(self.r, N)[:, None], np.tile(self.c, N)[:, None]

        def weights(H, mus, G, prox, n):
            """Σ_i μ_i r_m / |a_i| H_i' H_i + prox I for the columns of j < n, and the linear term
            Σ_i μ_i c_m H_i; G holds the current blocks [j][:, m]."""
            act = mus > 0
            if not act.any():
                return prox, 0.0
            Ha, ma = H[act], mus[act]
            a = np.swapaxes(Ha @ G[:n], 1, 2).reshape(n * nx, -1)  # (column, active row)
            w = ma[None, :] * rN[:n * nx] / np.maximum(np.abs(a), self.majorizer_floor)
            return np.einsum("ia,ci,ib->cab", Ha, w, Ha) + prox, cN[:n * nx] * (Ha.T @ ma)[None, :]

        def cols(G, n):  # blocks [j][:, m] of j < n -> (n nx, d) columns
            return np.swapaxes(G[:n], 1, 2).reshape(n * nx, -1)

        Qprox, Rprox = rho * self._eye_x, (2 * self.eps + rho) * self._eye_u
        S, s = weights(self.HN, muN, Phi[N], Qprox, N - 1)
        s = s - rho * cols(Phi[N], N - 1)
        S = np.broadcast_to(S, (len(s), nx, nx))
        gains = [None] * N
        AT, BT = A.T, B.T
        for k in range(N - 1, 0, -1):
            n = k * nx
            S, s = S[:n], s[:n]
            Qk, qk = weights(self.Hx, mux[k], Phi[k], Qprox, k)
            Rk, rk = weights(self.Hu, muu[k], Mu[k], Rprox, k)
            qk, rk = qk - rho * cols(Phi[k], k), rk - rho * cols(Mu[k], k)
            SB = S @ B
            Ruu = Rk + BT @ SB
            rhs = np.swapaxes(SB, 1, 2) @ A
            lin = s @ B + rk
            if nu == 1:  # the common single-input case: a division, not a batch of 1x1 solves
                Kk, kk = -rhs / Ruu, -lin / Ruu[:, 0]
            else:
                Kk = -np.linalg.solve(Ruu, rhs)
                kk = -np.linalg.solve(Ruu, lin[..., None])[..., 0]
            gains[k] = (Kk, kk)
            s = qk + (np.einsum("cab,cb->ca", SB, kk) + s) @ A
            S = Qk + AT @ (S @ A + SB @ Kk)
            S = (S + np.swapaxes(S, 1, 2)) / 2
        Phi2, Mu2 = np.zeros_like(Phi), np.zeros_like(Mu)
        phi = np.zeros((N * nx, nx))
        for k in range(1, N + 1):
            n = k * nx
            phi[n - nx:n] = self._eye_x  # the columns of w_{k-1} start here
            Phi2[k, :k] = _as_blocks(phi[:n], k, nx)
            if k < N:
                Kk, kk = gains[k]
                psi = np.einsum("cab,cb->ca", Kk, phi[:n]) + kk
                Mu2[k, :k] = _as_blocks(psi, k, nx)
                phi[:n] = phi[:n] @ AT + psi @ BT
        return Phi2, Mu2

    # ---- the descent ----------------------------------------------------------------------------
    def solve(self, x, **params) -> Solution:
        """The descent from the shifted previous answer (else from u = K x) at state ``x``; status
        optimal with the last feasible iterate, ``iterations`` the descent steps tried (a step the
        line search refused counts), or the nominal QP's status where neither start is feasible."""
        if params:
            raise InvalidArgumentError(f"RiccatiDFSolver takes only the state; got {sorted(params)}")
        t0 = time.perf_counter()
        x = as_vector(x, "x", self.nx)
        # (Φ, M, the trust region's first weight): the shifted previous answer with the weight it
        # ended with, then u = K x with ``rho``
        starts = ([(*self._shifted(*self._warm), self._warm_rho)] if self._warm is not None else [])
        for Phi, Mu, rho in starts + [(*self._gain, self.rho)]:
            sol, F, p = self._value(x, Phi, Mu)
            if np.isfinite(F):
                break
        if not np.isfinite(F):
            self._warm = None
            return self._answer(x, sol, None, None, F, 0, t0)
        it = 0
        mus = self._row_multipliers(sol, p)  # once per accepted point (a refused step keeps them)
        for it in range(1, self.max_iterations + 1):
            P1, M1 = self._columns_step(Phi, Mu, mus, rho)
            alpha, accepted = 1.0, False
            while alpha >= 1.0 / 64:
                Pa, Ma = Phi + alpha * (P1 - Phi), Mu + alpha * (M1 - Mu)
                sa, Fa, pa = self._value(x, Pa, Ma)
                if Fa < F:
                    accepted = True
                    break
                alpha /= 2
            rho = rho / 4 if alpha == 1.0 else rho * 8
            if not accepted:
                if rho > 1e6:
                    break
                continue
            decrease = F - Fa
            Phi, Mu, sol, F, p = Pa, Ma, sa, Fa, pa
            if decrease <= self.tol * max(abs(F), 1.0):
                break
            mus = self._row_multipliers(sol, p)
        self._warm, self._warm_rho = (Phi, Mu), min(max(rho, 1e-9), self.rho)
        return self._answer(x, sol, Phi, Mu, F, it, t0)

    def reset(self) -> None:
        """Forget the previous solution (the next solve starts from u = K x)."""
        self._warm = None

    def _answer(self, x, sol, Phi, Mu, F, iterations, t0) -> Solution:
        elapsed = time.perf_counter() - t0
        if Phi is None:
            return Solution._of(sol.status, np.full(self.nu, np.nan), sol.z, float("inf"), sol.primal_residual,
                                elapsed, sol.solver_status, "riccati-df", iterations)
        N = self.N
        Ms = np.concatenate([Mu[k, j].T.ravel() for k in range(1, N) for j in range(k)]) if N > 1 else np.zeros(0)
        plan = sol.plan

        def plan_fn():
            return {"u0": np.asarray(plan["u0"]), "v": self._nominal_inputs(x, plan["v"]), "M": Ms,
                    "Phi": Phi, "Mu": Mu}

        return Solution._of(Status.OPTIMAL, np.asarray(sol.u, float), sol.z, float(F), sol.primal_residual, elapsed,
                            sol.solver_status, "riccati-df", iterations, sol.lam_g, sol.lam_z, plan_fn=plan_fn)

    def _nominal_inputs(self, x, v):
        """ū_k = K x̄_k + v_k along the nominal prediction from x (DF's v)."""
        v = np.asarray(v, float).reshape(self.N, self.nu)
        out = np.zeros_like(v)
        for k in range(self.N):
            out[k] = self.K @ x + v[k]
            x = self.A @ x + self.B @ out[k]
        return out.ravel()


def _as_blocks(cols, n: int, nx: int):
    """(n nx, d) rows of columns (j, m) -> (n, d, nx) blocks [j][:, m]."""
    return np.swapaxes(cols.reshape(n, nx, -1), 1, 2)


def _family(H):
    """(U, idx, sign) of a family of rows up to sign: H_i = sign_i U_{idx_i} (``sets._symmetry``)."""
    reps, idx, sign = rows_up_to_sign(H)
    return np.asarray(H, float)[reps].reshape(-1, np.shape(H)[1]), idx, sign
