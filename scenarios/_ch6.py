"""Shared machinery of E14-E16 (Chapter 6): the Monte Carlo, the choices and the figures (the
adaptive controllers and their runs are library API: ``casadi_rmpc.algorithms.set_membership_ampc``).

Choices the text leaves open or gets wrong (recorded in every results.json through ``CHOICES``):

* E14, the gain K of (6.16). The text's LQR gain (Q_LQR = I, R_LQR = 10) admits no set (6.16):
  the minimal RPI set of A + BK for w + Eθ ∈ W ⊕ EΩ (a box of half-width 0.6) reaches
  |x_1| = 6.74 > 5, and every RPI set contains it. The largest R_LQR on {10, 5, 3, 2, 1} whose
  (6.16) is non-empty is used: R_LQR = 3 (bisection: the set exists for R_LQR <= 3.487). The
  grid is searched at run time (``set_membership_ampc.offset_gain``), and what was tried is recorded.
* E14, the terminal cost: the Lyapunov solution of Assumption 6.4 with equality for that K.
* E14, the simulation length: 25 steps, the longest run with the text's offset inside Ω
  (0.49 - 0.0395 t >= -0.5); the 100 Monte-Carlo runs share θ^a and draw w uniformly in W.
* E15, the update of [12, §3.1] (not in the text): Θ_{t+1} = Θ_t ∩ {θ : x_{t+1} - A(θ)x_t - B(θ)u_t ∈ W}.
* E15, what is recomputed as Θ_t shrinks: the vertex models of (3.6a) (N_t = 1) and w̃_max (2.57)
  of the N_t >= 2 problems, both parameters of the one declared bank; the nominal model stays
  (Ā, B̄) = (A_0, B_0) as the text gives it, and the terminal set (3.5) is the one for Θ_0, which
  is robust invariant for every Θ_t ⊆ Θ_0.
"""

from __future__ import annotations

import numpy as np

from casadi_rmpc import plotting
from casadi_rmpc.algorithms.set_membership_ampc import offset_run
from casadi_rmpc.timing import stats

from ._lti import progress_bar

E14_T = 25
E14_GROWING_T = 10  # the growing form's QP (LP duals over r_t rows) takes seconds per step by t = 10

CHOICES = {
    "E14_K": "LQR with Q_LQR = I and the largest R_LQR in {10, 5, 3, 2, 1} whose (6.16) is non-empty "
             "(the text's R_LQR = 10 admits none)",
    "E14_terminal_cost": "Assumption 6.4 with equality",
    "E14_length": f"{E14_T} steps (θ^a stays in Ω for t <= 25)",
    "E14_disturbance": "w uniform in W, one seed per Monte-Carlo run; θ^a shared",
    "E14_nominal_offset": "θ̄ = 0 (§6.4.1)",
    "E14_parameter_set": "template form (box normals, exact here: E = I, so every set is a box) for the "
                         "controller; the growing form (6.7) run beside it for its cost",
    "E14_facets": "(6.7) adds 2n = 4 rows per step (the text's r_t = r_0 + 2t counts one row pair)",
}


def e14_monte_carlo(solver, prob, runs: int, T: int, seed: int, X, U) -> dict:
    bar = progress_bar("E14 Monte Carlo")
    seeds = [(seed, "run", i) for i in range(runs)]
    mc = {"runs": runs, "steps": 0, "state_violations": 0, "input_violations": 0, "infeasible_steps": 0,
          "fallback_steps": 0}
    inside, trajectories, upd, solve = [], [], [], []
    for sd in (bar(seeds) if bar else seeds):
        r, ctl, log, _ = offset_run(solver, prob, sd, T)
        v = r.violations(X, U)
        mc["steps"] += len(r.steps)
        mc["state_violations"] += v["state"]
        mc["input_violations"] += v["input"]
        mc["infeasible_steps"] += len(r.steps) - r.feasible_steps
        mc["fallback_steps"] += sum(st.source.value != "solver" for st in r.steps)
        inside.extend(log.inside)
        trajectories.append(r.x)
        upd.extend(ctl.update_times_s)
        solve.extend(r.solve_time_s.tolist())
    return {"mc": mc, "theta_contains_truth": bool(all(inside)), "truth_checks": len(inside),
            "trajectories": trajectories, "update_s": stats(upd), "solve_s": stats(solve)}


# ----------------------------------------------------------------------------- figures
def fig_parameter_sets(bounds, truth, path, title):
    """Fig. 6.1: the bounds of Θ_t per component against t, with the true offset."""
    import matplotlib.pyplot as plt

    bounds = np.asarray(bounds)
    truth = np.asarray(truth)
    p = truth.shape[1]
    fig, axes = plt.subplots(1, p, figsize=(5 * p, 4))
    t = np.arange(len(bounds))
    for i, ax in enumerate(np.atleast_1d(axes)):
        ax.fill_between(t, -bounds[:, p + i], bounds[:, i], alpha=0.3, label=r"$\Theta_t$ (learned)")
        ax.plot(t, truth[: len(t), i], "k.-", label=r"true $\theta^a_t$")
        ax.axhline(0.5, color="r", lw=0.8, ls="--")
        ax.axhline(-0.5, color="r", lw=0.8, ls="--", label=r"$\Omega$")
        ax.set_xlabel("time step t")
        ax.set_ylabel(rf"$\theta_{i + 1}$")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    fig.suptitle(title)
    return plotting.save(fig, path)


def fig_trajectories(trajectories, X, path, title):
    """Fig. 6.2: the Monte-Carlo state trajectories inside X."""
    fig, ax = plotting.new_axes(title)
    plotting.plot_polytope(X, ax, fill=False, color="r", label="X")
    for i, x in enumerate(trajectories):
        ax.plot(x[:, 0], x[:, 1], lw=0.6, color="C0", alpha=0.5, label="closed loop" if i == 0 else None)
    ax.plot(*trajectories[0][0], "ko", label=r"$x_S$")
    ax.legend()
    return plotting.save(fig, path)


def fig_growing_cost(rec, fixed_step_s, path, title):
    """Time per step of the growing form (rebuild + solve) against t, beside the template form's."""
    fig, ax = plotting.new_axes(title, "time step t", "seconds per step")
    t = np.arange(len(rec["solve_s"]))
    ax.semilogy(t, np.add(rec["rebuild_s"], rec["solve_s"]), "o-", label="growing (6.7): rebuild + solve")
    ax.semilogy(t, rec["solve_s"], "s--", label="growing (6.7): solve only")
    ax.axhline(fixed_step_s, color="k", label="template form, compiled: median per step")
    ax2 = ax.twinx()
    ax2.plot(t, rec["facets"], "g:", label="facets r_t")
    ax2.set_ylabel("facets of Θ_t")
    ax.legend(fontsize=8, loc="upper left")
    return plotting.save(fig, path)


# ----------------------------------------------------------------------------- E15 / E16 (§6.7)
E15_T = 60


def fig_roa_growth(initial, final, X, path, title):
    """Fig. 6.4: the approximate ROA at the start and at the end of the run."""
    fig, ax = plotting.new_axes(title)
    plotting.plot_polytope(X, ax, fill=False, color="k", label="X")
    for label, polys, color in (("initial (Θ_0)", initial, "C0"), ("final (Θ_T)", final, "C1")):
        first = True
        for p in polys:
            if p is not None:
                plotting.plot_polytope(p, ax, alpha=0.25, color=color, label=label if first else None)
                first = False
    ax.legend()
    return plotting.save(fig, path)
