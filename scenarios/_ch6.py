"""Shared machinery of E14-E16 (Chapter 6): the adaptive controllers, their runs and figures.

Choices the text leaves open or gets wrong (recorded in every results.json through ``CHOICES``):

* E14, the gain K of (6.16). The text's LQR gain (Q_LQR = I, R_LQR = 10) admits no set (6.16):
  the minimal RPI set of A + BK for w + Eθ ∈ W ⊕ EΩ (a box of half-width 0.6) reaches
  |x_1| = 6.74 > 5, and every RPI set contains it. The largest R_LQR on {10, 5, 3, 2, 1} whose
  (6.16) is non-empty is used: R_LQR = 3 (bisection: the set exists for R_LQR <= 3.487). The
  grid is searched at run time (``e14_gain``), and what was tried is recorded.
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

import time

import numpy as np

from casadi_rmpc import plotting
from casadi_rmpc.formulations import offset_adaptive_mpc, offset_terminal_set
from casadi_rmpc.formulations.simple_lpv import net_additive_bound_of, vertex_vector
from casadi_rmpc.learning import OffsetParameterSet
from casadi_rmpc.plants import OffsetPlant
from casadi_rmpc.runtime import AdaptiveController, MPCController, simulate
from casadi_rmpc.solvers import QPSolver
from casadi_rmpc.timing import stats

from ._lti import progress_bar
from casadi_rmpc.formulations.problems import p6_23

E14_R_LQR_GRID = (10.0, 5.0, 3.0, 2.0, 1.0)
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


def e14_gain(prob):
    """The LQR gain of CHOICES['E14_K'], with the R_LQR tried and whether (6.16) was empty."""
    from casadi_rmpc.errors import EmptySetError

    s = prob["system"]
    tried = {}
    for r in E14_R_LQR_GRID:
        K, _ = s.lqr(np.eye(2), np.array([[r]]))
        try:
            XN = offset_terminal_set(s, K, prob["W"], prob["E"], prob["Omega"], prob["X"], prob["U"])
        except EmptySetError:
            tried[str(r)] = "empty"
            continue
        tried[str(r)] = f"area {XN.volume():.3f}"
        return K, XN, r, tried
    raise EmptySetError(f"(6.16) is empty for every R_LQR in {E14_R_LQR_GRID}")


def e14_setup(E=None):
    """(problem, K, terminal set, R_LQR, tried, declaration) of E14 (template form)."""
    prob = p6_23()
    if E is not None:
        prob["E"] = np.asarray(E, float)
    K, XN, r_lqr, tried = e14_gain(prob)
    d = offset_adaptive_mpc(prob["system"], K, prob["W"], prob["X"], prob["U"], E=prob["E"], Omega=prob["Omega"],
                            N=prob["N"], Q=prob["Q"], R=prob["R"], terminal_set=XN)
    return prob, K, XN, r_lqr, tried, d


def offset_learner(prob, form: str = "template"):
    s = prob["system"]
    return OffsetParameterSet(s.A, s.B, prob["E"], prob["w_bar"], prob["Omega"], rate_set=prob["rate_set"], form=form)


class TruthLog:
    """The controller's parameter callback for the template form: it records whether the true
    offset of the plant lies in the learned Θ_t at every step, and Θ_t's bounds."""

    def __init__(self, plant, N: int):
        self.plant, self.N = plant, N
        self.inside: list[bool] = []
        self.bounds: list[np.ndarray] = []

    def __call__(self, learner) -> dict:
        self.inside.append(learner.contains(self.plant.theta))
        self.bounds.append(learner.offsets.copy())
        return {"theta_offsets": learner.predicted_offsets(self.N).ravel()}


def e14_run(solver, prob, seed: int, T: int):
    """One closed-loop run of Algorithm 4 with the template parameter set; returns (result,
    controller, truth log, plant)."""
    s = prob["system"]
    plant = OffsetPlant(s, prob["W"], prob["E"], prob["theta0"], prob["rate"], seed=seed)
    log = TruthLog(plant, prob["N"])
    ctl = AdaptiveController(MPCController(solver), offset_learner(prob), log)
    return simulate(ctl, plant, prob["x_S"], T), ctl, log, plant


def e14_growing_run(prob, K, XN, T: int, seed: int):
    """The text's growing form (6.7): the declaration's parameter set has r_t rows, so it is
    rebuilt at every step (the cost this form carries). Returns per-step facets, rebuild and solve
    times, statuses and Θ_t areas."""
    s = prob["system"]
    plant = OffsetPlant(s, prob["W"], prob["E"], prob["theta0"], prob["rate"], seed=seed)
    learner = offset_learner(prob, "growing")
    x = plant.reset(prob["x_S"])
    rec = {"facets": [], "rebuild_s": [], "solve_s": [], "update_s": [], "status": [], "theta_area": [],
           "truth_inside": [], "x": [x.tolist()]}
    prev = None
    for _ in range(T):
        if prev is not None:
            rec["update_s"].append(learner.update(prev[0], prev[1], x).time_s)
        t0 = time.perf_counter()
        d = offset_adaptive_mpc(s, K, prob["W"], prob["X"], prob["U"], E=prob["E"], Omega=prob["Omega"],
                                N=prob["N"], Q=prob["Q"], R=prob["R"], terminal_set=XN, theta_normals=learner.set.A)
        solver = QPSolver(d, plugin="highs")
        rec["rebuild_s"].append(time.perf_counter() - t0)
        sol = solver.solve(x, theta_offsets=learner.predicted_offsets(prob["N"]).ravel())
        rec["solve_s"].append(sol.solve_time_s)
        rec["status"].append(str(sol.status))
        rec["facets"].append(learner.facets)
        rec["theta_area"].append(learner.set.volume())
        rec["truth_inside"].append(learner.contains(plant.theta))
        prev = (x, sol.u)
        x = plant.step(sol.u)
        rec["x"].append(x.tolist())
    return rec


def set_areas(prob, inputs, seed: int, E=None):
    """Θ_t's area per step in the growing and template forms on the same data (open loop with
    the given inputs), for E = prob['E'] or another E: what the template's fixed normals cost."""
    p = dict(prob)
    if E is not None:
        p["E"] = np.asarray(E, float)
    plant = OffsetPlant(p["system"], p["W"], p["E"], p["theta0"], p["rate"], seed=seed)
    grow, tmpl = offset_learner(p, "growing"), offset_learner(p, "template")
    x = plant.reset(p["x_S"])
    out = {"growing": [], "template": [], "truth_inside_both": True}
    for u in inputs:
        xn = plant.step(u)
        for L in (grow, tmpl):
            L.update(x, u, xn)
        out["truth_inside_both"] &= grow.contains(plant.theta) and tmpl.contains(plant.theta)
        out["growing"].append(grow.set.volume())
        out["template"].append(tmpl.set.volume())
        x = xn
    ratios = [t / g for t, g in zip(out["template"], out["growing"]) if g > 0]
    out["template_over_growing_max"] = max(ratios) if ratios else None
    out["template_over_growing_median"] = float(np.median(ratios)) if ratios else None
    return out


def e14_monte_carlo(solver, prob, runs: int, T: int, seed: int, X, U) -> dict:
    bar = progress_bar("E14 Monte Carlo")
    seeds = [seed * 1000 + i for i in range(runs)]
    mc = {"runs": runs, "steps": 0, "state_violations": 0, "input_violations": 0, "infeasible_steps": 0,
          "fallback_steps": 0}
    inside, trajectories, upd, solve = [], [], [], []
    for sd in (bar(seeds) if bar else seeds):
        r, ctl, log, _ = e14_run(solver, prob, sd, T)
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
E15_VERTICES = 8  # the box template of Θ_t in R^3 has 2^3 vertices


def lpv_setup():
    """(problem, nominal LPV system at Θ_0, the Ch. 3 bank declared once for learned vertices)."""
    from casadi_rmpc.formulations import simple_robust_mpc
    from casadi_rmpc.systems import LPVSystem

    from casadi_rmpc.formulations.problems import p6_7

    prob = p6_7()
    system = LPVSystem.affine(prob["A0"], prob["B0"], prob["A_list"], prob["B_list"], prob["Theta0"])
    bank = simple_robust_mpc(system, prob["K"], prob["W"], prob["X"], prob["U"], N=prob["N"], Q=prob["Q"],
                             R=prob["R"], learned_vertices=E15_VERTICES)
    return prob, system, bank


def lpv_learner(prob, form: str = "template"):
    from casadi_rmpc.learning import LPVParameterSet

    return LPVParameterSet(prob["A0"], prob["B0"], prob["A_list"], prob["B_list"], prob["W"], prob["Theta0"], form=form)


class LPVParameters:
    """Θ_t -> the bank's parameters: the vertex models of (3.6a) and w̃_max (2.57) about the
    fixed nominal (A_0, B_0). Records Θ_t's bounds and whether the truth is inside."""

    def __init__(self, prob):
        self.prob = prob
        self.bounds, self.inside, self.w_tilde = [], [], []

    def __call__(self, learner) -> dict:
        p = self.prob
        dA, dB = learner.vertex_perturbations()  # about (A_0, B_0): the nominal θ = 0
        wt = net_additive_bound_of(dA, dB, p["W"], p["X"], p["U"])
        self.bounds.append(learner.offsets.copy())
        self.inside.append(learner.contains(p["theta_true"]))
        self.w_tilde.append(wt)
        idx = np.arange(E15_VERTICES) % len(dA)
        pairs = list(zip(p["A0"] + dA[idx], p["B0"] + dB[idx]))
        return {"vertex_models": vertex_vector(pairs), "w_offsets": wt * np.ones(2 * p["A0"].shape[0])}


def true_model(prob):
    th = prob["theta_true"]
    return (prob["A0"] + sum(t * a for t, a in zip(th, prob["A_list"])),
            prob["B0"] + sum(t * b for t, b in zip(th, prob["B_list"])))


def lpv_run(solvers, prob, system, sampler: str, seed: int, T: int, x0):
    """Algorithm: measure, update Θ_t (template form), re-parameterize the bank, (3.9)-(3.10)."""
    from casadi_rmpc.plants import LinearPlant
    from casadi_rmpc.solvers import SolverBank

    plant = LinearPlant(system.nominal, prob["W"], sampler=sampler, seed=seed, models=[true_model(prob)])
    par = LPVParameters(prob)
    learner = lpv_learner(prob)
    ctl = AdaptiveController(MPCController(SolverBank(solvers)), learner, par)
    return simulate(ctl, plant, x0, T), ctl, par, learner


def lpv_roa(bank, params: dict, n_dirs: int, X):
    """Ch. 3's approximate ROA (Def. 3.1) at the given parameters: the union over N_t of the
    Algorithm-2 hulls; returns (union area, per-N_t areas, polygons)."""
    from casadi_rmpc.sets import convex_hull, union_area
    from casadi_rmpc.solvers import circle_directions, direction_roa

    polys = []
    for d in bank.declarations:
        pts, ok = direction_roa(d, circle_directions(n_dirs), params={k: v for k, v in params.items() if k in d.parameters})
        polys.append(convex_hull(pts[ok]) if ok.sum() > 2 else None)
    live = [p for p in polys if p is not None]
    return (union_area(live, X) if live else 0.0), [0.0 if p is None else p.volume() for p in polys], polys


def lpv_set_volumes(prob, xs, us):
    """Θ_t's volume per step in the growing and template forms on the same closed-loop data."""
    grow, tmpl = lpv_learner(prob, "growing"), lpv_learner(prob, "template")
    out = {"growing": [grow.set.volume()], "template": [tmpl.set.volume()], "growing_facets": [grow.facets]}
    for x, u, xn in zip(xs[:-1], us, xs[1:]):
        grow.update(x, u, xn)
        tmpl.update(x, u, xn)
        out["growing"].append(grow.set.volume())
        out["template"].append(tmpl.set.volume())
        out["growing_facets"].append(grow.facets)
    out["truth_inside_both"] = grow.contains(prob["theta_true"]) and tmpl.contains(prob["theta_true"])
    for label, L in (("growing", grow), ("template", tmpl)):  # w̃_max each final set would give Ch. 3
        out[f"w_tilde_final_{label}"] = net_additive_bound_of(*L.vertex_perturbations(), prob["W"], prob["X"], prob["U"])
    return out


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
