"""Beyond the text: nonlinear tube MPC with incremental-stability tightening on ampyc's robust
NMPC segway (its sim_RNMPC), the tube designed by an SDP on the model's differential inclusion
and certified by our own check.

1. The tube: ``solvers.tube_sdp.ellipsoidal_tube(..., A_vertices=...)`` at ρ = 0.6 (ampyc's), one
   contraction LMI per vertex of the Euler model's Jacobian over X, W = conv(0, G X) covering the
   state-dependent disturbance w = ξ G x; certified from P and K (contraction over the vertices,
   w̄, δ, the sampled boundary).
2. The guarantee: ``trajopt.nonlinear_tube_ocp`` (z_0 = x, stage-dependent tightening, a terminal
   sublevel set of P) in closed loop on the nonlinear system with w = ξ G x, ξ chosen each step as
   the worst of {0, 1} (the one that takes the next state closest to a bound) and uniform in
   [0, 1], from random feasible states: no state or input violation. Two exact paths: IPOPT, and
   compiled SQP iterations until the NLP's constraints hold to 1e-9 (``trajopt.SQPToTolerance``:
   the tube argument needs a feasible plan, not an optimal one), IPOPT its backup.
3. ampyc's NonlinearRMPC (CasADi Opti, IPOPT) when installed: its tube through our certificate,
   its closed loop on the same ξ, time per step.
4. A second system, the cart-pole of the NMPC path at the upright (``trajopt.problems.
   cartpole_robust_nmpc``: 64 vertex pairs (A_i, B_i), B varying with θ): the tube at ρ = 0.95, its
   contraction checked on Jacobians sampled in the box (not only at the vertices), and the closed
   loop under the worst vertex of W at every step.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from casadi_rmpc import plotting
from casadi_rmpc.experiments.claims import Claim
from casadi_rmpc.experiments.montecarlo import guarantee_record, wilson_interval
from casadi_rmpc.experiments.seeds import stream
from casadi_rmpc.plants import MapPlant
from casadi_rmpc.runtime import MPCController, run_loop
from casadi_rmpc.solvers import NLPSolver
from casadi_rmpc.solvers.tube_sdp import certify_tube, ellipsoidal_tube
from casadi_rmpc.systems import LTISystem
from casadi_rmpc.timing import stats_us
from casadi_rmpc.trajopt import (
    SEGWAY_TRANSCRIPTION,
    RTIScheme,
    RTISolver,
    SQPToTolerance,
    compile_rti,
    nonlinear_tube_ocp,
)
from casadi_rmpc.trajopt.problems import segway_robust_nmpc

from . import _ampyc

SUMMARY = "Beyond the text: nonlinear tube MPC (incremental stability, SDP tube on the differential inclusion; ampyc's sim_RNMPC)"
CLAIMS = (
    Claim("tube_certified", "the tube's contraction over every vertex of the differential inclusion and its RPI "
          "property, checked from P and K", "tube/rpi_by_sampling", kind="guarantee"),
    Claim("no_violations", "nonlinear tube MPC under worst-case and uniform state-dependent disturbances from "
          "feasible starts: no state or input violation, every step solved", "guarantee/holds", kind="guarantee"),
    Claim("cartpole_no_violations", "the cart-pole's nonlinear tube MPC under the worst vertex disturbance at every "
          "step: no violation, every step solved, the tube contracting on sampled Jacobians", "cartpole/holds",
          kind="guarantee"),
    Claim("ampyc_closed_loop_safe_too", "ampyc's NonlinearRMPC on the same disturbances: no violation either",
          "ampyc/closed_loop_violations", "equals", 0),
    Claim("faster_than_ampyc", "at least 30x less time per step than ampyc's NonlinearRMPC (ours: compiled SQP to a "
          "1e-9-feasible plan; ampyc: IPOPT in CasADi Opti)", "ampyc/ratio", "at_least", 30.0),
)
RHO, STEPS = 0.6, 40
X0 = np.deg2rad([20.0, 10.0])


def _worst_xi(prob, x, u):
    """ξ ∈ {0, 1} whose next state lies closest to (or furthest beyond) a bound of X."""
    X = prob.X
    margin = [np.max((X.A @ prob.step(x, u, xi) - X.b) / X.b) for xi in (0.0, 1.0)]
    return float(np.argmax(margin))


def _closed_loop(solver, prob, x0, xis=None):
    """One run on the true system; ``xis`` the ξ per step (None: the worst case at each step)."""
    chosen = []

    def f(x, u):
        xi = _worst_xi(prob, x, u) if xis is None else xis[len(chosen)]
        chosen.append(xi)
        return prob.step(x, u, xi)

    res = run_loop(MPCController(solver), MapPlant(f, 2), STEPS, x0=x0)
    return res, chosen


def run(fast: bool, seed: int, out: Path) -> dict:
    prob = segway_robust_nmpc()
    lin = LTISystem(prob.A_vertices[0], prob.B)
    t0 = time.perf_counter()
    tube = ellipsoidal_tube(lin, prob.W, prob.X, prob.U, RHO, A_vertices=list(prob.A_vertices))
    design_s = time.perf_counter() - t0
    tube_ocp = nonlinear_tube_ocp(prob.ocp, tube)
    layout = tube_ocp.to_mpc(SEGWAY_TRANSCRIPTION)
    solver = NLPSolver(layout.declaration)
    t0 = time.perf_counter()
    scheme = RTIScheme(layout)
    sqp = SQPToTolerance(RTISolver(scheme, compile_rti(scheme, out / "codegen")), backup=solver)
    build_s = time.perf_counter() - t0
    rng = stream(seed, "starts")
    starts = []
    while len(starts) < (4 if fast else 60):
        x = rng.uniform(*prob.X.bounds())
        if solver.solve(x).success:
            starts.append(x)
    paths, trajs = {}, []
    for name, slv in (("sqp_to_tolerance", sqp), ("ipopt", solver)):
        trials = viol = unsolved = 0
        lat = []
        for i, x0 in enumerate(starts):
            for mode in ("worst_case", "uniform"):
                xis = None if mode == "worst_case" else stream(seed, "xi", i).uniform(0.0, 1.0, STEPS)
                res, _ = _closed_loop(slv, prob, x0, xis)
                v = res.violations(prob.X, prob.U)
                trials, viol = trials + len(res.u), viol + v["state"] + v["input"]
                unsolved += STEPS - res.feasible_steps
                lat.extend(res.latency_s.tolist())
                if name == "ipopt" and mode == "worst_case" and i < 12:
                    trajs.append(res.x)
        lo, hi = wilson_interval(viol, trials)
        paths[name] = {"trials": trials, "violations": viol, "unsolved_steps": unsolved, "rate": viol / trials,
                       "ci95": [lo, hi], "time_per_step_us": stats_us(lat)}
    paths["sqp_to_tolerance"].update(backups=sqp.backups, iterations=np.bincount(sqp.iterations).tolist(),
                                     build_s=build_s)
    total = {k: sum(p[k] for p in paths.values()) for k in ("trials", "violations", "unsolved_steps")}
    guarantee = guarantee_record("no state or input violation for every disturbance the tube covers (both exact paths)",
                                 total["trials"], total["violations"],
                                 total["violations"] == 0 and total["unsolved_steps"] == 0,
                                 unsolved_steps=total["unsolved_steps"], starts=len(starts),
                                 disturbances=["worst of ξ ∈ {0, 1} per step", "ξ uniform in [0, 1]"], paths=paths)
    ours_us = paths["sqp_to_tolerance"]["time_per_step_us"]
    amp = _compare_ampyc(prob, lin, solver, fast, seed, ours_us["median"])
    cartpole = _cartpole(fast, seed, out)
    figs = [_figure(prob, trajs, out / "nonlinear_tube.png")]
    return {"problem": "ampyc NonlinearRMPCParams (notebook sim_RNMPC): segway, w = ξ G x", "rho_design": RHO,
            "design_s": design_s, "tube": {**tube.certificate, "P": tube.P.tolist(), "K": tube.K.tolist()},
            "tube_ocp": tube_ocp.info["tube"], "qp_or_nlp_size": solver.declaration.size(), "guarantee": guarantee,
            "time_per_step_us": ours_us, "ampyc": amp, "cartpole": cartpole,
            "choices": {"form": "z_0 = x with the tube's k-step reach as tightening and a terminal sublevel set of P "
                                "(ampyc: x - z_0 in the tube, z_N = 0)",
                        "solver": "compiled SQP until the NLP's primal residual <= 1e-9 (IPOPT its backup), and "
                                  "IPOPT alone; both in the guarantee", "W": "conv(0, G X): w = ξ G x over X"},
            "figures": figs}


def _cartpole(fast: bool, seed: int, out: Path) -> dict:
    from casadi_rmpc.trajopt import MultipleShooting
    from casadi_rmpc.trajopt.problems import cartpole_robust_nmpc

    cp = cartpole_robust_nmpc()
    tube = ellipsoidal_tube(LTISystem(cp.A_vertices[0], cp.B_vertices[0]), cp.W, cp.X, cp.U, 0.95,
                            A_vertices=list(cp.A_vertices), B_vertices=list(cp.B_vertices))
    # the contraction on Jacobians sampled inside the box (the inclusion's hull came from a grid)
    import casadi as ca

    sysn, dt = cp.ocp.system, cp.ocp.dt
    xs_, us_ = ca.SX.sym("x", 4), ca.SX.sym("u", 1)
    nxt = sysn.discretize(dt, "euler")(xs_, us_, sysn.p_default)
    J = ca.Function("J", [xs_, us_], [ca.jacobian(nxt, xs_), ca.jacobian(nxt, us_)])
    L = np.linalg.cholesky(np.linalg.inv(tube.P))
    rng = stream(seed, "cartpole_jacobians")
    worst = 0.0
    for _ in range(500 if fast else 5000):
        a, b = J(rng.uniform(*cp.X.bounds()), rng.uniform(*cp.U.bounds()))
        AK = np.array(a) + np.array(b) @ tube.K
        worst = max(worst, float(np.sqrt(np.max(np.linalg.eigvalsh(L.T @ AK.T @ tube.P @ AK @ L)))))
    layout = nonlinear_tube_ocp(cp.ocp, tube).to_mpc(MultipleShooting("euler"))
    ipopt = NLPSolver(layout.declaration)
    scheme = RTIScheme(layout)
    sqp = SQPToTolerance(RTISolver(scheme, compile_rti(scheme, out / "codegen")), backup=ipopt)
    Wv = cp.W.vertices

    def worst_w(x, u):  # the vertex of W that takes the next state closest to a bound
        return max((cp.step(x, u, w) for w in Wv), key=lambda z: np.max((cp.X.A @ z - cp.X.b) / cp.X.b))

    starts, rs = [], stream(seed, "cartpole_starts")
    while len(starts) < (2 if fast else 20):
        x = rs.uniform(*cp.X.bounds()) * 0.6
        if ipopt.solve(x).success:
            starts.append(x)
    trials = viol = unsolved = 0
    lat = []
    for x0 in starts:
        sqp.reset()
        res = run_loop(MPCController(sqp), MapPlant(worst_w, 4), 60, x0=x0)
        v = res.violations(cp.X, cp.U)
        trials, viol, unsolved = trials + len(res.u), viol + v["state"] + v["input"], unsolved + 60 - res.feasible_steps
        lat.extend(res.latency_s.tolist())
    contracts = bool(worst <= tube.rho + 1e-9)
    return {"problem": "trajopt.problems.cartpole_robust_nmpc", "vertex_pairs": len(cp.A_vertices),
            "tube": dict(tube.certificate), "sampled_jacobians": 500 if fast else 5000,
            "sampled_contraction_max": worst, "sampled_jacobians_contract": contracts,
            "trials": trials, "violations": viol, "unsolved_steps": unsolved, "starts": len(starts),
            "sqp_backups": sqp.backups, "time_per_step_us": stats_us(lat),
            "holds": bool(contracts and viol == 0 and unsolved == 0 and tube.certificate["rpi_by_sampling"])}


def _compare_ampyc(prob, lin, solver, fast, seed, ours_us) -> dict:
    amp = _ampyc.load("NonlinearRMPC", "NonlinearRMPCParams", "NonlinearSystem", rho=RHO)
    if amp is None:
        return {"installed": False, "agrees": None, "ratio": None}
    _, _, P, K, delta, _ = amp.ctrl.compute_tightening(RHO)
    theirs = certify_tube(lin, P, K, prob.W, prob.X, prob.U, rho_design=RHO, A_vertices=list(prob.A_vertices))
    viol, times, unsolved = 0, [], 0
    for r in range(1 if fast else 5):
        xis = stream(seed, "ampyc_xi", r).uniform(0.0, 1.0, STEPS)
        run = _ampyc.closed_loop(amp, X0, STEPS, lambda x, u, t, xis=xis: prob.step(x, u, xis[t]), prob.X, prob.U)
        viol, unsolved, times = viol + run["violations"], unsolved + run["unsolved"], times + run["times_s"]
        ours, _ = _closed_loop(solver, prob, X0, xis)
    t_amp = stats_us(times)
    return {"installed": True, "agrees": bool(viol == 0 and unsolved == 0 and ours.violations(prob.X, prob.U)
                                              == {"state": 0, "input": 0}),
            "ratio": t_amp["median"] / ours_us, "ampyc_time_per_step_us": t_amp, "closed_loop_violations": viol,
            "closed_loop_unsolved": unsolved, "ampyc_tube_certified_by_us": dict(theirs.certificate),
            "ampyc_delta": float(delta), "ampyc_delta_suffices": bool(delta >= theirs.delta - 1e-12)}


def _figure(prob, trajs, path):
    fig, ax = plotting.new_axes("Nonlinear tube MPC, worst-case w = ξ G x (deg)", "θ [deg]", "θ̇ [deg/s]")
    prob.X.affine_map(np.rad2deg(1.0) * np.eye(2)).plot(ax, fill=False, color="grey", ls=":", label="X")
    for x in trajs:
        ax.plot(*np.rad2deg(x).T, lw=0.7, alpha=0.7)
    ax.legend(fontsize=7)
    return plotting.save(fig, path)
