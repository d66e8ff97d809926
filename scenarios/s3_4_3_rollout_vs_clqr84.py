"""E08 — §3.4.3: the roll-out ("safe open-loop") policy (3.25) and its N̄_0-step sets (Fig. 3.3).

Measured: the approximate N̄_0-step robust controllable sets (Algorithm 2 on (3.8) with
N_t = N̄_0, N̄_0 = 1..5) and the roll-out policy in closed loop from their vertices (one solve at
t = 0, then u*_{t|0} on the measured w̃, then K x), with vertex-switching LPV realizations.
Compared with the constrained LQR of [84, §2.3] (``formulations.sls``: L = 15, τ = 0.99,
τ_∞ = 0.2) on the same 10 x 10 grid of X as E06: its approximate ROA is the hull of the grid
states where its program is feasible, and ``roa_ratio_vs_clqr84`` the area ratio per N̄_0.
ε_A, ε_B are not given: with P-2.54's bounds (0.1) the ℓ∞ small-gain margin alone needs
ε_A ||Φ_x||_L1 + ε_B ||Φ_u||_L1 >= 0.97 > τ_∞ for any FIR response (an LP, recorded), so the
program is infeasible at every state; we take the largest ε of a sweep for which it is feasible
somewhere, and report the sweep. Its controller is then run in closed loop from its feasible
states on models within that ε (its guarantee) and on P-2.54's own vertices (outside it).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from casadi_rmpc.experiments.claims import Claim
from casadi_rmpc.formulations.sls import small_gain_bound
from casadi_rmpc.plants import LinearPlant
from casadi_rmpc.runtime import RolloutController, SLSController, simulate
from casadi_rmpc.sets import convex_hull, grid_points
from casadi_rmpc.solvers.lmi import SLSConstrainedLQR

from . import _lpv

SUMMARY = "§3.4.3: roll-out policy (3.25) and its N̄_0-step sets on P-2.54 vs the constrained LQR of [84] (Fig. 3.3)"
EXTRAS = ("sdp",)  # checked before the run starts (casadi_rmpc._optional.check_extras)
CLAIMS = (
    Claim("rollout_safe", "(3.25): the roll-out policy from the N̄_0-step sets keeps every constraint and reaches X_N by N̄_0", "claims/rollout_safe", kind="guarantee"),
    Claim("larger_than_clqr84_every_N0", "Fig. 3.3: every N̄_0-step set (N̄_0 <= 5) is larger than the ROA of [84]", "claims/larger_than_clqr84_every_N0"),
    Claim("clqr84_safe_within_eps", "[84]'s controller keeps every constraint for models within its ε (small gain)",
          "clqr84/closed_loop/within_eps/violations", "equals", 0, kind="guarantee"),
    Claim("max_ratio_vs_clqr84", "Fig. 3.3: up to about 12x lower conservatism (largest ratio, within 25%)", "max_roa_ratio_vs_clqr84", "within", 12.0, tol=0.25),
)
N = 5
EPS_SWEEP = (0.1, 0.05, 0.02, 0.01)  # ε_A = ε_B; [84]'s values are not given
SLS = {"L": 15, "tau": 0.99, "tau_inf": 0.2}  # §3.4.3


def run(fast: bool, seed: int, out: Path) -> dict:
    prob, bank, solvers, _ = _lpv.ch3(N)
    polys = [_lpv.direction_hull(d, _lpv.n_directions(fast)) for d in bank.declarations]
    runs = viol = steps = not_in_terminal = 0
    for N0, (s, P) in enumerate(zip(solvers, polys), start=1):
        ctrl = RolloutController(s, prob.system.nominal, bank.K)
        for i, x0 in enumerate(_lpv.starts_from([P], 4 if fast else 16)):
            plant = LinearPlant(prob.system.nominal, prob.W, "vertex", seed=seed * 1009 + 31 * N0 + i,
                                models=prob.system.vertex_pairs, model_switching=True)
            tr = simulate(ctrl, plant, x0, N0 + (10 if fast else 30))
            v = tr.violations(prob.X, prob.U)
            runs, steps = runs + 1, steps + len(tr.status)
            viol += v["state"] + v["input"]
            not_in_terminal += int(np.sum(~bank.terminal_set.contains(tr.x[N0:], tol=1e-7)))
    clqr = _clqr84(prob, fast, seed)
    hull84 = clqr.pop("hull")
    ratios = [None if (P is None or hull84 is None) else P.volume() / hull84.volume() for P in polys]
    entries = [(f"Approx. {k}-step robust controllable set", [P]) for k, P in enumerate(polys, 1)]
    entries.append(("Approx. ROA of controller in [84]", [hull84] if hull84 is not None else []))
    figs = [_lpv.roa_figure(entries, out / "rollout_sets.png",
                            "Fig. 3.3 (§3.4.3): sets where a safe open-loop policy (3.25) exists")]
    return {
        "problem": prob.source, "N": N, "fast": fast,
        "roa_volume": {**{f"N0={k}": (0.0 if P is None else P.volume()) for k, P in enumerate(polys, 1)},
                       "clqr84": None if hull84 is None else hull84.volume()},
        "roa_ratio_vs_clqr84": ratios,
        "max_roa_ratio_vs_clqr84": max((r for r in ratios if r is not None), default=None),
        "clqr84": clqr,
        "rollout_closed_loop": {"runs": runs, "steps": steps, "violations": viol,
                                "states_outside_X_N_after_N0": not_in_terminal,
                                "model": "vertex switching every step, vertex disturbances"},
        "text": {"claim": "N̄_0-step sets larger than the ROA of [84] for all N̄_0 <= 5, up to ~12x"},
        "choices": {**_lpv.CHOICES, "fast_mode": "16 directions, 4 starts per set; [84] without its H∞ cost margin"
                    if fast else None, "clqr84": clqr["info"], "clqr84_eps": clqr["eps"],
                    "clqr84_grid": "10 x 10 grid of X (E06's), hull of the feasible states"},
        "claims": {"rollout_safe": viol == 0 and not_in_terminal == 0,
                   "larger_than_clqr84_every_N0": None if hull84 is None else all(r is not None and r > 1 for r in ratios)},
        "figures": figs,
    }


def _clqr84(prob, fast: bool, seed: int) -> dict:
    """[84]'s ROA on E06's grid for the largest feasible ε of EPS_SWEEP, and its controller in
    closed loop (see the module docstring)."""
    pts = grid_points(prob.X, 10)
    kw = dict(sigma_w=float(np.max(prob.W.b)), Q=prob.Q, R=prob.R, **SLS)
    sweep, chosen = {}, None
    for eps in EPS_SWEEP:  # without the H∞ margin: an LP per state (the margin is checked below)
        s = SLSConstrainedLQR(prob.system, prob.X, prob.U, eps_A=eps, eps_B=eps, hinf=False, **kw)
        feas = np.array([s.solve(x)[1] is not None for x in pts])
        sweep[str(eps)] = {"feasible_states": int(feas.sum()), "small_gain_lower_bound": small_gain_bound(prob.system, eps, eps, SLS["L"])}
        if chosen is None and feas.sum() > 2:
            chosen = eps
    if chosen is None:
        return {"hull": None, "eps": None, "eps_sweep": sweep, "info": SLS, "feasible_states": 0}
    s = SLSConstrainedLQR(prob.system, prob.X, prob.U, eps_A=chosen, eps_B=chosen, hinf=not fast, **kw)
    sols = [s.solve(x) for x in pts]
    feas = np.array([r[1] is not None for r in sols])
    hull = convex_hull(pts[feas])
    loops = {}
    for label, scale in (("within_eps", chosen / 0.1), ("p2_54_vertices", 1.0)):
        models = [(prob.system.nominal.A + scale * (A - prob.system.nominal.A),
                   prob.system.nominal.B + scale * (B - prob.system.nominal.B)) for A, B in prob.system.vertex_pairs]
        runs = viol = 0
        for i in np.flatnonzero(feas)[: 4 if fast else None]:
            plant = LinearPlant(prob.system.nominal, prob.W, "vertex", seed=seed * 1013 + int(i), models=models,
                                model_switching=True)
            tr = simulate(SLSController(sols[i][1]), plant, pts[i], 10 if fast else 30)
            v = tr.violations(prob.X, prob.U)
            runs, viol = runs + 1, viol + v["state"] + v["input"]
        loops[label] = {"runs": runs, "violations": viol, "uncertainty_scale_of_p2_54": scale}
    times = [r[2] for r in sols]
    return {"hull": hull, "eps": chosen, "eps_sweep": sweep, "info": s.info,
            "feasible_states": int(feas.sum()), "area": hull.volume(), "closed_loop": loops,
            "solve_time_s": _lpv.summary(times)}

