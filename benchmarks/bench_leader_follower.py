"""The leader's NLP (10.19) per control step: IPOPT options replayed on the same sequence of
(state, point cloud, warm start) from an Algorithm 7 trial, with their iterations and the
largest input difference to the default, and (full mode) the compiled NLP (generated IPOPT with
the structured Hessian) on the same sequence, as a ratio to the interpreted default."""

from __future__ import annotations

import tempfile
import time

import numpy as np

from casadi_rmpc.algorithms import leader_follower as lf
from casadi_rmpc.codegen.harness import RecordingSolver
from casadi_rmpc.solvers import NLPSolver
from casadi_rmpc.timing import stats
from casadi_rmpc.trajopt.leader import leader_nmpc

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
    if not fast:  # the generated C takes about a minute to build
        from casadi_rmpc.codegen import compile_solver

        with tempfile.TemporaryDirectory() as work:
            t = time.perf_counter()
            compiled = compile_solver(leader_nmpc(call_nodes=True), work)
            build_s = time.perf_counter() - t
            times, us = [], []
            for x, p in calls:
                t0 = time.perf_counter()
                us.append(compiled.solve(x, **p).u)
                times.append(time.perf_counter() - t0)
        out["compiled_ipopt_structured_hessian"] = {
            "per_step": stats(times), "build_s": build_s,
            "max_input_difference_to_default": float(np.nanmax(np.abs(np.array(us) - ref))),
            "speedup_vs_interpreted_median": out["ipopt_exact_hessian"]["per_step"]["median_s"] / stats(times)["median_s"]}
    out["note"] = ("the author's Python (SLSQP, finite differences) takes 0.41 s per step on this machine kind "
                   "(issue 14); goal <= 4 ms compiled. The declaration carries its structured Hessian (2x2 blocks "
                   "per rod point, exact), which IPOPT uses interpreted and compiled; with call_nodes=True the "
                   "generated C is about 1 MB (the cloud loops once). tests/test_leader_follower.py checks the "
                   "Hessian against AD and the compiled answers against the interpreted (slow)")
    return out
