"""Beyond the text: the size ladder (a chain of masses, 2 to 20 states, N = 10, 20, 30).

A user's plant, not the book's: ``formulations.problems.chain_of_masses_problem`` (springs and light
dampers between unit masses, the force on the last one, box X, U and W, W scaled so that the mRPI
set uses 30 % of U along the LQR gain), with the library's defaults everywhere. For each of the
nominal MPC, the shrinking tube (2.20), the rigid tube (2.24) and disturbance feedback (2.29), the
last also by the structured solver ``solvers.df_riccati`` (its nominal QP compiled; its offline
time includes that compile), at each size: the offline time (the plant's sets, computed once per plant and certified by LPs, plus
the declaration), the QP's size, the backend the user gets (the compiled real-time DAQP, or the
interpreted sparse solver above the dense size), its solve time over a closed loop (median, p99),
the QP data it holds, and the closed loop's violations and infeasible steps; a refusal is a typed
error naming the knob, and its time. The growth in n_x is fitted (log-log, N = 10, n_x >= 4: the
plane takes the exact vertex path) and plotted.

Full mode: n_x in {2, 4, 8, 12, 20}, N in {10, 20, 30}, 200 closed-loop steps (disturbance
feedback: as many as 60 s of solving allow, at least 3). Fast mode: n_x in {2, 4, 8}, N = 10,
20 steps (disturbance feedback: 3 s of solving).
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

from casadi_rmpc import plotting
from casadi_rmpc.experiments.claims import Claim
from casadi_rmpc.experiments.seeds import stream
from casadi_rmpc.formulations.problems import CHAIN_DAMPING, chain_of_masses_problem
from casadi_rmpc.timing import stats_us

from . import _scale

SUMMARY = "Beyond the text: every robust formulation on a chain of masses, 2-20 states (offline time, QP size, solve time, growth)"
CLAIMS = (
    Claim("no_untyped_errors", "every case builds or is refused with a typed error that names the knob (no untyped "
          "error at any size)", "untyped_errors", "equals", 0, kind="guarantee"),
    Claim("refusals_within_a_second", "every refusal comes within a second", "slowest_refusal_s", "at_most", 1.0,
          kind="guarantee"),
    Claim("sets_certified", "every set the cases use is certified invariant by LPs (terminal sets, E)",
          "sets_certified", kind="guarantee"),
    Claim("robust_closed_loops_safe", "the robust formulations' closed loops: 0 violations of the untightened X, U "
          "and 0 infeasible steps", "robust_closed_loop_failures", "equals", 0, kind="guarantee"),
    Claim("tubes_offline_12_states", "n_x = 12, N = 10: every tube formulation builds in <= 10 s offline",
          "goals/tubes_offline_s_nx12", "at_most", 10.0),
    Claim("tubes_solve_12_states", "n_x = 12, N = 10: the compiled tube solves take <= 100 µs (median)",
          "goals/tubes_solve_us_nx12", "at_most", 100.0),
    Claim("df_solve_12_states", "n_x = 12, N = 10: disturbance feedback solves in <= 2 ms (median)",
          "goals/df_solve_us_nx12", "at_most", 2000.0),
    Claim("df_solve_4_states", "n_x = 4, N = 10: disturbance feedback solves in <= 1 ms (median; 12.3 s before)",
          "goals/df_solve_us_nx4", "at_most", 1000.0),
    Claim("df_riccati_solve_12_states", "n_x = 12, N = 10: disturbance feedback by Riccati descent solves in <= 2 ms "
          "(median; the exact QP's goal)", "goals/df_riccati_solve_us_nx12", "at_most", 2000.0),
    Claim("df_riccati_solve_4_states", "n_x = 4, N = 10: disturbance feedback by Riccati descent solves in <= 1 ms "
          "(median; the exact QP's goal)", "goals/df_riccati_solve_us_nx4", "at_most", 1000.0),
    Claim("offline_20_states", "n_x = 20, N = 10: every formulation that builds does so in <= 60 s",
          "goals/offline_s_nx20", "at_most", 60.0),
    Claim("offline_growth_cubic", "the offline time's fitted exponent in n_x is <= 3 for every formulation",
          "goals/max_offline_exponent", "at_most", 3.0),
)
#: every formulation of the ladder: the QPs of Ch. 2 and (2.29) by the structured solver
LADDER = _scale.FORMULATIONS + (_scale.STRUCTURED_DF,)
FULL = {"nx": (2, 4, 8, 12, 20), "N": (10, 20, 30), "steps": 200, "df_budget_s": 60.0}
FAST = {"nx": (2, 4, 8), "N": (10,), "steps": 20, "df_budget_s": 3.0}


def _log(msg: str) -> None:
    print(f"[scale_chain_of_masses] {msg}", file=sys.stderr, flush=True)


def _x0(nx: int) -> np.ndarray:
    """Every mass displaced by 0.5 m, at rest (halved until the case's QP is feasible)."""
    return np.concatenate([0.5 * np.ones(nx // 2), np.zeros(nx // 2)])


def _case(formulation, prob, ps, N, grid, seed, out, start_scale: float = 1.0) -> dict:
    nx = prob.system.nx
    built, solver, backend, memory = _scale.build(formulation, prob, ps, N, out / "codegen")
    sets_s = sum(ps.seconds[k] for k in _scale.SET_KEYS[formulation])
    rec = {"formulation": formulation, "nx": nx, "N": N, **built, "sets_s": sets_s,
           "offline_s": sets_s + built["declare_s"]}
    if solver is None:
        return {**rec, "solve_us": None, "backend": None}
    x0, scale, first_s = _scale.feasible_start(solver.solve, start_scale * _x0(nx))
    scale *= start_scale
    T = grid["steps"]
    if formulation.startswith("disturbance_feedback") and np.isfinite(first_s):
        T = int(max(3, min(T, grid["df_budget_s"] / max(first_s, 1e-9))))
    loop = _scale.run(formulation, solver, prob, ps.K, x0, T, "uniform", stream(seed, "chain", nx, N).integers(2 ** 31))
    times = loop.pop("solve_times_s")
    return {**rec, "backend": backend, "qp_bytes": memory,
            "x0_scale": scale, "solve_us": stats_us(times) if times else None, "closed_loop": loop}


def _exponent(cases, formulation, key) -> float | None:
    """The slope of log(value) against log(n_x) over the N = 10 cases that built, n_x >= 4 (the plane
    takes the exact vertex path); a timing's median for ``solve_us``."""
    def value(c):
        v = c.get(key)
        return v["median"] if isinstance(v, dict) else v

    pts = [(c["nx"], value(c)) for c in cases if c["formulation"] == formulation and c["outcome"] == "ok"
           and c["N"] == 10 and c["nx"] >= 4 and value(c) is not None]
    if len(pts) < 2:
        return None
    nx, v = np.array(pts, float).T
    return float(np.polyfit(np.log(nx), np.log(v), 1)[0])


def _goals(cases) -> dict:
    def pick(nx, formulations, key):
        vals = [c[key] for c in cases if c["nx"] == nx and c["N"] == 10 and c["formulation"] in formulations
                and c["outcome"] == "ok"]
        if not vals or len(vals) < len(formulations):
            return None
        return max(v["median"] if isinstance(v, dict) else v for v in vals)

    tubes = ("shrinking_tube", "rigid_tube")
    at20 = [c["offline_s"] for c in cases if c["nx"] == 20 and c["N"] == 10 and c["outcome"] == "ok"]
    exps = [e for f in LADDER if (e := _exponent(cases, f, "offline_s")) is not None]
    return {"tubes_offline_s_nx12": pick(12, tubes, "offline_s"), "tubes_solve_us_nx12": pick(12, tubes, "solve_us"),
            "df_solve_us_nx12": pick(12, ("disturbance_feedback",), "solve_us"),
            "df_solve_us_nx4": pick(4, ("disturbance_feedback",), "solve_us"),
            "df_riccati_solve_us_nx12": pick(12, (_scale.STRUCTURED_DF,), "solve_us"),
            "df_riccati_solve_us_nx4": pick(4, (_scale.STRUCTURED_DF,), "solve_us"),
            "offline_s_nx20": max(at20) if at20 else None, "max_offline_exponent": max(exps) if exps else None}


def _figure(cases, path: Path) -> None:
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 3, figsize=(15, 4.2))
    for f in LADDER:
        for N, style in zip((10, 20, 30), ("-o", "--s", ":^")):
            ok = sorted((c for c in cases if c["formulation"] == f and c["N"] == N and c["outcome"] == "ok"),
                        key=lambda c: c["nx"])
            if not ok:
                continue
            nx = [c["nx"] for c in ok]
            label = f"{_scale.LABELS[f]}, N = {N}"
            axes[0].loglog(nx, [c["offline_s"] for c in ok], style, label=label)
            axes[1].loglog(nx, [c["solve_us"]["median"] if c["solve_us"] else np.nan for c in ok], style, label=label)
            axes[2].loglog(nx, [c["n_var"] * c["n_g"] for c in ok], style, label=label)
    sizes = sorted({c["nx"] for c in cases})
    for ax, title in zip(axes, ("offline (s): sets + declaration", "solve, median (µs)", "QP size n_var x n_g")):
        ax.set_xticks(sizes, [str(n) for n in sizes])
        ax.minorticks_off()
        ax.set_xlabel("n_x")
        ax.set_title(title)
        ax.grid(True, which="both", alpha=0.3)
    axes[0].legend(fontsize=6)
    fig.suptitle("A chain of masses: every robust formulation against the state dimension")
    plotting.save(fig, path)


def run(fast: bool, seed: int, out: Path) -> dict:
    grid = FAST if fast else FULL
    cases, design = [], {}
    for nx in grid["nx"]:
        prob = chain_of_masses_problem(nx // 2)
        t = time.perf_counter()
        ps = _scale.plant_sets(prob, LADDER)
        _log(f"n_x = {nx}: sets in {time.perf_counter() - t:.1f} s ({ps.info})")
        design[str(nx)] = {"sets_s": ps.seconds, "certified": ps.certified, **ps.info, "w": float(prob.W.b[0])}
        for N in grid["N"]:
            scale = 1.0
            for f in LADDER:
                # disturbance feedback starts where the shrinking tube (same terminal set, a smaller
                # ROA) was feasible: a sparse solver's infeasible probe costs as much as many solves
                c = _case(f, prob, ps, N, grid, seed, out, scale if f.startswith("disturbance_feedback") else 1.0)
                if f == "shrinking_tube" and c.get("x0_scale"):
                    scale = c["x0_scale"]
                cases.append(c)
                _log(f"n_x = {nx}, N = {N}, {f}: {c['outcome']}, offline {c['offline_s']:.2f} s, "
                     f"solve {c['solve_us']['median'] if c.get('solve_us') else None} µs")
    _figure(cases, out / "scaling.png")
    robust = [c for c in cases if c["formulation"] != "nominal" and c["outcome"] == "ok"]
    refusals = [c["refused_s"] for c in cases if c["outcome"] == "refused"]
    return {
        "cases": cases,
        "exponents": {f: {"offline": _exponent(cases, f, "offline_s"), "online": _exponent(cases, f, "solve_us")}
                      for f in LADDER},
        "design": design,
        "goals": _goals(cases),
        "untyped_errors": sum(c["outcome"] == "error" for c in cases),
        "slowest_refusal_s": max(refusals) if refusals else 0.0,
        "sets_certified": all(all(d["certified"].values()) for d in design.values()),
        "robust_closed_loop_failures": sum(c["closed_loop"]["state_violations"] + c["closed_loop"]["input_violations"]
                                           + c["closed_loop"]["infeasible"] for c in robust),
        "choices": {"plant": f"chain of masses, unit masses and springs, dampers {CHAIN_DAMPING} N s/m (without them "
                             "the LQR closed loop's spectral radius reaches 0.996 at 20 states and the invariant sets' "
                             "complexity grows like 1/(1 - rho))",
                    "W": "a box on every state, scaled so that the mRPI set uses 30 % of U along the LQR gain",
                    "x0": "every mass displaced 0.5 m, halved until the case's QP is feasible (disturbance "
                          "feedback from the shrinking tube's feasible start)",
                    "timing": "the solver's own solve time per closed-loop step (uniform disturbances in W)"},
    }

