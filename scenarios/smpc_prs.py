"""Beyond the text: stochastic MPC with probabilistic reachable sets (indirect feedback, Hewing,
Wabersich & Zeilinger 2020; recovery initialization, Hewing & Zeilinger 2018), side by side with
ampyc's sim_SMPC.

The problem is ampyc's (``formulations.problems.pendulum_smpc``): Gaussian noise of covariance
5e-4 I, N = 10, 40 steps from x_0 = (20°, 30°). ``formulations.stochastic_mpc`` is declared once;
the tightenings of the PRS (``sets.prs_tightening``) and the nominal state are parameters.

1. The PRS themselves: e_k sampled from its own dynamics, the share outside each kind's set at
   every k (Gaussian ellipsoid and half-space: exactly p; Cantelli, Chebyshev: below p).
2. The guarantee, where it bites: a reference beyond the bound θ <= 30° (x_r = 40°) keeps the
   nominal state on the tightened boundary; the indirect-feedback SMPC with Gaussian half-space
   tightenings at p = 0.1 over 1000 runs of 40 steps (full mode): each row's violation rate, its
   run-clustered interval (the steps of one run are correlated; the claim holds when p is not
   below it), and no infeasible step (recursive feasibility under unbounded noise). The distribution-free kinds and recovery initialization
   are reported beside it.
3. ampyc's example with ampyc's own tube gain and cost (its SDP), joint Gaussian ellipsoid PRS
   and z_N = 0: our tightenings against its ``compute_prs``, its IndirectFeedbackSMPC (cvxpy)
   against ours on the same noise, time per step. (ampyc's notebook propagates its IF loop with
   the recovery loop's x and u, a copy slip; both controllers here run in our loop.)
4. Non-Gaussian samples for a Gaussian PRS are refused (``sets.noise_covariance``).
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from casadi_rmpc import plotting
from casadi_rmpc.codegen import compile_solver
from casadi_rmpc.errors import InconsistentDataError
from casadi_rmpc.experiments.claims import Claim
from casadi_rmpc.experiments.montecarlo import clustered_interval, guarantee_record, wilson_interval
from casadi_rmpc.experiments.seeds import seed_sequence, stream
from casadi_rmpc.formulations import constraint_tightening_smpc, stochastic_mpc
from casadi_rmpc.formulations.problems import PENDULUM_SMPC_NOISE_COV, pendulum_rmpc_smpc, pendulum_smpc
from casadi_rmpc.plants import LinearPlant, MapPlant
from casadi_rmpc.runtime import MPCController, StochasticMPCController, run_loop, simulate
from casadi_rmpc.sets import PRS_KINDS, noise_covariance, prs_tightening
from casadi_rmpc.solvers import QPSolver
from casadi_rmpc.timing import stats_us

SUMMARY = "Beyond the text: stochastic MPC with probabilistic reachable sets (indirect feedback, recovery init.; ampyc's sim_SMPC)"
CLAIMS = (
    Claim("chance_constraint_holds", "indirect-feedback SMPC at p = 0.1: each row's closed-loop violation rate "
          "is not above p (p not below its run-clustered interval) with the state on the tightened boundary",
          "guarantee/holds", kind="guarantee"),
    Claim("recursively_feasible", "indirect-feedback SMPC: every step feasible under unbounded Gaussian noise",
          "guarantee/infeasible_steps", "equals", 0, kind="guarantee"),
    Claim("ct_smpc_recursively_feasible", "constraint-tightening SMPC (Kouvaritakis & Cannon): every step feasible "
          "under uniform and vertex noise in W", "constraint_tightening/infeasible_steps", "equals", 0, kind="guarantee"),
    Claim("ct_smpc_chance_constraint", "constraint-tightening SMPC: the violation rate is not above p",
          "constraint_tightening/holds", kind="guarantee"),
    Claim("ct_faster_than_ampyc", "constraint-tightening SMPC: at least 30x less time per step than ampyc's",
          "constraint_tightening/ampyc/ratio", "at_least", 30.0),
    Claim("prs_contain_the_error", "each PRS contains e_k with probability >= 1 - p (sampled, every k, every kind)",
          "prs/all_holds", kind="guarantee"),
    Claim("non_gaussian_refused", "uniform samples are refused for a Gaussian PRS", "non_gaussian/refused",
          kind="guarantee"),
    Claim("same_tightening_as_ampyc", "our Gaussian-ellipsoid tightenings equal ampyc's compute_prs",
          "ampyc/tightening_max_abs_diff", "at_most", 1e-9),
    Claim("same_closed_loop_as_ampyc", "with ampyc's gain, cost and tightenings, ampyc's inputs on its example "
          "(its cvxpy problem solved to 1e-10 by Clarabel; its default solve is off by up to 1e-4)",
          "ampyc/closed_loop_max_abs_du_vs_accurate_ampyc", "at_most", 1e-6),
    Claim("faster_than_ampyc", "at least 30x less time per step than ampyc's SMPC", "ampyc/ratio", "at_least", 30.0),
)
N, STEPS, P_VIOLATION = 10, 40, 0.1
X0 = np.deg2rad([20.0, 30.0])
X_REF = np.deg2rad([40.0, 0.0])  # beyond θ <= 30°: the nominal rides the tightened bound


def _u_ref(prob) -> np.ndarray:
    """The input that holds x_r at rest: (I - A) x_r = B u."""
    s = prob.system
    return np.linalg.lstsq(s.B, (np.eye(2) - s.A) @ X_REF, rcond=None)[0]


def _noise(seed, run, T):
    return stream(seed, "noise", run).multivariate_normal(np.zeros(2), PENDULUM_SMPC_NOISE_COV, T)


def _plant(s, ws):
    k = [0]

    def f(x, u):
        w = ws[k[0]]
        k[0] += 1
        return s.A @ x + s.B @ u + w

    return MapPlant(f, s.nx)


def _closed_loops(solver, tight, variant, prob, runs, seed, **params):
    """Closed loops from x_0: per run the violations of each row of X, infeasible steps, latency.

    What the PRS bounds: each row's P(h'x_t > b) <= p for a half-space kind, P(x_t ∉ X) <= p
    (any row) for an ellipsoid kind; ``rate`` is that quantity (the worst row, or any row) and
    ``ci95`` its run-clustered interval (``montecarlo.clustered_interval``, Bonferroni-widened
    over the rows for a half-space kind): the steps of one run are not independent trials."""
    from scipy.stats import norm

    rows = prob.X.n_constraints
    per_row, any_row, infeasible, resets = np.zeros((runs, rows)), np.zeros(runs), 0, 0
    trajs, lat = [], []
    for r in range(runs):
        ctl = StochasticMPCController(solver, tight, variant, **params)
        res = run_loop(ctl, _plant(prob.system, _noise(seed, r, STEPS)), STEPS, x0=X0)
        infeasible += len(res.u) - res.feasible_steps + STEPS - len(res.u)
        over = res.x[1:] @ prob.X.A.T > prob.X.b
        per_row[r], any_row[r] = over.sum(axis=0), over.any(axis=1).sum()
        resets += ctl.resets
        lat.extend(res.latency_s.tolist())
        if r < 20:
            trajs.append(res.x)
    trials = runs * STEPS
    if tight.kind.endswith("halfspace"):
        z = float(norm.ppf(1.0 - 0.025 / rows))
        worst = int(np.argmax(per_row.sum(axis=0)))
        counts, what = per_row[:, worst], f"row {worst} of X (the most violated)"
    else:
        z, counts, what = 1.959964, any_row, "any row of X"
    lo, hi = clustered_interval(counts, STEPS, z=z)
    return {"runs": runs, "trials": trials, "violations": int(counts.sum()), "rate": float(counts.sum() / trials),
            "ci95": [lo, hi], "rate_of": what, "z": z,
            "rate_per_row": (per_row.sum(axis=0) / trials).tolist(), "rate_any_row": float(any_row.sum() / trials),
            "wilson95_if_steps_were_independent": list(wilson_interval(int(counts.sum()), trials)),
            "infeasible_steps": infeasible, "resets": resets, "latency_us": stats_us(lat)}, trajs


def _prs_check(prob, K, samples, seed) -> dict:
    """Share of sampled errors outside each kind's PRS (per row of X for the half-space kinds):
    at most p each. Every sampled path of e is tested at one time k drawn uniformly from
    1..STEPS, so the samples are independent (the same path at several k is not) and the share
    estimates the average over k of P(e_k outside). The Gaussian sets hold with equality, so the
    Wilson interval is Bonferroni-widened over the 10 shares tested."""
    from scipy.stats import norm

    z = float(norm.ppf(1.0 - 0.025 / 10))
    s = prob.system
    out, ok = {}, True
    AK = s.A + s.B @ K
    E = np.zeros((samples, 2))
    W = stream(seed, "prs").multivariate_normal(np.zeros(2), PENDULUM_SMPC_NOISE_COV, (STEPS, samples))
    errs = []
    for k in range(STEPS):
        E = E @ AK.T + W[k]
        errs.append(E.copy())
    at = stream(seed, "prs_times").integers(1, STEPS + 1, samples)  # one time per path
    e = np.array([errs[k - 1][i] for i, k in enumerate(at)])
    for kind in PRS_KINDS:
        t = prs_tightening(s, K, prob.X, prob.U, PENDULUM_SMPC_NOISE_COV, P_VIOLATION, STEPS, kind=kind)
        if kind.endswith("ellipsoid"):
            inv = np.array([np.linalg.inv(t.covariances[k]) for k in at])
            counts = np.array([np.sum(np.einsum("ij,ijk,ik->i", e, inv, e) > t.quantile ** 2)])
        else:  # each row of X on its own
            counts = np.sum(e @ prob.X.A.T > t.state[at], axis=0)
        n = samples
        rows = [wilson_interval(int(c), n, z=z) for c in counts]
        out[kind] = {"share_outside": (counts / n).tolist(), "ci_low": [lo for lo, _ in rows],
                     "holds": bool(all(lo <= P_VIOLATION for lo, _ in rows))}
        ok &= out[kind]["holds"]
    return {**out, "samples": samples, "steps": STEPS, "bonferroni_z": z, "all_holds": bool(ok)}


def run(fast: bool, seed: int, out: Path) -> dict:
    prob = pendulum_smpc()
    s = prob.system
    K, P = s.lqr(prob.Q, prob.R)
    runs = 30 if fast else 1000  # full mode: 1000 x 40 = 40 000 closed-loop steps per case
    prs = _prs_check(prob, K, 4000 if fast else 40000, seed)

    # 2. the guarantee on the tightened boundary
    t0 = time.perf_counter()
    cases, trajs = {}, {}
    for kind in ("gaussian_halfspace", "gaussian_ellipsoid", "cantelli_halfspace", "chebyshev_ellipsoid"):
        tight = prs_tightening(s, K, prob.X, prob.U, PENDULUM_SMPC_NOISE_COV, P_VIOLATION, STEPS + N, kind=kind)
        decl = stochastic_mpc(s, K, prob.X, prob.U, N=N, Q=prob.Q, R=prob.R, P=P, terminal="invariant",
                              tightening=tight)
        solver = compile_solver(decl, out / "codegen") if kind == "gaussian_halfspace" else QPSolver(decl)
        if not solver.solve(X0, z_nominal=X0, **tight.window(0, N), x_ref=X_REF, u_ref=_u_ref(prob)).success:
            cases[f"{kind}/indirect_feedback"] = {"feasible_at_x0": False}  # too conservative a PRS for x_0
            continue
        for variant in ("indirect_feedback", "recovery_initialization"):
            if kind != "gaussian_halfspace" and variant == "recovery_initialization":
                continue
            rec, tr = _closed_loops(solver, tight, variant, prob, runs, seed, x_ref=X_REF, u_ref=_u_ref(prob))
            cases[f"{kind}/{variant}"] = rec
            trajs[f"{kind}/{variant}"] = tr
    campaign_s = time.perf_counter() - t0
    main = cases["gaussian_halfspace/indirect_feedback"]
    guarantee = guarantee_record(f"P(h'x_t > b) <= p = {P_VIOLATION} for every row of X in closed loop (indirect "
                                 "feedback, Gaussian half-space PRS)", main["trials"], main["violations"],
                                 main["ci95"][0] <= P_VIOLATION, ci95=main["ci95"],
                                 **{k: v for k, v in main.items() if k not in ("trials", "violations", "rate", "ci95")})

    # 4. non-Gaussian samples for a Gaussian PRS
    uniform = stream(seed, "uniform").uniform(-1.0, 1.0, (2000, 2))
    try:
        noise_covariance(uniform, "gaussian_halfspace")
        refused = False
    except InconsistentDataError:
        refused = True
    non_gaussian = {"refused": refused, "distribution_free_accepts": bool(
        np.allclose(noise_covariance(uniform, "cantelli_halfspace"), np.cov(uniform, rowvar=False)))}

    amp = _compare_ampyc(prob, seed, fast, out)
    ct = _constraint_tightening(fast, seed, out)
    figs = [_figure(prob, trajs, out / "smpc.png")]
    return {
        "problem": prob.source, "N": N, "p": P_VIOLATION, "steps_per_run": STEPS, "x_ref_deg": np.rad2deg(X_REF).tolist(),
        "K": K.tolist(), "prs": prs, "cases": cases, "guarantee": guarantee, "campaign_time_s": campaign_s,
        "non_gaussian": non_gaussian, "ampyc": amp, "constraint_tightening": ct,
        "choices": {"K": "LQR (Q = I, R = 10) for our cases; ampyc's SDP gain for the side by side",
                    "terminal": "maximal PI set of A + BK in the stationary tightening (ampyc: z_N = 0)",
                    "violation": "per row of X for the half-space PRS (what it bounds), any row for an ellipsoid",
                    "criterion": "the claim holds when p is not below the run-clustered 95 % interval of the rate "
                                 "(Bonferroni over the rows): no evidence that the rate exceeds p"},
        "figures": figs,
    }


def _constraint_tightening(fast: bool, seed: int, out: Path) -> dict:
    """The third variant on its own example (ampyc's sim_RMPC_SMPC: w uniform on a box, N = 6)."""
    prob = pendulum_rmpc_smpc()
    s = prob.system
    K, P = s.lqr(prob.Q, prob.R)
    decl, offsets = constraint_tightening_smpc(s, K, prob.W, prob.X, prob.U, N=6, Q=prob.Q, R=prob.R, p=P_VIOLATION, P=P)
    solver = compile_solver(decl, out / "codegen")  # the real-time backend
    x0 = np.deg2rad([20.0, -5.0])
    runs = 20 if fast else 250
    counts, infeasible = [], 0
    for sampler in ("uniform", "vertex"):
        for r in range(runs):
            res = simulate(MPCController(solver, **offsets), LinearPlant(s, prob.W, sampler, seed=seed_sequence(seed, sampler, r),
                                                                         X=prob.X), x0, STEPS)
            infeasible += STEPS - res.feasible_steps
            if sampler == "uniform":  # the chance constraint is about the uniform noise
                counts.append(int(np.sum(~prob.X.contains(res.x[1:], tol=0.0))))
    lo, hi = clustered_interval(counts, STEPS)
    rate_ = sum(counts) / (runs * STEPS)
    return {"problem": prob.source, "N": 6, "p": P_VIOLATION, "runs_per_sampler": runs, "trials": runs * STEPS,
            "violations": int(sum(counts)), "rate": rate_, "ci95": [lo, hi], "holds": bool(lo <= P_VIOLATION),
            "infeasible_steps": infeasible, "samplers": ["uniform (rate)", "vertex (feasibility)"],
            "note": "the stage-1 back-off (1 - p)^(1/n) W: w uniform on the box W lies in it with probability 1 - p",
            "ampyc": _ampyc_ct(prob, solver, offsets, x0, seed, fast)}


def _ampyc_ct(prob, solver, offsets, x0, seed, fast) -> dict:
    """ampyc's ConstraintTighteningSMPC on its own sim_RMPC_SMPC, in our loop on the same vertex
    noise: its feasibility, its violations, time per step against ours."""
    try:
        from ampyc.controllers import ConstraintTighteningSMPC
        from ampyc.params import RMPCSMPCParams
        from ampyc.systems import LinearSystem
    except ImportError:
        return {"installed": False, "agrees": None, "ratio": None}
    params = RMPCSMPCParams()
    ctrl = ConstraintTighteningSMPC(LinearSystem(params.sys), params.ctrl, 1.0 - P_VIOLATION)
    s = prob.system
    t_amp, t_ours, infeasible, viol, visited = [], [], 0, 0, []
    for r in range(2 if fast else 10):
        ws = prob.W.vertices[stream(seed, "ct_ampyc", r).integers(len(prob.W.vertices), size=STEPS)]
        x = x0.copy()
        for t in range(STEPS):
            visited.append(x.copy())
            t1 = time.perf_counter()
            u, _, err = ctrl.solve(x, additional_parameters={}, verbose=False)
            t_amp.append(time.perf_counter() - t1)
            if err is not None:
                infeasible += 1
                break
            u = np.atleast_1d(np.asarray(u, float)[:, 0])
            viol += int(not prob.U.contains(u, tol=1e-9))
            x = s.A @ x + s.B @ u + ws[t]
            viol += int(not prob.X.contains(x, tol=1e-9))
    for x in visited:  # ours on the same states, in a loop of its own (a controller's steady state)
        t1 = time.perf_counter()
        solver.solve(x, **offsets)
        t_ours.append(time.perf_counter() - t1)
    ta, to = stats_us(t_amp), stats_us(t_ours)
    return {"installed": True, "agrees": bool(infeasible == 0), "ratio": ta["median"] / to["median"],
            "ampyc_time_per_step_us": ta, "ours_time_per_step_us": to, "ampyc_infeasible_steps": infeasible,
            "ampyc_violations_under_vertex_noise": viol,
            "note": "ampyc leaves the stage-0 input unconstrained; ours bounds it (the applied input must lie in U)"}


class _Ampyc:
    """ampyc's IndirectFeedbackSMPC with its own compute_prs (gain, cost P, tightenings)."""

    def __init__(self):
        from ampyc.controllers import IndirectFeedbackSMPC
        from ampyc.params import SMPCParams
        from ampyc.systems import LinearSystem
        from ampyc.utils import compute_prs

        self.params = SMPCParams()
        self.sys = LinearSystem(self.params.sys)
        self.x_tight, self.u_tight, _, _, self.P, self.K = compute_prs(self.sys, 1.0 - P_VIOLATION, STEPS + N)
        self.ctrl = IndirectFeedbackSMPC(self.sys, self.params.ctrl, self.P, self.K)

    def solve(self, x, z, t, accurate: bool = False):
        extra = {"x_tight": self.x_tight[:, t:t + N], "u_tight": self.u_tight[:, t:t + N], "z_0": z}
        opts = {"solver": "CLARABEL", "options": {"tol_gap_abs": 1e-10, "tol_gap_rel": 1e-10, "tol_feas": 1e-10}} \
            if accurate else {}
        u, zs, err = self.ctrl.solve(np.asarray(x, float), additional_parameters=extra, verbose=False, **opts)
        return (None, None) if err is not None else (float(np.asarray(u)[0, 0]), np.asarray(zs)[:, 1])


def _compare_ampyc(prob, seed, fast, out) -> dict:
    try:
        amp = _Ampyc()
    except ImportError:
        return {"installed": False, "agrees": None, "ratio": None}
    s = prob.system
    K, P = np.asarray(amp.K, float), np.asarray(amp.P, float)
    tight = prs_tightening(s, K, prob.X, prob.U, PENDULUM_SMPC_NOISE_COV, P_VIOLATION, STEPS + N, kind="gaussian_ellipsoid")
    cols = amp.x_tight.shape[1]
    t_diff = max(float(np.max(np.abs(tight.state[:cols].T - amp.x_tight))),
                 float(np.max(np.abs(tight.input[:cols].T - amp.u_tight))))
    ours = compile_solver(stochastic_mpc(s, K, prob.X, prob.U, N=N, Q=prob.Q, R=prob.R, P=P, terminal="origin"),
                          out / "codegen")
    du, du_accurate, t_amp, t_ours, infeasible = 0.0, 0.0, [], [], 0
    for r in range(2 if fast else 10):
        ws = _noise(seed, 10_000 + r, STEPS)
        x, z = X0.copy(), X0.copy()
        for t in range(STEPS):  # ampyc's loop; at each step both solve for its (x, z, t)
            t1 = time.perf_counter()
            ua, za = amp.solve(x, z, t)
            t_amp.append(time.perf_counter() - t1)
            t1 = time.perf_counter()
            sol = ours.solve(x, z_nominal=z, **tight.window(t, N))
            t_ours.append(time.perf_counter() - t1)
            if ua is None or not sol.success:
                infeasible += 1
                break
            du = max(du, abs(ua - float(sol.u[0])))
            ua_acc, _ = amp.solve(x, z, t, accurate=True)  # who is right: ampyc's problem solved to 1e-10
            du_accurate = max(du_accurate, abs(ua_acc - float(sol.u[0])))
            z = za
            x = s.A @ x + s.B @ np.array([ua]) + ws[t]
    ta, to = stats_us(t_amp), stats_us(t_ours)
    return {"installed": True, "agrees": bool(t_diff <= 1e-9 and du_accurate <= 1e-6 and infeasible == 0),
            "ratio": ta["median"] / to["median"], "tightening_max_abs_diff": t_diff, "closed_loop_max_abs_du": du,
            "closed_loop_max_abs_du_vs_accurate_ampyc": du_accurate,
            "infeasible": infeasible, "ampyc_time_per_step_us": ta, "ours_time_per_step_us": to,
            "notebook_slip": "sim_SMPC propagates its indirect-feedback loop with the recovery loop's x and u"}


def _figure(prob, trajs, path):
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(11, 4))
    for ax, key in zip(axes, ("gaussian_halfspace/indirect_feedback", "cantelli_halfspace/indirect_feedback")):
        for x in trajs[key]:
            ax.plot(np.rad2deg(x[:, 0]), lw=0.6, alpha=0.5, color="C0")
        ax.axhline(30.0, color="r", ls="--", label="θ <= 30°")
        ax.axhline(np.rad2deg(X_REF[0]), color="grey", ls=":", label="reference 40°")
        ax.set_title(key.replace("/", ", "), fontsize=9)
        ax.set_xlabel("step")
        ax.set_ylabel("θ [deg]")
        ax.legend(fontsize=7)
    fig.suptitle(f"SMPC at p = {P_VIOLATION}: the state rides the tightened bound; violations at the PRS's rate")
    return plotting.save(fig, path)
