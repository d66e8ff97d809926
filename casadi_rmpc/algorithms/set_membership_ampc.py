"""Chapter 6: set-membership adaptive MPC — Algorithm 4 with a learned offset set (§6.6) and the
LPV parameter set learned beside Ch. 3's robust MPC (§6.7), declared once and re-parameterized.

* Algorithm 4 (§6.4-6.6): the offset set Θ_t of (6.6)-(6.7) (template form for the controller,
  the growing form (6.7) beside it for its cost), the MPC (6.12) with the terminal set (6.16) for
  a gain K found by ``offset_gain``: the text's LQR (Q_LQR = I, R_LQR = 10) admits no (6.16), so
  the largest R_LQR on ``R_LQR_GRID`` whose (6.16) is non-empty is used, and what was tried is
  returned.
* §6.7: Θ_t by the update of [12, §3.1], Θ_{t+1} = Θ_t ∩ {θ : x_{t+1} - A(θ)x_t - B(θ)u_t ∈ W};
  as Θ_t shrinks the vertex models of (3.6a) and w̃_max (2.57) of the one declared Ch. 3 bank are
  re-parameterized (``LPVParameters``), the nominal (A_0, B_0) and the terminal set for Θ_0 stay.
"""

from __future__ import annotations

import time
from dataclasses import replace

import numpy as np

from ..errors import EmptySetError
from ..experiments.seeds import seed_sequence
from ..formulations import offset_adaptive_mpc, offset_terminal_set, simple_robust_mpc
from ..formulations.problems import p6_7, p6_23
from ..formulations.simple_lpv import net_additive_bound_of, vertex_vector
from ..learning import LPVParameterSet, OffsetParameterSet
from ..plants import LinearPlant, OffsetPlant
from ..runtime import AdaptiveController, MPCController, simulate
from ..sets import union_area
from ..solvers import QPSolver, SolverBank, direction_hull
from ..systems import LPVSystem

__all__ = ["R_LQR_GRID", "LPV_TEMPLATE_VERTICES", "offset_gain", "offset_setup", "offset_learner", "TruthLog",
           "offset_run", "offset_growing_run", "set_areas", "lpv_setup", "lpv_learner", "LPVParameters",
           "true_model", "lpv_run", "lpv_roa", "lpv_set_volumes"]

#: the R_LQR tried for the gain of (6.16), largest first (Q_LQR = I)
R_LQR_GRID = (10.0, 5.0, 3.0, 2.0, 1.0)
#: the box template of Θ_t in R^3 has 2^3 vertices: the bank's vertex-model parameters
LPV_TEMPLATE_VERTICES = 8


def offset_gain(prob):
    """The LQR gain of CHOICES['E14_K'], with the R_LQR tried and whether (6.16) was empty."""
    s = prob.system
    tried = {}
    for r in R_LQR_GRID:
        K, _ = s.lqr(np.eye(2), np.array([[r]]))
        try:
            XN = offset_terminal_set(s, K, prob.W, prob.E, prob.Omega, prob.X, prob.U)
        except EmptySetError:
            tried[str(r)] = "empty"
            continue
        tried[str(r)] = f"area {XN.volume():.3f}"
        return K, XN, r, tried
    raise EmptySetError(f"(6.16) is empty for every R_LQR in {R_LQR_GRID}")


def offset_setup(E=None):
    """(problem, K, terminal set, R_LQR, tried, declaration) of E14 (template form)."""
    prob = p6_23() if E is None else replace(p6_23(), E=np.asarray(E, float))
    K, XN, r_lqr, tried = offset_gain(prob)
    d = offset_adaptive_mpc(prob.system, K, prob.W, prob.X, prob.U, E=prob.E, Omega=prob.Omega,
                            N=prob.N, Q=prob.Q, R=prob.R, terminal_set=XN)
    return prob, K, XN, r_lqr, tried, d


def offset_learner(prob, form: str = "template"):
    """Θ_t of (6.6)-(6.7) for E14 in ``form`` ("template" or "growing"), from Ω and the rate set."""
    s = prob.system
    return OffsetParameterSet(s.A, s.B, prob.E, prob.w_bar, prob.Omega, rate_set=prob.rate_set, form=form)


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


def offset_run(solver, prob, seed: int, T: int):
    """One closed-loop run of Algorithm 4 with the template parameter set; returns (result,
    controller, truth log, plant)."""
    s = prob.system
    plant = OffsetPlant(s, prob.W, prob.E, prob.theta0, prob.rate, seed=seed_sequence(seed))
    log = TruthLog(plant, prob.N)
    ctl = AdaptiveController(MPCController(solver), offset_learner(prob), log)
    return simulate(ctl, plant, prob.x_S, T), ctl, log, plant


def offset_growing_run(prob, K, XN, T: int, seed: int):
    """The text's growing form (6.7): the declaration's parameter set has r_t rows, so it is
    rebuilt at every step (the cost this form carries). Returns per-step facets, rebuild and solve
    times, statuses and Θ_t areas."""
    s = prob.system
    plant = OffsetPlant(s, prob.W, prob.E, prob.theta0, prob.rate, seed=seed_sequence(seed))
    learner = offset_learner(prob, "growing")
    x = plant.reset(prob.x_S)
    rec = {"facets": [], "rebuild_s": [], "solve_s": [], "update_s": [], "status": [], "theta_area": [],
           "truth_inside": [], "x": [x.tolist()]}
    prev = None
    for _ in range(T):
        if prev is not None:
            rec["update_s"].append(learner.update(prev[0], prev[1], x).time_s)
        t0 = time.perf_counter()
        d = offset_adaptive_mpc(s, K, prob.W, prob.X, prob.U, E=prob.E, Omega=prob.Omega,
                                N=prob.N, Q=prob.Q, R=prob.R, terminal_set=XN, theta_normals=learner.set.A)
        solver = QPSolver(d, plugin="highs")
        rec["rebuild_s"].append(time.perf_counter() - t0)
        sol = solver.solve(x, theta_offsets=learner.predicted_offsets(prob.N).ravel())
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
    the given inputs), for E = prob.E or another E: what the template's fixed normals cost."""
    p = prob if E is None else replace(prob, E=np.asarray(E, float))
    plant = OffsetPlant(p.system, p.W, p.E, p.theta0, p.rate, seed=seed_sequence(seed))
    grow, tmpl = offset_learner(p, "growing"), offset_learner(p, "template")
    x = plant.reset(p.x_S)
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


def lpv_setup():
    """(problem, nominal LPV system at Θ_0, the Ch. 3 bank declared once for learned vertices)."""
    prob = p6_7()
    system = LPVSystem.affine(prob.A0, prob.B0, prob.A_list, prob.B_list, prob.Theta0)
    bank = simple_robust_mpc(system, prob.K, prob.W, prob.X, prob.U, N=prob.N, Q=prob.Q,
                             R=prob.R, learned_vertices=LPV_TEMPLATE_VERTICES)
    return prob, system, bank


def lpv_learner(prob, form: str = "template"):
    """Θ_t of §6.7 (the update of [12, §3.1]) in ``form`` ("template" or "growing"), from Θ_0."""
    return LPVParameterSet(prob.A0, prob.B0, prob.A_list, prob.B_list, prob.W, prob.Theta0, form=form)


class LPVParameters:
    """Θ_t -> the bank's parameters: the vertex models of (3.6a) and w̃_max (2.57) about the
    fixed nominal (A_0, B_0). Records Θ_t's bounds and whether the truth is inside."""

    def __init__(self, prob):
        self.prob = prob
        self.bounds, self.inside, self.w_tilde = [], [], []

    def __call__(self, learner) -> dict:
        p = self.prob
        dA, dB = learner.vertex_perturbations()  # about (A_0, B_0): the nominal θ = 0
        wt = net_additive_bound_of(dA, dB, p.W, p.X, p.U)
        self.bounds.append(learner.offsets.copy())
        self.inside.append(learner.contains(p.theta_true))
        self.w_tilde.append(wt)
        idx = np.arange(LPV_TEMPLATE_VERTICES) % len(dA)
        pairs = list(zip(p.A0 + dA[idx], p.B0 + dB[idx]))
        return {"vertex_models": vertex_vector(pairs), "w_offsets": wt * np.ones(2 * p.A0.shape[0])}


def true_model(prob):
    """(A(θ^a), B(θ^a)): the true model of §6.7.1."""
    th = prob.theta_true
    return (prob.A0 + sum(t * a for t, a in zip(th, prob.A_list)),
            prob.B0 + sum(t * b for t, b in zip(th, prob.B_list)))


def lpv_run(solvers, prob, system, sampler: str, seed: int, T: int, x0):
    """Algorithm: measure, update Θ_t (template form), re-parameterize the bank, (3.9)-(3.10)."""
    plant = LinearPlant(system.nominal, prob.W, sampler=sampler, seed=seed, models=[true_model(prob)])
    par = LPVParameters(prob)
    learner = lpv_learner(prob)
    ctl = AdaptiveController(MPCController(SolverBank(solvers)), learner, par)
    return simulate(ctl, plant, x0, T), ctl, par, learner


def lpv_roa(bank, params: dict, n_dirs: int, X):
    """Ch. 3's approximate ROA (Def. 3.1) at the given parameters: the union over N_t of the
    Algorithm-2 hulls; returns (union area, per-N_t areas, polygons)."""
    polys = [direction_hull(d, n_dirs, params={k: v for k, v in params.items() if k in d.parameters})
             for d in bank.declarations]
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
    out["truth_inside_both"] = grow.contains(prob.theta_true) and tmpl.contains(prob.theta_true)
    for label, L in (("growing", grow), ("template", tmpl)):  # w̃_max each final set would give Ch. 3
        out[f"w_tilde_final_{label}"] = net_additive_bound_of(*L.vertex_perturbations(), prob.W, prob.X, prob.U)
    return out
