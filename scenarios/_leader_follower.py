"""Ch. 10's scenarios (E26, E27): Algorithm 7 and its two ablations on the text's model."""

from __future__ import annotations

import numpy as np

from casadi_rmpc import plotting
from casadi_rmpc.algorithms import leader_follower as lf
from casadi_rmpc.algorithms.leader_follower import LABELS

TEXT_TABLE_10_2 = {"no_learning": {"success": 0.00, "collision": 1.00, "timeout": 0.00, "avg_steps_cft": None},
                   "no_switching": {"success": 0.24, "collision": 0.56, "timeout": 0.20, "avg_steps_cft": 87},
                   "algorithm7": {"success": 0.86, "collision": 0.14, "timeout": 0.00, "avg_steps_cft": 49}}
def solve_ms_summary(trials) -> dict:
    """Median and p99 of the leader's per-step solve times (ms) over trials, and their count."""
    ts = np.concatenate([t["solve_ms"] for t in trials]) if trials else np.zeros(0)
    if len(ts) == 0:
        return {"median": None, "p99": None, "solves": 0}
    return {"median": float(np.median(ts)), "p99": float(np.percentile(ts, 99)), "solves": int(len(ts))}


def rates(trials: list, seed) -> dict:
    """Table 10.2's rows for one strategy, with Wilson intervals."""
    from casadi_rmpc.experiments.montecarlo import rate

    n = len(trials)
    out = {"trials": n}
    for key in ("success", "collision", "timeout"):
        r = rate(sum(t["outcome"] == key for t in trials), n, seed)
        out[key], out[f"{key}_ci95"] = r["value"], r["wilson95"]
    out["ci95"] = out["success_ci95"]
    cft = [t["steps"] for t in trials if t["outcome"] != "collision"]
    out["avg_steps_cft"] = float(np.mean(cft)) if cft else None
    out["other"] = sum(t["outcome"] not in ("success", "collision", "timeout") for t in trials)
    out["switches_per_trial"] = float(np.mean([len(t["switches"]) for t in trials])) if trials else None
    out["solver_failures"] = sum(t["solver_failures"] for t in trials)
    out["switch_mismatches"] = sum(t["switch_mismatches"] for t in trials)
    return out


def table_figure(table: dict, path, plant: str = "") -> str:
    fig, ax = plotting.new_axes(f"Table 10.2: outcomes per strategy, {plant} (measured vs text)", "",
                                "share of trials")
    xs = np.arange(3)
    for i, key in enumerate(("success", "collision", "timeout")):
        vals = [table[s][key] for s in lf.STRATEGIES]
        ci = np.array([table[s][f"{key}_ci95"] for s in lf.STRATEGIES]).T
        ax.bar(xs + (i - 1) * 0.27, vals, 0.25, yerr=np.abs(ci - vals), capsize=3, label=f"{key} (measured)")
        ax.plot(xs + (i - 1) * 0.27, [TEXT_TABLE_10_2[s][key] for s in lf.STRATEGIES], "k*", ms=9)
    ax.set_xticks(xs, [LABELS[s].split(": ")[1] for s in lf.STRATEGIES])
    ax.legend(fontsize=8, title="* = text")
    return plotting.save(fig, path)
