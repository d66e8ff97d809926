"""The LRBF campaign of §7.5 (P-7.5), shared by E18 and E19."""

from __future__ import annotations

import time

import numpy as np

from casadi_rmpc import plotting
from casadi_rmpc.algorithms.lrbf import LRBFJob, cached_solver
from casadi_rmpc.experiments.montecarlo import run_campaign

FAMILIES = ("uniform", "truncated_normal")
ALPHAS = (0.05, 0.70)


def campaign(fast: bool, seed: int, workers=None, scheduler=None) -> dict:
    J = 6 if fast else 30
    draws = 4 if fast else 100
    runs_m = list(range(draws))  # run m draws from the streams of (seed, m)
    solver = cached_solver()  # built once here too: its size and build count go into the results
    t0 = time.perf_counter()
    runs, failures = {}, {}
    jobs = [("true", fam, 0.05) for fam in FAMILIES] + \
           [(meth, fam, a) for fam in FAMILIES for a in ALPHAS for meth in ("lrbf", "hull")]
    for meth, fam, a in jobs:
        res = run_campaign(LRBFJob(meth, fam, a, J, seed), runs_m, workers=workers, scheduler=scheduler,
                           desc=f"{meth} {fam} α={a}")
        runs[(meth, fam, a)] = res.ok
        failures.update({f"{meth}/{fam}/{a}/{s}": tb.splitlines()[-1] for s, tb in res.failures.items()})
    cases = []
    for fam in FAMILIES:
        v_star = _per_iteration_cost(runs[("true", fam, 0.05)], J)
        for a in ALPHAS:
            lr, hu = runs[("lrbf", fam, a)], runs[("hull", fam, a)]
            cost_lr = _per_iteration_cost(lr, J)
            cases.append({
                "family": fam, "alpha": a, "draws": len(lr),
                "p_dsf_lrbf": _p_dsf(lr, J), "p_dsf_hull": _p_dsf(hu, J),
                "cost_ratio": [c / v if c is not None and v else None for c, v in zip(cost_lr, v_star)],
                "cost_ratio_hull": [c / v if c is not None and v else None
                                    for c, v in zip(_per_iteration_cost(hu, J), v_star)],
                "scf_events": [sum(r["iterations"][j]["scf"] for r in lr) for j in range(J)],
                "infeasible_events": [sum(r["iterations"][j]["infeasible"] for r in lr) for j in range(J)],
                "successful_runs": [sum(r["iterations"][j]["cost"] is not None for r in lr) for j in range(J)],
                "scf_events_hull": [sum(r["iterations"][j]["scf"] for r in hu) for j in range(J)],
                "builds_per_worker": max(r["builds"] for r in lr) if lr else None,
            })
    return {"J": J, "draws": draws, "seed": seed, "cases": cases, "failures": failures,
            "campaign_time_s": time.perf_counter() - t0, "qp_size": solver.declaration.size(),
            "terminal_template_rows": int(len(solver.rows)),
            "choices": {
                "W1": "{0}: the first iteration runs the nominal MPC (the text leaves W^1 open)",
                "terminal_cost": "(x - x_ref)' P (x - x_ref), P = LQR Riccati matrix of Q = 10 I, R = 2",
                "hull_controller": "bounding box of C_hull (box template); DSF counted on the hull itself",
                "failure": "an iteration stops at a State Constraint Failure or an infeasible QP (Remark 7.2)",
                "slack_formulation": "not used (7.26)",
                "p_dsf": "share of steps of iteration j with w_t not in W^j, over all draws",
                "truncated_normal_sigma": "sample std divided by the truncation factor 0.9866 (see learning)",
                "remark_7_6": "W^j shrunk by 0.8 about its center until t = 0 is feasible (counted)",
            }}


def _p_dsf(runs, J):
    out = []
    for j in range(J):
        steps = sum(r["iterations"][j]["steps"] for r in runs)
        out.append(sum(r["iterations"][j]["dsf"] for r in runs) / steps if steps else None)
    return out


def _per_iteration_cost(runs, J):
    out = []
    for j in range(J):
        c = [r["iterations"][j]["cost"] for r in runs if r["iterations"][j]["cost"] is not None]
        out.append(float(np.mean(c)) if c else None)
    return out


def mean_reduction(a, b):
    """1 - mean(a) / mean(b) over iterations j >= 2 (j = 1 uses the same W^1 for both)."""
    a, b = [x for x in a[1:] if x is not None], [x for x in b[1:] if x is not None]
    if not a or not b or np.mean(b) == 0:
        return None
    return float(1 - np.mean(a) / np.mean(b))


def figure(cases, key_a, key_b, ylabel, title, path, labels=("LRBF", "convex hull"), symlog=False):
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(10, 4), sharey=False)
    for ax, fam in zip(axes, FAMILIES):
        for k, c in enumerate(c for c in cases if c["family"] == fam):
            # one colour per α, shifted by a few hundredths of an iteration so that equal series (both at
            # 0, or the α-independent hull) stay visible side by side; LRBF drawn on top
            j = np.arange(1, len(c[key_a]) + 1) + 0.06 * (k - 0.5)
            color = f"C{k}"
            if key_b:
                ax.plot(j, [np.nan if v is None else v for v in c[key_b]], "s--", ms=4, color=color, alpha=0.6,
                        mfc="none", label=f"{labels[1]}, α={c['alpha']}")
            ax.plot(j, [np.nan if v is None else v for v in c[key_a]], "o-", ms=3, color=color, zorder=3,
                    label=f"{labels[0]}, α={c['alpha']}")
        ax.set_title(fam.replace("_", " "))
        if symlog:  # LRBF's failure rates are orders of magnitude below the hull's
            ax.set_yscale("symlog", linthresh=1e-3)
        ax.set_xlabel("iteration j")
        ax.set_ylabel(ylabel)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    fig.suptitle(title)
    return plotting.save(fig, path)


#: the codegen check's states: uniform in [-35, 35]^2, beyond X = [-30, 30]^2
CODEGEN_BOX = 35.0


def codegen_declarations() -> dict:
    """One declaration serves every iteration, method and draw of E18/E19."""
    return {"lrbf_mpc_7_4": cached_solver().declaration}
