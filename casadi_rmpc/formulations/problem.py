"""The data of a robust MPC problem, bundled: system, constraint sets, disturbance set, weights."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..sets import Polytope

__all__ = ["Problem"]


@dataclass(frozen=True, eq=False)
class Problem:
    """x+ = A x + B u + w (LTI or LPV ``system``), x ∈ X, u ∈ U, w ∈ W, stage cost x'Qx + u'Ru.

    ``source`` says where the numbers come from (e.g. an equation of the dissertation)."""

    system: object
    X: Polytope
    U: Polytope
    W: Polytope
    Q: np.ndarray
    R: np.ndarray
    source: str = ""
