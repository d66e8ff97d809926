"""RMPC-ICL (Algorithm 6, Ch. 8) per iteration: SVM training, polytope extraction, the terminal set
(8.3), declaring (8.2), and the T closed-loop solves (interpreted and compiled); and the wall time
of a 100-iteration validation campaign on 2 worker processes against 1 (the same process pool)."""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

import numpy as np

from casadi_rmpc.algorithms.icl import ICLMPC, ICLValidationJob, run_algorithm6, warm_start_data
from casadi_rmpc.codegen import compile_solver
from casadi_rmpc.experiments.seeds import stream
from casadi_rmpc.learning.constraints import SVMConstraintEstimate
from casadi_rmpc.timing import stats

from .timing import campaign_walls


def _timed(fn, repeat):
    out, val = [], None
    for _ in range(repeat):
        t = time.perf_counter()
        val = fn()
        out.append(time.perf_counter() - t)
    return stats(out), val


def run(fast: bool = False) -> dict:
    repeat = 3 if fast else 10
    ctrl = ICLMPC()
    run0 = run_algorithm6(ctrl, 0.5, seed=1, beta=0.05, max_iterations=20)
    X, ok = warm_start_data(ctrl, stream(1, 0))
    X = np.vstack([X, np.array(ctrl.problem.x_S) + stream(2).normal(0, 6, (60, 2))])
    ok = ctrl.true.contains(X, tol=1e-9)
    svm = SVMConstraintEstimate(ctrl.known)
    out = {"repeat": repeat, "data_points": len(X)}
    out["svm_fit"], _ = _timed(lambda: svm.fit(X, ok), repeat)
    out["polytope_extraction"], P = _timed(lambda: svm.polytope(stream(3)), repeat)
    out["terminal_set_8_3"], _ = _timed(lambda: ctrl.terminal_set(P), repeat)
    ws = stream(4).uniform(-0.5, 0.5, (ctrl.problem.T, 2))
    out["estimate_facets"] = P.n_constraints
    with tempfile.TemporaryDirectory() as tmp:
        for label, factory in (("interpreted", None), ("compiled", lambda d: compile_solver(d, Path(tmp)))):
            c = ICLMPC(solver_factory=factory)
            t = time.perf_counter()
            c.use_scaled(P)
            declare = time.perf_counter() - t
            it, res = _timed(lambda: c.iteration(ws), repeat)
            out[label] = {"declare_and_build_s": declare, "iteration_T_solves": it, "violated": res.violated}
    task = ICLValidationJob(tuple(map(tuple, run0.final_set.A)), tuple(run0.final_set.b), seed=0)
    trials = 20 if fast else 100
    walls = campaign_walls(task, range(trials))
    out["validation_campaign"] = {"trials": trials, "wall_s": walls,
                                  "speedup_2_over_1": walls["workers=1"] / walls["workers=2"]}
    return out
