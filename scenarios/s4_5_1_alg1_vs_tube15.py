"""E09 — §4.5.1: Algorithm 1 (N = 3) with Algorithm 2 vs the tube MPC of [15, §5] (horizon 5).

Fig. 4.1 (ROA overlay), Table 4.1 (online times per N_t, offline times of the bounds).
Text: Algorithm 1's ROA ≈ 1.04x the tube MPC's; 3x-20x faster online.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from casadi_rmpc.experiments.claims import Claim
from casadi_rmpc.experiments.seeds import stream

from . import _lpv

SUMMARY = "§4.5.1: Algorithm 1 vs the polytopic tube MPC of [15] on P-2.54 (Fig. 4.1, Table 4.1)"
CLAIMS = (
    Claim("tube15_grid_hull_inside_certified_outer", "the tube MPC's grid-hull ROA lies inside its certified outer bound",
          "tube15_certified/grid_hull_inside_outer", kind="guarantee"),
    Claim("roa_ratio_vs_tube15", "Fig. 4.1: Algorithm 1's ROA is about 1.04x the tube MPC's at horizon 5 (within 10%)", "roa_ratio_vs_tube15", "within", 1.04, tol=0.1),
    Claim("speedup_at_least_3x", "Table 4.1: Algorithm 1 is 3x-20x faster online than the tube MPC (at least 3x at N_t = 3)", "speedup_tube15_over_alg1/N_t=3", "at_least", 3.0),
    Claim("mc_no_violations_time_invariant", "closed loop, time-invariant uncertainty: no violation, never infeasible", "claims/mc_no_violations_time_invariant", kind="guarantee"),
    Claim("mc_no_violations_time_varying", "closed loop, vertex switching (the switching-robust bounds): no violation", "claims/mc_no_violations_time_varying", kind="guarantee"),
)
N = 3
TUBE_N = 5
TEXT_TABLE_4_1 = {"alg1_online": [0.0019, 0.0058, 0.0111], "alg1_offline": [0.0, 0.0279, 0.0687],
                  "tube15_online": [0.0054, 0.1042, 0.2057]}


def run(fast: bool, seed: int, out: Path) -> dict:
    prob, alg, solvers, off_alg = _lpv.alg1(N)
    n_dirs = _lpv.n_directions(fast)
    hull = _lpv.direction_hull(alg.declarations[-1], n_dirs)  # Algorithm 2 (4.22) with N_0 = N
    # the switching-robust variant (the bounds (4.12) and Remark 4.1 stage by stage), for reference
    _, alg_tv, solvers_tv, _ = _lpv.alg1(N, "time_varying", terminal_set=alg.terminal_set)
    hull_tv = _lpv.direction_hull(alg_tv.declarations[-1], n_dirs)

    Z, z_info = _lpv.lpv_z(_lpv.KZ_E09)
    tube_N = 3 if fast else TUBE_N  # the text's horizon
    grid_n = 6 if fast else 10
    horizons = [1, tube_N] if fast else list(range(1, TUBE_N + 1))
    tubes = _lpv.tube15_roa(Z, alg.terminal_set, alg.P, horizons, grid_n)
    tube = tubes[tube_N]
    best_N = max(tubes, key=lambda h: tubes[h]["area"])
    ours, theirs, best = hull.volume(), tube["area"], tubes[best_N]["area"]
    cert = _lpv.tube15_certified(tube, _lpv.n_directions(fast))  # the text's horizon, certified both ways

    rng = stream(seed)
    xs = np.vstack([hull.vertices * 0.98, rng.uniform(-1, 1, (10, 2))])
    if not fast:
        xs = np.vstack([xs, rng.dirichlet(np.ones(len(hull.vertices)), 150) @ hull.vertices])
    ours_t = _lpv.online_times(solvers, xs)
    ours_warm = _lpv.warm_online_times(alg.declarations, xs, out)
    tube_t = _lpv.summary(tube["times"] if len(tube["times"]) else tube["times_all"])  # feasible states if any
    speedup = {k: tube_t["median_s"] / v["median_s"] for k, v in ours_t.items()}

    starts = _lpv.starts_from([hull], 6 if fast else 40)
    steps = 10 if fast else 30
    mc = {"time_invariant_bounds": _lpv.monte_carlo(_lpv.alg1_controller(solvers), starts, steps, seed, prob.X, prob.U),
          # from its own (smaller) ROA: the time-invariant hull's vertices lie outside it
          "time_varying_bounds": _lpv.monte_carlo(_lpv.alg1_controller(solvers_tv),
                                                  _lpv.starts_from([hull_tv], 6 if fast else 40), steps, seed,
                                                  prob.X, prob.U)}

    figs = [_lpv.roa_figure([("Algorithm 1, N = 3", [hull]), (f"Tube MPC [15], N = {best_N}", [tubes[best_N]["hull"]]),
                             (f"Tube MPC [15], N = {tube_N}", [tube["hull"]]),
                             (f"Tube MPC [15], N = {tube_N}: certified inner (support LPs)", [cert["inner"]])],
                            out / "roa.png", "Fig. 4.1 (§4.5.1): approximate ROAs"),
            _lpv.time_table_figure({"Algorithm 1": {h: ours_t[f"N_t={h}"]["median_s"] for h in range(1, N + 1)},
                                    f"tube [15] N={tube_N} (LP)": {1: tube_t["median_s"]},
                                    "text: Algorithm 1": dict(zip(range(1, 4), TEXT_TABLE_4_1["alg1_online"])),
                                    "text: tube [15]": dict(zip(range(1, 4), TEXT_TABLE_4_1["tube15_online"]))},
                                   out / "online_times.png", "Table 4.1 (§4.5.1): online times")]
    return {
        "problem": prob.source, "N": N, "K": _lpv.K_CH4.tolist(), "fast": fast,
        "roa_volume": {"alg1": ours, "alg1_time_varying_bounds": hull_tv.volume(), "tube15": theirs,
                       "tube15_per_N": {str(h): t["area"] for h, t in tubes.items()},
                       "terminal_set": alg.terminal_set.volume()},
        "roa_ratio_vs_tube15": ours / theirs if theirs else None,
        "tube15_certified": cert["record"],
        "roa_ratio_vs_tube15_certified": (ours / cert["record"]["inner_area"] if cert["record"]["inner_area"] else None,
                                          ours / cert["record"]["outer_area"] if cert["record"]["outer_area"] else None),
        "roa_ratio_vs_tube15_best_horizon": ours / best if best else None,
        "tube15_best_horizon": best_N,
        "roa_containment_vs_tube15": _lpv.share_inside([tubes[best_N]["hull"]], [hull], prob.X),
        "online_time_s": {"alg1": ours_t, "alg1_warm_daqp": ours_warm, "tube15": {f"N={h}": _lpv.summary(t["times"]) for h, t in tubes.items()},
                          "tube15_all_grid_states": {f"N={h}": _lpv.summary(t["times_all"]) for h, t in tubes.items()}},
        "speedup_tube15_over_alg1": speedup,  # tube at the text's horizon vs each N_t
        "offline_time_s": {**alg.offline_time_s, "declarations_total": off_alg, "tube15_Z": z_info["time_s"]},
        "bounds": {str(n): b.to_dict() for n, b in alg.bounds.items()},
        "tube15": {"Z": z_info, "grid": grid_n, "horizon": tube_N, "qp_size": tube["size"],
                   "feasible_points": {str(h): t["feasible_points"] for h, t in tubes.items()}},
        "qp_size": {f"N_t={i + 1}": d.size() for i, d in enumerate(alg.declarations)},
        "mc": mc,
        "text": {"roa_ratio_vs_tube15": 1.04, "speedup_range": [3, 20], "table_4_1_s": TEXT_TABLE_4_1,
                 "tube15_Z_offline_s": 49},
        "choices": {**_lpv.CHOICES, "directions_n": n_dirs, **alg.info,
                    "fast_mode": "16 directions, tube grid 6x6 with horizon 3" if fast else None},
        "claims": {"mc_no_violations_time_invariant": _lpv.no_violations(mc["time_invariant_bounds"]),
                   "mc_no_violations_time_varying": _lpv.no_violations(mc["time_varying_bounds"])},
        "figures": figs,
    }


def codegen_declarations() -> dict:
    _, alg, _, _ = _lpv.alg1(N)
    return {f"alg1_N{i + 1}": d for i, d in enumerate(alg.declarations)}


def export_controllers() -> dict:
    """`casadi-rmpc export`: Algorithm 1 whole, (4.8) and the backup (4.15) in C, its
    disturbances reconstructed by the least-norm QP (formulations.disturbance_reconstruction).
    The example replays ``export_episodes(100)``, in which the backup runs."""
    import tempfile

    from casadi_rmpc.codegen import compile_solver
    from casadi_rmpc.formulations import disturbance_reconstruction
    from casadi_rmpc.runtime import ShrinkingHorizonController

    prob, alg, _, _ = _lpv.alg1(N)
    build = tempfile.mkdtemp(prefix="alg1_solvers_")  # the controller's compiled solvers: the example's reference
    ctl = ShrinkingHorizonController([compile_solver(d, build, fallback=None) for d in alg.declarations], prob.system,
                                     prob.W, reconstruction=compile_solver(disturbance_reconstruction(prob.system, prob.W),
                                                                           build, fallback=None))
    return {"alg1_N3": {"what": ctl, "states": export_episodes(100)}}


def export_episodes(n: int, seed: int = 0) -> list:
    """n episodes of 6 measurements: a start in ±2, then states that follow a contraction or jump
    anywhere in ±9 (each with probability 1/2), so that some leave every horizon's feasible set."""
    rng = stream(seed, "export_episodes")
    episodes = []
    for _ in range(n):
        ep = [rng.uniform(-2, 2, 2)]
        for _ in range(5):
            ep.append(rng.uniform(-9, 9, 2) if rng.random() < 0.5 else 0.8 * ep[-1] + rng.normal(0, 0.3, 2))
        episodes.append(np.array(ep))
    return episodes
