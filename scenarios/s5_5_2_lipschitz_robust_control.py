"""E13 — §5.5.2: Algorithm 3's control phase: (5.14) from x_S with the true d(x), the terminal set
recomputed as data accrue (Fig. 5.2), robust constraint satisfaction (Theorem 5.1, Fig. 5.3), and a
Monte Carlo over exploration seeds with zero violations (F1)."""

from __future__ import annotations

from pathlib import Path

from casadi_rmpc.algorithms.lipschitz_ampc import CHOICES, LipschitzAMPC
from casadi_rmpc.experiments.claims import Claim
from casadi_rmpc.experiments.seeds import stream

from . import _lipschitz

SUMMARY = "§5.5.2: Lipschitz robust adaptive MPC in closed loop, terminal set enlarged, MC over seeds (Figs. 5.2, 5.3)"
EXTRAS = ("sdp",)  # checked before the run starts (casadi_rmpc._optional.check_extras)
CLAIMS = (
    Claim("no_violations", "Theorem 5.1: robust constraint satisfaction from x_S", "claims/no_violations", kind="guarantee"),
    Claim("recursively_feasible", "Theorem 5.1: recursive feasibility", "claims/recursively_feasible", kind="guarantee"),
    Claim("truth_inside", "the true d(x_t) inside the learned set at every step", "claims/truth_inside", kind="guarantee"),
    Claim("terminal_set_grows", "Fig. 5.3: the terminal set grows as data accrue", "terminal_set_grows"),
)
T = 20
BUDGET = 10


def run(fast: bool, seed: int, out: Path) -> dict:
    ctrl = LipschitzAMPC(budget=BUDGET)
    js = ctrl.explore(stream(seed))
    first = ctrl.terminal
    recs, X, m = _lipschitz.closed_loop(ctrl, T)
    mc = _lipschitz.monte_carlo(2 if fast else 20, 10 if fast else T, seed, BUDGET)
    figs = [_lipschitz.fig_terminal([("at t = 0", first), (f"after {ctrl.rebuilds - 1} recomputation(s)", ctrl.terminal)],
                                    ctrl.X, out / "terminal_set.png"),
            _lipschitz.fig_trajectory(X, ctrl.X, ctrl.terminal, out / "trajectory.png")]
    total = {k: mc["mc"][k] + m.get(k, 0) for k in ("steps", "state_violations", "input_violations", "infeasible_steps")}
    return {"problem": "§5.5.2, (5.17)", "fast": fast, "T": T, "j_terminal_nonempty": js["j_terminal_nonempty"],
            "j_feasible_at_x_S": js["j_feasible_at_x_S"],
            "closed_loop": {**m, "x": X.tolist()},
            "terminal_set_area": [h["area"] for h in ctrl.terminal_history],
            "terminal_set_grows": all(b["area"] >= a["area"] - 1e-9 for a, b in zip(ctrl.terminal_history, ctrl.terminal_history[1:])),
            "mc": {**mc["mc"], "runs": mc["mc"]["runs"] + 1, "steps": total["steps"],
                   "state_violations": total["state_violations"], "input_violations": total["input_violations"],
                   "infeasible_steps": total["infeasible_steps"]},
            "mc_j_feasible": mc["j_feasible"],
            "per_step_ms": mc["per_step_ms"], "rebuilds": ctrl.rebuilds,
            "choices": {**CHOICES, "data_budget": f"{BUDGET} nearest samples per SDP", "T": f"{T} steps",
                        "refresh": f"terminal set every {_lipschitz.REFRESH} steps (the author's code)"},
            "claims": {"no_violations": total["state_violations"] == 0 and total["input_violations"] == 0,
                       "recursively_feasible": total["infeasible_steps"] == 0,
                       "truth_inside": m["truth_inside_first_box"] and mc["truth_inside_first_box"]},
            "figures": figs}
