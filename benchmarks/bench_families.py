"""ampyc's method families side by side: time per control step of our safety filter, stochastic
MPC (indirect feedback and constraint tightening), SDP ellipsoidal tube MPC and nonlinear tube MPC
against ampyc's controllers on ampyc's own examples, each pair in this process (the scenarios'
comparisons, fast mode: medians and p99 of the per-step times and their ratio).
Goal (issue 29): >= 30x less time per step than ampyc for every family."""

from __future__ import annotations

import tempfile
from pathlib import Path


def _pick(r: dict, ours_path, amp_path) -> dict:
    def get(d, path):
        for k in path:
            d = d.get(k) if isinstance(d, dict) else None
        return d

    amp = get(r, amp_path)
    return {"ours_time_per_step_us": get(r, ours_path), "ampyc": amp}


def run(fast: bool = False) -> dict:
    from casadi_rmpc.scenarios import ellipsoidal_tube_sdp, nonlinear_tube_mpc, safety_filter, smpc_prs

    out = {}
    cases = (("safety_filter", safety_filter, ("time_per_step_us", "compiled"), ("ampyc",)),
             ("smpc_indirect_feedback", smpc_prs, ("ampyc", "ours_time_per_step_us"), ("ampyc",)),
             ("ellipsoidal_tube", ellipsoidal_tube_sdp, ("time_per_step_us", "compiled"), ("ampyc",)),
             ("nonlinear_tube", nonlinear_tube_mpc, ("time_per_step_us",), ("ampyc",)))
    results = {}
    for name, module, ours, amp in cases:
        with tempfile.TemporaryDirectory(prefix=f"bench_{name}_") as tmp:
            results[module.__name__] = results.get(module.__name__) or module.run(fast=True, seed=0, out=Path(tmp))
        r = results[module.__name__]
        out[name] = _pick(r, ours, amp)
    ct = results[smpc_prs.__name__]["constraint_tightening"]["ampyc"]
    out["smpc_constraint_tightening"] = {"ours_time_per_step_us": ct.get("ours_time_per_step_us"), "ampyc": ct}
    out["goal_ratio_vs_ampyc"] = 30.0
    return out
