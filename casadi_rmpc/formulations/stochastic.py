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

import casadi as ca
import numpy as np

from ..errors import EmptySetError, InvalidArgumentError
from ..sets import Polytope, maximal_positive_invariant
from ._common import check_gain, check_lti, check_set, check_weights, stage_cost
from .declaration import Declaration, DeclarationBuilder, quad

__all__ = ["stochastic_mpc"]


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
        Zf = maximal_positive_invariant(system, K, X=Polytope(X.A, X.b - tightening.state[-1]),
                                        U=Polytope(U.A, U.b - tightening.input[-1])).set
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
                    "terminal": "z_N = 0" if Zf is None else "maximal PI set of A + BK in the stationary tightening", "cost": "on the expected state x̄ from the measurement"})
