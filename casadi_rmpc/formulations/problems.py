"""The text's problems and the gains it gives for them: one copy of every number.

P-2.25 and P-2.54 (Ch. 2-4) as ``Problem``s; the Ch. 6 examples (6.23) and §6.7.1; the iterative
tasks of Ch. 5 (5.17), Ch. 7 (P-7.5) and Ch. 8 (P-8.16) as frozen dataclasses (hashable: a
campaign's worker cache is keyed by them) with the weights Q, R as matrices. Every test,
benchmark, notebook, algorithm and scenario takes these numbers from here.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..sets import Box, Polytope
from ..systems import LPVSystem, LTISystem, chain_of_masses, quadrotor_hover
from .problem import Problem

__all__ = ["Problem", "p2_25", "p2_54", "p6_23", "p6_7", "OffsetProblem", "LPVAdaptationProblem", "LipschitzProblem", "LRBFProblem", "ICLProblem",
           "K_CH3", "K_CH4", "KZ_E06", "KZ_E09", "K_E15", "pendulum_sf",
           "pendulum_smpc", "PENDULUM_SMPC_NOISE_COV", "pendulum_rmpc",
           "pendulum_rmpc_smpc", "chain_of_masses_problem", "quadrotor_hover_problem", "CHAIN_DAMPING",
           "QUADROTOR_X_MAX", "QUADROTOR_U_MAX"]

K_CH3 = np.array([[-0.4866, -0.4374]])  # §3.4: Ch. 3's K for P-2.54
K_CH4 = np.array([[-0.452, -0.418]])  # §4.5: Algorithm 1's K for P-2.54
KZ_E06 = np.array([[-0.7701, -0.7936]])  # §3.4.1: the gain of Z of [15]
KZ_E09 = np.array([[-1.2604, -0.7036]])  # §4.5.1
K_E15 = np.array([[-0.85, -1.5]])  # §6.7.1


def p2_25() -> Problem:
    """Example 2.1 (2.25): double-integrator-like LTI system, X = [-8, 8]^2, U = [-4, 4], ||w||∞ <= 0.1."""
    return Problem(
        system=LTISystem([[1.0, 0.05], [0.0, 1.0]], [[0.0], [1.1]]),
        X=Box([-8.0, -8.0], [8.0, 8.0]),
        U=Box([-4.0], [4.0]),
        W=Box([-0.1, -0.1], [0.1, 0.1]),
        Q=10.0 * np.eye(2),
        R=np.array([[2.0]]),
        source="Example 2.1, eq. (2.25)",
    )


def p2_54() -> Problem:
    """Example 2.4 (2.54): LPV benchmark with P_A, P_B of 4 vertices each."""
    dA = [np.array([[0.0, a], [c, 0.0]]) for a in (-0.1, 0.1) for c in (-0.1, 0.1)]
    dB = [np.array([[0.0], [0.1]]), np.array([[0.0], [-0.1]]),
          np.array([[0.1], [0.0]]), np.array([[-0.1], [0.0]])]
    return Problem(
        system=LPVSystem([[1.0, 0.15], [0.1, 1.0]], [[0.1], [1.1]], dA, dB),
        X=Box([-8.0, -8.0], [8.0, 8.0]),
        U=Box([-4.0], [4.0]),
        W=Box([-0.1, -0.1], [0.1, 0.1]),
        Q=10.0 * np.eye(2),
        R=np.array([[2.0]]),
        source="Example 2.4, eq. (2.54)",
    )


def pendulum_sf() -> Problem:
    """Beyond the text: ampyc's safety-filter example (``SFParams``, its notebook sim_SF): the
    pendulum linearized about the upright, Euler at dt = 0.1, k = 8, g = 9.81, l = 1.3, c = 1;
    -30° <= θ <= 45°, |θ̇| <= 30°/s, |u| <= 2. ampyc's example has no disturbance; W = [-1e-3,
    1e-3]² (rad, rad/s) is ours, for the robust filter on the same system. Q = I, R = 1 weight the
    LQR gain of the filter's terminal controller."""
    dt, k, g, l, c = 0.1, 8.0, 9.81, 1.3, 1.0
    return Problem(
        system=LTISystem([[1.0, dt], [dt * (-k + g / l), 1.0 - dt * c]], [[0.0], [dt]], dt=dt),
        X=Polytope(np.array([[1.0, 0.0], [-1.0, 0.0], [0.0, 1.0], [0.0, -1.0]]), np.deg2rad([45.0, 30.0, 30.0, 30.0])),
        U=Box([-2.0], [2.0]),
        W=Box([-1e-3, -1e-3], [1e-3, 1e-3]),
        Q=np.eye(2),
        R=np.eye(1),
        source="ampyc SFParams (notebook sim_SF); W ours",
    )


#: ampyc's SMPC noise: Gaussian, zero mean, covariance 5e-4 I (rad², rad²/s²)
PENDULUM_SMPC_NOISE_COV = 5e-4 * np.eye(2)


def pendulum_smpc() -> Problem:
    """Beyond the text: ampyc's stochastic-MPC example (``SMPCParams``, its notebook sim_SMPC): the
    pendulum linearized about the upright with k = 4, c = 1.5 (Euler, dt = 0.1, g = 9.81, l = 1.3),
    |θ| <= 30°, |θ̇| <= 45°/s, |u| <= 5, Q = I, R = 10; the noise is Gaussian with covariance
    ``PENDULUM_SMPC_NOISE_COV`` (``W`` holds ampyc's box of it, ±0.2°, ±0.3°/s, unused by the
    Gaussian PRS)."""
    dt, k, g, l, c = 0.1, 4.0, 9.81, 1.3, 1.5
    return Problem(
        system=LTISystem([[1.0, dt], [dt * (-k + g / l), 1.0 - dt * c]], [[0.0], [dt]], dt=dt),
        X=Polytope(np.array([[1.0, 0.0], [-1.0, 0.0], [0.0, 1.0], [0.0, -1.0]]), np.deg2rad([30.0, 30.0, 45.0, 45.0])),
        U=Box([-5.0], [5.0]),
        W=Box(-np.deg2rad([0.2, 0.3]), np.deg2rad([0.2, 0.3])),
        Q=np.eye(2),
        R=np.array([[10.0]]),
        source="ampyc SMPCParams (notebook sim_SMPC)",
    )


def pendulum_rmpc() -> Problem:
    """Beyond the text: ampyc's robust-MPC example (``RMPCParams``, its notebook sim_RMPC): the
    pendulum of ``pendulum_smpc`` with W the box ±0.4°, ±0.5°/s, Q = 100 I, R = 10."""
    base = pendulum_smpc()
    return Problem(system=base.system, X=base.X, U=base.U,
                   W=Box(-np.deg2rad([0.4, 0.5]), np.deg2rad([0.4, 0.5])), Q=100.0 * np.eye(2), R=np.array([[10.0]]),
                   source="ampyc RMPCParams (notebook sim_RMPC)")


def pendulum_rmpc_smpc() -> Problem:
    """Beyond the text: ampyc's robust / constraint-tightening stochastic MPC example
    (``RMPCSMPCParams``, notebook sim_RMPC_SMPC): the pendulum with k = 0, c = 0.5, dt = 0.15,
    |θ|, |θ̇| <= 25°, |u| <= 4, w uniform on the box ±2°, ±2.2°/s, Q = I, R = 1000."""
    dt, k, g, l, c = 0.15, 0.0, 9.81, 1.3, 0.5
    return Problem(system=LTISystem([[1.0, dt], [dt * (-k + g / l), 1.0 - dt * c]], [[0.0], [dt]], dt=dt),
                   X=Box(-np.deg2rad([25.0, 25.0]), np.deg2rad([25.0, 25.0])), U=Box([-4.0], [4.0]),
                   W=Box(-np.deg2rad([2.0, 2.2]), np.deg2rad([2.0, 2.2])), Q=np.eye(2), R=np.array([[1000.0]]),
                   source="ampyc RMPCSMPCParams (notebook sim_RMPC_SMPC)")


@dataclass(frozen=True, eq=False)
class OffsetProblem:
    """§6.6 (6.23): the offset-adaptation example of E14: x⁺ = A x + B u + E θ_t + w with the true
    offset θ_t = theta0 + t·rate, Θ_0 = Ω, Δθ ∈ rate_set, the stage cost x'Qx + u'Ru (the text's
    P of Assumption 6.3: ||x||² + 10 ||u||²)."""

    system: LTISystem
    E: np.ndarray
    W: Polytope
    w_bar: np.ndarray
    Omega: Polytope
    rate_set: Polytope
    theta0: np.ndarray
    rate: np.ndarray
    X: Polytope
    U: Polytope
    Q: np.ndarray
    R: np.ndarray
    N: int
    x_S: np.ndarray
    source: str


def p6_23() -> OffsetProblem:
    """§6.6 (6.23): E14's problem (see ``OffsetProblem``)."""
    return OffsetProblem(
        system=LTISystem([[1.2, 1.5], [0.0, 1.3]], [[0.0], [1.0]]),
        E=np.eye(2),
        W=Box([-0.1, -0.1], [0.1, 0.1]),
        w_bar=np.array([0.1, 0.1]),
        Omega=Box([-0.5, -0.5], [0.5, 0.5]),
        rate_set=Box([-0.05, -0.05], [0.05, 0.05]),
        theta0=np.array([0.49, 0.49]),
        rate=np.array([-0.0395, -0.0395]),
        X=Box([-5.0, -2.5], [5.0, 2.5]),
        U=Box([-4.0], [4.0]),
        Q=np.eye(2),
        R=np.array([[10.0]]),
        N=6,
        x_S=np.array([-3.21, -0.25]),
        source="§6.6, (6.23)",
    )


@dataclass(frozen=True, eq=False)
class LPVAdaptationProblem:
    """§6.7.1: the LPV example of E15/E16: A(θ) = A0 + Σ θ_i A_i, B(θ) = B0 + Σ θ_i B_i with the
    true θ^a = theta_true inside Θ_0, the Ch. 3 robust MPC's X, U, W, N, Q, R and its gain K."""

    A0: np.ndarray
    B0: np.ndarray
    A_list: list
    B_list: list
    theta_true: np.ndarray
    Theta0: Polytope
    X: Polytope
    U: Polytope
    W: Polytope
    N: int
    Q: np.ndarray
    R: np.ndarray
    K: np.ndarray
    source: str


def p6_7() -> LPVAdaptationProblem:
    """§6.7.1: E15/E16's problem (see ``LPVAdaptationProblem``)."""
    return LPVAdaptationProblem(
        A0=np.array([[0.5, 0.2], [-0.1, 0.6]]),
        B0=np.array([[0.0], [0.5]]),
        A_list=[np.array([[0.042, 0.0], [0.072, 0.03]]), np.zeros((2, 2)),
                np.array([[0.015, 0.019], [0.009, 0.035]])],
        B_list=[np.array([[0.01], [0.0]]), np.array([[0.02], [0.01]]), np.zeros((2, 1))],
        theta_true=np.array([0.2, 0.8, 0.05]),
        Theta0=Box(-1.5 * np.ones(3), 1.5 * np.ones(3)),
        X=Box([-1.0, -1.0], [1.0, 1.0]),
        U=Box([-1.0], [1.0]),
        W=Box([-0.2, -0.2], [0.2, 0.2]),
        N=3,
        Q=10.0 * np.eye(2),  # printed "Q = 10": read as 10 I_2
        R=np.array([[1.0]]),
        K=K_E15,
        source="§6.7.1",
    )


class _TaskProblem:
    """What the iterative tasks share: the system (A, B), the weights and the stage cost."""

    def system(self) -> LTISystem:
        """The LTISystem (A, B) of the task."""
        return LTISystem(np.array(self.A), np.array(self.B))

    def weights(self) -> tuple[np.ndarray, np.ndarray]:
        """(Q, R) as arrays."""
        return np.array(self.Q, float), np.array(self.R, float)

    def stage_cost(self, x, u, x_ref=None) -> float:
        """(x - x_ref)' Q (x - x_ref) + u' R u (x_ref = 0 when not given)."""
        Q, R = self.weights()
        dx = np.asarray(x, float) - (0.0 if x_ref is None else np.asarray(x_ref, float))
        u = np.atleast_1d(np.asarray(u, float))
        return float(dx @ Q @ dx + u @ R @ u)


@dataclass(frozen=True)
class LipschitzProblem(_TaskProblem):
    """(5.17) by default, with A = [[1.2, 1.3], [0, 1.5]]: the printed [[1.2, 1.5], [0, 1.3]] sends
    x_S = [-1, 2] to x_1 = 1.8 + d_1 > 1.5 whatever the input (B = [0, 1]'), so (5.17) would be
    infeasible at its own start; the swapped entries (the matrix of Ch. 7 and of the author's code)
    make it feasible. Q = 10 I, R = 2 (the LQR's: (5.17) gives no stage weights)."""

    A: tuple = ((1.2, 1.3), (0.0, 1.5))
    B: tuple = ((0.0,), (1.0,))
    x_lo: tuple = (-1.0, -1.0)
    x_hi: tuple = (1.5, 3.0)
    u_lo: float = -4.0
    u_hi: float = 1.0
    x_S: tuple = (-1.0, 2.0)
    L: float = 0.05
    N: int = 3
    Q: tuple = ((10.0, 0.0), (0.0, 10.0))
    R: tuple = ((2.0,),)

    @staticmethod
    def d(x) -> np.ndarray:
        """The true uncertainty 0.05 [atan(x_1), x_2] (unknown to the controller)."""
        x = np.asarray(x, float)
        return 0.05 * np.array([np.arctan(x[0]), x[1]])


@dataclass(frozen=True)
class LRBFProblem(_TaskProblem):
    """P-7.5 by default: the iterative task of §7.5 (Q_LQR = 10 I, R_LQR = 2 also weight the MPC)."""

    A: tuple = ((1.2, 1.3), (0.0, 1.5))
    B: tuple = ((0.0,), (1.0,))
    x_lim: float = 30.0
    u_lim: float = 40.0
    w_lim: float = 3.0  # the true support W = [-3, 3]^2
    x_S: tuple = (0.0, 0.0)
    x_ref: tuple = (27.0, 27.0)
    T: int = 20
    N: int = 4
    Q: tuple = ((10.0, 0.0), (0.0, 10.0))
    R: tuple = ((2.0,),)

    def sets(self):
        """(X, U, W): the state and input boxes and the true disturbance support."""
        n = len(self.A)
        return (Box(-self.x_lim * np.ones(n), self.x_lim * np.ones(n)), Box([-self.u_lim], [self.u_lim]),
                Box(-self.w_lim * np.ones(n), self.w_lim * np.ones(n)))


@dataclass(frozen=True)
class ICLProblem(_TaskProblem):
    """P-8.16 by default (§8.5; Q_LQR = 10 I, R_LQR = 2 also weight the MPC)."""

    A: tuple = ((1.0, 1.0), (0.0, 1.0))
    B: tuple = ((0.0,), (1.0,))
    known_lim: float = 20.0  # H_x^b x <= 20: the box |x_i| <= 20
    unknown_H: tuple = ((1.0, 1.0), (1.0, -1.0))  # H_x^ub
    unknown_h: tuple = (5.0, 5.0)
    u_lim: float = 30.0
    w_lim: float = 0.5
    x_S: tuple = (-15.0, 15.0)
    x_ref: tuple = (5.0, 0.0)
    T: int = 10
    N: int = 4
    Q: tuple = ((10.0, 0.0), (0.0, 10.0))
    R: tuple = ((2.0,),)

    def sets(self):
        """(known state set, true state set, U, W)."""
        n = len(self.A)
        known = Box(-self.known_lim * np.ones(n), self.known_lim * np.ones(n))
        true = known.intersect(Polytope(np.array(self.unknown_H), np.array(self.unknown_h)))
        return known, true, Box([-self.u_lim], [self.u_lim]), Box(-self.w_lim * np.ones(n), self.w_lim * np.ones(n))


# ------------------------------------------------------------------ beyond the text: a user's plant
#: the chain's dampers (N s/m): without them its LQR closed loop nears the unit circle as it grows
#: (spectral radius 0.996 at 20 states), and every invariant set's complexity grows like 1/(1 - ρ)
CHAIN_DAMPING = 0.1


def _scaled_box_disturbance(system, K, U, shape: np.ndarray, share: float) -> Polytope:
    """W = w x Box(-shape, shape) with w chosen so that the minimal RPI set of e+ = (A + BK) e + w
    uses ``share`` of U along K: max_rows h_{F_∞}(±K' u_row) = share x h_U (its support summed over
    400 terms, exact to the closed loop's decay)."""
    from ..sets import disturbance_support

    unit = Box(-shape, shape)
    D = U.A @ K
    h = disturbance_support(system, K, unit, D, N=400)[-1]
    w = share * float(np.min(U.b / h))
    return Box(-w * shape, w * shape)


def chain_of_masses_problem(n_masses: int, *, damping: float = CHAIN_DAMPING, share: float = 0.3) -> Problem:
    """The size ladder's plant (beyond the text): ``systems.chain_of_masses`` with unit masses and
    springs, dt = 0.2 s, |positions|, |velocities| <= 4, |force| <= 1, Q = I, R = 1, and a box W on
    every state scaled so that the mRPI set under the LQR gain uses ``share`` (30 %) of U."""
    system = chain_of_masses(n_masses, damping=damping)
    nx = system.nx
    Q, R = np.eye(nx), np.eye(1)
    X, U = Box(-4.0 * np.ones(nx), 4.0 * np.ones(nx)), Box([-1.0], [1.0])
    K, _ = system.lqr(Q, R)
    W = _scaled_box_disturbance(system, K, U, np.ones(nx), share)
    return Problem(system=system, X=X, U=U, W=W, Q=Q, R=R,
                   source=f"beyond the text: a chain of {n_masses} masses, damping {damping} N s/m, W scaled to "
                          f"{share:.0%} of U along the LQR gain")


#: the quadrotor's state box: position (m), velocity (m/s), roll / pitch / yaw (rad), body rates (rad/s)
QUADROTOR_X_MAX = np.array([1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 0.3, 0.3, 0.3, 1.5, 1.5, 1.5])
#: thrust deviation from hover (N) and body torques (N m)
QUADROTOR_U_MAX = np.array([2.0, 0.05, 0.05, 0.02])


def quadrotor_hover_problem(disturbance_share: float = 0.01) -> Problem:
    """A 12-state quadrotor at hover (``systems.quadrotor_hover``: 1 kg, J = diag(0.01, 0.01, 0.02),
    dt = 0.1 s) with the boxes ``QUADROTOR_X_MAX`` / ``QUADROTOR_U_MAX``, Bryson's weights
    Q = diag(1 / x_max^2), R = diag(1 / u_max^2), and W = 1 % of the state box on every state."""
    system = quadrotor_hover()
    xm, um = QUADROTOR_X_MAX, QUADROTOR_U_MAX
    return Problem(system=system, X=Box(-xm, xm), U=Box(-um, um),
                   W=Box(-disturbance_share * xm, disturbance_share * xm),
                   Q=np.diag(1.0 / xm ** 2), R=np.diag(1.0 / um ** 2),
                   source=f"beyond the text: a quadrotor's hover model, W = {disturbance_share:.0%} of the state box")
