"""Nonlinear tube MPC with incremental-stability tightening (Bayer, Bürger & Allgöwer 2013; Köhler
et al.), declared from any OCP and an ellipsoidal tube designed on a differential inclusion of its
model (``solvers.tube_sdp.ellipsoidal_tube(..., A_vertices=...)``).

With the tube's contraction ρ in the metric P (‖f(x, v + K(x − z)) − f(z, v)‖_P <= ρ ‖x − z‖_P for
the model's Jacobians in the hull of the vertices) and ‖w‖_P <= w̄ for every disturbance, the
nominal plan starts at the measured state (z_0 = x) and stage k's bounds are tightened by the
tube's reach after k steps, (1 − ρ^k) δ c (δ = w̄ / (1 − ρ), c the rows' ‖P^{-1/2} h‖). The
terminal set is the sublevel set ‖z_N‖_P <= r of the equilibrium: r >= ρ^N w̄ / (1 − ρ) keeps the
shifted plan, completed by u = K z, inside it, and r <= (b − (1 − ρ^N) δ c) / c keeps its last
stage inside the tightened bounds, so the closed loop is recursively feasible and never leaves
the bounds for any disturbance the tube covers (additive, or state dependent: w = G x over X).
"""

from __future__ import annotations

import dataclasses

import casadi as ca
import numpy as np

from ..errors import EmptySetError, InvalidArgumentError
from .ocp import OCP

__all__ = ["nonlinear_tube_ocp", "differential_inclusion", "MARGIN"]


def differential_inclusion(system, dt: float, x_bounds, u_bounds, *, method: str = "euler", points: int = 5,
                           pad: float = 0.05):
    """Vertex pairs (A_i, B_i) of a polytopic differential inclusion of the discretized model over
    the box x_bounds x u_bounds: the interval hull of its Jacobians on a grid of ``points`` per
    axis, each varying entry's interval widened by ``pad`` of its width (the grid can miss an
    extreme between its points; ``certify_tube`` and the sampled check of a scenario say whether
    the tube contracts on the true Jacobians). 2^m pairs for m varying entries."""
    import itertools

    F = system.discretize(dt, method)
    x, u = ca.SX.sym("x", system.nx), ca.SX.sym("u", system.nu)
    nxt = F(x, u, system.p_default)
    J = ca.Function("J", [x, u], [ca.jacobian(nxt, x), ca.jacobian(nxt, u)])
    lo, hi = (np.concatenate([np.asarray(a, float), np.asarray(b, float)]) for a, b in zip(x_bounds, u_bounds))
    grid = [np.linspace(a, b, points) for a, b in zip(lo, hi)]
    As, Bs = [], []
    for pt in itertools.product(*grid):
        a, b = J(np.array(pt[:system.nx]), np.array(pt[system.nx:]))
        As.append(np.array(a))
        Bs.append(np.array(b))
    M = np.concatenate([np.array(As).reshape(len(As), -1), np.array(Bs).reshape(len(Bs), -1)], axis=1)
    mlo, mhi = M.min(axis=0), M.max(axis=0)
    width = mhi - mlo
    vary = np.flatnonzero(width > 1e-12)
    mlo[vary], mhi[vary] = mlo[vary] - pad * width[vary], mhi[vary] + pad * width[vary]
    if len(vary) > 12:
        raise InvalidArgumentError(f"{len(vary)} Jacobian entries vary over the box: 2^{len(vary)} vertices are too many")
    na = system.nx * system.nx
    A_v, B_v = [], []
    for bits in itertools.product((0, 1), repeat=len(vary)):
        m = mlo.copy()
        m[vary] = np.where(np.array(bits, bool), mhi[vary], mlo[vary])
        A_v.append(m[:na].reshape(system.nx, system.nx))
        B_v.append(m[na:].reshape(system.nx, system.nu))
    return A_v, B_v


def _box(bounds, n, name):
    if bounds is None:
        raise InvalidArgumentError(f"nonlinear tube MPC: the OCP needs finite {name} bounds")
    lo, hi = (np.broadcast_to(np.asarray(b, float), (n,)) for b in bounds)
    if not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi))):
        raise InvalidArgumentError(f"nonlinear tube MPC: the OCP needs finite {name} bounds")
    return np.vstack([np.eye(n), -np.eye(n)]), np.concatenate([hi, -lo])


#: how far inside the bounds the plans stay: an NLP solver meets its constraints to its own
#: tolerance (IPOPT's answers left |u| <= 10 by 1e-7 in the cart-pole's full run without it)
MARGIN = 1e-6


def nonlinear_tube_ocp(ocp: OCP, tube, *, equilibrium=None, margin: float = MARGIN) -> OCP:
    """The OCP of the tube MPC of the module docstring: ``ocp``'s model, costs and horizon, its
    box bounds replaced by the stage-dependent tightened ones and its terminal constraint by
    ‖z_N − x_e‖_P <= r (the largest r the argument allows). The equilibrium x_e (default 0) must
    hold with the input 0 (f(x_e, 0) = x_e) and K x_e = 0. ``margin``: every bound moved inward
    by it (solver tolerances)."""
    nx, nu = ocp.system.nx, ocp.system.nu
    HX, hx = _box(ocp.x_bounds, nx, "state")
    HU, hu = _box(ocp.u_bounds, nu, "input")
    hx, hu = hx - float(margin), hu - float(margin)
    P, K = np.asarray(tube.P, float), np.atleast_2d(np.asarray(tube.K, float))
    Pinv = np.linalg.inv(P)
    cx = np.sqrt(np.einsum("ij,jk,ik->i", HX, Pinv, HX))
    cu = np.sqrt(np.einsum("ij,jk,ik->i", HU @ K, Pinv, HU @ K))
    rho, w_bar, delta, N = float(tube.rho), float(tube.w_bar), float(tube.delta), int(ocp.N)
    xe = np.zeros(nx) if equilibrium is None else np.asarray(equilibrium, float)
    r_min = rho ** N * w_bar / (1.0 - rho)
    r_max = min(np.min((hx - HX @ xe - (1.0 - rho ** N) * delta * cx) / cx),
                np.min((hu - (1.0 - rho ** N) * delta * cu) / np.where(cu > 0, cu, np.inf)))
    if not r_max >= r_min > 0.0 or r_max <= 0.0:
        raise EmptySetError(f"nonlinear tube MPC: no terminal sublevel set: r must lie in [{r_min:.3g}, {r_max:.3g}]")

    def path(x, u, Pm, k):
        shrink = 1.0 - rho ** k
        return [(ca.mtimes(ca.DM(HX), x), -np.inf, hx - shrink * delta * cx),
                (ca.mtimes(ca.DM(HU), u), -np.inf, hu - shrink * delta * cu)]

    def terminal(x, Pm, E):
        dz = x - ca.DM(xe)
        return [(ca.mtimes([dz.T, ca.DM(P), dz]), -np.inf, r_max ** 2)]

    info = {**ocp.info, "tube": {"rho": rho, "w_bar": w_bar, "delta": delta, "terminal_radius": float(r_max),
                                 "terminal_radius_min": float(r_min)}}
    return dataclasses.replace(ocp, x_bounds=None, u_bounds=None, path_constraints=path, terminal_constraints=terminal,
                               terminal_state=None, terminal_set=None, name=f"{ocp.name}_tube", info=info)
