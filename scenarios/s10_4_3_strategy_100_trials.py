"""E27 — §10.4.3: 100 randomized layouts x the three strategies (Table 10.2, Fig. 10.6).

Each (layout, strategy, plant) triple is one ``run_campaign`` task (local processes, or Dask with
a scheduler); the layouts vary the left-most and the centre obstacle in the author's regions. Two
plants run the same controllers: the text's model (Euler, the reproduction plant) and MuJoCo
(``plants.MujocoRodPlant``: RK4 at 1 ms, lidar by ray casting, collisions from contacts), where
the robots' Euler-model inferences are no longer exact. The leader's NLP (10.19) is declared once
and, in full mode, compiled once (generated IPOPT with its structured Hessian, which takes the
interpreted solver's path: E26 checks it trial by trial) and loaded by every worker; fast mode
solves it interpreted. Table 10.2 with 95% Wilson intervals, per plant.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from casadi_rmpc.algorithms import leader_follower as lf
from casadi_rmpc.experiments.claims import Claim
from casadi_rmpc.experiments.montecarlo import run_campaign

from ._leader_follower import TEXT_TABLE_10_2, rates, solve_ms_summary, table_figure

USES_MUJOCO = True
SUMMARY = "§10.4.3: 100 layouts x 3 strategies (Table 10.2), leader-follower rod transport"
CLAIMS = (
    Claim("ordering_reproduced", "Table 10.2: success ordering no learning < no switching < Algorithm 7 (text's model)", "claims/ordering_reproduced"),
    Claim("algorithm7_rate_inside_interval", "Table 10.2: Algorithm 7's 86% success inside our 95% Wilson interval", "claims/algorithm7_rate_inside_interval"),
    Claim("algorithm7_fastest", "Table 10.2: Algorithm 7 needs the fewest steps per collision-free trial (49 vs 87)", "claims/algorithm7_fastest"),
    Claim("ordering_reproduced_mujoco", "the same ordering on the MuJoCo plant", "claims/ordering_reproduced_mujoco"),
    Claim("no_campaign_crash", "every trial of the campaign completes and is counted", "claims/no_campaign_crash", kind="guarantee"),
    Claim("sqp_algorithm7_inside_ipopt_interval", "the leader by the convexified SQP: Algorithm 7's success inside IPOPT's 95% Wilson interval", "claims/sqp_algorithm7_inside_ipopt_interval"),
    Claim("sqp_leader_within_2ms", "the leader by the convexified SQP: median solve <= 2 ms (compiled in full mode)", "leader_solve_ms/sqp/median", "at_most", 2.0),
)


def run(fast: bool, seed: int, out: Path, workers=None, scheduler=None) -> dict:
    layouts = 4 if fast else 100
    library = None
    sqp_library = None
    if not fast:
        from casadi_rmpc.codegen import compile_solver, compile_sqp
        from casadi_rmpc.trajopt.leader import leader_nmpc

        library = str(compile_solver(leader_nmpc(call_nodes=True), out / "codegen").library)
        sqp_library = str(compile_sqp(leader_nmpc(call_nodes=True), out / "codegen").library)
    task = lf.LeaderFollowerTrial(seed, library=library)
    runs = [(i, j, k) for i in range(layouts) for j in range(len(lf.STRATEGIES)) for k in range(len(task.PLANTS))]
    t0 = time.perf_counter()
    res = run_campaign(task, runs, workers=workers, scheduler=scheduler, desc="leader-follower trials")
    wall = time.perf_counter() - t0
    plants = {}
    for k, plant in enumerate(task.PLANTS):
        by = {s: [res.results[(i, j, k)] for i in range(layouts) if (i, j, k) in res.results]
              for j, s in enumerate(lf.STRATEGIES)}
        trials = [t for ts in by.values() for t in ts]
        f_err = [t["follower_inference_error"] for t in trials]
        plants[plant] = {"strategies": {s: rates(by[s], [seed, s, plant]) for s in lf.STRATEGIES},
                         "leader_solve_ms": {**solve_ms_summary(trials),
                                             "solver": sorted({f"IPOPT ({t['leader_solver']})" for t in trials})},
                         "follower_inference_error": {"max": max(f_err, default=None),
                                                      "median": float(np.median(f_err)) if f_err else None},
                         "switch_mismatches": sum(t["switch_mismatches"] for t in trials)}
    # the same layouts on the text's model with the leader solved by the few-iteration SQP with a
    # convexified Hessian (issue 41): an option reported beside IPOPT, which stays the reference
    sqp_task = lf.LeaderFollowerTrial(seed, library=sqp_library, solver="sqp")
    sqp_runs = [(i, j, 0) for i in range(layouts) for j in range(len(lf.STRATEGIES))]
    sqp = run_campaign(sqp_task, sqp_runs, workers=workers, scheduler=scheduler, desc="leader-follower trials (SQP)")
    sqp_by = {s: [sqp.results[(i, j, 0)] for i in range(layouts) if (i, j, 0) in sqp.results]
              for j, s in enumerate(lf.STRATEGIES)}
    sqp_trials = [t for ts in sqp_by.values() for t in ts]
    sqp_table = {s: rates(sqp_by[s], [seed, s, "model", "sqp"]) for s in lf.STRATEGIES}
    table = plants["model"]["strategies"]
    a7, s2, s1 = table["algorithm7"], table["no_switching"], table["no_learning"]
    mj = plants["mujoco"]["strategies"]
    claims = {
        "text": "success 0 / 24 / 86 %, collisions 100 / 56 / 14 %, time-outs 0 / 20 / 0 %, 87 and 49 steps per CFT",
        "ordering_reproduced": bool(s1["success"] <= s2["success"] <= a7["success"]),
        "algorithm7_rate_inside_interval": bool(a7["ci95"][0] <= TEXT_TABLE_10_2["algorithm7"]["success"] <= a7["ci95"][1]),
        "algorithm7_fastest": bool(a7["avg_steps_cft"] is not None and all(
            t["avg_steps_cft"] is None or a7["avg_steps_cft"] <= t["avg_steps_cft"] for t in (s1, s2))),
        "ordering_reproduced_mujoco": bool(mj["no_learning"]["success"] <= mj["no_switching"]["success"]
                                           <= mj["algorithm7"]["success"]),
        "no_campaign_crash": not res.failures and not sqp.failures,
    }
    a7_sqp = sqp_table["algorithm7"]
    claims["sqp_algorithm7_inside_ipopt_interval"] = bool(a7["ci95"][0] - 1e-9 <= a7_sqp["success"] <= a7["ci95"][1] + 1e-9)
    sqp_ms = {**solve_ms_summary(sqp_trials), "solver": sorted({t["leader_solver"] for t in sqp_trials})}
    return {"fast": fast, "layouts": layouts, "strategies": table, "text_table_10_2": TEXT_TABLE_10_2,
            "plant": "model: the text's model (10.3), Euler at δ and T_s - δ; mujoco: plants.MujocoRodPlant",
            "plants": plants, "leader_solve_ms": {"ipopt": plants["model"]["leader_solve_ms"], "sqp": sqp_ms},
            "table_10_2": {"ipopt": table, "sqp": sqp_table},
            "follower_inference_error": plants["model"]["follower_inference_error"]["max"],
            "campaign_time_s": wall, "backend": res.backend,
            "trial_errors": {str(s): tb.strip().splitlines()[-1] for s, tb in {**res.failures, **sqp.failures}.items()},
            "claims": claims, "choices": lf.CHOICES,
            "figures": [table_figure(table, out / "table10_2.png", "the text's model"),
                        table_figure(mj, out / "table10_2_mujoco.png", "MuJoCo")]}
