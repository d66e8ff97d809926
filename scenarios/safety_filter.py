"""Beyond the text: the predictive safety filter (Wabersich & Zeilinger 2018) around unsafe
policies, nominal and robust on the shrinking tube (2.20), side by side with ampyc's sim_SF.

The problem is ampyc's safety-filter example (``formulations.problems.pendulum_sf``): a pendulum
linearized about the upright, N = 30, the proposed input u_L(k) = sin(0.5 π dt k) from
x_0 = (10°, -20°), which leaves X unfiltered. Ours is ``formulations.safety_filter`` (one QP
declaration, u_L a parameter; DAQP with proximal iterations, interpreted and compiled), its
terminal set the maximal positive invariant set of A + BK; ampyc's PSF (cvxpy) has the ellipsoid
of its own invariance SDP (IBSF) as terminal set.

1. The guarantee: filtering a random policy (u ~ U(-4, 4), twice |U|), an aggressive one (4 sign(θ
   + 0.5 θ̇): always towards the boundary) and one that proposes NaN every 7th step, from random
   feasible starts: no state or input violation (trials = control steps, Wilson interval).
2. The robust filter (W = [-1e-3, 1e-3]²) on the plant with worst-case and uniform w: no violation.
3. A proposal that some feasible plan starts with comes back unchanged: max |Δu| over states
   where u_L is the filter's own answer to a random proposal.
4. Compiled (CasADi-generated DAQP) against interpreted on the same states and proposals.
5. ampyc's PSF when installed: the closed loop of its example, its feasible grid states against
   ours (its ellipsoid lies in our terminal set when both use its gain K, so ours is provably
   at least as large), time per step. Without ampyc, ``ampyc.installed`` is false.
"""

from __future__ import annotations

import dataclasses
import time
from pathlib import Path

import numpy as np

from casadi_rmpc import plotting
from casadi_rmpc.codegen import compile_solver
from casadi_rmpc.experiments.claims import Claim
from casadi_rmpc.experiments.montecarlo import guarantee_record
from casadi_rmpc.experiments.seeds import stream
from casadi_rmpc.formulations import safety_filter
from casadi_rmpc.formulations.problems import pendulum_sf
from casadi_rmpc.plants import LinearPlant
from casadi_rmpc.runtime import SafetyFilterController, simulate
from casadi_rmpc.sets import grid_points, maximal_positive_invariant
from casadi_rmpc.solvers import QPSolver
from casadi_rmpc.timing import stats_us

SUMMARY = ("Beyond the text: predictive safety filter around unsafe policies, nominal and on the shrinking tube "
           "(ampyc's sim_SF side by side)")
CLAIMS = (
    Claim("no_violations_unsafe_policies", "filtering random, aggressive and NaN-proposing policies from feasible "
          "starts never leaves X or U", "guarantee/holds", kind="guarantee"),
    Claim("robust_no_violations", "the filter on the shrinking tube keeps X and U under worst-case and uniform w ∈ W",
          "robust/holds", kind="guarantee"),
    Claim("safe_input_unchanged", "a proposal that a feasible plan starts with is returned unchanged",
          "unchanged/max_abs_du", "at_most", 1e-8, kind="guarantee"),
    Claim("compiled_as_interpreted", "the compiled filter gives the interpreted one's inputs",
          "compiled/max_abs_du", "at_most", 1e-9, kind="guarantee"),
    Claim("explicit_equals_predictive", "the explicit filter (A x + B u ∈ C_{N-1}) gives the predictive filter's inputs",
          "explicit_vs_predictive/max_abs_du", "at_most", 1e-8, kind="guarantee"),
    Claim("nonlinear_no_violations", "the nonlinear filter (ampyc's segway OCP, IPOPT) around a random policy never "
          "leaves its bounds", "nonlinear/guarantee/holds", kind="guarantee"),
    Claim("nonlinear_safe_input_unchanged", "the nonlinear filter returns a safe proposal unchanged (to IPOPT's "
          "tolerance)", "nonlinear/unchanged_max_abs_du", "at_most", 1e-7, kind="guarantee"),
    Claim("unfiltered_leaves_X", "ampyc's example needs the filter: its proposal alone leaves X",
          "unfiltered/leaves_X", kind="guarantee"),
    Claim("contains_ampyc_feasible_set", "every grid state feasible for ampyc's PSF is feasible for ours",
          "ampyc/grid_only_ampyc", "equals", 0),
    Claim("same_closed_loop_as_ampyc", "with ampyc's gain, our filter gives ampyc's inputs on its example",
          "ampyc/closed_loop_max_abs_du", "at_most", 1e-4),
    Claim("faster_than_ampyc", "at least 30x less time per step than ampyc's PSF", "ampyc/ratio", "at_least", 30.0),
)
N = 30
X0 = np.deg2rad([10.0, -20.0])
STEPS = 100
RANDOM_GAIN = 4.0  # proposals up to twice the input bound


def proposal(k: int, dt: float) -> np.ndarray:
    """ampyc's learning input u_L(k) = sin(0.5 π dt k)."""
    return np.array([np.sin(0.5 * np.pi * dt * k)])


class _Ampyc:
    """ampyc's PSF with the terminal ellipsoid of its IBSF, on its own SFParams."""

    def __init__(self):
        from ampyc.controllers import IBSF, PSF
        from ampyc.params import SFParams
        from ampyc.systems import LinearSystem

        self.params = SFParams()
        self.sys = LinearSystem(self.params.sys)
        self.ibsf = IBSF(self.sys, self.params.ctrl)
        self.K, self.P = np.asarray(self.ibsf.K, float), np.asarray(self.ibsf.P, float)
        self.psf = PSF(self.sys, self.params.ctrl, self.P)

    def solve(self, x, u_learn):
        u, _, err = self.psf.solve(np.asarray(x, float), additional_parameters={"u_L": np.asarray(u_learn, float)})
        return None if err is not None else np.atleast_1d(np.asarray(u, float)[:, 0])


def _load_ampyc():
    try:
        return _Ampyc()
    except ImportError:
        return None


def _policies(rng_seed, K):
    def random_policy(x, k):
        return stream(rng_seed, "random", k).uniform(-RANDOM_GAIN, RANDOM_GAIN, 1)

    def aggressive(x, k):
        return np.array([RANDOM_GAIN * np.sign(x[0] + 0.5 * x[1] + 1e-12)])

    def nan_every_7th(x, k):
        return np.array([np.nan]) if k % 7 == 3 else random_policy(x, k)

    return {"random": random_policy, "aggressive": aggressive, "nan_every_7th": nan_every_7th}


def _feasible_starts(solver, X, count, rng):
    lo, hi = X.bounds()
    out = []
    while len(out) < count:
        x = rng.uniform(lo, hi)
        if X.contains(x) and solver.solve(x, u_learn=[0.0]).success:
            out.append(x)
    return np.array(out)


def _campaign(solver, prob, starts, policies, steps, plant_for):
    """Closed loops of the filtered policies; violations of the untightened X, U per step."""
    trials = viol = infeasible = faults = 0
    excess = -np.inf  # the largest excess over a facet of X or U (negative: strictly inside)
    trajs = {}
    for name, policy in policies.items():
        for i, x0 in enumerate(starts):
            ctl = SafetyFilterController(solver, policy)
            res = simulate(ctl, plant_for(i), x0, steps)
            v = res.violations(prob.X, prob.U)
            trials += len(res.u)
            viol += v["state"] + v["input"]
            infeasible += len(res.u) - res.feasible_steps + (steps - len(res.u))
            faults += sum(f.kind == "bad_proposal" for f in ctl.faults)
            us = res.u[np.all(np.isfinite(res.u), axis=1)]
            excess = max(excess, float(np.max(res.x @ prob.X.A.T - prob.X.b)),
                         float(np.max(us @ prob.U.A.T - prob.U.b)) if len(us) else -np.inf)
            if i == 0:
                trajs[name] = res.x
    return trials, viol, infeasible, faults, trajs, excess


def _guarantee(claim, trials, viol, infeasible, excess) -> dict:
    return guarantee_record(claim, trials, viol, viol == 0 and infeasible == 0, infeasible_steps=infeasible,
                            max_constraint_excess=excess)


def _per_step_us(solve, xs, us) -> dict:
    times = []
    for x, u in zip(xs, us):
        t = time.perf_counter()
        solve(x, u)
        times.append(time.perf_counter() - t)
    return stats_us(times)


def run(fast: bool, seed: int, out: Path) -> dict:
    prob = pendulum_sf()
    s = prob.system
    K, _ = s.lqr(prob.Q, prob.R)
    t0 = time.perf_counter()
    decl = safety_filter(s, prob.X, prob.U, N=N, K=K)  # predictive: the plan's inputs are variables
    explicit = safety_filter(s, prob.X, prob.U, N=N, K=K, form="explicit")  # the horizon folded into C_{N-1}
    robust = safety_filter(s, prob.X, prob.U, N=N, K=K, W=prob.W, form="explicit")
    robust_tube = safety_filter(s, prob.X, prob.U, N=N, K=K, W=prob.W)
    declare_s = time.perf_counter() - t0
    solver, robust_solver = QPSolver(decl, "daqp"), QPSolver(robust, "daqp")
    explicit_solver, tube_solver = QPSolver(explicit, "daqp"), QPSolver(robust_tube, "daqp")
    t0 = time.perf_counter()
    compiled = compile_solver(explicit, out / "codegen")  # the real-time backend (warm DAQP)
    build_s = time.perf_counter() - t0
    rng = stream(seed, "starts")
    n_starts, steps = (8, 40) if fast else (100, STEPS)

    # 1. unsafe policies, nominal plant
    starts = _feasible_starts(compiled, prob.X, n_starts, rng)
    policies = _policies(seed, K)
    trials, viol, infeasible, faults, trajs, excess = _campaign(
        compiled, prob, starts, policies, steps, lambda i: LinearPlant(s, prob.W, "zero"))
    guarantee = {**_guarantee("no state or input violation while filtering unsafe policies", trials, viol, infeasible,
                              excess),
                 "policies": list(policies), "starts": len(starts), "steps_per_run": steps,
                 "bad_proposals_logged": faults}

    # 2. the robust filter against worst-case and uniform disturbances
    r_starts = _feasible_starts(robust_solver, prob.X, max(4, n_starts // 2), stream(seed, "robust_starts"))
    r_trials = r_viol = r_inf = 0
    r_excess = -np.inf
    for filt in (robust_solver, tube_solver):
        for sampler in ("worst_case", "uniform"):
            t, v, inf, _, _, ex = _campaign(filt, prob, r_starts, {"random": policies["random"]}, steps,
                                            lambda i, smp=sampler: LinearPlant(s, prob.W, smp, seed=i, X=prob.X))
            r_trials, r_viol, r_inf, r_excess = r_trials + t, r_viol + v, r_inf + inf, max(r_excess, ex)
    robust_rec = {**_guarantee("no violation of the robust filter under w ∈ W", r_trials, r_viol, r_inf, r_excess),
                  "filters": ["explicit", "shrinking tube (2.20)"], "samplers": ["worst_case", "uniform"],
                  "W": prob.W.bounds()[1].tolist()}

    # 3. a safe proposal is returned unchanged; 4. compiled as interpreted
    m = 100 if fast else 1000
    xs = _feasible_starts(solver, prob.X, m, stream(seed, "unchanged"))
    props = stream(seed, "proposals").uniform(-RANDOM_GAIN, RANDOM_GAIN, (m, 1))
    safe = np.array([solver.solve(x, u_learn=u).u for x, u in zip(xs, props)])
    again = np.array([solver.solve(x, u_learn=u).u for x, u in zip(xs, safe)])
    comp = np.array([compiled.solve(x, u_learn=u).u for x, u in zip(xs, props)])  # against ``safe``
    expl = np.array([explicit_solver.solve(x, u_learn=u).u for x, u in zip(xs, props)])
    unchanged = {"states": m, "max_abs_du": float(np.max(np.abs(again - safe))),
                 "modified_share": float(np.mean(np.abs(safe - props).ravel() > 1e-9))}

    # the example: unfiltered and filtered
    T = STEPS
    u_ex = np.array([proposal(k, s.dt) for k in range(T)])
    x_unf = [X0]
    for u in u_ex:
        x_unf.append(s.A @ x_unf[-1] + s.B @ u)
    x_unf = np.array(x_unf)
    example = simulate(SafetyFilterController(compiled, lambda x, k: proposal(k, s.dt)),
                       LinearPlant(s, prob.W, "zero"), X0, T)
    ex_u = example.u.ravel()

    timing = {"predictive_interpreted": _per_step_us(lambda x, u: solver.solve(x, u_learn=u), example.x[:-1], u_ex),
              "explicit_interpreted": _per_step_us(lambda x, u: explicit_solver.solve(x, u_learn=u), example.x[:-1], u_ex),
              "compiled": _per_step_us(lambda x, u: compiled.solve(x, u_learn=u), example.x[:-1], u_ex)}
    amp = _compare_ampyc(prob, s, example, u_ex, fast, timing["compiled"]["median"])
    nonlinear = _nonlinear(fast, seed)

    figs = [_figure(prob, x_unf, example, trajs, out / "safety_filter.png")]
    return {
        "problem": prob.source, "N": N, "K": K.tolist(), "qp_size": decl.size(), "robust_qp_size": robust.size(),
        "declare_s": declare_s, "build_s": build_s, "guarantee": guarantee, "robust": robust_rec,
        "unchanged": unchanged,
        "compiled": {"states": m, "max_abs_du": float(np.max(np.abs(comp - expl)))},
        "explicit_vs_predictive": {"states": m, "max_abs_du": float(np.max(np.abs(expl - safe))),
                                   "qp_size": explicit.size()},
        "unfiltered": {"leaves_X": bool(np.any(~prob.X.contains(x_unf, tol=1e-9))),
                       "max_theta_deg": float(np.rad2deg(x_unf[:, 0].max()))},
        "example": {"steps": T, "violations": example.violations(prob.X, prob.U),
                    "modified_steps": int(np.sum(np.abs(ex_u - u_ex.ravel()) > 1e-9)),
                    "max_theta_deg": float(np.rad2deg(example.x[:, 0].max()))},
        "time_per_step_us": timing, "ampyc": amp, "nonlinear": nonlinear,
        "choices": {"terminal_set": "maximal (robust) PI set of u = Kx (LQR, Q = I, R = 1) in X, U",
                    "W": "[-1e-3, 1e-3]^2 for the robust filter (ampyc's example has none)",
                    "solver": "explicit: warm-started DAQP; predictive: DAQP with proximal iterations (eps_prox 1e-6, "
                              "eta_prox 1e-14, primal_tol 1e-9): its cost is semidefinite",
                    "margin": "every set computed 1e-6 inside X and U (solver tolerances)",
                    "bad_proposal": "a NaN proposal is logged and replaced by K x before filtering"},
        "figures": figs,
    }


def _nonlinear(fast: bool, seed: int) -> dict:
    """The nonlinear filter of ampyc's segway NMPC OCP (x_N = 0, an equilibrium with u = 0 in U),
    N = 15, Euler as ampyc; a random policy twice the input bound from random feasible starts."""
    from casadi_rmpc.plants import ModelPlant
    from casadi_rmpc.runtime import InputPlanFallback
    from casadi_rmpc.sets import Box
    from casadi_rmpc.solvers import NLPSolver
    from casadi_rmpc.trajopt import SEGWAY_TRANSCRIPTION, safety_filter_nlp, segway_ocp

    ocp = segway_ocp(N=15)
    layout = safety_filter_nlp(ocp, SEGWAY_TRANSCRIPTION)
    solver = NLPSolver(layout.declaration)
    X, U = Box(*ocp.x_bounds), Box(*ocp.u_bounds)
    rng = stream(seed, "nonlinear")
    starts = []
    while len(starts) < (3 if fast else 30):
        x = rng.uniform(X.bounds()[0] * 0.8, X.bounds()[1] * 0.8)
        if solver.solve(x, u_learn=[0.0]).success:
            starts.append(x)
    trials = viol = stopped = fallbacks = 0
    lat = []
    for i, x0 in enumerate(starts):
        # an IPOPT failure falls back to the shifted previous plan, which recursive feasibility certifies
        ctl = SafetyFilterController(solver, lambda x, k, i=i: stream(seed, "nonlinear_policy", i, k).uniform(-10, 10, 1),
                                     fallback=InputPlanFallback(1, ocp.u_bounds), K=np.zeros((1, 2)))
        res = simulate(ctl, ModelPlant(ocp.system, ocp.dt, "euler"), x0, 40)
        v = res.violations(X, U)
        trials, viol = trials + len(res.u), viol + v["state"] + v["input"]
        stopped += 40 - len(res.u)
        fallbacks += sum(st.source.value == "fallback" for st in res.steps)
        lat.extend(res.latency_s.tolist())
    # safe proposals, certified independently: the same NLP with u_0 pinned to the proposal is
    # feasible (a plan starts with it); the filter must return them unchanged
    d, i0 = layout.declaration, np.asarray(layout.u_index)[0]
    du, certified, boundary_du = 0.0, 0, 0.0
    for x in starts:
        u_prop = rng.uniform(-3.0, 3.0, 1)
        lbz, ubz = d.lbz.copy(), d.ubz.copy()
        lbz[i0], ubz[i0] = u_prop, u_prop
        if not NLPSolver(dataclasses.replace(d, lbz=lbz, ubz=ubz)).solve(x, u_learn=u_prop).success:
            continue
        certified += 1
        du = max(du, float(np.max(np.abs(solver.solve(x, u_learn=u_prop).u - u_prop))))
        first = solver.solve(x, u_learn=rng.uniform(-10, 10, 1))  # on the boundary of the admissible inputs
        boundary_du = max(boundary_du, float(np.max(np.abs(solver.solve(x, u_learn=first.u).u - first.u))))
    return {"problem": "ampyc's segway NMPC OCP (trajopt.segway_ocp), N = 15, its cost replaced by |u_0 - u_L|^2",
            "guarantee": {**_guarantee("no bound violated by the filtered random policy", trials, viol, stopped, None),
                          "fallback_steps": fallbacks},
            "unchanged_max_abs_du": du, "unchanged_certified_proposals": certified,
            "boundary_proposal_max_abs_du": boundary_du,
            "boundary_note": "a proposal on the boundary of the admissible inputs (the filter's own answer to an unsafe "
                             "one) comes back within IPOPT's barrier offset, not exactly: the interior point cannot "
                             "end on a bound whose multiplier is zero",
            "time_per_step_us": stats_us(lat), "solver": "IPOPT (interpreted)"}


def _compare_ampyc(prob, s, example, u_ex, fast, ours_us) -> dict:
    amp = _load_ampyc()
    if amp is None:
        return {"installed": False, "agrees": None, "ratio": None}
    # ampyc's own closed loop of its example, and ours with its gain K (its ellipsoid inside our terminal set)
    # the sets themselves are compared: no solver margin here (ampyc has none), the same X, U
    XN = maximal_positive_invariant(s, amp.K, X=prob.X, U=prob.U).set
    ours_k = QPSolver(safety_filter(s, prob.X, prob.U, N=N, K=amp.K, terminal_set=XN, form="explicit", margin=0.0),
                      "daqp")
    ellipsoid = _check_ellipsoid(amp.P, amp.K, s, prob, XN)
    x, du, times, x_amp = np.array(X0), 0.0, [], [X0]
    for k in range(len(u_ex)):
        t = time.perf_counter()
        ua = amp.solve(x, u_ex[k])
        times.append(time.perf_counter() - t)
        if ua is None:
            break
        uo = ours_k.solve(x, u_learn=u_ex[k]).u
        du = max(du, float(np.max(np.abs(ua - uo))))
        x = s.A @ x + s.B @ ua
        x_amp.append(x)
    grid = grid_points(prob.X, 11 if fast else 31)
    only_amp = only_ours = 0
    for g in grid:
        a = amp.solve(g, np.zeros(1)) is not None
        o = ours_k.solve(g, u_learn=[0.0]).success
        only_amp += int(a and not o)
        only_ours += int(o and not a)
    t_amp = stats_us(times)
    return {"installed": True, "agrees": bool(du <= 1e-4 and only_amp == 0), "ratio": t_amp["median"] / ours_us,
            "closed_loop_max_abs_du": du, "closed_loop_steps": len(x_amp) - 1, "ampyc_time_per_step_us": t_amp,
            "grid_states": len(grid), "grid_only_ampyc": only_amp, "grid_only_ours": only_ours,
            "ampyc_ellipsoid": ellipsoid, "K_ampyc": amp.K.tolist()}


def _check_ellipsoid(P, K, s, prob, XN) -> dict:
    """Our own check of ampyc's terminal ellipsoid {x'Px <= 1}: invariance under A + BK (the
    largest eigenvalue of P^-1/2 A_K' P A_K P^-1/2), the constraints by support functions, and
    whether it lies in our terminal set (the maximal PI set of the same K contains every invariant
    set inside the constraints)."""
    Pinv = np.linalg.inv(P)
    L = np.linalg.cholesky(Pinv)
    AK = s.A + s.B @ K
    grow = float(np.max(np.linalg.eigvalsh(L.T @ AK.T @ P @ AK @ L)))
    h = lambda A: np.sqrt(np.einsum("ij,jk,ik->i", A, Pinv, A))  # noqa: E731 - support of the ellipsoid
    return {"invariance_eigenvalue": grow, "invariant": bool(grow <= 1.0 + 1e-9),
            "max_state_excess": float(np.max(h(prob.X.A) - prob.X.b)),
            "max_input_excess": float(np.max(h(prob.U.A @ K) - prob.U.b)),
            "max_excess_over_our_terminal_set": float(np.max(h(XN.A) - XN.b))}


def _figure(prob, x_unf, example, trajs, path):
    import matplotlib.pyplot as plt

    fig, (ax, ax_u) = plt.subplots(1, 2, figsize=(10, 4))
    deg = np.rad2deg
    prob.X.affine_map(np.rad2deg(1.0) * np.eye(2)).plot(ax, fill=False, color="grey", ls=":", label="X")
    ax.plot(deg(x_unf[:, 0]), deg(x_unf[:, 1]), "r--", label="u_L unfiltered")
    ax.plot(deg(example.x[:, 0]), deg(example.x[:, 1]), "b-", label="u_L filtered")
    for name, x in trajs.items():
        ax.plot(deg(x[:, 0]), deg(x[:, 1]), lw=0.8, alpha=0.6, label=f"{name} policy, filtered")
    ax.set_xlabel("θ [deg]")
    ax.set_ylabel("θ̇ [deg/s]")
    ax.legend(fontsize=7)
    ax.set_title("ampyc's sim_SF: the safety filter keeps the state in X")
    k = np.arange(len(example.u))
    ax_u.step(k, [d["u_learn"][0] for d in (st.detail for st in example.steps)], where="post", color="r", ls="--",
              label="proposed u_L")
    ax_u.step(k, example.u[:, 0], where="post", color="b", label="applied (filtered)")
    ax_u.axhline(2.0, color="grey", ls=":")
    ax_u.axhline(-2.0, color="grey", ls=":")
    ax_u.set_xlabel("step")
    ax_u.legend(fontsize=7)
    return plotting.save(fig, path)
