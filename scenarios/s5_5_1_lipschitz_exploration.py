"""E12 — §5.5.1: Algorithm 3's exploration: the S-procedure ellipses (5.10) at the query points
contain the true d(x) and shrink (Prop. 5.2, Fig. 5.1); the step at which the terminal set (5.13)
becomes non-empty (text: j_max = 30, Fig. 5.2)."""

from __future__ import annotations

from pathlib import Path

from casadi_rmpc.algorithms.lipschitz_ampc import CHOICES
from casadi_rmpc.experiments.claims import Claim

from . import _lipschitz

SUMMARY = "§5.5.1: Lipschitz learning by exploration: query-point ellipses, first non-empty terminal set (Figs. 5.1, 5.2)"
EXTRAS = ("sdp",)  # checked before the run starts (casadi_rmpc._optional.check_extras)
CLAIMS = (
    Claim("truth_inside_all", "Prop. 5.2: the true d(x) lies in every intersection at the query points", "claims/truth_inside_all", kind="guarantee"),
    Claim("intersections_shrink", "Prop. 5.2: the intersections shrink as data accrue", "claims/intersections_shrink", kind="guarantee"),
    Claim("terminal_set_by_j_max", "§5.5.1: X_N is non-empty by j_max = 30 exploration steps", "j_terminal_nonempty", "at_most", 30),
)


def run(fast: bool, seed: int, out: Path) -> dict:
    ctrl, log, js, q = _lipschitz.explore_with_queries(seed)
    figs = [_lipschitz.fig_queries(log, ctrl.problem.d, out / "query_points.png"),
            _lipschitz.fig_terminal([(f"first non-empty (j = {js['j_terminal_nonempty']})", ctrl.terminal)], ctrl.X,
                                    out / "terminal_set.png")]
    return {"problem": "§5.5.1, (5.17)", "fast": fast,
            "j_terminal_nonempty": js["j_terminal_nonempty"], "j_feasible_at_x_S": js["j_feasible_at_x_S"],
            "text_j_max": 30,
            "truth_inside_all": q["truth_inside_all"], "intersections_shrink": q["intersections_shrink"],
            "query_points": _lipschitz.QUERY_POINTS.tolist(), "ellipse_traces": q["traces"],
            "terminal_set_area": [h["area"] for h in ctrl.terminal_history],
            "P_d_X_box": ctrl._Pd_bounds[0].tolist() + ctrl._Pd_bounds[1].tolist(),
            "choices": {**CHOICES, "sdp_data": "all samples (no budget) during exploration",
                        "shrink_tolerance": f"traces non-increasing up to {_lipschitz.SHRINK_TOL} (the SDP accuracy)"},
            "claims": {"truth_inside_all": q["truth_inside_all"], "intersections_shrink": q["intersections_shrink"]},
            "figures": figs}
