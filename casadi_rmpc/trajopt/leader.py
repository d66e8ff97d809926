"""The leader's MPC of Ch. 10 in its tractable form (10.19): an OCP (``leader_ocp``), declared once
as a receding-horizon NLP by single shooting (``leader_nmpc``).

min Σ_{k=1}^N (T(S_k) - S_tar)' Q_s (T(S_k) - S_tar) + u_{k-1}' Q_i u_{k-1}
      + Σ_{i=1}^d Σ_j mask_j ℓ(‖α_i [S_k,1; S_k,3] + (1 - α_i) R_k - c_j‖)
s.t.  S_k = S_{k-1} + T_s f_c(S_{k-1}, u_{k-1}, K_2 u_{k-1})   (Euler, (10.10c): v = f_1(u) = K_2 u)
      u_k ∈ U (10.5),  S_0 = Ŝ_t^(l)

- The obstacle set C_{l,t} is a point cloud: a fixed-capacity parameter buffer ``obstacles``
  (capacity x 2) with a 0/1 ``obstacle_mask``, so new points never rebuild the solver (the caller
  keeps the points nearest the rod in the buffer).
- dist(x, C) of (10.19) is a minimum over the cloud, which is not smooth; ℓ is applied to every
  point's distance and summed. ℓ(d) = w_obs max(0, d_s - d)² / (d + ε) vanishes beyond d_s, so the
  sum differs from ℓ(dist) only where several points are within d_s, and it is C¹ (IPOPT needs
  derivatives; the author's ℓ, 6/(0.001 + d) within 0.3 m and 0.1 outside, is discontinuous).
- The cloud penalty is the OCP's ``PointCost`` on the rod's d points of x_1..x_N, so the cost's
  gradient and Hessian are declared with their structure (``cost_gradient``, ``cost_hessian``): each rod point p_{k,i} enters only
  through Σ_j mask_j ℓ(‖p - c_j‖), whose gradient g and 2x2 Hessian G in p are one loop over the
  cloud (g and G in closed form, ``obstacle_cost_derivatives``), so ∇f = Σ_{k,i} J' g + ∇(tracking)
  and ∇²f = Σ_{k,i} (J' G J + Σ_r g_r ∇²p_r) + ∇²(tracking), J = ∂p/∂z. That is exact (a
  test compares it with CasADi's AD of f), costs 2x2 blocks instead of CasADi's dense
  reverse-over-forward sweeps through the dynamics for every (stage, α, point) term, and with
  ``call_nodes`` its generated C holds the cloud loop once (1.1 MB per IPOPT solver; a library
  holds a cold and a warm-start one, 2.2 MB, built in about a minute).
- The tracking and input costs are the stage cost on x_{k+1} (``stage_cost_state="next"``): (10.19)
  sums over k = 1..N; the model input is w = [u; K_2 u], so the OCP's input is u (3).
- T(S) is the tracked state: S itself, or (after a role switch, ``track_follower`` = 1) the
  follower's [X_f, Ẋ_f, Y_f, Ẏ_f, θ + π, θ̇]: "penalizing the deviation of the initial leader from
  S_tar" (§10.3.6).
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from ..errors import InvalidArgumentError
from ..formulations.declaration import Declaration, quad
from ..systems.nonlinear import NonlinearSystem
from ..systems.rod import RodParameters, rod_transport
from .ocp import OCP, PointCost
from .transcription import SingleShooting, transcribe

__all__ = ["leader_ocp", "leader_nmpc", "obstacle_cost", "obstacle_cost_derivatives", "ALPHAS"]

#: α samples along the rod (d = 11: both robots and nine points between)
ALPHAS = tuple(np.linspace(0.0, 1.0, 11))


def obstacle_cost(d, d_s: float = 0.3, weight: float = 150.0, eps: float = 0.01):
    """ℓ of (10.19) (see the module docstring); works on CasADi and numpy values."""
    gap = d_s - d
    if isinstance(d, (ca.SX, ca.MX, ca.DM)):
        return weight * ca.fmax(gap, 0) ** 2 / (d + eps)
    return weight * np.maximum(gap, 0.0) ** 2 / (np.asarray(d) + eps)


def _cloud_penalty(capacity: int, d_s: float, weight: float, call_node: bool):
    """Σ_j mask_j ℓ(‖p - c_j‖) as one CasADi Function of (p, C, mask). With ``call_node`` it is
    mapped over the cloud and kept as a call node (``never_inline``): the NLP's graph and its
    generated C then hold ℓ once, not once per (stage, α, point) — 3 x 11 x 96 copies made the
    generated C 38 MB; otherwise an SX function that the NLP inlines."""
    if not call_node:
        P, obs, m = ca.SX.sym("p", 2), ca.SX.sym("obstacles", 2 * capacity), ca.SX.sym("mask", capacity)
        dist = ca.sqrt(ca.sum1((ca.reshape(obs, 2, capacity) - ca.repmat(P, 1, capacity)) ** 2) + 1e-9)
        return ca.Function("cloud_penalty", [P, obs, m], [ca.dot(m, obstacle_cost(dist.T, d_s, weight))])
    p, c = ca.SX.sym("p", 2), ca.SX.sym("c", 2)
    d = ca.sqrt(ca.sumsqr(p - c) + 1e-9)
    ell = ca.Function("obstacle_cost", [p, c], [obstacle_cost(d, d_s, weight)])
    P, obs, m = ca.MX.sym("p", 2), ca.MX.sym("obstacles", 2 * capacity), ca.MX.sym("mask", capacity)
    total = ca.mtimes(ell.map(capacity)(ca.repmat(P, 1, capacity), ca.reshape(obs, 2, capacity)), m)
    return ca.Function("cloud_penalty", [P, obs, m], [total], {"never_inline": True})


def obstacle_cost_derivatives(p, c, d_s: float = 0.3, weight: float = 150.0, eps: float = 0.01):
    """(g, G): the gradient and Hessian in p of ℓ(‖p - c‖) (``obstacle_cost``), in closed form on
    SX: with d = √(‖p - c‖² + 1e-9), a = max(0, d_s - d), s = d + ε and u = (p - c)/d,

        ℓ' = -w a (2 s + a) / s²,   ℓ'' = 2 w (s + a)² / s³ where a > 0, else 0,
        g = ℓ' u,   G = ℓ'' u u' + (ℓ' / d) (I - u u').

    Equal to CasADi's AD of ℓ to rounding (a test checks it), at half the instructions: this is
    the inner loop of the leader's derivatives (3 stages x 11 rod points x the cloud)."""
    diff = p - c
    d = ca.sqrt(ca.sumsqr(diff) + 1e-9)
    a = ca.fmax(d_s - d, 0)
    s = d + eps
    r = 1 / s
    l1 = -weight * a * (2 * s + a) * r * r
    l2 = ca.if_else(a > 0, 2 * weight * (s + a) ** 2 * r * r * r, 0)
    u = diff / d
    k = l1 / d
    return l1 * u, (l2 - k) * ca.mtimes(u, u.T) + k * ca.SX.eye(2)


def _cloud_derivatives(capacity: int, d_s: float, weight: float, call_node: bool):
    """(g, G) = gradient and Hessian in p of Σ_j mask_j ℓ(‖p - c_j‖), as one Function of
    (p, C, mask): the per-point derivatives (``obstacle_cost_derivatives``) mapped over the cloud
    (a loop in generated C), kept as a call node when ``call_node``."""
    q, c = ca.SX.sym("p", 2), ca.SX.sym("c", 2)
    g, G = obstacle_cost_derivatives(q, c, d_s, weight)
    one = ca.Function("obstacle_cost_derivatives", [q, c], [g, ca.reshape(G, 4, 1)])
    P, obs, m = ca.MX.sym("p", 2), ca.MX.sym("obstacles", 2 * capacity), ca.MX.sym("mask", capacity)
    gs, Gs = one.map(capacity, "serial")(ca.repmat(P, 1, capacity), ca.reshape(obs, 2, capacity))
    out = [ca.mtimes(gs, m), ca.reshape(ca.mtimes(Gs, m), 2, 2)]
    f = ca.Function("cloud_penalty_derivatives", [P, obs, m], out, {"never_inline": True} if call_node else {})
    return f if call_node else f.expand()


def leader_system(K2: float = 0.5, params: RodParameters = RodParameters()) -> NonlinearSystem:
    """(10.3) with the follower's forces v = f_1(u) = K_2 u of (10.10c): input u (3)."""
    model = rod_transport(params)
    S, u = ca.SX.sym("S", 6), ca.SX.sym("u", 3)
    return NonlinearSystem(S, u, model.f(S, ca.vertcat(u, K2 * u), ca.DM.zeros(0, 1)), name="leader",
                           state_names=model.state_names)


def leader_ocp(*, N: int = 3, dt: float = 0.03, K2: float = 0.5, capacity: int = 96,
               Q_s=(120.0, 4.0, 120.0, 4.0, 0.0, 0.01), Q_i=(0.05, 0.05, 0.01), u_max=(5.0, 5.0, 0.5),
               params: RodParameters = RodParameters(), alphas=ALPHAS, d_s: float = 0.3,
               weight: float = 150.0, call_nodes: bool = False) -> OCP:
    """(10.19) with Table 10.1's N, T_s, K_2 and §10.4.1's weights (see the module docstring).
    ``call_nodes``: the cloud penalty as one mapped function call per rod point (for code
    generation) instead of inlined expressions."""
    if not (0.0 <= K2 < 1.0):
        raise InvalidArgumentError(f"K2 = {K2}: §10.3.1 takes K_2 in [0, 1)")
    if capacity < 1 or N < 1:
        raise InvalidArgumentError("N and capacity must be positive")
    Qs, Qi, L = np.diag(Q_s), np.diag(Q_i), params.length

    def rod(S):
        lead = ca.vertcat(S[0], S[2])
        return lead, lead - L * ca.vertcat(ca.cos(S[4]), ca.sin(S[4]))

    def tracking(S, u, P):  # T(S) of the module docstring, on x_{k+1}
        th, thd = S[4], S[5]
        _, R = rod(S)
        fol = ca.vertcat(R[0], S[1] + L * ca.sin(th) * thd, R[1], S[3] - L * ca.cos(th) * thd, th + np.pi, thd)
        w = P["track_follower"]
        return quad((1 - w) * S + w * fol - P["target"], Qs) + quad(u, Qi)

    def points(S, P):
        lead, R = rod(S)
        return [a * lead + (1 - a) * R for a in alphas]

    cloud = PointCost(points, _cloud_penalty(capacity, d_s, weight, call_nodes), ("obstacles", "obstacle_mask"),
                      _cloud_derivatives(capacity, d_s, weight, call_nodes))
    u_max = np.asarray(u_max, float)
    return OCP(leader_system(K2, params), N, dt, stage_cost=tracking, stage_cost_state="next",
               u_bounds=(-u_max, u_max), point_costs=(cloud,), name="leader",
               parameters={"obstacles": np.zeros(2 * capacity), "obstacle_mask": np.zeros(capacity),
                           "target": [3.0, 0.0, 3.95, 0.0, 0.0, 0.0], "track_follower": [0.0]},
               info={"formulation": "leader MPC (10.19)", "T_s": dt, "K2": K2, "capacity": capacity,
                     "alphas": list(alphas),
                     "obstacle_cost": f"{weight} max(0, {d_s} - d)^2 / (d + 0.01), summed",
                     "discretization": "Euler at T_s (the author's), v = K_2 u",
                     "cloud_penalty": "call nodes" if call_nodes else "inlined",
                     "hessian": "structured: per rod point 2x2 blocks of the cloud penalty (exact)"})


def leader_nmpc(**options) -> Declaration:
    """The receding-horizon NLP of ``leader_ocp(**options)``: single shooting with Euler (the
    author's), the measured joint state as ``x_meas``, the obstacle buffer ``obstacles``
    (capacity x 2, column-major) with ``obstacle_mask``, ``target`` and ``track_follower``."""
    return transcribe(leader_ocp(**options), SingleShooting("euler"), mpc=True).declaration
