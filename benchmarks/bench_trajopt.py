"""The swing-up NLP (9.3): cold and warm-started IPOPT solve times for multiple shooting and
collocation, with iteration counts (medians and spread over repeated solves; warm/cold ratios
measured in the same process). Goals on a 2-core machine: cold < 100 ms, warm < 20 ms."""

from __future__ import annotations

import numpy as np

from casadi_rmpc.timing import stats
from casadi_rmpc.trajopt import DirectCollocation, MultipleShooting, TrajectoryOptimizer
from casadi_rmpc.trajopt.problems import hover_guess, swingup_ocp, x_init

M_CUP, M_BALL = 1.0099762113305442, 0.005  # the MJCF cup subtree and ball masses


def run(fast: bool = False) -> dict:
    ocp = swingup_ocp(M_CUP, M_BALL)
    repeat = 3 if fast else 10
    rng = np.random.default_rng(0)
    out = {"N": ocp.N, "repeat": repeat, "goal": {"cold_s": 0.1, "warm_s": 0.02},
           "warm": "from the previous optimal primal-dual solution, initial state moved by ~0.03 rad"}
    for tr in (MultipleShooting("rk4"), MultipleShooting("euler"), DirectCollocation(3, "radau"),
               DirectCollocation(3, "legendre")):
        cold, warm, it_cold, it_warm = [], [], [], []
        opt = TrajectoryOptimizer(ocp, tr)
        cold_opt = TrajectoryOptimizer(ocp, tr, warm_start=False)
        guess = hover_guess(M_CUP, M_BALL)
        for _ in range(repeat):
            c = cold_opt.solve(x_init(), us=guess).solution
            cold.append(c.solve_time_s)
            it_cold.append(c.iterations)
            opt.solve(x_init(), us=guess)
            w = opt.solve(x_init() + np.array([0.0, 0.0, rng.uniform(-0.03, 0.03), 0.0, 0.0, 0.0])).solution
            warm.append(w.solve_time_s)
            it_warm.append(w.iterations)
        sc, sw = stats(cold), stats(warm)
        out[tr.describe()] = {"cold": sc, "warm": sw, "iterations_cold": int(np.median(it_cold)),
                              "iterations_warm": int(np.median(it_warm)),
                              "warm_over_cold": sw["median_s"] / sc["median_s"],
                              "size": opt.declaration.size()}
    return out
