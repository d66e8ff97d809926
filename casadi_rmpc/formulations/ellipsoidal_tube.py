"""Tube MPC on an SDP-designed ellipsoidal tube (``solvers.tube_sdp``), as a QP: the nominal plan
starts at the measured state and the constraints tighten by the tube's reach after k steps,

    z_0 = x,  u_k = K z_k + v_k,  z_{k+1} = A z_k + B u_k,
    H_x z_k <= h_x - (1 - ρ^k) δ c_x,  H_u u_k <= h_u - (1 - ρ^k) δ d_u  (k = 0..N-1),  z_N ∈ X_f,

with c_x, d_u the tube's per-row factors (``EllipsoidalTube.state`` / ``input`` are δ c_x, δ d_u):
an error started at 0 stays in ||e||_P <= (1 - ρ^k) δ after k steps. X_f is the maximal robust
positively invariant set of z⁺ = (A + BK) z + d, d in the box of (A + BK)^N {||e||_P <= w̄}, in
the fully tightened sets; then the shifted plan with the new error fed back through K is feasible
at the next step (the tightening shrinks by exactly what the fed-back error adds), so the closed
loop is recursively feasible and never leaves X, U for w ∈ W. Unlike ampyc's form (x - z_0 in
the ellipsoid, a second-order cone) this stays a QP for DAQP and the real-time backend.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from ..errors import DimensionError, EmptySetError, InvalidArgumentError
from ..sets import Box, Polytope, maximal_robust_positive_invariant
from ._common import check_lti, check_set, check_weights, stage_cost, tightened
from .declaration import Declaration, DeclarationBuilder, quad

__all__ = ["ellipsoidal_tube_mpc", "ellipsoidal_tube_terminal_set"]


def ellipsoidal_tube_terminal_set(system, tube, X, U, N: int) -> Polytope:
    """X_f of the module docstring for the tube and horizon N."""
    AK = system.A + system.B @ tube.K
    M = np.linalg.matrix_power(AK, int(N))
    half = tube.w_bar * np.sqrt(np.diag(M @ np.linalg.inv(tube.P) @ M.T))
    return maximal_robust_positive_invariant(system, tube.K, X=tightened(X, tube.state, "X ⊖ tube"),
                                             U=tightened(U, tube.input, "U ⊖ K tube"), W=Box(-half, half)).set


def _check_tube(system, tube, X, U) -> None:
    """The tube was certified for this system, X and U (its sizes), before any arithmetic with it."""
    if not all(hasattr(tube, f) for f in ("K", "P", "rho", "state", "input")):  # solvers sit above formulations
        raise InvalidArgumentError(f"tube must be an EllipsoidalTube (solvers.certify_tube); got {type(tube).__name__}")
    K, P = np.atleast_2d(tube.K), np.atleast_2d(tube.P)
    if K.shape != (system.nu, system.nx) or P.shape != (system.nx, system.nx):
        raise DimensionError(f"the tube has K {K.shape} and P {P.shape}; this system needs K ({system.nu}, {system.nx}) "
                             f"and P ({system.nx}, {system.nx})")
    for name, values, S in (("state", tube.state, X), ("input", tube.input, U)):
        if np.size(values) != S.n_constraints:
            raise DimensionError(f"the tube's {name} tightenings are {np.size(values)}; the set has {S.n_constraints} "
                                 "rows: certify the tube with the same X and U")


def ellipsoidal_tube_mpc(system, tube, X, U, *, N: int, Q, R, P=None, terminal_set=None) -> Declaration:
    """The QP of the module docstring for an ``EllipsoidalTube`` (certified by ``certify_tube``)."""
    system = check_lti(system)
    N, Q, R, P = check_weights(system, N, Q, R, P)
    X, U = check_set(X, "X", system.nx), check_set(U, "U", system.nu)
    _check_tube(system, tube, X, U)
    K = np.atleast_2d(tube.K)
    XN = terminal_set if terminal_set is not None else ellipsoidal_tube_terminal_set(system, tube, X, U, N)
    if XN.is_empty:
        raise EmptySetError("ellipsoidal tube MPC: the terminal set in the tightened constraints is empty")
    b = DeclarationBuilder("ellipsoidal_tube_mpc")
    x0, _ = b.initial_state(system.nx)
    z, vs = x0, []
    for k in range(N):
        v = b.variable(f"v_{k}", system.nu)
        vs.append(v)
        u = K @ z + v
        shrink = 1.0 - tube.rho ** k
        b.leq(X.A @ z, X.b - shrink * tube.state)
        b.leq(U.A @ u, U.b - shrink * tube.input)
        b.cost += stage_cost(z, u, Q, R)
        z = system.A @ z + system.B @ u
    b.leq(XN.A @ z, XN.b)
    b.cost += quad(z, P)
    b.outputs["u0"] = K @ x0 + vs[0]
    b.outputs["v"] = ca.vertcat(*vs)
    return b.build({"formulation": "ellipsoidal tube MPC (SDP-designed tube, incremental tightening)", "N": N,
                    "K": K.tolist(), "tube": dict(tube.certificate), "terminal_set_facets": XN.n_constraints})
