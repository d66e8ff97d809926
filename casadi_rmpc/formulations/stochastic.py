"""Stochastic MPC with probabilistic reachable sets: one QP declaration for the indirect-feedback
SMPC (Hewing, Wabersich & Zeilinger, Automatica 2020) and the recovery-initialization SMPC
(Hewing & Zeilinger 2018), which differ only in the nominal state they pass.

    min_v  Σ_k ‖x̄_k - x_r‖²_Q + ‖u_k - u_r‖²_R + ‖x̄_N - x_r‖²_P
    s.t.   x̄_0 = x,  z_0 = z (a parameter),  u_k = K (x̄_k - z_k) + v_k,
           x̄_{k+1} = A x̄_k + B u_k,  z_{k+1} = A z_k + B v_k,
           H_x z_k <= h_x - t_x(k),  H_u v_k <= h_u - t_u(k)  (k = 0..N-1),  z_N ∈ Z_f,

with the tightenings t_x(k), t_u(k) of the PRS of the error e = x - z at the stage's time (the
parameters ``state_tightening``, ``input_tightening``: ``sets.PRSTightening.window``). The
nominal z evolves without the measurement (indirect feedback), so the shifted plan is always
feasible (completed by v = 0 in Z_f): recursive feasibility holds whatever the noise, and
z_k ∈ X ⊖ PRS_k gives
P(x_k ∉ X) <= p in closed loop. The cost sees the measurement through x̄ (the expected state).
Recovery initialization tries z = x first (e restarts at 0) and falls back to the predicted z.
The reference (x_r, u_r) (parameters, default 0) may lie outside X: the controller then rides the
tightened boundary, where the chance constraints are what keeps it inside.

Z_f is {0} (``terminal="origin"``, ampyc's choice) or, given the tightenings, the maximal
positively invariant set of z⁺ = (A + BK) z in the largest tightened sets X ⊖ t_x(∞), U ⊖ t_u(∞)
(``terminal="invariant"``): the PRS grows with k, so the stages past the horizon stay within it.
"""

from __future__ import annotations

import dataclasses

import casadi as ca
import numpy as np

from ..errors import EmptySetError, InvalidArgumentError
from ..sets import maximal_positive_invariant
from ._common import check_gain, check_lti, check_set, check_weights, stage_cost, tightened
from .declaration import Declaration, DeclarationBuilder, quad

__all__ = ["stochastic_mpc", "constraint_tightening_smpc"]


def stochastic_mpc(system, K, X, U, *, N: int, Q, R, P=None, terminal: str = "origin", tightening=None) -> Declaration:
    """The SMPC QP of the module docstring. Parameters: the measured state, ``z_nominal``,
    ``state_tightening`` (N x rows of X, stage-major), ``input_tightening`` (N x rows of U),
    ``x_ref`` and ``u_ref`` (the reference of the cost).
    Outputs: ``u0`` = K (x - z) + v_0 and ``z1`` = A z + B v_0 (the next nominal state).
    ``terminal="invariant"`` needs ``tightening`` (a ``sets.PRSTightening``: its last, largest row)."""
    system = check_lti(system)
    N, Q, R, P = check_weights(system, N, Q, R, P)
    K = check_gain(system, K)
    X, U = check_set(X, "X", system.nx), check_set(U, "U", system.nu)
    A, B = system.A, system.B
    sx, su = X.n_constraints, U.n_constraints
    if terminal not in ("origin", "invariant"):
        raise InvalidArgumentError(f"terminal {terminal!r} unknown; valid: origin, invariant")
    Zf = None
    if terminal == "invariant":
        if tightening is None:
            raise InvalidArgumentError("terminal='invariant' needs the tightening (a sets.PRSTightening)")
        Zf = maximal_positive_invariant(system, K, X=tightened(X, tightening.state[-1], "X ⊖ PRS (the last tightening)"),
                                        U=tightened(U, tightening.input[-1], "U ⊖ K PRS (the last tightening)")).set
        if Zf.is_empty or not Zf.contains(np.zeros(system.nx)):
            raise EmptySetError("stochastic MPC: the tightened sets leave no invariant terminal set around 0")

    b = DeclarationBuilder("stochastic_mpc")
    x0, _ = b.initial_state(system.nx)
    z0 = b.parameter("z_nominal", np.zeros(system.nx))
    tx = b.parameter("state_tightening", np.zeros(N * sx))
    tu = b.parameter("input_tightening", np.zeros(N * su))
    x_ref = b.parameter("x_ref", np.zeros(system.nx))
    u_ref = b.parameter("u_ref", np.zeros(system.nu))
    xb, z, vs = x0, z0, []
    for k in range(N):
        v = b.variable(f"v_{k}", system.nu)
        vs.append(v)
        u = K @ (xb - z) + v
        b.leq(X.A @ z + tx[k * sx:(k + 1) * sx], X.b)
        b.leq(U.A @ v + tu[k * su:(k + 1) * su], U.b)
        b.cost += stage_cost(xb - x_ref, u - u_ref, Q, R)
        xb, z = A @ xb + B @ u, A @ z + B @ v
    if Zf is None:
        b.equal(z)  # z_N = 0: the shifted plan stays feasible with v_N = 0
    else:
        b.leq(Zf.A @ z, Zf.b)
    b.cost += quad(xb - x_ref, P)
    b.outputs["u0"] = K @ (x0 - z0) + vs[0]
    b.outputs["z1"] = A @ z0 + B @ vs[0]
    b.outputs["v"] = ca.vertcat(*vs)
    return b.build({"formulation": "stochastic MPC with PRS tightenings (indirect feedback / recovery initialization)",
                    "N": N, "K": K.tolist(), "A": A.tolist(), "B": B.tolist(),
                    "terminal": "z_N = 0" if Zf is None else "maximal PI set of A + BK in the stationary tightening",
                    "cost": "on the expected state x̄ from the measurement"},
                   horizon=N, gain=K, model=(A, B), nominal_parameter="z_nominal")


def constraint_tightening_smpc(system, K, W, X, U, *, N: int, Q, R, p: float, P=None):
    """The constraint-tightening SMPC of Kouvaritakis & Cannon (2016, ampyc's
    ``ConstraintTighteningSMPC``) for w uniform on a box W: the shrinking-tube QP (2.20) from the
    measured state with stage 1 tightened by the one-step back-off s W (s = (1 - p)^{1/n}: w ∈ s W
    with probability 1 - p) and stages k >= 2 by A_K F_{k-1} ⊕ s W (F the robust disturbance
    reachable sets), the terminal set the maximal RPI set of u = Kx less F_N. The robust part makes
    it recursively feasible for w ∈ W; the chance constraint P(x_{t+1} ∈ X | x_t) >= 1 - p holds
    one step ahead. Returns (declaration, its offsets as parameters); the offsets are also the
    declaration's defaults, so ``solve(x)`` alone is this SMPC, not (2.20)'s robust tube. Stage 0
    constrains the input only (x_t is measured, not decided)."""
    from ..sets import Box as _Box
    from ..sets import disturbance_reachable_sets, maximal_robust_positive_invariant
    from .shrinking_tube import shrinking_tube_mpc

    system = check_lti(system)
    K = check_gain(system, K)
    W, X, U = (check_set(S, name, dim) for S, name, dim in ((W, "W", system.nx), (X, "X", system.nx), (U, "U", system.nu)))
    if not 0.0 < float(p) < 1.0:
        raise InvalidArgumentError(f"p = {p}: the violation probability must lie in (0, 1)")
    lo, hi = W.bounds()
    if not np.allclose(lo, -hi) or not W.equals(_Box(lo, hi), tol=1e-9):
        raise InvalidArgumentError("constraint-tightening SMPC: W must be a box symmetric about 0 (uniform noise)")
    s = (1.0 - float(p)) ** (1.0 / system.nx)
    back = W.scale(s)
    F = disturbance_reachable_sets(system, K, W, N=N)  # F[i] = ⊕_{l <= i} A_K^l W
    AK = system.A + system.B @ K
    XN = maximal_robust_positive_invariant(system, K, X=X, U=U, W=W).set
    state, inp = [np.full(X.n_constraints, 1e6)], [U.b]  # stage 0: x_t measured; its input bounded
    for k in range(1, N):
        T = back if k == 1 else F[k - 2].affine_map(AK).minkowski_sum(back)
        state.append(X.b - T.support(X.A))
        inp.append(U.b - T.support(U.A @ K))
    term = XN.b - F[N - 1].support(XN.A)
    decl = shrinking_tube_mpc(system, K, W, X, U, N=N, Q=Q, R=R, P=P, terminal_set=XN, verify_terminal_set=False)
    offsets = {"state_offsets": np.concatenate(state), "input_offsets": np.concatenate(inp), "terminal_offsets": term}
    params = {name: (sl, offsets.get(name, default)) for name, (sl, default) in decl.parameters.items()}
    decl = dataclasses.replace(decl, name="constraint_tightening_smpc", parameters=params,
                               info={**decl.info, "formulation": "constraint-tightening SMPC (Kouvaritakis & Cannon)",
                                     "p": float(p), "stage1_backoff_scale": s})
    return decl, offsets
