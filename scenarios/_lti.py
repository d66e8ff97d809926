"""Shared machinery of E01/E03: the three robust MPCs of P-2.25, grid ROAs, Monte-Carlo runs."""

from __future__ import annotations

import time

import numpy as np

from casadi_rmpc import plotting
from casadi_rmpc.experiments.montecarlo import ClosedLoopTally
from casadi_rmpc.experiments.seeds import seed_sequence, stream
from casadi_rmpc.formulations import disturbance_feedback_mpc, rigid_tube_mpc, shrinking_tube_mpc
from casadi_rmpc.formulations.problems import p2_25
from casadi_rmpc.plants import LinearPlant
from casadi_rmpc.runtime import MPCController, simulate
from casadi_rmpc.sets import grid_roa
from casadi_rmpc.solvers import QPSolver
from casadi_rmpc.solvers.roa import certified_roa
from casadi_rmpc.timing import time_calls

LABELS = {"shrinking_tube": "Shrinking tube (2.20)", "rigid_tube": "Rigid tube (2.24)",
          "disturbance_feedback": "Disturbance feedback (2.29)"}
BUILDERS = {
    "shrinking_tube": lambda p, K, N: shrinking_tube_mpc(p.system, K, p.W, p.X, p.U, N=N, Q=p.Q, R=p.R),
    "rigid_tube": lambda p, K, N: rigid_tube_mpc(p.system, K, p.W, p.X, p.U, N=N, Q=p.Q, R=p.R),
    "disturbance_feedback": lambda p, K, N: disturbance_feedback_mpc(p.system, K, p.W, p.X, p.U, N=N, Q=p.Q, R=p.R),
}


def stage(scenario: str, k: int, n: int, what: str) -> None:
    """One line on stderr per stage of a long scenario (so a long run is never silent)."""
    import sys

    print(f"[{scenario} {k}/{n}] {what}", file=sys.stderr, flush=True)


def progress_bar(desc: str):
    try:
        from tqdm import tqdm
    except ImportError:  # pragma: no cover
        return None
    return lambda it: tqdm(it, desc=desc, leave=False, mininterval=1.0)


def build(methods, N: int = 5):
    """Declare and build each method's solver once; return (problem, K, {name: solver}, build times)."""
    prob = p2_25()
    K, _ = prob.system.lqr(prob.Q, prob.R)
    solvers, build_s = {}, {}
    for m in methods:
        t = time.perf_counter()
        solvers[m] = QPSolver(BUILDERS[m](prob, K, N))
        build_s[m] = time.perf_counter() - t
    return prob, K, solvers, build_s


def codegen_declarations(methods) -> dict:
    """The declarations `casadi-rmpc codegen` compiles for E01/E03 (P-2.25, N = 5)."""
    prob = p2_25()
    K, _ = prob.system.lqr(prob.Q, prob.R)
    return {m: BUILDERS[m](prob, K, 5) for m in methods}


def roas(prob, solvers, n: int):
    return {m: grid_roa(lambda x, s=s: s.solve(x).success, prob.X, n, progress_bar(f"ROA {m}"))
            for m, s in solvers.items()}


def start_states(hull, n_inside: int, rng) -> np.ndarray:
    """ROA hull vertices plus points sampled inside the hull (random convex combinations)."""
    V = hull.vertices
    inside = rng.dirichlet(np.ones(len(V)), size=n_inside) @ V
    return np.vstack([V, inside])


def monte_carlo(prob, solver, hull, n_inside: int, steps: int, seed: int) -> dict:
    """Closed loop from ROA vertices and interior points under the three disturbance samplers."""
    rng = stream(seed)
    starts = start_states(hull, n_inside, rng)
    tally = ClosedLoopTally()
    ctrl = MPCController(solver)
    for sampler in ("uniform", "vertex", "worst_case"):
        for i, x0 in enumerate(starts):
            plant = LinearPlant(prob.system, prob.W, sampler, seed=seed_sequence(seed, "start", i), X=prob.X)
            tally.add(simulate(ctrl, plant, x0, steps), prob.X, prob.U, steps)
    out = {k: v for k, v in tally.to_dict().items() if k != "backup_steps"}
    out.update({"samplers": ["uniform", "vertex", "worst_case"], "seed": seed, "starts": len(starts)})
    return out


def roa_figure(prob, results: dict, path, title: str):
    """The grid ROA hulls; series that coincide get distinct line styles and say so in the legend."""
    fig, ax = plotting.new_axes(title, xlabel="$x_1$", ylabel="$x_2$")
    prob.X.plot(ax, fill=False, color="grey", ls=":", label="X")
    drawn = []
    for i, (m, r) in enumerate(results.items()):
        if r.hull is None:
            continue
        same = [LABELS[o] for o, h in drawn if h.equals(r.hull, tol=1e-7)]
        label = LABELS[m] + (f" (coincides with {', '.join(same)})" if same else "")
        r.hull.plot(ax, alpha=0.2, label=label, ls=("-", "--", "-.")[i % 3], lw=1 + 1.2 * (len(results) - i))
        drawn.append((m, r.hull))
    ax.legend(fontsize=8, loc="upper right")
    return plotting.save(fig, path)


def certified(prob, solvers, grid: dict, n_dirs: int) -> dict:
    """Each method's ROA between the certified inner and outer polytopes of ``certified_roa``
    (Algorithm 2 by support functions), with its grid hull checked inside the outer one."""
    return {m: certified_roa(s.declaration, n_dirs, prob.X, grid_hull=grid[m].hull) for m, s in solvers.items()}


def certified_figure(prob, cert: dict, path, title: str):
    """The certified inner approximations (filled) and outer bounds (dashed) of each method."""
    fig, ax = plotting.new_axes(title, xlabel="$x_1$", ylabel="$x_2$")
    prob.X.plot(ax, fill=False, color="grey", ls=":", label="X")
    for i, (m, c) in enumerate(cert.items()):
        color = f"C{i}"
        if c["inner"] is not None:
            c["inner"].plot(ax, alpha=0.2, color=color, label=f"{LABELS[m]}: inner, area {c['record']['inner_area']:.1f}")
        if c["outer"] is not None:
            c["outer"].plot(ax, fill=False, color=color, ls="--",
                            label=f"{LABELS[m]}: outer, area {c['record']['outer_area']:.1f}")
    ax.legend(fontsize=7, loc="upper right")
    return plotting.save(fig, path)


def trajectory_figure(prob, solvers, x0, steps, seed, path):
    """Closed-loop states in the plane and the inputs over time, each with its constraint."""
    import matplotlib.pyplot as plt

    plotting.new_axes()  # selects the Agg backend
    fig, (ax, ax_u) = plt.subplots(1, 2, figsize=(11, 4.5))
    ax.set_title(f"Closed loop from x0 = {np.round(x0, 2).tolist()} (vertex disturbances)")
    prob.X.plot(ax, fill=False, color="grey", ls=":", label="X")
    u_max = float(np.max(np.abs(prob.U.vertices)))
    for i, (m, s) in enumerate(solvers.items()):
        traj = simulate(MPCController(s), LinearPlant(prob.system, prob.W, "vertex", seed=seed), x0, steps)
        line = ax.plot(traj.x[:, 0], traj.x[:, 1], marker=".", ms=3, ls=("-", "--", "-.")[i % 3], label=LABELS[m])[0]
        ax_u.step(np.arange(len(traj.u)), traj.u[:, 0], where="post", color=line.get_color(),
                  ls=("-", "--", "-.")[i % 3], label=LABELS[m])
    ax.set_xlabel("$x_1$")
    ax.set_ylabel("$x_2$")
    ax.legend(fontsize=8)
    for bound in (u_max, -u_max):
        ax_u.axhline(bound, color="r", ls=":")
    ax_u.set_xlabel("time step t")
    ax_u.set_ylabel(f"input u (constraint |u| <= {u_max:g}, dotted)")
    ax_u.legend(fontsize=8)
    return plotting.save(fig, path)


def timings(solvers, xs) -> dict:
    """Per-step latency in Python: the whole ``solve()`` call, and the QP call inside it."""
    out = {}
    for m, s in solvers.items():
        qp = []
        wall = time_calls(lambda x, s=s: qp.append(s.solve(x).solve_time_s), xs)
        out[m] = {"median_s": wall["median_s"], "p90_s": wall["p90_s"],
                  "qp_call_median_s": float(np.median(qp)), "samples": wall["samples"]}
    return out


def sizes(solvers) -> dict:
    return {m: s.declaration.size() for m, s in solvers.items()}


def compare(methods, fast: bool, seed: int, out, title: str, n_inside: int, steps: int) -> dict:
    """E01/E03: grid ROAs (50x50, 20x20 in fast mode), containment of the hulls, closed-loop
    Monte Carlo from ROA vertices and interior points under the three samplers, timings."""
    n = 20 if fast else 50
    prob, K, solvers, build_s = build(methods)
    r = roas(prob, solvers, n)
    mc = {m: monte_carlo(prob, solvers[m], r[m].hull, n_inside, steps, seed) for m in methods}
    inner = methods[-1]  # the most conservative method: its ROA vertices start the trajectory plot
    cert = certified(prob, solvers, r, 16 if fast else 64)
    figs = [roa_figure(prob, r, out / "roa.png", title),
            certified_figure(prob, cert, out / "roa_certified.png",
                             title.split(":")[0] + ": certified ROA (inner filled, outer dashed)"),
            trajectory_figure(prob, solvers, r[inner].hull.vertices[0], 40, seed, out / "trajectory.png")]
    total = {k: sum(mc[m][k] for m in methods)
             for k in ("runs", "steps", "state_violations", "input_violations", "infeasible_steps")}
    return {
        "grid": {"n": n, "extent": "state constraint box X", "fast_mode_note": "20x20 grid" if fast else None},
        "roa": r,
        "roa_area": {m: r[m].area() for m in methods},
        "roa_certified": {m: c["record"] for m, c in cert.items()},
        "grid_hulls_inside_certified_outer": all(c["record"].get("grid_hull_inside_outer") is True for c in cert.values()),
        "feasible_points": {m: r[m].n_feasible for m in methods},
        "mc": {**total, "per_method": mc, "seed": seed},
        "qp_size": sizes(solvers),
        "build_time_s": build_s,
        "online_time_s": timings(solvers, r[inner].points[r[inner].feasible][:200]),
        "choices": {m: solvers[m].declaration.info for m in methods},
        "figures": figs,
    }


def no_violations(mc: dict) -> bool:
    return mc["state_violations"] == 0 and mc["input_violations"] == 0 and mc["infeasible_steps"] == 0
