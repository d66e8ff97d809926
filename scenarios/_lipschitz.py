"""Shared machinery of E12-E13 (Chapter 5, (5.17)): exploration with the query points of Fig. 5.1,
the closed loop of Fig. 5.3, their Monte Carlo over exploration seeds, figures."""

from __future__ import annotations

import numpy as np

from casadi_rmpc import plotting
from casadi_rmpc.algorithms.lipschitz_ampc import CHOICES, LipschitzAMPC
from casadi_rmpc.experiments.seeds import stream

from ._lti import progress_bar

QUERY_POINTS = np.array([[-1.0, 2.0], [1.0, 1.0], [-1.0, 1.0], [-2.0, -1.0]])  # Fig. 5.1 ([-2, -1] ∉ X, AS PRINTED)
REFRESH = 5  # steps between terminal-set recomputations (the author's code)
SHRINK_TOL = 2e-5  # "non-increasing" up to the SDP's accuracy (traces at a data point jitter by ~1.5e-5)


class QueryLog:
    """Exploration callback: the SDP ellipse E^d(x_q) at each query point after every sample."""

    def __init__(self):
        self.ellipses: list[list] = []  # per j: one EllipseBound (or None) per query point

    def __call__(self, j, ctrl) -> None:
        self.ellipses.append([ctrl.point_bound(x) for x in QUERY_POINTS])


def explore_with_queries(seed: int, budget=None):
    ctrl = LipschitzAMPC(budget=budget)
    log = QueryLog()
    js = ctrl.explore(stream(seed), callback=log)
    d = ctrl.problem.d
    inside = all(E is None or E.contains(d(x)) for row in log.ellipses for E, x in zip(row, QUERY_POINTS))
    traces = [[None if E is None else E.trace for E in row] for row in log.ellipses]
    shrink = True
    for q in range(len(QUERY_POINTS)):
        seq = [t[q] for t in traces if t[q] is not None]
        shrink &= all(b <= a * (1 + 1e-4) + SHRINK_TOL for a, b in zip(seq, seq[1:]))
    exact = all(ctrl.data.range_contains(x, d(x)) for x in QUERY_POINTS)
    return ctrl, log, js, {"truth_inside_all": bool(inside and exact), "intersections_shrink": bool(shrink),
                           "traces": traces}


def closed_loop(ctrl, T: int):
    recs = ctrl.run(T, refresh=REFRESH)
    X = np.array([r.x for r in recs] + [ctrl.final_state.tolist()])
    U = np.array([r.u for r in recs])
    ok = np.all(np.isfinite(U))
    state_v = int(np.sum(~ctrl.X.contains(X, tol=1e-9)))
    input_v = int(np.sum(~ctrl.U.contains(U, tol=1e-9))) if ok else 0
    return recs, X, {"steps": len(recs), "state_violations": state_v, "input_violations": input_v,
                     "infeasible_steps": sum(r.status != "optimal" for r in recs),
                     "truth_inside_first_box": all(r.truth_in_first_box for r in recs)}


def monte_carlo(runs: int, T: int, seed: int, budget=10) -> dict:
    bar = progress_bar("E13 Monte Carlo")
    seeds = [(seed, "run", i) for i in range(runs)]
    tot = {"runs": runs, "steps": 0, "state_violations": 0, "input_violations": 0, "infeasible_steps": 0}
    sdp, qp, js, truth = [], [], [], True
    for sd in (bar(seeds) if bar else seeds):
        ctrl = LipschitzAMPC(budget=budget)
        js.append(ctrl.explore(stream(sd))["j_feasible_at_x_S"])
        recs, _, m = closed_loop(ctrl, T)
        for k in ("steps", "state_violations", "input_violations", "infeasible_steps"):
            tot[k] += m[k]
        truth &= m["truth_inside_first_box"]
        sdp.extend(r.sdp_s for r in recs)
        qp.extend(r.qp_s for r in recs)
    return {"mc": tot, "truth_inside_first_box": bool(truth), "j_feasible": js,
            "per_step_ms": {"sdps_median": 1e3 * float(np.median(sdp)), "sdps_p90": 1e3 * float(np.percentile(sdp, 90)),
                            "qp_median": 1e3 * float(np.median(qp)), "qp_p90": 1e3 * float(np.percentile(qp, 90))}}


def fig_queries(log: QueryLog, d, path) -> str:
    """Fig. 5.1: E^d at each query point for a few j, the true d(x) as a star."""
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(QUERY_POINTS), figsize=(4 * len(QUERY_POINTS), 4))
    J = len(log.ellipses)
    picks = sorted({max(0, J // 4 - 1), J // 2, J - 1})
    t = np.linspace(0, 2 * np.pi, 100)
    for q, ax in enumerate(axes):
        for j in picks:
            E = log.ellipses[j][q]
            if E is None:
                continue
            Lc = np.linalg.cholesky(E.shape + 1e-14 * np.eye(2))
            pts = E.center[:, None] + Lc @ np.vstack([np.cos(t), np.sin(t)])
            ax.plot(pts[0], pts[1], label=f"j = {j + 1}")
        ax.plot(*d(QUERY_POINTS[q]), "k*", ms=12, label="true d(x)")
        ax.set_title(f"x = {QUERY_POINTS[q].tolist()}")
        ax.set_xlabel("$d_1$")
        ax.set_ylabel("$d_2$")
        ax.grid(alpha=0.3)
        ax.locator_params(nbins=4)  # fewer, non-overlapping ticks on the narrow panels
        ax.tick_params(labelsize=7)
        ax.legend(fontsize=7, loc="best", framealpha=0.6)
    fig.suptitle("Fig. 5.1 (§5.5.1): uncertainty bounds at the query points")
    fig.tight_layout()
    return plotting.save(fig, path)


def fig_terminal(sets, X, path) -> str:
    """Fig. 5.2: the terminal set when first non-empty and after refinement."""
    fig, ax = plotting.new_axes("Fig. 5.2 (§5.5): terminal set (5.13) as data accrue")
    plotting.plot_polytope(X, ax, fill=False, color="k", label="X")
    for label, S in sets:
        plotting.plot_polytope(S, ax, alpha=0.25, label=label)
    ax.legend()
    return plotting.save(fig, path)


def fig_trajectory(X_traj, X, XN, path) -> str:
    """Fig. 5.3: the closed-loop state trajectory inside X."""
    fig, ax = plotting.new_axes("Fig. 5.3 (§5.5.2): closed loop with robust constraint satisfaction")
    plotting.plot_polytope(X, ax, fill=False, color="k", label="X")
    plotting.plot_polytope(XN, ax, alpha=0.2, label="terminal set (final)")
    ax.plot(X_traj[:, 0], X_traj[:, 1], "o-", ms=3, label="closed loop")
    ax.legend()
    return plotting.save(fig, path)


__all__ = ["QUERY_POINTS", "CHOICES", "explore_with_queries", "closed_loop", "monte_carlo"]
