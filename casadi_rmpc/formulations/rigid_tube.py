"""Rigid tube MPC [53], problem (2.24), policy u = K x̄ + K_e e + v (2.21)."""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from ..errors import EmptySetError, InvalidArgumentError
from ..sets import Polytope, maximal_positive_invariant, minimal_rpi_outer, rpi_in_template
from ..sets.polytope import VERTEX_METHODS_MAX_DIM
from ._common import check_gain, check_lti, check_set, check_weights, stage_cost
from .declaration import Declaration, DeclarationBuilder, quad

__all__ = ["RigidTubeSets", "rigid_tube_sets", "rigid_tube_mpc", "TUBE_SETS"]

#: how E is computed: "explicit" Raković et al.'s F(α, s) (vertices: the plane), "template" the
#: maximal RPI set in a template hull around it (LPs: any dimension), "auto" the first in the plane, else the second
TUBE_SETS = ("auto", "explicit", "template")


@dataclass
class RigidTubeSets:
    """Offline sets of (2.23)-(2.24): E, X ⊖ E, U ⊖ K_e E and the nominal terminal set X̄_N."""

    E: Polytope
    X_tight: Polytope
    U_tight: Polytope
    terminal_set: Polytope
    info: dict


def rigid_tube_sets(system, K, W, X, U, *, K_e, epsilon: float | None = None, E=None,
                    terminal_set=None, tube: str = "auto") -> RigidTubeSets:
    """E = an RPI set of e+ = (A + B K_e) e + w holding the minimal one, the tightened sets
    (2.23a)-(2.23b), and X̄_N = maximal positive invariant set of x̄+ = (A + BK) x̄ in
    {x̄ ∈ X ⊖ E : K x̄ ∈ U ⊖ K_e E} (Example 2.1). ``epsilon``: the mRPI tolerance, by default
    relative to W (``sets.minimal_rpi_outer``: 1e-2 of W's radius, 1e-3 for P-2.25).

    ``tube`` (``TUBE_SETS``): "explicit" is the text's E, the mRPI outer ε-approximation
    F(α, s) (Example 2.1), whose vertices grow combinatorially with the state dimension (a box W
    in R^4 gives up to 5.6e7); "template" is ``sets.rpi_in_template``, the maximal RPI set that
    reaches at most 10 % beyond F(α, s) along X's normals, K_e' U's normals and ±e_i, found by LPs,
    with F_∞ ⊆ F(α, s) ⊆ E (so the tightenings are within 10 % of the text's); "auto" takes
    "explicit" in the plane (the text's examples, unchanged) and "template" above it.
    ``info["E"]`` records which."""
    if tube not in TUBE_SETS:
        raise InvalidArgumentError(f"tube must be one of {TUBE_SETS}; got {tube!r}")
    info = {}
    if E is None:
        if tube == "auto":
            tube = "explicit" if system.nx <= VERTEX_METHODS_MAX_DIM else "template"
        if tube == "explicit":
            res = minimal_rpi_outer(system, K_e, W, epsilon=epsilon, max_iter=2000)
        else:
            res = rpi_in_template(system, K_e, W, directions=np.vstack([X.A, U.A @ K_e]), epsilon=epsilon)
        E = res.set
        info["mrpi"] = {"terms": res.info.get("s", res.iterations), "alpha": res.info.get("alpha"),
                        "epsilon": res.info["epsilon"], "verified_invariant": res.is_invariant}
        info["E"] = {"tube": tube, "method": res.info.get("method"), "rows": E.n_constraints}
    else:
        info["E"] = {"tube": "given", "rows": E.n_constraints}
    Xt = X.pontryagin_difference(E)
    # U ⊖ K_e E on U's normals: h_{K_e E}(a) = h_E(K_e' a), an LP on E (no image of E is formed)
    Ut = U.tighten(E.support(U.A @ K_e))
    if terminal_set is None:
        if Xt.is_empty or Ut.is_empty:
            terminal_set = Polytope.empty(system.nx)
        else:
            res = maximal_positive_invariant(system, K, X=Xt, U=Ut)
            terminal_set = res.set
            info["terminal_set"] = {"iterations": res.iterations, "verified_invariant": res.is_invariant}
    return RigidTubeSets(E, Xt, Ut, terminal_set, info)


def rigid_tube_mpc(system, K, W, X, U, *, N: int, Q, R, P=None, K_e=None, sets: RigidTubeSets | None = None,
                   epsilon: float | None = None, tube: str = "auto") -> Declaration:
    """Problem (2.24). Decision variables x̄_{t|t} and v_0..v_{N-1}; x_t − x̄_{t|t} ∈ E (2.24g).

    The tightened state and input sets keep the facet normals of X and U; their offsets are the
    parameters ``state_offsets`` and ``input_offsets``; E's offsets are ``tube_offsets``.
    Stage cost ℓ(x̄, K x̄ + v) and terminal cost x̄' P x̄ (LQR Riccati matrix, a Lyapunov, hence
    control-Lyapunov, function on X̄_N). x_t ∈ X is implied by x̄ ∈ X ⊖ E and x_t − x̄ ∈ E.
    """
    system = check_lti(system)
    N, Q, R, P = check_weights(system, N, Q, R, P)
    K = check_gain(system, K)
    K_e = K if K_e is None else check_gain(system, K_e, "K_e")
    W = check_set(W, "W", system.nx)
    X, U = check_set(X, "X", system.nx), check_set(U, "U", system.nu)
    sets = sets or rigid_tube_sets(system, K, W, X, U, K_e=K_e, epsilon=epsilon, tube=tube)
    E, XN = sets.E, sets.terminal_set
    if XN.is_empty:
        raise EmptySetError("rigid tube: the terminal set in X ⊖ E is empty (E does not fit in X, U)")
    Acl = system.A + system.B @ K
    # offsets on X's and U's own normals (support of E), so the parameters keep a fixed template
    hx_tight = X.b - E.support(X.A)
    hu_tight = U.b - E.support(U.A @ K_e)

    b = DeclarationBuilder("rigid_tube_mpc")
    x0, _ = b.initial_state(system.nx)
    hE = b.parameter("tube_offsets", E.b)
    hx = b.parameter("state_offsets", hx_tight)
    hu = b.parameter("input_offsets", hu_tight)
    xbar0 = b.variable("xbar_0", system.nx)
    b.leq(E.A @ (x0 - xbar0) - hE, 0.0)  # (2.24g)
    x = xbar0
    vs = []
    for k in range(N):
        v = b.variable(f"v_{k}", system.nu)
        vs.append(v)
        u = K @ x + v
        b.leq(X.A @ x - hx, 0.0)  # (2.24c)
        b.leq(U.A @ u - hu, 0.0)  # (2.24d)
        b.cost += stage_cost(x, u, Q, R)
        x = Acl @ x + system.B @ v  # (2.24b)
    b.leq(XN.A @ x, XN.b)  # (2.24e)
    b.cost += quad(x, P)
    b.outputs["u0"] = K @ xbar0 + K_e @ (x0 - xbar0) + vs[0]
    b.outputs["xbar0"] = xbar0
    b.outputs["v"] = ca.vertcat(*vs)
    return b.build({"formulation": "rigid tube MPC (2.24)", "N": N, "K": K.tolist(), "K_e": K_e.tolist(),
                    "terminal_cost": "LQR Riccati matrix P",
                    "terminal_set": "nominal maximal PI set in the tightened constraints", **sets.info},
                   horizon=N, gain=K_e)
