"""Lipschitz adaptive MPC (Ch. 5) per control step: the N = 3 SDPs (5.10) and the QP (5.14), with
the data budget on (the 10 nearest samples) and off (every sample, up to the slot capacity),
against the number of data points. Goal (issue): <= 30 ms per step with Clarabel at N = 3, not
growing with t."""

from __future__ import annotations

import time

import numpy as np

from casadi_rmpc.algorithms.lipschitz_ampc import LipschitzAMPC
from casadi_rmpc.timing import stats


def _per_data(budget, sizes, repeat) -> dict:
    out = {}
    rng = np.random.default_rng(0)
    c = LipschitzAMPC(budget=budget, capacity=max(sizes))
    c.explore(np.random.default_rng(1))
    d = c.problem.d
    x = np.array(c.problem.x_S)
    for n in sizes:
        while len(c.data) < n:
            z = rng.uniform([-1, -1], [1.5, 3])
            c.data.add(z, d(z))
        sdp, qp, width = [], [], []
        for _ in range(repeat):
            t = time.perf_counter()
            boxes = c.horizon_boxes(x, commit=False)
            sdp.append(time.perf_counter() - t)
            qp.append(c.solver.solve(x, d_offsets=c._offsets(boxes)).solve_time_s)
            width.append(float(np.mean([np.sum(hi - lo) for lo, hi in boxes])))
        out[str(n)] = {"sdps": stats(sdp), "qp": stats(qp), "mean_box_width": float(np.mean(width))}
    return out


def run(fast: bool = False) -> dict:
    sizes = [20, 40] if fast else [20, 40, 80, 160]
    repeat = 3 if fast else 10
    on, off = _per_data(10, sizes, repeat), _per_data(None, sizes, repeat)
    return {"N": 3, "goal_step_s": 0.03, "data_points": sizes, "budget_10": on, "no_budget": off,
            "budget_over_no_budget_time_at_largest": on[str(sizes[-1])]["sdps"]["median_s"] /
            off[str(sizes[-1])]["sdps"]["median_s"],
            "box_width_cost_of_budget_at_largest": on[str(sizes[-1])]["mean_box_width"] /
            off[str(sizes[-1])]["mean_box_width"]}
