"""Ready-made OCPs of the NMPC literature (beyond the text), for the NMPC path and its benchmarks.

* ``cartpole_swingup_ocp``: acados' getting-started swing-up of the pendulum on a cart: RK4
  multiple shooting, N = 20 stages over 1 s, |F| <= 80 N, the cost
  ½ Σ (x'Qx + u'Ru) + ½ x_N'Q x_N with Q = diag(1e3, 1e3, 1e-2, 1e-2), R = 1e-2 (acados writes
  W = 2 diag(...) in its ½-scaled least-squares cost); target the upright state 0.
* ``swingup_ocp``: the cup-and-ball swing-up NLP (9.3) of §9.2 (Ch. 9): the cart-pendulum (9.1)
  of the string's anchor and the ball, RK4 at T_s = 0.01 s, N = 150, the terminal swing state
  φ = 2.44 rad, φ̇ = 4.18 rad/s and the ball's free fall onto the cup's target point after a free
  time t_c; ``x_init`` (hanging at rest below the anchor at (0, 0.51) m) and ``hover_guess`` with
  it. The choices the text leaves open are listed in ``scenarios/s9_2_swingup_rollouts.CHOICES``.
* ``cstr_multistage``: do-mpc's robust multi-stage CSTR (its ``examples/CSTR``): N = 20 steps of
  0.005 h, C_b to 0.6 (stage and terminal cost (C_b - 0.6)²), input rates penalized 0.1 and 1e-3
  in do-mpc's scaled units (F / 100, Q̇ / 2000), T_R <= 140 °C soft (penalty 100), the bounds of
  the example, α ∈ {1, 1.05, 0.95} × β ∈ {1, 1.1, 0.9} (9 branches), robust horizon 1. do-mpc
  collocates the continuous model; here one RK4 step per interval (the same map is handed to
  do-mpc as a discrete model when the two are compared).
* ``segway_ocp``: ampyc's nominal NMPC (``NonlinearMPCParams``): Euler at dt = 0.1, N = 6,
  Σ_{k<N} x'Qx + u'Ru with Q = 100 I, R = 10, |θ| <= 45°, |θ̇| <= 60°, |u| <= 5, x_N = 0.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import casadi as ca
import numpy as np

from ..formulations.declaration import quad
from ..systems.benchmarks import cstr, pendulum_on_cart, segway
from ..systems.lagrangian import cart_pendulum
from .ocp import OCP
from .transcription import MultipleShooting

__all__ = ["cstr_multistage", "MultiStageCSTR", "cartpole_swingup_ocp", "segway_ocp", "segway_robust_nmpc", "RobustSegway", "cartpole_robust_nmpc", "RobustCartPole", "swingup_ocp", "x_init", "hover_guess", "CARTPOLE_TRANSCRIPTION",
           "SEGWAY_TRANSCRIPTION", "SWINGUP"]

#: §9.2's swing-up: the terminal swing state, string length, gravity, step, horizon, and the
#: cup's target point above the string's anchor (the target box at (0, -0.05) in the cup frame,
#: the anchor at (0, -0.09))
SWINGUP = {"phi_f": 2.44, "phidot_f": 4.18, "L": 0.43, "G": 9.81, "DT": 0.01, "N": 150, "target_above_anchor": 0.04}

CARTPOLE_TRANSCRIPTION = MultipleShooting("rk4")
SEGWAY_TRANSCRIPTION = MultipleShooting("euler")  # ampyc's x⁺ = x + dt f(x, u)


def cartpole_swingup_ocp(N: int = 20, horizon_s: float = 1.0, f_max: float = 80.0) -> OCP:
    """The cart-pole swing-up OCP of the module docstring."""
    Q, R = np.diag([1e3, 1e3, 1e-2, 1e-2]), np.diag([1e-2])
    q, r = (lambda v: quad(v, Q)), (lambda v: quad(v, R))
    return OCP(pendulum_on_cart(), N=N, dt=horizon_s / N, stage_cost=lambda x, u, P: 0.5 * (q(x) + r(u)),
               terminal_cost=lambda x, P, E: 0.5 * q(x), u_bounds=([-f_max], [f_max]), name="cartpole")


def segway_ocp(N: int = 6, dt: float = 0.1) -> OCP:
    """ampyc's segway NMPC of the module docstring."""
    q, r = (lambda v: quad(v, 100 * np.eye(2))), (lambda v: quad(v, 10 * np.eye(1)))
    th, om = np.deg2rad(45.0), np.deg2rad(60.0)
    return OCP(segway(), N=N, dt=dt, stage_cost=lambda x, u, P: q(x) + r(u), x_bounds=([-th, -om], [th, om]),
               u_bounds=([-5.0], [5.0]), terminal_state=np.zeros(2), name="segway")


class _EulerTruth:
    """The true systems' nominal part x + dt f(x, u), discretized once: ``step`` runs at every plant
    step of a closed loop, and building the CasADi function there cost more than evaluating it."""

    @functools.cached_property
    def _euler(self):
        return self.ocp.system.discretize(self.ocp.dt, "euler")

    def _nominal(self, x, u) -> np.ndarray:
        return np.asarray(self._euler(x, u, self.ocp.system.p_default)).ravel()


@dataclass(frozen=True, eq=False)
class RobustSegway(_EulerTruth):
    """ampyc's robust NMPC example (``NonlinearRMPCParams``, notebook sim_RNMPC): the segway
    OCP (N = 15, Q = 10 I, R = 100, |θ| <= 30°, |θ̇| <= 45°/s, |u| <= 5, Euler at dt = 0.1), the
    vertices of the differential inclusion of its Euler model over X (cos θ at 0 and 30°) with B,
    and its state-dependent disturbance w = ξ G x, ξ ∈ [0, 1], G = diag(0, dt μ̄), μ̄ = 0.7:
    over X it lies in W = conv(0, G X)."""

    ocp: OCP
    A_vertices: tuple
    B: np.ndarray
    G: np.ndarray
    X: object
    U: object
    W: object

    def step(self, x, u, xi: float) -> np.ndarray:
        """The true system: the Euler model plus w = ξ G x."""
        return self._nominal(x, u) + xi * self.G @ np.asarray(x, float)


def segway_robust_nmpc(k: float = 4.0, g: float = 9.81, length: float = 1.3, c: float = 1.5, mu_bar: float = 0.7,
                       dt: float = 0.1, N: int = 15) -> RobustSegway:
    """ampyc's robust NMPC segway (``RobustSegway``)."""
    from ..sets import Box, convex_hull

    th, om = np.deg2rad(30.0), np.deg2rad(45.0)
    ocp = OCP(segway(k, g, length, c), N=N, dt=dt, stage_cost=lambda x, u, P: quad(x, 10 * np.eye(2)) + quad(u, 100 * np.eye(1)),
              x_bounds=([-th, -om], [th, om]), u_bounds=([-5.0], [5.0]), terminal_state=np.zeros(2), name="robust_segway")
    A = [np.array([[1.0, dt], [dt * (-k + g / length * np.cos(a)), 1.0 - dt * c]]) for a in (0.0, th)]
    G = np.array([[0.0, 0.0], [0.0, dt * mu_bar]])
    X, U = Box([-th, -om], [th, om]), Box([-5.0], [5.0])
    return RobustSegway(ocp, tuple(A), np.array([[0.0], [dt]]), G, X, U, convex_hull(np.vstack([np.zeros((1, 2)), X.vertices @ G.T])))


@dataclass(frozen=True, eq=False)
class RobustCartPole(_EulerTruth):
    """The cart-pole of the NMPC path (acados' pendulum on a cart) stabilized at the upright under
    an additive disturbance on the velocities (our problem, beyond ampyc's examples): |p| <= 1 m,
    |θ| <= 15°, |v| <= 1 m/s, |ω| <= 1 rad/s, |F| <= 10 N, Euler at dt = 0.05, N = 20; W the box
    ±2e-3 on v and ω; the differential inclusion of the Euler model over X x U (64 vertex pairs:
    B varies with θ too)."""

    ocp: OCP
    A_vertices: tuple
    B_vertices: tuple
    X: object
    U: object
    W: object

    def step(self, x, u, w) -> np.ndarray:
        """The true system: the Euler model plus w."""
        return self._nominal(x, u) + np.asarray(w, float)


def cartpole_robust_nmpc(dt: float = 0.05, N: int = 20) -> RobustCartPole:
    """The robust cart-pole of ``RobustCartPole``."""
    from ..sets import Box
    from .nonlinear_tube import differential_inclusion

    hi = np.array([1.0, np.deg2rad(15.0), 1.0, 1.0])
    system = pendulum_on_cart()
    ocp = OCP(system, N=N, dt=dt, stage_cost=lambda x, u, P: quad(x, np.diag([10.0, 10.0, 1.0, 1.0])) + quad(u, 0.1 * np.eye(1)),
              x_bounds=(-hi, hi), u_bounds=([-10.0], [10.0]), terminal_state=np.zeros(4), name="robust_cartpole")
    A_v, B_v = differential_inclusion(system, dt, (-hi, hi), ([-10.0], [10.0]))
    return RobustCartPole(ocp, tuple(A_v), tuple(B_v), Box(-hi, hi), Box([-10.0], [10.0]),
                          Box([0.0, 0.0, -2e-3, -2e-3], [0.0, 0.0, 2e-3, 2e-3]))


def swingup_ocp(m_cup: float, m_ball: float, N: int = SWINGUP["N"], method: str = "rk4") -> OCP:
    """NLP (9.3) for the cup-and-ball (see the module docstring).

    ``method`` is kept for callers; the transcription chooses the integrator."""
    L, G, DT = SWINGUP["L"], SWINGUP["G"], SWINGUP["DT"]
    TARGET_ABOVE_ANCHOR, PHI_F, PHIDOT_F = SWINGUP["target_above_anchor"], SWINGUP["phi_f"], SWINGUP["phidot_f"]
    model = cart_pendulum(m_cup, m_ball, L, G)
    f_weight = (m_cup + m_ball) * G
    Qs, Rs = np.diag([1.0, 1.0, 1e-3, 0.1, 0.1, 1e-3]), np.diag([1e-3, 1e-3])

    def stage(x, u, P):
        dx, du = x - P["x_init"], u - ca.DM([0.0, f_weight])
        return ca.mtimes([dx.T, ca.DM(Qs), dx]) + ca.mtimes([du.T, ca.DM(Rs), du])

    def terminal(x, P, E):
        phi, phid, tc = x[2], x[5], E["t_c"]
        ball = ca.vertcat(x[0] + L * ca.sin(phi), x[1] - L * ca.cos(phi))
        v_ball = ca.vertcat(x[3] + L * ca.cos(phi) * phid, x[4] + L * ca.sin(phi) * phid)
        landing = ball + v_ball * tc + ca.vertcat(0.0, -0.5 * G * tc ** 2) - ca.vertcat(x[0], x[1] + TARGET_ABOVE_ANCHOR)
        return [(phi - P["phi_f"], 0.0, 0.0), (phid - P["phidot_f"], 0.0, 0.0), (landing, 0.0, 0.0)]

    x0 = x_init()
    x_bounds = ([x0[0] - 0.35, x0[1] - 0.25, -np.inf, -2.0, -2.0, -np.inf],
                [x0[0] + 0.35, x0[1] + 0.25, np.inf, 2.0, 2.0, np.inf])
    u_bounds = ([-20.0, f_weight - 20.0], [20.0, f_weight + 20.0])
    return OCP(model.system, N=N, dt=DT, stage_cost=stage, terminal_constraints=terminal, x_bounds=x_bounds,
               u_bounds=u_bounds, parameters={"phi_f": [PHI_F], "phidot_f": [PHIDOT_F]},
               extra_variables={"t_c": (1, 0.05, 1.0, 0.3)}, name="swingup")


def x_init() -> np.ndarray:
    """Hanging at rest below the anchor at (0, 0.51) m."""
    return np.array([0.0, 0.51, 0.0, 0.0, 0.0, 0.0])


def hover_guess(m_cup: float, m_ball: float, N: int = SWINGUP["N"]) -> np.ndarray:
    """Inputs that hold the cup still: the first guess of the NLP."""
    return np.tile([0.0, (m_cup + m_ball) * SWINGUP["G"]], (N, 1))


@dataclass(frozen=True)
class MultiStageCSTR:
    """do-mpc's robust CSTR as the arguments of ``multistage_mpc`` (see the module docstring)."""

    ocp: OCP
    realizations: np.ndarray
    robust_horizon: int
    input_rate_weight: np.ndarray
    soft_constraints: tuple
    x0: np.ndarray
    #: do-mpc's scaling of the variables (its IPOPT works on x / scaling, u / scaling)
    scaling: dict


def cstr_multistage(N: int = 20, dt: float = 0.005) -> MultiStageCSTR:
    """The multi-stage CSTR of the module docstring."""
    from .multistage import realization_grid

    target = 0.6
    ocp = OCP(cstr(), N=N, dt=dt, name="cstr",
              stage_cost=lambda x, u, P: (x[1] - target) ** 2,
              terminal_cost=lambda x, P, E: (x[1] - target) ** 2,
              x_bounds=([0.1, 0.1, 50.0, 50.0], [2.0, 2.0, np.inf, 140.0]),
              u_bounds=([5.0, -8500.0], [100.0, 0.0]))
    # do-mpc's rterm penalizes the change of its scaled inputs: 0.1 (ΔF / 100)² + 1e-3 (ΔQ̇ / 2000)²
    rate = np.array([0.1 / 100.0 ** 2, 1e-3 / 2000.0 ** 2])
    grid = realization_grid({"alpha": [1.0, 1.05, 0.95], "beta": [1.0, 1.1, 0.9]}, ("alpha", "beta"))
    soft = ((lambda x: x[2], 140.0, 100.0),)
    return MultiStageCSTR(ocp, grid, 1, rate, soft, np.array([0.8, 0.5, 134.14, 130.0]),
                          {"T_R": 100.0, "T_K": 100.0, "Q_dot": 2000.0, "F": 100.0})
