"""Beyond the text: tube MPC on an ellipsoidal tube whose feedback an SDP designs (cvxpy +
Clarabel), the tube certified by our own check, side by side with ampyc's sim_RMPC.

The problem is ampyc's robust-MPC pendulum (``formulations.problems.pendulum_rmpc``): W the box
±0.4°, ±0.5°/s, N = 10, Q = 100 I, R = 10, x_0 = (25°, 20°).

1. The tube: ``solvers.tube_sdp.ellipsoidal_tube`` at ρ = 0.9 (ampyc's LMIs and objective), then
   ``certify_tube``: the contraction factor and w̄ recomputed from P and K, δ = w̄ / (1 - ρ_c),
   the boundary sampled with every vertex of W; ampyc's own tube through the same check.
2. The guarantee: ``formulations.ellipsoidal_tube_mpc`` (a QP, compiled to the real-time
   backend) from random feasible states under vertex, worst-case and uniform disturbances: no
   state or input violation and no infeasible step.
3. ampyc's RMPC (x - z_0 in the ellipsoid: a cone program in cvxpy) when installed: its feasible
   grid states against ours, both closed loops on the same vertex disturbances from its x_0, time
   per step.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from casadi_rmpc import plotting
from casadi_rmpc.codegen import compile_solver
from casadi_rmpc.experiments.claims import Claim
from casadi_rmpc.experiments.montecarlo import guarantee_record
from casadi_rmpc.experiments.seeds import seed_sequence, stream
from casadi_rmpc.formulations import ellipsoidal_tube_mpc
from casadi_rmpc.formulations.problems import pendulum_rmpc
from casadi_rmpc.plants import LinearPlant
from casadi_rmpc.runtime import MPCController, simulate
from casadi_rmpc.sets import grid_points
from casadi_rmpc.solvers import QPSolver
from casadi_rmpc.solvers.tube_sdp import certify_tube, ellipsoidal_tube
from casadi_rmpc.timing import stats_us

from . import _ampyc

SUMMARY = "Beyond the text: tube MPC on an SDP-designed ellipsoidal tube, certified by our own check (ampyc's sim_RMPC)"
CLAIMS = (
    Claim("tube_certified_rpi", "the SDP's tube, certified from P and K alone, is robust positively invariant "
          "(sampled boundary, every vertex of W)", "tube/rpi_by_sampling", kind="guarantee"),
    Claim("no_violations", "tube MPC on the certified tube: no state or input violation, no infeasible step, under "
          "vertex, worst-case and uniform disturbances from feasible starts", "guarantee/holds", kind="guarantee"),
    Claim("compiled_as_interpreted", "the compiled tube MPC gives the interpreted inputs", "compiled/max_abs_du",
          "at_most", 1e-7, kind="guarantee"),
    Claim("ampyc_closed_loop_safe_too", "ampyc's RMPC on the same disturbances: no violation either",
          "ampyc/closed_loop_violations", "equals", 0),
    Claim("faster_than_ampyc", "at least 30x less time per step than ampyc's RMPC", "ampyc/ratio", "at_least", 30.0),
)
N, RHO, STEPS = 10, 0.9, 30
X0 = np.deg2rad([25.0, 20.0])
SAMPLERS = ("vertex", "worst_case", "uniform")


def _feasible(solver, X, count, rng):
    lo, hi = X.bounds()
    out = []
    while len(out) < count:
        x = rng.uniform(lo, hi)
        if solver.solve(x).success:
            out.append(x)
    return np.array(out)


def run(fast: bool, seed: int, out: Path) -> dict:
    prob = pendulum_rmpc()
    s = prob.system
    t0 = time.perf_counter()
    tube = ellipsoidal_tube(s, prob.W, prob.X, prob.U, RHO)
    design_s = time.perf_counter() - t0
    decl = ellipsoidal_tube_mpc(s, tube, prob.X, prob.U, N=N, Q=prob.Q, R=prob.R)
    interp = QPSolver(decl)
    compiled = compile_solver(decl, out / "codegen")
    starts = _feasible(interp, prob.X, 10 if fast else 200, stream(seed, "starts"))
    viol = inf = trials = 0
    excess = -np.inf
    trajs = []
    for i, x0 in enumerate(starts):
        for smp in SAMPLERS:
            res = simulate(MPCController(compiled), LinearPlant(s, prob.W, smp, seed=seed_sequence(seed, smp, i), X=prob.X),
                           x0, STEPS)
            v = res.violations(prob.X, prob.U)
            viol += v["state"] + v["input"]
            inf += STEPS - res.feasible_steps
            trials += len(res.u)
            excess = max(excess, float(np.max(res.x @ prob.X.A.T - prob.X.b)))
            if smp == "worst_case" and i < 15:
                trajs.append(res.x)
    guarantee = guarantee_record("no state or input violation under w ∈ W from the certified region", trials, viol,
                                 viol == 0 and inf == 0, infeasible_steps=inf, starts=len(starts),
                                 samplers=list(SAMPLERS), max_state_excess=excess)
    xs = _feasible(interp, prob.X, 100 if fast else 1000, stream(seed, "compare"))
    du = max(float(np.max(np.abs(interp.solve(x).u - compiled.solve(x).u))) for x in xs)
    timing = {"interpreted": stats_us(_times(interp, xs)),
              "compiled": stats_us(_times(compiled, xs))}
    amp = _compare_ampyc(prob, s, tube, interp, compiled, fast, seed, timing["compiled"]["median"])
    figs = [_figure(prob, tube, trajs, out / "ellipsoidal_tube.png")]
    return {"problem": prob.source, "N": N, "rho_design": RHO, "design_s": design_s,
            "tube": {**tube.certificate, "K": tube.K.tolist(), "P": tube.P.tolist(), "state_tightening": tube.state.tolist(),
                     "input_tightening": tube.input.tolist()},
            "qp_size": decl.size(), "terminal_set_facets": decl.info["terminal_set_facets"], "guarantee": guarantee,
            "compiled": {"states": len(xs), "max_abs_du": du}, "time_per_step_us": timing, "ampyc": amp,
            "choices": {"rho": "0.9 (ampyc's)", "form": "z_0 = x with the tube's k-step reach as tightening "
                        "(a QP); ampyc: x - z_0 in the ellipsoid (a cone program)",
                        "terminal_set": "maximal RPI set of the nominal under u = Kz for the tube's N-step reach"},
            "figures": figs}


def _times(solver, xs):
    out = []
    for x in xs:
        t = time.perf_counter()
        solver.solve(x)
        out.append(time.perf_counter() - t)
    return out


def _compare_ampyc(prob, s, tube, interp, compiled, fast, seed, ours_us) -> dict:
    amp = _ampyc.load("RMPC", "RMPCParams", "LinearSystem", rho=RHO)
    if amp is None:
        return {"installed": False, "agrees": None, "ratio": None}
    x_t, u_t, P, K, delta = amp.ctrl.compute_tightening(RHO)
    theirs = certify_tube(s, P, K, prob.W, prob.X, prob.U, rho_design=RHO)
    grid = grid_points(prob.X, 11 if fast else 31)
    ours_ok = np.array([interp.solve(g).success for g in grid])
    amp_ok = np.array([amp.solve(g) is not None for g in grid])
    viol, steps, times, inf = 0, 0, [], 0
    for r in range(2 if fast else 10):
        ws = np.array([prob.W.vertices[i] for i in stream(seed, "ampyc", r).integers(len(prob.W.vertices), size=STEPS)])
        run = _ampyc.closed_loop(amp, X0, STEPS, lambda x, u, t, ws=ws: s.A @ x + s.B @ u + ws[t], prob.X, prob.U)
        viol, steps, inf, times = viol + run["violations"], steps + run["steps"], inf + run["unsolved"], times + run["times_s"]
        ours = simulate(MPCController(compiled), LinearPlant(s, prob.W, disturbances=ws), X0, STEPS)
        viol_ours = ours.violations(prob.X, prob.U)
    t_amp = stats_us(times)
    return {"installed": True, "agrees": bool(viol == 0 and inf == 0 and viol_ours == {"state": 0, "input": 0}),
            "ratio": t_amp["median"] / ours_us, "ampyc_time_per_step_us": t_amp,
            "closed_loop_violations": viol, "closed_loop_infeasible": inf, "closed_loop_steps": steps,
            "ours_on_the_same_disturbances": viol_ours,
            "ampyc_tube_certified_by_us": {k: v for k, v in theirs.certificate.items()},
            "ampyc_delta": float(delta), "ampyc_delta_suffices": bool(delta >= theirs.delta - 1e-12),
            "grid_states": len(grid), "grid_feasible_ours": int(ours_ok.sum()), "grid_feasible_ampyc": int(amp_ok.sum()),
            "grid_only_ours": int(np.sum(ours_ok & ~amp_ok)), "grid_only_ampyc": int(np.sum(amp_ok & ~ours_ok))}


def _figure(prob, tube, trajs, path):
    import matplotlib.pyplot as plt

    fig, ax = plotting.new_axes("Ellipsoidal tube MPC: worst-case closed loops (deg)", "θ [deg]", "θ̇ [deg/s]")
    D = np.rad2deg(1.0) * np.eye(2)
    prob.X.affine_map(D).plot(ax, fill=False, color="grey", ls=":", label="X")
    ang = np.linspace(0, 2 * np.pi, 200)
    L = np.linalg.cholesky(np.linalg.inv(tube.P))
    ell = tube.delta * (L @ np.vstack([np.cos(ang), np.sin(ang)]))
    for x in trajs:
        ax.plot(*np.rad2deg(x).T, lw=0.7, alpha=0.6)
    ax.plot(*np.rad2deg(ell), "k-", lw=1, label=f"tube ||e||_P <= δ (ρ = {tube.rho:.4f})")
    ax.legend(fontsize=7)
    plt.tight_layout()
    return plotting.save(fig, path)
