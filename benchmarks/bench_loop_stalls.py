"""The loop's worst case (issue 41): the cart-pole swing-up at 100 Hz against MuJoCo, the compiled
RTI in ``runtime.NMPCController``, trial after trial, with Python's collector left on and paused
(``run_loop(collector=...)``), the two alternating trial by trial so that they share the machine's
load. Per mode: the steps whose whole time (feedback, preparation, measurement, plant) passed the
10 ms deadline, the median, p99 and maximum step, and the slowest step split into its parts with
the collector's time inside it. Goal: 0 misses over 30,000 steps at load <= 2, the maximum under 2 ms."""

from __future__ import annotations

import os
import tempfile

import numpy as np

from casadi_rmpc.runtime import NMPCController, run_loop
from casadi_rmpc.solvers import NLPSolver
from casadi_rmpc.trajopt import CARTPOLE_TRANSCRIPTION, RTIScheme, RTISolver, cartpole_swingup_ocp, compile_rti

CONTROL_DT = 0.01
STEPS_PER_TRIAL = 300  # 3 s: the swing-up and a second upright


def run(fast: bool = False) -> dict:
    try:
        from casadi_rmpc.plants.cartpole import CartPolePlant
    except ImportError:  # MuJoCo is an extra
        return {"skipped": "MuJoCo is not installed (pip install 'casadi_rmpc[mujoco]')"}
    trials = 10 if fast else 100
    ocp = cartpole_swingup_ocp()
    layout = ocp.to_mpc(CARTPOLE_TRANSCRIPTION)
    scheme = RTIScheme(layout)
    rti = RTISolver(scheme, compile_rti(scheme, tempfile.mkdtemp(prefix="bench_loop_")))
    ipopt = NLPSolver(layout.declaration)
    ctrl = NMPCController(rti, steps_per_stage=5, u_bounds=ocp.u_bounds)
    plant = CartPolePlant(seed=0)
    rng = np.random.default_rng(0)
    modes = {m: {"steps": [], "worst": {"step_s": -1.0}} for m in ("on", "pause")}
    for trial in range(trials):
        x0 = np.array([0.0, np.pi, 0.0, 0.0]) + rng.uniform(-1, 1, 4) * np.array([0.2, 0.3, 0.2, 0.3])
        z0 = ipopt.solve(x0).z
        for mode in (("on", "pause") if trial % 2 == 0 else ("pause", "on")):
            ctrl.warm_start(z0)
            res = run_loop(ctrl, plant, STEPS_PER_TRIAL, CONTROL_DT, x0=x0, budget_s=np.inf, collector=mode)
            # the whole step: the loop's own split (feedback inside the controller) plus the
            # preparation the controller runs after the input is known
            whole = [s.latency_s + s.detail.get("preparation_s", 0.0) for s in res.steps]
            modes[mode]["steps"] += whole
            if res.worst_step["step_s"] > modes[mode]["worst"]["step_s"]:
                modes[mode]["worst"] = {**res.worst_step, "trial": trial}
    out = {"trials": trials, "steps_per_mode": trials * STEPS_PER_TRIAL, "deadline_s": CONTROL_DT,
           "load_avg": [round(v, 2) for v in os.getloadavg()]}
    for mode, m in modes.items():
        s = np.array(m["steps"])
        out[mode] = {"missed_deadlines": int(np.sum(s > CONTROL_DT)), "median_us": float(np.median(s) * 1e6),
                     "p99_us": float(np.percentile(s, 99) * 1e6), "max_us": float(s.max() * 1e6),
                     "worst_step": {k: (v * 1e6 if k.endswith("_s") else v) for k, v in m["worst"].items()}}
    return out
