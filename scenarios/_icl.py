"""Shared machinery of E20-E21 (Chapter 8, P-8.16): Algorithm 6 for ε = 0, 0.3, 0.5, the offline
validation of each final set (ε̂, average cost) and V* with the true constraints.

Choices the text leaves open (recorded in every results.json through ``CHOICES``):
* β = 1e-7 (the author's code), so N_it = 46 (ε = 0.3) and 24 (ε = 0.5);
* w uniform on W; iteration j of case c draws from ``stream([seed, c], j)``; the 100
  validation sequences are the same for every set (``stream([seed, 999], m)``);
* the SVM: scikit-learn's SVC with the RBF kernel and its defaults (C = 1, gamma = 'scale'),
  feasible = 1; 1000 test points uniform in the known box before each update;
* the warm start: 40 states uniform in the known box plus x_S and x_ref (the author's code); the
  text's "two trajectories of random inputs" leave the known box within a few steps;
* the ε̂ of the text is written with the estimated set but called the actual failure probability:
  it is measured against the true constraints;
* V̂ = Σ_t 10 ||x_t - x_ref||² + 2 ||u_t||² over the T = 10 applied steps; terminal cost the LQR
  Riccati matrix; Remark 8.1's scaling ×(1 + 0.5 k) about the origin.
The text's own footnote 3: j̄ and the sets depend on the disturbance sequence, so the run is
repeated over seeds and the spread reported beside the main seed's numbers.
"""

from __future__ import annotations

import numpy as np

from casadi_rmpc import plotting
from casadi_rmpc.algorithms.icl import BETA, ICLMPC, run_algorithm6, validate
from casadi_rmpc.experiments.montecarlo import rate
from casadi_rmpc.learning.constraints import iterations_required

from ._lti import progress_bar

EPSILONS = (0.0, 0.3, 0.5)
TEXT = {0.0: {"j_bar": 4, "eps_hat": 0.0, "cost_ratio": 1.04},
        0.3: {"j_bar": 5, "eps_hat": 0.01, "cost_ratio": 0.97},
        0.5: {"j_bar": 3, "eps_hat": 0.04, "cost_ratio": 0.93}}
CHOICES = {
    "beta": f"{BETA} (author's code); N_it = {iterations_required(0.3, BETA)} (ε = 0.3), {iterations_required(0.5, BETA)} (ε = 0.5)",
    "disturbance": "w uniform on W",
    "svm": "sklearn SVC, RBF kernel, defaults (C = 1, gamma = 'scale'); 1000 test points uniform in the known box",
    "warm_start": "40 states uniform in the known box + x_S + x_ref (author's code)",
    "eps_hat": "fraction of validation iterations whose states leave the TRUE constraint set",
    "cost": "Σ_t 10||x_t - x_ref||² + 2||u_t||² over the T applied steps; V* with the true constraints",
    "scaling": "Remark 8.1: (1 + 0.5k) X̂ ∩ known, k = 1, 2, ...",
    "declaration": "(8.2) declared per estimate (its facets are QP rows); reused while the estimate is unchanged",
}


def campaign(fast: bool, seed: int, out) -> dict:
    """Algorithm 6 per ε on the main seed (validated), plus repetitions over further seeds. Each
    estimate's QP is compiled (real-time backend) into ``out/codegen``."""
    from casadi_rmpc.codegen import compile_solver

    ctrl = ICLMPC(solver_factory=lambda d: compile_solver(d, out / "codegen"))
    trials = 20 if fast else 100
    repeats = 1 if fast else 10
    max_it = 60 if fast else 200
    beta = 1e-2 if fast else BETA
    v_star = validate(ctrl, ctrl.true, trials, seed)
    cases, finals = [], {}
    bar = progress_bar("ICL cases")
    jobs = [(c, eps, r) for r in range(repeats) for c, eps in enumerate(EPSILONS)]
    spread = {eps: [] for eps in EPSILONS}
    for c, eps, r in (bar(jobs) if bar else jobs):
        run = run_algorithm6(ctrl, eps, seed=[seed, c, r], beta=beta, max_iterations=max_it)
        val = validate(ctrl, run.final_set, trials, seed)
        row = {"j_bar": run.j_bar, "iterations": len(run.iterations), "eps_hat": val["eps_hat"],
               "cost_ratio": val["mean_cost"] / v_star["mean_cost"], "area": run.final_set.volume(),
               "inside_true": bool(run.final_set.issubset(ctrl.true, tol=1e-7)), "rebuilds": run.rebuilds,
               "terminated_by": run.terminated_by}
        spread[eps].append(row)
        if r == 0:
            finals[eps] = run.final_set
            cases.append({"epsilon": eps, "j_bar": run.j_bar, "iterations_run": len(run.iterations),
                          "terminated_by": run.terminated_by,
                          "eps_hat": val["eps_hat"],
                          "eps_hat_ci95": rate(val["violations"], trials, [seed, 999], TEXT[eps]["eps_hat"])["wilson95"],
                          "cost_ratio": row["cost_ratio"], "mean_cost": val["mean_cost"],
                          "set_area": row["area"], "set_inside_true_constraints": row["inside_true"],
                          "certificate": run.certificate, "rebuilds": run.rebuilds,
                          "violating_iterations": [it["j"] for it in run.iterations if it["violated"]],
                          "scaled_iterations": sum(bool(it["scaled"]) for it in run.iterations),
                          "validation": val, "text": TEXT[eps]})
    summary = {str(eps): {"repeats": len(rows),
                          "j_bar": [r["j_bar"] for r in rows],
                          "eps_hat": [r["eps_hat"] for r in rows],
                          "cost_ratio_median": float(np.median([r["cost_ratio"] for r in rows])),
                          "cost_ratio_range": [float(min(r["cost_ratio"] for r in rows)), float(max(r["cost_ratio"] for r in rows))],
                          "certified": sum("Prop." in r["terminated_by"] for r in rows)}
               for eps, rows in spread.items()}
    return {"cases": cases, "repeats": summary, "v_star": v_star, "finals": finals, "true_set": ctrl.true,
            "known_set": ctrl.known, "rebuilds": ctrl.rebuilds, "trials": trials,
            "choices": {**CHOICES, "fast_mode": f"{trials} validation trials, 1 repeat, <= {max_it} iterations, β = {beta}"
                        if fast else None}}


def fig_sets(r: dict, path) -> str:
    """Fig. 8.1: the final estimated sets for every ε, the true constraints outlined."""
    fig, ax = plotting.new_axes("Fig. 8.1 (§8.5.1): estimated state constraint sets")
    plotting.plot_polytope(r["known_set"], ax, fill=False, color="0.6", label="known constraints")
    for eps, color in zip(EPSILONS, ("C2", "C0", "C1")):
        label = "convex hull (ε = 0)" if eps == 0 else f"SVM, ε = {eps}"
        plotting.plot_polytope(r["finals"][eps], ax, alpha=0.2, color=color, label=label)
    plotting.plot_polytope(r["true_set"], ax, fill=False, color="k", lw=2, label="true constraints")
    ax.plot(-15, 15, "ks")
    ax.plot(5, 0, "k*", ms=10)
    ax.legend(fontsize=8)
    return plotting.save(fig, path)


def fig_costs(r: dict, path) -> str:
    """Table 8.1's last column as bars: measured (main seed and spread) against the text."""
    fig, ax = plotting.new_axes("Table 8.1 (§8.5.2): E[V̂^j̄] / V*", "ε", "cost ratio")
    xs = np.arange(len(EPSILONS))
    meas = [c["cost_ratio"] for c in r["cases"]]
    ax.bar(xs - 0.2, meas, 0.4, label="measured (main seed)")
    ax.bar(xs + 0.2, [TEXT[e]["cost_ratio"] for e in EPSILONS], 0.4, label="text")
    for i, eps in enumerate(EPSILONS):
        lo, hi = r["repeats"][str(eps)]["cost_ratio_range"]
        ax.plot([i - 0.2, i - 0.2], [lo, hi], "k-", lw=2)
    ax.set_xticks(xs, [str(e) for e in EPSILONS])
    ax.axhline(1.0, color="k", lw=0.8)
    ax.set_ylim(0.8, 1.2)
    ax.legend()
    return plotting.save(fig, path)


def public(r: dict) -> dict:
    """The JSON-able part of a campaign."""
    return {k: v for k, v in r.items() if k not in ("finals", "true_set", "known_set")} | {
        "final_sets": {str(e): P.to_dict() for e, P in r["finals"].items()}}
