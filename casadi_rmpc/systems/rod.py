"""The two-robot rod of Ch. 10, (10.2)-(10.3): point robots m_l (leader) and m_f (follower) at the
ends of a rigid rod of mass m_r; state S = [X_l, Ẋ_l, Y_l, Ẏ_l, θ, θ̇] (the leader's position and
velocity, the rod's angle from follower to leader), inputs u = [F_al, F_pl, τ_l] (leader) and
v = [F_af, F_pf, τ_f] (follower): axial and perpendicular forces on the rod and torques.

As printed, q_2 of (10.2) closes the 1/m bracket before "+ cos θ (F_pl + F_pf)"; the force term
belongs inside it (dimensionally, and as the author's code has it). The follower sits at
R = [X_l - (l_l + l_f) cos θ, Y_l - (l_l + l_f) sin θ] ((10.10a) prints l_r for l_l).
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from .nonlinear import NonlinearSystem

__all__ = ["RodParameters", "rod_transport", "follower_state", "swap_roles"]


@dataclass(frozen=True)
class RodParameters:
    """Table 10.1."""

    m_l: float = 0.04
    m_f: float = 0.04
    m_r: float = 0.01
    l_l: float = 0.8
    l_f: float = 0.8

    @property
    def length(self) -> float:
        """l_l + l_f."""
        return self.l_l + self.l_f

    @property
    def mass(self) -> float:
        """m = m_r + m_l + m_f."""
        return self.m_r + self.m_l + self.m_f

    @property
    def inertia(self) -> float:
        """J = J_r + m_r((l_l - l_f)/2)² + m_l l_l² + m_f l_f², J_r = m_r (l_l + l_f)² / 12."""
        J_r = self.m_r * self.length ** 2 / 12.0
        return J_r + self.m_r * ((self.l_l - self.l_f) / 2) ** 2 + self.m_l * self.l_l ** 2 + self.m_f * self.l_f ** 2


def rod_transport(params: RodParameters = RodParameters()) -> NonlinearSystem:
    """(10.3) as a NonlinearSystem with input w = [u; v] (6)."""
    S = ca.SX.sym("S", 6)
    w = ca.SX.sym("w", 6)
    F_al, F_pl, t_l, F_af, F_pf, t_f = (w[i] for i in range(6))
    th, thd = S[4], S[5]
    m, J, l_l, l_f = params.mass, params.inertia, params.l_l, params.l_f
    tq = (-F_pf * l_f + F_pl * l_l + t_l + t_f) / J  # 𝒯
    q1 = -(l_l * ca.sin(th) * tq + l_l * ca.cos(th) * thd ** 2) + (ca.cos(th) * (F_al + F_af)
                                                                    - ca.sin(th) * (F_pl + F_pf)) / m
    q2 = (l_l * ca.cos(th) * tq - l_l * ca.sin(th) * thd ** 2) + (ca.sin(th) * (F_al + F_af)
                                                                   + ca.cos(th) * (F_pl + F_pf)) / m
    xdot = ca.vertcat(S[1], q1, S[3], q2, thd, tq)
    return NonlinearSystem(S, w, xdot, name="rod_transport",
                           state_names=["X_l", "Xd_l", "Y_l", "Yd_l", "theta", "thetad"])


def follower_state(S, params: RodParameters = RodParameters()) -> np.ndarray:
    """(10.4b) inverted: the follower's [X_f, Ẋ_f, Y_f, Ẏ_f] from the joint state."""
    S = np.asarray(S, float)
    L, th, thd = params.length, S[4], S[5]
    return np.array([S[0] - L * np.cos(th), S[1] + L * np.sin(th) * thd,
                     S[2] - L * np.sin(th), S[3] - L * np.cos(th) * thd])


def swap_roles(S, params: RodParameters = RodParameters()) -> np.ndarray:
    """The same configuration with the roles exchanged: the follower becomes the leader (θ + π).
    Needs l_l = l_f (the model's leader and follower ends are then interchangeable)."""
    f = follower_state(S, params)
    return np.array([f[0], f[1], f[2], f[3], float(S[4]) + np.pi, float(S[5])])
