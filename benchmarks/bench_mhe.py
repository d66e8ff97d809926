"""MHE by real-time iteration on the cart-pole (scenario mhe_cartpole's estimator, N = 20): the
time per update through runtime.MHEObserver of the sparse QP on the stage kernel (one C call a
sample, compiled; the Python loop over it, interpreted) against the same iteration on the QP
condensed onto (w, x_0) and solved by DAQP (compiled and interpreted), all in this process on the
same recorded swing-up, alternating the four so that they share the machine's load; the kernel's
C call alone, and the estimates' largest difference. Goal (issue 41): <= 100 µs per update in C."""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

import numpy as np

from casadi_rmpc.runtime import MHEObserver
from casadi_rmpc.timing import stats
from casadi_rmpc.trajopt import MHERTIScheme, MHERTISolver, compile_mhe_rti


def _observer(layout, x0_hat, qp_solver, build_dir=None):
    scheme = MHERTIScheme(layout, qp_solver=qp_solver)
    library = None if build_dir is None else compile_mhe_rti(scheme, build_dir)
    return MHEObserver(MHERTISolver(scheme, library), layout, x0_hat, accept_inaccurate=True)


def _replay(obs, U, Y):
    """(estimates, seconds per update, seconds of the solver's iterations per update)."""
    est, times, inner = [obs.reset(Y[0])], [], []
    for k in range(len(U)):
        t = time.perf_counter()
        est.append(obs.update(Y[k + 1], U[k]))
        times.append(time.perf_counter() - t)
        inner.append(obs.solver.step_s)
    return np.array(est), times, inner


def run(fast: bool = False) -> dict:
    from casadi_rmpc.scenarios.mhe_cartpole import X0_HAT, _layout, _trajectory

    steps, rounds = (100, 2) if fast else (300, 5)
    system, X, U, Y = _trajectory(0, steps)
    layout = _layout(system)
    build_dir = Path(tempfile.mkdtemp(prefix="bench_mhe_"))
    cases = {"riccati_c": ("riccati", build_dir), "condensed_daqp_c": ("daqp", build_dir),
             "riccati_interpreted": ("riccati", None), "condensed_daqp_interpreted": ("daqp", None)}
    observers = {name: _observer(layout, X0_HAT, q, d) for name, (q, d) in cases.items()}
    times = {name: [] for name in cases}
    inner = {name: [] for name in cases}
    estimates = {}
    for _ in range(rounds):
        for name, obs in observers.items():
            E, t, s = _replay(obs, U, Y)
            times[name] += t
            inner[name] += s
            estimates[name] = E
    out = {name: {"update": stats(times[name]), "iterations_call": stats(inner[name]),
                  "faults": len(observers[name].faults)} for name in cases}
    out["ratio_condensed_over_riccati_c"] = (out["condensed_daqp_c"]["update"]["median_s"]
                                             / out["riccati_c"]["update"]["median_s"])
    out["max_abs_diff_riccati_vs_condensed"] = float(np.abs(estimates["riccati_c"]
                                                            - estimates["condensed_daqp_c"]).max())
    out["samples_per_case"] = steps * rounds
    out["goal_update_s"] = 100e-6
    return out
