"""E27 — §10.4.3: 100 randomized layouts x the three strategies (Table 10.2, Fig. 10.6).

Each (layout, strategy) pair is one ``run_campaign`` task (local processes, or Dask with a
scheduler); the layouts vary the left-most and the centre obstacle in the author's regions. The
leader's NLP (10.19) is declared once per worker and solved by IPOPT (interpreted: faster than
its generated C here, see ``leader_solve_ms``). Table 10.2 with 95% Wilson intervals.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from casadi_rmpc import leader_follower as lf
from casadi_rmpc.montecarlo import run_campaign

from ._leader_follower import TEXT_TABLE_10_2, rates, table_figure

SUMMARY = "§10.4.3: 100 layouts x 3 strategies (Table 10.2), leader-follower rod transport"


def run(fast: bool, seed: int, out: Path, workers=None, scheduler=None) -> dict:
    layouts = 6 if fast else 100
    task = lf.LeaderFollowerTrial(seed)
    seeds = [i * 10 + j for i in range(layouts) for j in range(len(lf.STRATEGIES))]
    t0 = time.perf_counter()
    res = run_campaign(task, seeds, workers=workers, scheduler=scheduler, desc="leader-follower trials")
    wall = time.perf_counter() - t0
    by = {s: [res.results[i * 10 + j] for i in range(layouts) if i * 10 + j in res.results]
          for j, s in enumerate(lf.STRATEGIES)}
    table = {s: rates(by[s], [seed, s]) for s in lf.STRATEGIES}
    solve_ms = np.concatenate([t["solve_ms"] for ts in by.values() for t in ts]) if res.results else np.zeros(0)
    a7, s2, s1 = table["algorithm7"], table["no_switching"], table["no_learning"]
    claims = {
        "text": "success 0 / 24 / 86 %, collisions 100 / 56 / 14 %, time-outs 0 / 20 / 0 %, 87 and 49 steps per CFT",
        "ordering_reproduced": bool(s1["success"] <= s2["success"] <= a7["success"]),
        "algorithm7_rate_inside_interval": bool(a7["ci95"][0] <= TEXT_TABLE_10_2["algorithm7"]["success"] <= a7["ci95"][1]),
        "algorithm7_fastest": bool(a7["avg_steps_cft"] is not None and all(
            t["avg_steps_cft"] is None or a7["avg_steps_cft"] <= t["avg_steps_cft"] for t in (s1, s2))),
        "no_campaign_crash": not res.failures,
    }
    return {"fast": fast, "layouts": layouts, "strategies": table, "text_table_10_2": TEXT_TABLE_10_2,
            "plant": "the text's model (10.3), Euler at δ and T_s - δ (the reproduction plant)",
            "leader_solve_ms": {"interpreted_ipopt": {"median": float(np.median(solve_ms)) if len(solve_ms) else None,
                                                      "p99": float(np.percentile(solve_ms, 99)) if len(solve_ms) else None,
                                                      "solves": int(len(solve_ms))}},
            "follower_inference_error": max((t["follower_inference_error"] for ts in by.values() for t in ts), default=None),
            "leader_inference_error": max((t["leader_inference_error"] for ts in by.values() for t in ts), default=None),
            "campaign_time_s": wall, "backend": res.backend,
            "trial_errors": {str(s): tb.strip().splitlines()[-1] for s, tb in res.failures.items()},
            "claims": claims, "choices": lf.CHOICES, "figures": [table_figure(table, out / "table10_2.png")]}
