"""The leader's NLP (10.19) per control step: IPOPT options replayed on the same sequence of
(state, point cloud, warm start) from an Algorithm 7 trial, with their iterations and the
largest input difference to the default; and one trial per strategy, wall time per step."""

from __future__ import annotations

import time

import numpy as np

from casadi_rmpc import leader_follower as lf
from casadi_rmpc.codegen.harness import RecordingSolver
from casadi_rmpc.formulations.leader_nmpc import leader_nmpc
from casadi_rmpc.solvers import NLPSolver
from casadi_rmpc.timing import stats

VARIANTS = {"ipopt_exact_hessian": {}, "ipopt_adaptive_mu": {"ipopt.mu_strategy": "adaptive"},
            "ipopt_limited_memory": {"ipopt.hessian_approximation": "limited-memory"}}


def run(fast: bool = False) -> dict:
    decl = leader_nmpc()
    layout = lf.random_layout(np.random.default_rng([0, 0]))
    rec = RecordingSolver(NLPSolver(decl))
    t = time.perf_counter()
    trial = lf.run_trial("algorithm7", layout, rec)
    out = {"nlp_size": decl.size(), "trial": {"outcome": trial.outcome, "steps": trial.steps,
                                              "wall_s": time.perf_counter() - t}}
    calls = rec.calls[: 20 if fast else None]
    ref = None
    for name, opts in VARIANTS.items():
        solver = NLPSolver(decl, options=opts)
        times, iters, us = [], [], []
        for x, p in calls:
            t0 = time.perf_counter()
            sol = solver.solve(x, **p)
            times.append(time.perf_counter() - t0)
            iters.append(sol.iterations)
            us.append(sol.u)
        us = np.array(us)
        ref = us if ref is None else ref
        out[name] = {"per_step": stats(times), "iterations_median": float(np.median(iters)),
                     "max_input_difference_to_default": float(np.nanmax(np.abs(us - ref)))}
    out["note"] = ("the author's Python (SLSQP, finite differences) takes 0.41 s per step on this machine kind "
                   "(issue 14). Compiled: the inlined NLP's generated C is 38 MB (gcc -O3 did not finish in 19 min); "
                   "with call_nodes=True it compiles in about 220 s and is no faster than IPOPT interpreted, so it "
                   "is not timed here (tests/test_leader_follower.py checks its answers, marked slow)")
    return out
