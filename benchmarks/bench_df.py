"""Disturbance feedback (2.29) on a user's plant: the exact QP against the Riccati descent.

In one process and interleaved state by state, on the chain of masses at 4 and 8 states (N = 10,
the maximal RPI terminal set, box W): the exact dual QP of Example 2.2 by the solver the size rule
picks (``QPSolver``: OSQP at these sizes), ``solvers.RiccatiDFSolver`` (numpy inner loops, the
nominal QP compiled) and ``codegen.compile_df_riccati`` (the inner loops in C), each from a cold
start (no previous answer) at the same random states where the exact QP is feasible. Medians with
spread, the ratios to the exact QP, and the descent's objective against the exact QP's policy
evaluated by the same F (the relative gap: the price of stopping a first-order descent).
"""

from __future__ import annotations

import tempfile
import time

import numpy as np

from casadi_rmpc.codegen import compile_df_riccati
from casadi_rmpc.formulations import disturbance_feedback_mpc
from casadi_rmpc.formulations.problems import chain_of_masses_problem
from casadi_rmpc.sets import maximal_robust_positive_invariant
from casadi_rmpc.solvers import QPSolver, RiccatiDFSolver


def _stats(v) -> dict:
    v = np.asarray(v, float)
    return {"median_ms": float(np.median(v) * 1e3), "min_ms": float(v.min() * 1e3), "max_ms": float(v.max() * 1e3),
            "samples": int(v.size)}


def _case(n_masses: int, states: int, seed: int) -> dict:
    prob = chain_of_masses_problem(n_masses)
    nx = prob.system.nx
    K, _ = prob.system.lqr(prob.Q, prob.R)
    XN = maximal_robust_positive_invariant(prob.system, K, X=prob.X, U=prob.U, W=prob.W).set
    kw = dict(N=10, Q=prob.Q, R=prob.R, terminal_set=XN, verify_terminal_set=False)
    exact = QPSolver(disturbance_feedback_mpc(prob.system, K, prob.W, prob.X, prob.U, **kw))
    compiled = compile_df_riccati(prob.system, K, prob.W, prob.X, prob.U, out_dir=tempfile.mkdtemp(), **kw)
    plain = RiccatiDFSolver(prob.system, K, prob.W, prob.X, prob.U, nominal_solver=lambda d: compiled.nominal, **kw)
    rng = np.random.default_rng(seed)
    times = {"exact_qp": [], "riccati_numpy": [], "riccati_c": []}
    gaps, tried = [], 0
    while len(gaps) < states and tried < 20 * states:
        tried += 1
        x0 = rng.uniform(-1, 1, nx) * 2.0
        t = time.perf_counter()
        ref = exact.solve(x0)
        t_exact = time.perf_counter() - t
        if not ref.success:
            continue
        runs = {}
        for name, s in (("riccati_numpy", plain), ("riccati_c", compiled)):
            s.reset()
            t = time.perf_counter()
            runs[name] = s.solve(x0)
            times[name].append(time.perf_counter() - t)
        times["exact_qp"].append(t_exact)
        a = runs["riccati_c"]
        gaps.append((a.objective - compiled.value_at(x0, ref.plan["M"])) / abs(a.objective)
                    if a.success else float("inf"))
    out = {k: _stats(v) for k, v in times.items()}
    out["exact_plugin"] = exact.choice["plugin"]
    out["ratio_exact_over_riccati_c"] = out["exact_qp"]["median_ms"] / out["riccati_c"]["median_ms"]
    out["ratio_numpy_over_c"] = out["riccati_numpy"]["median_ms"] / out["riccati_c"]["median_ms"]
    out["relative_gap"] = {"median": float(np.median(gaps)), "max": float(np.max(gaps)), "states": len(gaps)}
    return out


def run(fast: bool = False) -> dict:
    states = 3 if fast else 12
    return {f"chain_{2 * m}_states": _case(m, states, seed=m) for m in ((2,) if fast else (2, 4))}
