"""The text's benchmark problems (P-2.25, P-2.54) and the gains it gives for them, built once per call.

Every test, benchmark, notebook and scenario takes these numbers from here (one copy).
"""

from __future__ import annotations

import numpy as np

from ..sets import Box
from ..systems import LPVSystem, LTISystem
from .problem import Problem

__all__ = ["Problem", "p2_25", "p2_54", "p6_23", "p6_7", "K_CH3", "K_CH4", "KZ_E06", "KZ_E09", "K_E15"]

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
        source="SCENARIOS.md P-2.25 (Example 2.1, eq. 2.25)",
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
        source="SCENARIOS.md P-2.54 (Example 2.4, eq. 2.54)",
    )


def p6_23() -> dict:
    """§6.6 (6.23): the offset-adaptation example of E14 (A, B, E, W, Ω, 𝒫, the true offset)."""
    return {
        "system": LTISystem([[1.2, 1.5], [0.0, 1.3]], [[0.0], [1.0]]),
        "E": np.eye(2),
        "W": Box([-0.1, -0.1], [0.1, 0.1]),
        "w_bar": np.array([0.1, 0.1]),
        "Omega": Box([-0.5, -0.5], [0.5, 0.5]),
        "rate_set": Box([-0.05, -0.05], [0.05, 0.05]),
        "theta0": np.array([0.49, 0.49]),
        "rate": np.array([-0.0395, -0.0395]),
        "X": Box([-5.0, -2.5], [5.0, 2.5]),
        "U": Box([-4.0], [4.0]),
        "Q": np.eye(2),  # the text's P of Assumption 6.3: ||x||^2 + 10 ||u||^2
        "R": np.array([[10.0]]),
        "N": 6,
        "x_S": np.array([-3.21, -0.25]),
        "source": "SCENARIOS.md E14, (6.23)",
    }


def p6_7() -> dict:
    """§6.7.1: the LPV example of E15/E16 (A_0, B_0, A_i, B_i, θ^a, Θ_0, X, U, W, N, Q, R, K)."""
    return {
        "A0": np.array([[0.5, 0.2], [-0.1, 0.6]]),
        "B0": np.array([[0.0], [0.5]]),
        "A_list": [np.array([[0.042, 0.0], [0.072, 0.03]]), np.zeros((2, 2)),
                   np.array([[0.015, 0.019], [0.009, 0.035]])],
        "B_list": [np.array([[0.01], [0.0]]), np.array([[0.02], [0.01]]), np.zeros((2, 1))],
        "theta_true": np.array([0.2, 0.8, 0.05]),
        "Theta0": Box(-1.5 * np.ones(3), 1.5 * np.ones(3)),
        "X": Box([-1.0, -1.0], [1.0, 1.0]),
        "U": Box([-1.0], [1.0]),
        "W": Box([-0.2, -0.2], [0.2, 0.2]),
        "N": 3,
        "Q": 10.0 * np.eye(2),  # printed "Q = 10": read as 10 I_2
        "R": np.array([[1.0]]),
        "K": K_E15,
        "source": "SCENARIOS.md E15/E16, §6.7.1",
    }
