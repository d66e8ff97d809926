"""NMPC path, side by side with a peer (beyond the text): ampyc's nominal NMPC of a segway.

ampyc (ETH's advanced-MPC library, PyPI ``ampyc``, an optional peer) declares its
``NonlinearMPC`` in CasADi Opti and solves it with IPOPT; its ``NonlinearMPCParams`` are the
problem: Euler at dt = 0.1 of θ̈ = -kθ - cθ̇ + (g/l) sin θ + u, N = 6, Q = 100 I, R = 10,
|θ| <= 45°, |θ̇| <= 60°, |u| <= 5, x_N = 0 (``trajopt.segway_ocp``). Ours is the same OCP through
``OCP.to_mpc()``, solved by IPOPT (interpreted and compiled) and by the compiled SQP-RTI.

1. Feasible states on a grid of X: our IPOPT and ampyc's, state by state.
2. The closed loop of ampyc's example (x_0 = (20°, 0), 30 steps, the nominal model): ampyc's and
   our IPOPT inputs step by step; our RTI (started from IPOPT's solution at x_0) beside them.
3. Time per control step, every path in this process on the same states, and the ratio to ampyc.

Without ampyc installed the scenario runs ours alone and says so (``ampyc.installed``).
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from casadi_rmpc import plotting
from casadi_rmpc.codegen import compile_casadi_solver
from casadi_rmpc.experiments.claims import Claim
from casadi_rmpc.plants import ModelPlant  # Euler: ampyc's nominal f
from casadi_rmpc.runtime import NMPCController, simulate
from casadi_rmpc.solvers import NLPSolver
from casadi_rmpc.timing import stats_us
from casadi_rmpc.trajopt import SEGWAY_TRANSCRIPTION, RTIScheme, RTISolver, compile_rti, segway_ocp

SUMMARY = "NMPC: ampyc's segway NMPC side by side (feasible grid, closed loop, time per step: IPOPT and RTI)"
CLAIMS = (
    Claim("closed_loop_inputs_within_x", "the closed loop keeps |θ| <= 45°, |θ̇| <= 60°, |u| <= 5",
          "closed_loop/constraints_hold", kind="guarantee"),
    Claim("same_closed_loop_as_ampyc", "our IPOPT NMPC gives ampyc's closed loop (max |Δu| <= 1e-6)",
          "ampyc/closed_loop_max_abs_du", "at_most", 1e-6),
    Claim("same_feasible_grid_as_ampyc", "the same feasible grid states as ampyc", "ampyc/grid_disagreements",
          "equals", 0),
)
X0 = np.array([np.deg2rad(20.0), 0.0])
STEPS = 30
REPEATS = 10  # closed loops timed for the RTI (its per-step times are µs: more samples for a stable median)


class _Ampyc:
    """ampyc's own NonlinearMPC on its own parameters (None when ampyc is not installed)."""

    def __init__(self):
        from ampyc.controllers import NonlinearMPC
        from ampyc.params import NonlinearMPCParams
        from ampyc.systems import NonlinearSystem

        self.params = NonlinearMPCParams()
        self.ctrl = NonlinearMPC(NonlinearSystem(self.params.sys), self.params.ctrl)

    def solve(self, x):
        u, _, err = self.ctrl.solve(np.asarray(x, float).reshape(-1, 1), additional_parameters={}, verbose=False)
        return None if err is not None else np.atleast_1d(np.asarray(u, float).ravel()[0])


def _load_ampyc():
    try:
        return _Ampyc()
    except ImportError:
        return None



def _timed(solve, states):
    out, times = [], []
    for x in states:
        t = time.perf_counter()
        out.append(solve(x))
        times.append(time.perf_counter() - t)
    return out, times


def run(fast: bool, seed: int, out: Path) -> dict:
    ocp = segway_ocp()
    layout = ocp.to_mpc(SEGWAY_TRANSCRIPTION)
    decl = layout.declaration
    ipopt = NLPSolver(decl, warm_start=False)
    compiled = compile_casadi_solver(decl, out / "codegen", "ipopt", warm_start=False)
    scheme = RTIScheme(layout)
    rti = RTISolver(scheme, compile_rti(scheme, out / "codegen"))
    peer = _load_ampyc()

    n = 11 if fast else 21
    th, om = (np.linspace(lo, hi, n) for lo, hi in zip(*ocp.x_bounds))
    grid = np.array([[a, b] for a in th for b in om])
    ours = np.array([ipopt.solve(x).success for x in grid])

    # the closed loop of ampyc's example: our IPOPT NMPC, then the RTI from IPOPT's solution at x_0
    res_ip = simulate(NMPCController(ipopt), ModelPlant(ocp.system, ocp.dt, "euler"), X0, STEPS)
    rti_ctrl = NMPCController(rti)
    rti_ctrl.warm_start(ipopt.solve(X0).z)
    res_rti = simulate(rti_ctrl, ModelPlant(ocp.system, ocp.dt, "euler"), X0, STEPS)
    lo, hi = ocp.x_bounds
    constraints_hold = bool(np.all(res_ip.x >= lo - 1e-7) and np.all(res_ip.x <= hi + 1e-7)
                            and np.all(np.abs(res_ip.u) <= 5 + 1e-7) and not res_ip.stopped_early)
    states = res_ip.x[:-1]
    _, t_ip = _timed(ipopt.solve, states)
    _, t_c = _timed(compiled.solve, states)
    # the RTI's time per step in the loop (feedback + preparation), over REPEATS runs of the loop
    t_rti, t_fb = [], []
    for _ in range(REPEATS):
        rti_ctrl.warm_start(ipopt.solve(X0).z)
        rerun = simulate(rti_ctrl, ModelPlant(ocp.system, ocp.dt, "euler"), X0, STEPS)
        t_rti += [s.latency_s + s.detail.get("preparation_s", 0.0) for s in rerun.steps]
        t_fb += [s.latency_s for s in rerun.steps]
    latency = {"ipopt_interpreted": stats_us(t_ip), "ipopt_compiled": stats_us(t_c),
               "rti_compiled_step": stats_us(t_rti), "rti_compiled_feedback": stats_us(t_fb)}
    results = {
        "grid": {"points": int(len(grid)), "feasible": int(ours.sum()), "size": [n, n]},
        "closed_loop": {"steps": STEPS, "x0": X0.tolist(), "constraints_hold": constraints_hold,
                        "ipopt_u": res_ip.u.ravel().tolist(), "rti_u": res_rti.u.ravel().tolist(),
                        "rti_vs_ipopt_max_abs_du": float(np.max(np.abs(res_rti.u - res_ip.u))),
                        "final_state_ipopt": res_ip.x[-1].tolist(), "final_state_rti": res_rti.x[-1].tolist()},
        "latency_us": latency, "rti": scheme.size(), "nlp_size": decl.size(),
        "ampyc": {"installed": peer is not None},
        "choices": {"problem": "ampyc 0.0.3 NonlinearMPCParams, unchanged", "grid": f"{n} x {n} over X",
                    "feasible": "IPOPT reports optimal from the declaration's guess (ampyc: its Opti solve succeeds)",
                    "timing": "one solve per state of our IPOPT closed loop, every path in this process; the RTI's "
                              "feedback + preparation per step over 10 runs of its closed loop"},
    }
    if peer is not None:
        theirs = np.array([peer.solve(x) is not None for x in grid])
        u_peer, t_peer = _timed(peer.solve, states)
        du = [float(np.max(np.abs(a - b))) if a is not None else np.inf for a, b in zip(u_peer, res_ip.u)]
        results["ampyc"].update({
            "grid_feasible": int(theirs.sum()), "grid_disagreements": int(np.sum(theirs != ours)),
            "disagreeing_states": grid[theirs != ours].tolist(), "closed_loop_max_abs_du": float(max(du)),
            "latency_us": stats_us(t_peer),
            "ratio": {k: float(np.median(t_peer) / (v["median"] * 1e-6)) for k, v in latency.items()},
        })
    results["figures"] = [_figure(grid, ours, res_ip, res_rti, out / "segway_nmpc.png")]
    return results


def _figure(grid, feasible, res_ip, res_rti, path) -> str:
    import matplotlib.pyplot as plt

    fig, (a, b) = plt.subplots(1, 2, figsize=(10, 4))
    deg = np.rad2deg(grid)
    a.scatter(deg[feasible, 0], deg[feasible, 1], s=12, c="C0", label="feasible (IPOPT)")
    a.scatter(deg[~feasible, 0], deg[~feasible, 1], s=12, c="0.7", marker="x", label="infeasible")
    a.set_xlabel("θ [deg]")
    a.set_ylabel("θ̇ [deg/s]")
    a.set_title("Segway NMPC (N = 6, x_N = 0): feasible initial states")
    a.legend(fontsize=8)
    t = np.arange(len(res_ip.u)) * 0.1
    b.step(t, res_ip.u[:, 0], where="post", label="IPOPT", color="C0", lw=2)
    b.step(t, res_rti.u[:, 0], where="post", label="RTI (compiled)", color="C3", ls="--")
    b.set_xlabel("time [s]")
    b.set_ylabel("input u")
    b.set_title("Closed loop from θ = 20°")
    b.legend(fontsize=8)
    return plotting.save(fig, path)
