"""The NMPC path: one control step of the cart-pole swing-up (acados' example, N = 20) and of
ampyc's segway NMPC, by IPOPT (interpreted and warm) and by the SQP real-time iteration
(interpreted and compiled; feedback alone and the whole step), on the states of one closed loop,
all in this process; ampyc's own NonlinearMPC on the same states when it is installed (ratios).
Goals (issue 25): cart-pole RTI feedback <= 150 µs per step from Python; segway >= 300x ampyc."""

from __future__ import annotations

import tempfile
import time

import numpy as np

from casadi_rmpc.plants import ModelPlant
from casadi_rmpc.runtime import NMPCController, simulate
from casadi_rmpc.solvers import NLPSolver
from casadi_rmpc.timing import stats
from casadi_rmpc.trajopt import (
    CARTPOLE_TRANSCRIPTION,
    SEGWAY_TRANSCRIPTION,
    RTIScheme,
    RTISolver,
    cartpole_swingup_ocp,
    compile_rti,
    segway_ocp,
)


def _time_rti(rti, z0, states) -> tuple[dict, dict]:
    """Per state, wall time of the Python calls: feedback, then the whole step (preparation +
    feedback), each from the same guess."""
    fb, step = [], []
    for x in states:
        rti.set_guess(z0)
        rti.prepare()
        t = time.perf_counter()
        rti.feedback(x)
        fb.append(time.perf_counter() - t)
        rti.set_guess(z0)
        t = time.perf_counter()
        rti.prepare()
        rti.feedback(x)
        step.append(time.perf_counter() - t)
    return stats(fb), stats(step)


def _case(ocp, transcription, x0, steps, build_dir) -> dict:
    layout = ocp.to_mpc(transcription)
    ipopt = NLPSolver(layout.declaration)
    z0 = ipopt.solve(x0).z
    loop = simulate(NMPCController(ipopt), ModelPlant(ocp.system, ocp.dt, transcription.method), x0, steps)
    states = loop.x[:-1]
    ipopt_warm = stats([s.solution.solve_time_s for s in loop.steps if s.solution is not None])
    scheme = RTIScheme(layout)
    out = {"steps": int(len(states)), "ipopt_warm_in_loop": ipopt_warm, "rti": scheme.size()}
    for label, rti in (("rti_interpreted", RTISolver(scheme)), ("rti_compiled", RTISolver(scheme, compile_rti(scheme, build_dir)))):
        fb, step = _time_rti(rti, z0, states)
        out[label] = {"feedback": fb, "step": step}
    out["ipopt_warm_over_rti_compiled_step"] = ipopt_warm["median_s"] / out["rti_compiled"]["step"]["median_s"]
    return out, states


def run(fast: bool = False) -> dict:
    build_dir = tempfile.mkdtemp(prefix="bench_nmpc_")
    cart, _ = _case(cartpole_swingup_ocp(), CARTPOLE_TRANSCRIPTION, np.array([0.0, np.pi, 0.0, 0.0]),
                    40 if fast else 100, build_dir)
    seg, states = _case(segway_ocp(), SEGWAY_TRANSCRIPTION, np.array([np.deg2rad(20.0), 0.0]), 30, build_dir)
    try:
        from ampyc.controllers import NonlinearMPC
        from ampyc.params import NonlinearMPCParams
        from ampyc.systems import NonlinearSystem
    except ImportError:
        seg["ampyc"] = {"installed": False}
    else:
        params = NonlinearMPCParams()
        peer = NonlinearMPC(NonlinearSystem(params.sys), params.ctrl)
        times = []
        for x in states:
            t = time.perf_counter()
            peer.solve(x.reshape(-1, 1), additional_parameters={}, verbose=False)
            times.append(time.perf_counter() - t)
        st = stats(times)
        seg["ampyc"] = {"installed": True, "step": st,
                        "ratio_vs_rti_compiled_step": st["median_s"] / seg["rti_compiled"]["step"]["median_s"],
                        "ratio_vs_ipopt_warm": st["median_s"] / seg["ipopt_warm_in_loop"]["median_s"]}
    return {"cartpole_swingup": cart, "segway": seg,
            "goals": {"cartpole_rti_feedback_python_s": 150e-6, "segway_ratio_vs_ampyc": 300}}
