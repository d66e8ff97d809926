"""The text's benchmark problems (P-2.25, P-2.54) and the gains it gives for them, built once per call.

Every test, benchmark, notebook and scenario takes these numbers from here (one copy).
"""

from __future__ import annotations

import numpy as np

from casadi_rmpc.formulations import Problem
from casadi_rmpc.sets import Box
from casadi_rmpc.systems import LPVSystem, LTISystem

__all__ = ["Problem", "p2_25", "p2_54", "K_CH3", "K_CH4", "KZ_E06", "KZ_E09"]

K_CH3 = np.array([[-0.4866, -0.4374]])  # §3.4: Ch. 3's K for P-2.54
K_CH4 = np.array([[-0.452, -0.418]])  # §4.5: Algorithm 1's K for P-2.54
KZ_E06 = np.array([[-0.7701, -0.7936]])  # §3.4.1: the gain of Z of [15]
KZ_E09 = np.array([[-1.2604, -0.7036]])  # §4.5.1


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
