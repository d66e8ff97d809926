"""Beyond the text: a 12-state quadrotor at hover, every robust formulation in closed loop.

``formulations.problems.quadrotor_hover_problem``: the hover linearization (12 states, 4 inputs,
dt = 0.1 s), box X and U, Bryson's weights, W = 1 % of the state box on every state, and the
library's defaults everywhere (LQR K, N = 10, the sets by LPs). The nominal MPC, the shrinking
tube (2.20), the rigid tube (2.24), disturbance feedback (2.29) (the exact QP, and by Riccati
descent) and the robust safety filter
(around an aggressive LQR that ignores the constraints) run in closed loop from random starts
(each halved until its QP is feasible) under vertex and uniform disturbances, and every step is
checked against the untightened X and U (tolerance 1e-9). Full mode: 25 runs of 200 steps per
sampler (10^4 steps per formulation); disturbance feedback, whose sparse QP takes seconds at this
size, 1 run of 30 steps per sampler; disturbance feedback by Riccati descent
(``codegen.compile_df_riccati``) as many steps as the tubes. Fast mode: 2 runs of 20 steps
(disturbance feedback: 1 step).
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

from casadi_rmpc import plotting
from casadi_rmpc.experiments.claims import Claim
from casadi_rmpc.experiments.seeds import stream
from casadi_rmpc.formulations.problems import quadrotor_hover_problem
from casadi_rmpc.plants import LinearPlant
from casadi_rmpc.runtime import simulate
from casadi_rmpc.timing import stats_us

from . import _scale

SUMMARY = ("Beyond the text: a 12-state quadrotor at hover, the nominal MPC, tubes, disturbance feedback (the exact QP "
           "and by Riccati descent) and the safety filter in closed loop")
ROBUST = ("shrinking_tube", "rigid_tube", "disturbance_feedback", _scale.STRUCTURED_DF, "safety_filter")
FORMULATIONS = ("nominal",) + ROBUST
CLAIMS = (
    Claim("robust_no_violations", "the robust formulations (tubes, disturbance feedback, safety filter): 0 violations "
          "of the untightened X and U over every closed-loop step", "robust/violations", "equals", 0, kind="guarantee"),
    Claim("robust_recursively_feasible", "the robust formulations: 0 infeasible steps", "robust/infeasible", "equals", 0,
          kind="guarantee"),
    Claim("sets_certified", "every set used is certified invariant by LPs", "sets_certified", kind="guarantee"),
    Claim("builds_within_10_s", "every formulation builds with the defaults in <= 10 s offline", "max_offline_s",
          "at_most", 10.0),
    Claim("tube_solves_within_100_us", "the compiled tube solves (shrinking, rigid) take <= 100 µs (median)",
          "max_tube_solve_us", "at_most", 100.0),
    Claim("ten_thousand_steps_each", "every formulation runs >= 10^4 closed-loop steps", "min_steps", "at_least", 10000),
    Claim("ten_thousand_steps_structured", "every formulation runs >= 10^4 closed-loop steps, disturbance feedback by "
          "its structured solver (Riccati descent); the exact QP, seconds a solve at 12 states, runs fewer as a "
          "cross-check", "min_steps_structured", "at_least", 10000),
)
FULL = {"runs": 25, "steps": 200, "df_runs": 1, "df_steps": 30}
FAST = {"runs": 2, "steps": 20, "df_runs": 1, "df_steps": 1}
SAMPLERS = ("vertex", "uniform")


def _log(msg: str) -> None:
    print(f"[quadrotor_hover_robust] {msg}", file=sys.stderr, flush=True)


def aggressive_policy(prob):
    """The proposal the safety filter certifies: LQR with a 100x cheaper input, unclipped."""
    K_fast, _ = prob.system.lqr(prob.Q, prob.R / 100.0)
    return lambda x: K_fast @ x


def run(fast: bool, seed: int, out: Path) -> dict:
    grid = FAST if fast else FULL
    prob = quadrotor_hover_problem()
    t = time.perf_counter()
    ps = _scale.plant_sets(prob, FORMULATIONS)
    _log(f"sets in {time.perf_counter() - t:.1f} s: {ps.info}")
    policy = aggressive_policy(prob)
    rng = stream(seed, "quadrotor", "starts")
    starts = rng.uniform(-0.3, 0.3, size=(grid["runs"], 12)) * prob.X.b[:12]
    closed, build, examples = {}, {}, {}
    for f in FORMULATIONS:
        rec, solver, backend, _ = _scale.build(f, prob, ps, 10, out / "codegen")
        if solver is None:
            closed[f] = {"outcome": rec["outcome"], "message": rec["message"]}
            continue
        offline = rec["declare_s"] + sum(ps.seconds[k] for k in _scale.SET_KEYS[f])
        runs, steps = (grid["df_runs"], grid["df_steps"]) if f == "disturbance_feedback" else (grid["runs"], grid["steps"])
        tally = {"steps": 0, "state_violations": 0, "input_violations": 0, "infeasible": 0, "faults": 0,
                 "runs": 0, "start_scales": []}
        times = []
        solve = (lambda x: solver.solve(x, u_learn=policy(x))) if f == "safety_filter" else solver.solve
        for r in range(runs):
            x0, scale, _ = _scale.feasible_start(solve, starts[r])
            tally["start_scales"].append(scale)
            for sampler in SAMPLERS:
                loop = _scale.run(f, solver, prob, ps.K, x0, steps, sampler,
                                  stream(seed, "quadrotor", f, r, sampler).integers(2 ** 31),
                                  policy=policy if f == "safety_filter" else None)
                times += loop.pop("solve_times_s")
                for k in ("steps", "state_violations", "input_violations", "infeasible", "faults"):
                    tally[k] += loop[k]
                tally["runs"] += 1
        closed[f] = {**tally, "outcome": "ok", "sampler": list(SAMPLERS), "solve_us": stats_us(times) if times else None}
        build[f] = {"offline_s": offline, "declare_s": rec["declare_s"], "compile_s": rec["compile_s"],
                    "backend": backend, "n_var": rec["n_var"], "n_g": rec["n_g"]}
        examples[f] = (solver, starts[0])
        _log(f"{f}: {tally['steps']} steps, {tally['state_violations']} + {tally['input_violations']} violations, "
             f"{tally['infeasible']} infeasible, solve {closed[f]['solve_us']}")
    _figure(prob, ps, examples, policy, seed, out / "trajectories.png")
    robust = [closed[f] for f in ROBUST if closed[f]["outcome"] == "ok"]
    tubes = [closed[f]["solve_us"]["median"] for f in ("shrinking_tube", "rigid_tube") if closed[f].get("solve_us")]
    return {
        "closed_loop": closed,
        "build": build,
        "sets": {"seconds": ps.seconds, "certified": ps.certified, **ps.info},
        "sets_certified": all(ps.certified.values()),
        "robust": {"violations": sum(c["state_violations"] + c["input_violations"] for c in robust),
                   "infeasible": sum(c["infeasible"] for c in robust), "formulations": len(robust)},
        "max_offline_s": max(b["offline_s"] for b in build.values()) if build else None,
        "max_tube_solve_us": max(tubes) if tubes else None,
        "min_steps": min(c.get("steps", 0) for c in closed.values()),
        "min_steps_structured": min(c.get("steps", 0) for f, c in closed.items() if f != "disturbance_feedback"),
        "choices": {"problem": prob.source, "starts": "uniform in 30 % of the state box, halved until feasible",
                    "safety_filter_policy": "LQR with R / 100, unclipped", "N": 10,
                    "disturbance_feedback_steps": "fewer than the others: its sparse QP (about 1.5e4 variables) "
                                                  "takes seconds per solve at 12 states",
                    "disturbance_feedback_riccati": "(2.29) by solvers.df_riccati on the same terminal set, its "
                                                    "nominal QP compiled; as many steps as the tubes"},
    }


def _figure(prob, ps, examples, policy, seed, path: Path) -> None:
    """Position and thrust of one vertex-disturbance run per formulation, with the bounds."""
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 3, figsize=(15, 4))
    for f, (solver, x0) in examples.items():
        if f == "disturbance_feedback":
            continue
        solve = (lambda x: solver.solve(x, u_learn=policy(x))) if f == "safety_filter" else solver.solve
        x0, _, _ = _scale.feasible_start(solve, x0)
        ctrl = _scale.controller(f, solver, ps.K, prob.U, policy if f == "safety_filter" else None)
        res = simulate(ctrl, LinearPlant(prob.system, prob.W, "vertex", seed=seed), x0, 60)
        t = np.arange(len(res.x)) * prob.system.dt
        axes[0].plot(t, res.x[:, 0], label=_scale.LABELS[f])
        axes[1].plot(t, res.x[:, 7], label=_scale.LABELS[f])
        axes[2].step(t[:-1], res.u[:, 0], where="post", label=_scale.LABELS[f])
    for ax, (i, title, bound) in zip(axes, ((0, "p_x (m)", prob.X.b[0]), (7, "pitch θ (rad)", prob.X.b[7]),
                                            (None, "thrust δT (N)", prob.U.b[0]))):
        ax.axhline(bound, color="k", ls="--", lw=0.8)
        ax.axhline(-bound, color="k", ls="--", lw=0.8)
        ax.set_title(title)
        ax.set_xlabel("t (s)")
    axes[0].legend(fontsize=7)
    fig.suptitle("Quadrotor at hover, vertex disturbances: one run per formulation (bounds dashed)")
    plotting.save(fig, path)
