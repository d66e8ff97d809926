"""Set operations and invariant-set computations on P-2.25 and P-2.54 (median and spread)."""

from __future__ import annotations

import numpy as np

from casadi_rmpc.formulations.problems import p2_25, p2_54
from casadi_rmpc.sets import (
    Box,
    maximal_robust_positive_invariant,
    minimal_rpi_outer,
)

from .timing import measure


def run(fast: bool = False) -> dict:
    rep = 3 if fast else 15
    a, b = p2_25(), p2_54()
    K, _ = a.system.lqr(a.Q, a.R)
    K_lpv = np.array([[-0.4866, -0.4374]])
    E = minimal_rpi_outer(a.system, K, a.W, epsilon=1e-3, max_iter=1000).set
    octagon = Box([-1, -1], [1, 1]).affine_map(np.array([[1, 1], [-1, 1]]) / np.sqrt(2))
    out = {
        "minkowski_sum_box_octagon": measure(lambda: Box([-1, -1], [1, 1]) + octagon, rep),
        "pontryagin_difference_X_mrpi": measure(lambda: a.X - E, rep),
        "support_function_100_dirs": measure(lambda: E.support(np.random.default_rng(0).normal(size=(100, 2))), rep),
        "p2_25_mrpi_eps_1e-3": measure(lambda: minimal_rpi_outer(a.system, K, a.W, epsilon=1e-3, max_iter=1000), rep),
        "p2_25_max_rpi": measure(lambda: maximal_robust_positive_invariant(a.system, K, X=a.X, U=a.U, W=a.W), rep),
        "p2_54_lpv_max_rpi": measure(lambda: maximal_robust_positive_invariant(b.system, K_lpv, X=b.X, U=b.U, W=b.W),
                                     max(2, rep // 3)),
    }
    out["reference"] = {"p2_54_lpv_max_rpi_text_s": 7.12,
                        "note": "the text reports 7.12 s for the LPV terminal set (3.5) (MATLAB, §3.4)"}
    return out
