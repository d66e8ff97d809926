"""Multi-stage robust NMPC, side by side with a peer (beyond the text): do-mpc's robust CSTR.

do-mpc (PyPI ``do-mpc``, an optional peer) is the reference for multi-stage NMPC: a scenario tree
over the realizations of uncertain parameters, branching over a robust horizon. Its robust
example is the CSTR of ``examples/CSTR`` (``trajopt.cstr_multistage``): α ∈ {1, 1.05, 0.95} ×
β ∈ {1, 1.1, 0.9}, robust horizon 1, N = 20 steps of 0.005 h, C_b to 0.6, T_R <= 140 °C soft.
Ours is ``trajopt.multistage_mpc`` of the same OCP, solved by IPOPT (interpreted; compiled in
full mode) in ``runtime.NMPCController`` with the applied input as ``u_prev``.

1. The trees: scenarios and variables (do-mpc's NLP also holds slots of the scenarios a stage
   does not have yet; the used ones are counted beside its total).
2. The closed loop of do-mpc's example (x_0 = (0.8, 0.5, 134.14, 130), the nominal plant): do-mpc's
   inputs and ours step by step, each loop on its own plant.
3. Robustness: the closed loop on plants at the corners of the uncertainty (full mode: all nine),
   the multi-stage NMPC against a nominal one (a tree of one branch), T_R's largest value.
4. Time per step in this process: do-mpc's ``make_step`` against ours.

Both sides get the same discrete-time model (one RK4 step per interval): do-mpc collocates the
continuous model in its example, and comparing two discretizations would not compare the trees.
Without do-mpc the scenario runs ours alone and says so (``do_mpc.installed``).
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from casadi_rmpc import plotting
from casadi_rmpc.experiments.claims import Claim
from casadi_rmpc.plants import MapPlant
from casadi_rmpc.runtime import NMPCController, run_loop
from casadi_rmpc.solvers import NLPSolver
from casadi_rmpc.timing import stats_us
from casadi_rmpc.trajopt.multistage import multistage_mpc
from casadi_rmpc.trajopt.problems import cstr_multistage

from ._dompc_peer import dompc_cstr, dompc_step

SUMMARY = "NMPC: multi-stage robust NMPC of do-mpc's CSTR side by side (tree, closed loop, robustness, time per step)"
CLAIMS = (
    Claim("same_tree_as_dompc", "the same scenario tree as do-mpc (scenarios and the variables it uses)",
          "do_mpc/same_tree"),
    Claim("same_closed_loop_as_dompc", "do-mpc's closed loop on its own example (max |Δu| / input range <= 1e-6)",
          "do_mpc/max_rel_du", "at_most", 1e-6),
    Claim("robust_within_soft_bound", "multi-stage: T_R stays within 140 °C + 0.5 on every corner plant",
          "robustness/multistage_max_T_R", "at_most", 140.5, kind="guarantee"),
    Claim("faster_than_dompc", "at least 20x less time per step than do-mpc's make_step (IPOPT both sides)",
          "do_mpc/ratio/best", "at_least", 20.0),
)
TOL = 1e-12  # IPOPT's tolerance on both sides: the inputs agree to what the solver resolves
#: IPOPT relaxes bounds by bound_relax_factor (1e-8 relative): T_K's bound 140 comes back 1.4e-6 past
RESIDUAL_TOL = 1e-5
CHOICES = {
    "model": "do-mpc's CSTR constants; one RK4 step of 0.005 h per interval on both sides (do-mpc as a discrete model)",
    "tree": "α, β each over (nominal, upper, lower): 9 branches, robust horizon 1, equal weights (do-mpc's)",
    "soft constraint": "T_R <= 140 + ε per node at stages 0..N-1, penalty 100 ε counted per branch (do-mpc's)",
    "input rate": "0.1 (ΔF / 100)² + 1e-3 (ΔQ̇ / 2000)²: do-mpc's rterm on its scaled inputs",
    "solver": f"IPOPT (MUMPS) tol {TOL:g} on both sides; ours checks the primal residual at {RESIDUAL_TOL:g}",
    "comparison": "|Δu| relative to the input range (95 1/h, 8500 kW), each closed loop on its own plant",
}


def _layout(pr, realizations=None):
    return multistage_mpc(pr.ocp, pr.realizations if realizations is None else realizations,
                          robust_horizon=pr.robust_horizon, input_rate_weight=pr.input_rate_weight,
                          soft_constraints=pr.soft_constraints, soft_weight="per_branch", x_guess=pr.x0)


def _plant(pr, p_true):
    step = pr.ocp.system.discretize(pr.ocp.dt, "rk4")
    return MapPlant(lambda x, u: np.asarray(step(x, u, p_true), float).ravel(), pr.ocp.system.nx)


def _loop(solver, pr, p_true, steps):
    ctrl = NMPCController(solver, fallback=None, previous_input="u_prev")
    return run_loop(ctrl, _plant(pr, p_true), steps, x0=pr.x0)


def run(fast: bool, seed: int, out: Path) -> dict:
    pr = cstr_multistage()
    steps = 10 if fast else 50
    lay = _layout(pr)
    d = lay.declaration
    options = {"ipopt.tol": TOL, "ipopt.print_level": 0, "print_time": False}
    ours = NLPSolver(d, options=options, residual_tol=RESIDUAL_TOL)
    res = _loop(ours, pr, [1.0, 1.0], steps)
    u_range = pr.ocp.u_bounds[1] - pr.ocp.u_bounds[0]
    results = {"tree": {"scenarios": lay.tree.scenarios, "variables": d.n_z, "constraints": d.n_g,
                        "branches": lay.tree.branches, "robust_horizon": lay.tree.robust_horizon},
               "closed_loop": {"steps": steps, "x0": pr.x0.tolist(), "u": res.u.tolist(),
                               "statuses_optimal": int(sum(s.status == "optimal" for s in res.steps)),
                               "faults": len(res.faults), "max_T_R": float(res.x[:, 2].max())},
               "choices": CHOICES}
    latency = {"ours_interpreted": stats_us([s.latency_s for s in res.steps])}
    if not fast:  # CasADi's generated IPOPT: ~7 min to build for this tree, cached by hash in out/codegen
        from casadi_rmpc.codegen import compile_casadi_solver

        compiled = compile_casadi_solver(d, out / "codegen", "ipopt", options=options, residual_tol=RESIDUAL_TOL)
        res_c = _loop(compiled, pr, [1.0, 1.0], steps)
        latency["ours_compiled"] = stats_us([s.latency_s for s in res_c.steps])
        results["closed_loop"]["compiled_vs_interpreted_max_abs_du"] = float(np.max(np.abs(res_c.u - res.u)))
    results["latency_us"] = latency
    results["robustness"] = _robustness(pr, ours, options, fast)
    peer = dompc_cstr(pr, TOL)
    results["do_mpc"] = {"installed": peer is not None}
    if peer is not None:
        results["do_mpc"].update(_side_by_side(peer, pr, d, res, steps, u_range, latency))
    results["figures"] = [_figure(res, results, out / "cstr_multistage.png")]
    return results


def _side_by_side(peer, pr, d, res, steps, u_range, latency) -> dict:
    """do-mpc's closed loop on its own plant (the same nominal map), its tree and its time."""
    used = peer.n_opt_x - (pr.realizations.shape[0] ** pr.robust_horizon - 1) * (d.nx + d.nu + 1)
    step = pr.ocp.system.discretize(pr.ocp.dt, "rk4")
    peer.x0 = pr.x0.reshape(-1, 1)  # as do-mpc's example: the initial guess from x_0
    peer.set_initial_guess()
    x, us, times = pr.x0.copy(), [], []
    for _ in range(steps):
        t = time.perf_counter()
        u = dompc_step(peer, x)
        times.append(time.perf_counter() - t)
        us.append(u)
        x = np.asarray(step(x, u, [1.0, 1.0]), float).ravel()
    us = np.array(us)
    du = np.abs(us - res.u)
    theirs = stats_us(times)
    return {"variables_total": int(peer.n_opt_x), "variables_used": int(used),
            "same_tree": bool(used == d.n_z),
            "u": us.tolist(), "max_abs_du": du.max(axis=0).tolist(), "max_rel_du": float((du / u_range).max()),
            "agrees": bool((du / u_range).max() <= 1e-6), "latency_us": theirs,
            "ratio": {**{k: theirs["median"] / v["median"] for k, v in latency.items()},
                      "best": max(theirs["median"] / v["median"] for v in latency.values())}}


def _robustness(pr, ours, options, fast) -> dict:
    """The multi-stage NMPC and a nominal one (one branch, α = β = 1) on corner plants."""
    nominal = NLPSolver(_layout(pr, [[1.0, 1.0]]).declaration, options=options, residual_tol=RESIDUAL_TOL)
    corners = pr.realizations if not fast else pr.realizations[[0, 8]]
    steps = 10 if fast else 50
    rows = []
    for p_true in corners:
        ms, nom = _loop(ours, pr, p_true, steps), _loop(nominal, pr, p_true, steps)
        rows.append({"alpha": float(p_true[0]), "beta": float(p_true[1]),
                     "multistage_max_T_R": float(ms.x[:, 2].max()), "nominal_max_T_R": float(nom.x[:, 2].max()),
                     "multistage_cost": float(np.sum((ms.x[:, 1] - 0.6) ** 2)),
                     "nominal_cost": float(np.sum((nom.x[:, 1] - 0.6) ** 2)),
                     "multistage_faults": len(ms.faults), "nominal_faults": len(nom.faults)})
    return {"plants": rows, "multistage_max_T_R": max(r["multistage_max_T_R"] for r in rows),
            "nominal_max_T_R": max(r["nominal_max_T_R"] for r in rows), "steps": steps}


def _figure(res, results, path) -> str:
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(3, 1, figsize=(7.5, 7), sharex=True)
    t = np.arange(len(res.x)) * 0.005
    axes[0].plot(t, res.x[:, 1], label="C_b (ours)")
    axes[0].axhline(0.6, color="k", ls=":", lw=0.8)
    axes[1].plot(t, res.x[:, 2], label="T_R (ours)")
    axes[1].axhline(140, color="r", ls="--", lw=0.8, label="140 °C (soft)")
    axes[2].step(t[:-1], res.u[:, 1], where="post", label="Q̇ (ours)")
    peer = results.get("do_mpc", {})
    if "u" in peer:
        axes[2].step(t[:-1], np.array(peer["u"])[:, 1], where="post", ls="--", label="Q̇ (do-mpc)")
    axes[0].set_ylabel("C_b [mol/l]")
    axes[1].set_ylabel("T_R [°C]")
    axes[2].set_ylabel("Q̇ [kW]")
    axes[2].set_xlabel("time [h]")
    for ax in axes:
        ax.legend(fontsize=7)
    axes[0].set_title("Multi-stage NMPC of do-mpc's CSTR (9 scenarios)")
    return plotting.save(fig, path)
