"""E26 — §10.4.2: one obstacle layout, the three strategies of §10.4 (Figs. 10.3-10.5).

The leader's MPC (10.19) is declared once (``trajopt.leader``) and solved by IPOPT, warm
from the shifted previous solution; the layout is the author's, drawn with the seed; everything
the text leaves open is in ``casadi_rmpc.algorithms.leader_follower.CHOICES``. The same controllers run on
the text's model and on MuJoCo (``plants.MujocoRodPlant``). In full mode the leader's NLP is also
compiled (generated IPOPT with the structured Hessian, ``leader_nmpc(call_nodes=True)``) and the
three trials on the text's model run again with it: same outcomes, and both solvers' times.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from casadi_rmpc.algorithms import leader_follower as lf
from casadi_rmpc.experiments.claims import Claim
from casadi_rmpc.experiments.seeds import stream
from casadi_rmpc.solvers import NLPSolver
from casadi_rmpc.trajopt.leader import leader_nmpc

from ._leader_follower import solve_ms_summary

USES_MUJOCO = True
SUMMARY = "§10.4.2: leader-follower rod transport, three strategies on one layout (Figs. 10.3-10.5)"
CLAIMS = (
    Claim("outcomes_as_in_text", "Figs. 10.3-10.5: no learning collides, no switching collides, Algorithm 7 succeeds (text's model)", "claims/outcomes_as_in_text"),
    Claim("outcomes_as_in_text_mujoco", "the same outcomes on the MuJoCo plant", "claims/outcomes_as_in_text_mujoco"),
    Claim("compiled_same_trials", "the compiled leader NLP gives the interpreted trials (outcomes and steps; full mode)",
          "compiled/same_trials"),
)
TEXT = {"no_learning": "collision (the rod hits the left-most obstacle on the follower's side)",
        "no_switching": "collision (the follower still hits the left-most obstacle)",
        "algorithm7": "success: the initial leader reaches S_tar by T = 2.7 s"}


def run(fast: bool, seed: int, out: Path) -> dict:
    from casadi_rmpc.plants.rod_mujoco import MujocoRodPlant

    layout = lf.random_layout(stream(seed, 0))  # layout 0 of the 100-trial campaign
    solver = NLPSolver(leader_nmpc())
    runs = {plant: {s: lf.run_trial(s, layout, solver, record=True,
                                    plant=MujocoRodPlant(layout.boxes) if plant == "mujoco" else None).to_dict()
                    for s in lf.STRATEGIES} for plant in ("model", "mujoco")}
    import matplotlib.pyplot as plt

    from casadi_rmpc import plotting

    plotting.new_axes()
    fig, axes = plt.subplots(2, 3, figsize=(15, 10))
    for row, plant in zip(axes, runs):
        for ax, s in zip(row, lf.STRATEGIES):
            lf.draw_trial(ax, runs[plant][s], layout, f"{lf.LABELS[s]} ({plant})")
    figs = [plotting.save(fig, out / "fig10_3_to_10_5_strategies.png")]
    keys = ("outcome", "steps", "switches", "solver_failures", "switch_mismatches", "follower_inference_error",
            "leader_inference_error", "buffer_overflow")
    summary = {plant: {s: {k: t[k] for k in keys} | {"inferred_points": len(t["inferred_points"]),
                                                      "leader_solve_ms_median": float(np.median(t["solve_ms"]))}
                       for s, t in trials.items()} for plant, trials in runs.items()}
    expected = {"no_learning": "collision", "no_switching": "collision", "algorithm7": "success"}
    compiled = {"same_trials": None, "reason": "skipped in fast mode (the generated C takes about a minute to build)"}
    if not fast:
        compiled = _compiled_trials(layout, runs["model"], out)
    return {"layout": [list(b) for b in layout.boxes], "strategies": summary["model"], "plants": summary,
            "text": TEXT,
            "claims": {"outcomes_as_in_text": all(runs["model"][s]["outcome"] == expected[s] for s in lf.STRATEGIES),
                       "outcomes_as_in_text_mujoco": all(runs["mujoco"][s]["outcome"] == expected[s]
                                                         for s in lf.STRATEGIES)},
            "compiled": compiled, "choices": lf.CHOICES, "figures": figs}


def _compiled_trials(layout, interpreted: dict, out: Path) -> dict:
    """The three trials on the text's model with the compiled leader NLP, against the interpreted."""
    import time

    from casadi_rmpc.codegen import compile_solver

    t = time.perf_counter()
    solver = compile_solver(leader_nmpc(call_nodes=True), out / "codegen")
    build_s = time.perf_counter() - t
    trials = {s: lf.run_trial(s, layout, solver, record=True).to_dict() for s in lf.STRATEGIES}
    return {"build_s": build_s, "same_trials": all((trials[s]["outcome"], trials[s]["steps"]) ==
                                                   (interpreted[s]["outcome"], interpreted[s]["steps"]) for s in trials),
            "outcomes": {s: [trials[s]["outcome"], trials[s]["steps"]] for s in trials},
            "leader_solve_ms": {"compiled": solve_ms_summary(list(trials.values())),
                                "interpreted": solve_ms_summary(list(interpreted.values()))}}
