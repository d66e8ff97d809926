"""Shared problem definitions of SCENARIOS.md §2 (P-2.25, P-2.54), built once per call."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from casadi_rmpc.sets import Box, Polytope
from casadi_rmpc.systems import LPVSystem, LTISystem


@dataclass
class Problem:
    system: object
    X: Polytope
    U: Polytope
    W: Polytope
    Q: np.ndarray
    R: np.ndarray
    source: str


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
