"""E24 — §9.4.2: cup-and-ball catches in MuJoCo with V̂(n) learned from n camera-noise samples
(Fig. 9.4: 46.9% of 1000 roll-outs at n = 50, 68.3% at n = 2000).

1. The swing-up of E22: NLP (9.3) solved once by IPOPT, applied with its TVLQR feedback.
2. E_tr, as the text builds it (Fig. 9.2): the bounding box of the relative position at i = N
   over calibration swing-ups (seeds of their own); E from (9.5).
3. For each n: n static camera samples (the noise of E23), V̂(n) the (1 - ε) truncated-normal
   confidence support of Ch. 7 (7.23); the sets (9.9)-(9.11) and ê_0 (9.14) for it.
4. (9.12) declared once and compiled once (the real-time backend); every V̂(n) and every step of
   the shrinking horizon is a parameter update of that one solver.
5. Roll-outs through ``run_campaign`` (``casadi_rmpc.algorithms.kendama``): per n and per variant, the same
   seeds (initial states, perturbations and camera noise shared across n: a paired comparison).

Design choices: ``ours`` (the text's (9.12)-(9.14)) for every cell, and ``author_code`` (the
author's code's: the propagated nominal shifted by 0.6 of R^con, ê_0 from the first measurement,
its cost; ``kendama.author_code``) with the author's V̂(n), post-swing-up and end to end.

Supports: ``ch7``, the Ch. 7 estimate (7.23) from n samples (ours), for every variant; ``author``,
the construction of the author's public code (``learning.author_support``: the first n - 2
samples of one 20 000-sample record plus the record's extremes, bootstrap bounds ± 3.08 σ), for
the end-to-end variants. Per n, each case is paired with the smallest n (McNemar's exact test on
the roll-outs that differ), and reports V̂(n), the tightened input box Ū (9.9b) and the commanded
relative z velocity at T: why the rate moves, or does not.

Variants: the start (``end_to_end``: swing-up and catch in one MuJoCo episode; ``post_swingup``:
the author's simulation's random post-swing-up state) x the catch (``text``: e measured from the
cup's target site, the cup stops after T, as the author's simulation; ``soft``: ours, e measured
from the ball's resting position on the lips, the cup follows the falling ball after T, then
decelerates; see ``casadi_rmpc.algorithms.kendama``). The text's configuration is end_to_end / text.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from casadi_rmpc import plotting
from casadi_rmpc.algorithms import kendama as kd
from casadi_rmpc.codegen import compile_solver
from casadi_rmpc.experiments.claims import Claim
from casadi_rmpc.experiments.montecarlo import rate, run_campaign
from casadi_rmpc.experiments.seeds import seed_sequence, stream
from casadi_rmpc.learning import author_support, box_sample_count, box_violation_tail, confidence_support, sample_box
from casadi_rmpc.plants import Camera, CupBallPlant
from casadi_rmpc.plants.cup_ball import CommandGain
from casadi_rmpc.runtime import PlanController, run_loop
from casadi_rmpc.sets import Box
from casadi_rmpc.trajopt import MultipleShooting, TrajectoryOptimizer
from casadi_rmpc.trajopt.problems import hover_guess, swingup_ocp, x_init

from .s9_3_3_camera_noise_histogram import SIGMA

SUMMARY = "§9.4.2: output-feedback tube MPC catches in MuJoCo, catch rate vs noise samples n (Fig. 9.4)"
CLAIMS = (
    Claim("text_rate_at_n_max", "Fig. 9.4: 68.3% of 1000 roll-outs catch at n = 2000 (the text's configuration reaches it)", "claims/goal_text_rate_at_n_max"),
    Claim("rate_rises_with_n", "Fig. 9.4: the catch rate rises with n (46.9% at n = 50), beyond the intervals", "claims/rate_rises_with_n"),
    Claim("rate_rises_with_n_author", "with the author's V̂(n) construction and the author's code's design choices, in its own setting (post-swing-up, the cup stops after T), the catch rate rises from the smallest to the largest n beyond the intervals, paired test significant", "claims/rate_rises_with_n_author"),
    Claim("trial_failures_end_to_end", "Def. 9.1 trial failures end to end at most 1% at every n (the issue's goal; the text's 4.3%), E_tr calibrated to miss at most 1% of the e_0 with 99% confidence", "claims/trial_failures_end_to_end_at_most_1pct"),
    Claim("beats_author_simulation", "more than the author's own simulation (42.3%) on the author's criterion after the swing-up", "claims/beats_author_simulation"),
    Claim("no_campaign_crash", "every roll-out of the campaign completes and is counted", "claims/no_campaign_crash", kind="guarantee"),
)
USES_MUJOCO = True
N_GRID = (50, 100, 200, 500, 1000, 2000)
EPSILON = 0.05
TEXT_RATES = {50: 0.469, 2000: 0.683}
AUTHOR_SIM_RATE = 0.423  # the author's simulation, unmodified, on MuJoCo 4.0.1 (issue 13), post-swing-up start
VARIANTS = (("end_to_end", "text"), ("end_to_end", "soft"), ("post_swingup", "text"), ("post_swingup", "soft"))
PRIMARY = "end_to_end/text"
#: the author's construction runs on the end-to-end variants (its record: one set of 20 000 samples)
AUTHOR_VARIANTS = (("end_to_end", "text"), ("end_to_end", "soft"))
#: the author's V̂(n) with the author's code's design choices (``kendama.author_code``) and its
#: geometry (variant "author": e from the cup body's origin, the cup stops after T), in the
#: author's own setting (post-swing-up start) and end to end
AUTHOR_CODE_VARIANTS = (("post_swingup", "author"), ("end_to_end", "author"))
AUTHOR_CODE_CELL = "post_swingup/author/author/author_code"
AUTHOR_RECORD = 20_000
#: Fig. 9.2's E_tr is the bounding box of m calibration swing-ups. Distribution-free (the scenario
#: approach, ``learning.scenario``): the box of m samples misses more than ε of the swing-ups' e_0
#: with probability <= Σ_{i<4} C(m, i) ε^i (1 - ε)^{m-i}; m is the smallest count that makes this
#: <= β, so Def. 9.1's e_0 failures are <= ε = 1 % with confidence 1 - β = 99 % (m = 1001; the
#: expected share outside is <= 4 / (m + 1) = 0.4 %). 399, the count before, gave <= 1 % only in
#: expectation: its box misses more than 1 % with probability 0.43.
CALIBRATION_EPSILON, CALIBRATION_BETA = 0.01, 0.01
CALIBRATION_SWINGUPS = box_sample_count(CALIBRATION_EPSILON, CALIBRATION_BETA, 2)
CHOICES = {
    "model": "(9.4) with A = I, B = dt I, dt = 0.01 s; u = cup velocity - the ball's predicted mean velocity over "
             "the step (free fall from its velocity at the catch's start, Assumption 9.3); W = {0} ((9.18) ignores it)",
    "gains": "K = -29.65 I, L = diag(0.25, 0.267) (the author's simulation; the text leaves them open)",
    "weights": "(9.18): Q = 500 I, R = 0.4 I, |u| <= 8 m/s, T = 25; terminal ē_T = 0 (its cost is then zero)",
    "E_tr": f"bounding box of e at i = N over {CALIBRATION_SWINGUPS} calibration swing-ups with TVLQR (Fig. 9.2's "
            "procedure; the text's count is open: the smallest m whose box misses at most "
            f"{CALIBRATION_EPSILON:.0%} of the swing-ups' e_0 with confidence {1 - CALIBRATION_BETA:.0%}, by the "
            "scenario approach, learning.box_sample_count; the expected share outside is <= 4 / (m + 1)); "
            "post_swingup: the author's initial-error box [-0.3492, -0.3158] x [-0.2457, -0.2095] m, which the "
            "text prints as [-0.316, 0.349] x [-0.2095, 0.2457] (the same magnitudes, signs garbled)",
    "E": "(9.5) from E_tr",
    "9.14": "as printed, ê_0 ∈ -(R^est ⊖ E) is empty; with E_tr for E it is the set of a-priori estimates whose "
            "initial error lies in R^est for every e_0 ∈ E_tr; its point nearest the origin (1-norm)",
    "observer": "ê⁺ = ê + B u + L (y - ê) (§9.3.2's prediction form), started at ê_0 of (9.14)",
    "noise": "E23's camera: 60 FPS, read at 100 Hz, truncated normal (9.15) with μ = 0, σ = 0.05/3 m, k = 3; a "
             "stale frame is moved to the present by the ball's predicted free-fall displacement (known time stamp)",
    "V_hat": f"ch7: Ch. 7 truncated-normal confidence support (7.23), ε = {EPSILON} (open in the text), one sample "
             "set per n (the text's procedure); author: the author's code's construction (learning.author_support, "
             f"conf = 0.9975, k = 3.08, 1000 bootstraps) from the first n - 2 samples of one {AUTHOR_RECORD}-sample "
             "record plus that record's extremes (data beyond the n samples, as the author's code does)",
    "author_code": "cells '/author_code': the author's code's choices where the text leaves the design open or "
                   "ours differs (kendama.author_code): ē propagated from ē_0 = ê_0 - 0.6 v(R^con); ê_0 the point of "
                   "(Y_0 ⊕ -V̂) ⊖ R^est nearest y_0; nominal box γ̂; cost + k² R on late inputs, 50 I on input rates, "
                   "diag(50, 500) on ū_0 - the measured relative velocity; its trial failure: e_t - ē_t ∉ "
                   "R^est ⊕ R^con (the code's own check). Same sets, K, L, post-catch phase and success criterion",
    "paired": "per case, against the smallest n of the same support and variant: gained / lost = roll-outs that "
              "catch only at n / only at the smallest n, p = McNemar's exact two-sided test on those",
    "sets": "mRPI outer ε-approximations (ε = 1e-4) of (9.10), (9.11); all sets are boxes, so every V̂(n) is a "
            "parameter update of the one compiled (9.12)",
    "servo": "the cup's velocity command tracked by a 4 ms first-order servo on the force-actuated MJCF",
    "infeasible": "a logged fault and a Trial Failure (P1/P2); the input is the latest feasible plan's "
                  "ū_s + K(ê - ē_s), or K ê, clipped to U",
    "cup_point": "text: e = the cup's target site (0.05 m below the cup body: where E22 aims the ball, where the "
                 "author's criterion is measured) - the ball centre; soft: e = the resting ball centre's position "
                 "(0.0277 m below the cup body) - the ball centre; author: e = the cup body's origin - the ball "
                 "centre (the author's code's ball_to_cup; its initial-error box is in these coordinates)",
    "post_catch": "text and author: the cup stops after T (the author's simulation); soft (ours): the cup keeps the ball's "
                  "free-fall velocity and closes the gap to the resting offset with a 30 ms time constant "
                  "(at most 15 steps), then decelerates at 3 m/s² per axis",
    "success": "the text's: at the end of the 1 s roll-out the ball rests on the cup (|e - (0, 0.0277)| <= 1 cm "
               "per axis, relative speed <= 0.1 m/s); the author's: the ball never falls more than 0.3 m below "
               "the target site within the 1 s",
    "trial_failure": "Def. 9.1: e_t ∉ E for some t <= T, or (9.12) infeasible at some step",
    "post_swingup_string": "the string's limit is switched off (the author's offsets put the ball 0.45-0.48 m from "
                           "its anchor, beyond its 0.43 m). The author's simulation keeps it on, and its rise with n "
                           "comes from that: run here (benchmarks/peer_author_kendama.py) it catches more at n = 2000 "
                           "than at n = 50 with the limit on, and equally often with it off",
    "feedforward": "the cup's command adds the ball's predicted mean velocity over the step (Assumption 9.3); the "
                   "author's code adds the simulator's current ball velocity (catch_rollout(feedforward='measured'))",
    "common_random_numbers": "roll-out r draws the same initial state, perturbation and camera noise for every n, "
                             "support and variant",
}


def _swingup(plant):
    ocp = swingup_ocp(plant.cup_mass, plant.ball_mass)
    opt = TrajectoryOptimizer(ocp, MultipleShooting("rk4"))
    traj = opt.solve(x_init(), us=hover_guess(plant.cup_mass, plant.ball_mass))
    if not traj.success:
        raise RuntimeError(f"the swing-up NLP was not solved: {traj.solution.status}")
    gains = opt.tvlqr_gains(traj, np.diag([10.0, 10.0, 10.0, 1.0, 1.0, 1.0]), 1e-2 * np.eye(2))
    return kd.SwingUpPlan(traj.u, traj.x, gains, ocp.u_bounds), traj


def _calibrate_e_tr(plant, plan, count: int, seed: int):
    """Fig. 9.2's E_tr: the box of e at i = N over ``count`` perturbed swing-ups, per variant."""
    rng = stream(seed, 92)
    es = []
    for _ in range(count):
        dx0, gain = kd.swingup_perturbation(rng)
        plant.model.tendon_limited[:] = 1
        run_loop(PlanController(plan.u, plan.x, plan.gains, plan.u_bounds), CommandGain(plant, gain), len(plan.u),
                 kd.DT, x0=x_init() + dx0)
        es.append(plant.relative_position())
    es = np.array(es)
    box = sample_box(es)
    return {v: box.translate(kd.CUP_POINTS[v]) for v in kd.VARIANTS}, es


def support(n: int, seed: int):
    """V̂(n) from n static camera samples (seeded by n)."""
    Z = Camera(SIGMA, seed=int(seed_sequence(seed, n, 24).generate_state(1)[0])).static_samples(n)
    return confidence_support(Z, EPSILON, "truncated_normal", rng=stream(seed, n, 25))


def author_record(seed: int) -> np.ndarray:
    """The author's noise record: one set of static camera samples, shared by every n."""
    return Camera(SIGMA, seed=int(seed_sequence(seed, "author_record").generate_state(1)[0])).static_samples(AUTHOR_RECORD)


def author_support_of(n: int, record: np.ndarray, seed: int):
    """The author's V̂(n): the record's first n samples and its extremes (``learning.author_support``)."""
    return author_support(record[:n], record, rng=stream(seed, n, "author_bootstrap"))


def run(fast: bool, seed: int, out: Path, workers=None, scheduler=None) -> dict:
    t0 = time.perf_counter()
    plant = CupBallPlant("force", seed=seed)
    plan, traj = _swingup(plant)
    e_tr_e2e, e_cal = _calibrate_e_tr(plant, plan, 20 if fast else CALIBRATION_SWINGUPS, seed)
    grid = (50, 2000) if fast else N_GRID
    rollouts = 24 if fast else 1000
    record = author_record(seed)
    supports = {("ch7", n): support(n, seed) for n in grid} | {("author", n): author_support_of(n, record, seed) for n in grid}
    e_trs = {(start, v): e_tr_e2e[v] if start == "end_to_end" else kd.author_e_tr(v)
             for start, v in VARIANTS + AUTHOR_CODE_VARIANTS}
    cells = ([("ch7", "ours", start, v) for start, v in VARIANTS]
             + [("author", "ours", start, v) for start, v in AUTHOR_VARIANTS]
             + [("author", "author", start, v) for start, v in AUTHOR_CODE_VARIANTS])
    designs = {(sup, ch, start, v, n): kd.design_catch(supports[(sup, n)], e_trs[(start, v)], variant=v, choices=ch)
               for sup, ch, start, v in cells for n in grid}
    reference = (kd.box_bounds(supports[("ch7", grid[-1])]), kd.box_bounds(kd.AUTHOR_E_TR))
    tb = time.perf_counter()
    ref_design = kd.design_catch(Box(*reference[0]), Box(*reference[1]))
    decl = kd.catch_declaration(ref_design)
    solver = compile_solver(decl, out / "codegen")
    # the author's QP, compiled here once so that every worker loads it
    compile_solver(kd.catch_declaration(kd.design_catch(Box(*reference[0]), Box(*reference[1]), choices="author")),
                   out / "codegen")
    build_s = time.perf_counter() - tb
    cases = tuple(kd.CatchCase(n, kd.box_bounds(supports[(sup, n)]), kd.box_bounds(e_trs[(start, v)]), start, v, sup,
                               ch)
                  for sup, ch, start, v in cells for n in grid)
    task = kd.CatchCampaign(cases, reference, str(out / "codegen"), tuple(SIGMA), seed, plan, tuple(x_init()),
                            record=3)
    runs = [(c, r) for c in range(len(cases)) for r in range(rollouts)]
    tc = time.perf_counter()
    res = run_campaign(task, runs, workers=workers, scheduler=scheduler, desc="catches")
    campaign_s = time.perf_counter() - tc
    by_case = {c: {r: res.results[(c, r)] for r in range(rollouts) if (c, r) in res.results}
               for c in range(len(cases))}
    variants, latencies, first = {}, [], {}
    for c, case in enumerate(cases):
        outs = list(by_case[c].values())
        name = _cell_name(case)
        if name == PRIMARY:
            latencies += [x for o in outs for x in o["qp_latency_s"]]
        first.setdefault(name, c)  # the smallest n of the cell: the pairs' reference
        summary = _case_summary(case, outs, rollouts, seed,
                                designs[(case.support, case.choices, case.start, case.variant, case.n)])
        summary["paired"] = _paired(by_case[first[name]], by_case[c])
        variants.setdefault(name, []).append(summary)
    errors = {str(s): tb_.strip().splitlines()[-1] for s, tb_ in res.failures.items()}
    harness = _harness_latency(plant, plan, decl, designs[("ch7", "ours", *VARIANTS[0], grid[-1])], out / "codegen", seed,
                               3 if fast else 20)
    lat = np.array(latencies) * 1e6
    primary = variants[PRIMARY]
    author = variants[PRIMARY + "/author"]
    author_code = variants[AUTHOR_CODE_CELL]
    claims = {
        "text": "46.9% of 1000 roll-outs catch at n = 50, 68.3% at n = 2000 (Fig. 9.4)",
        "goal_text_rate_at_n_max": bool(primary[-1]["catch_rate"] >= TEXT_RATES[2000]) if not fast else None,
        "rate_rises_with_n": bool(primary[-1]["ci95"][0] > primary[0]["ci95"][1]),
        "rate_rises_with_n_author": _rises(author_code),
        "rate_rises_with_n_author_cells": {name: {"trend": _trend(cs),
                                                  "rate_n_min": cs[0]["catch_rate"], "rate_n_max": cs[-1]["catch_rate"],
                                                  "gained": cs[-1]["paired"]["gained"],
                                                  "lost": cs[-1]["paired"]["lost"],
                                                  "p_value": cs[-1]["paired"]["p_value"]}
                                           for name, cs in variants.items() if "/author" in name},
        "why_ours_is_flat": {"V_hat_width_ratio_nmin_over_nmax": _width_ratio(primary),
                             "V_hat_width_ratio_author": _width_ratio(author),
                             "U_bar_half_width": {"ours": [primary[0]["U_bar"], primary[-1]["U_bar"]],
                                                  "author": [author[0]["U_bar"], author[-1]["U_bar"]]},
                             "velocity_z_at_T": {name: [cs[0]["velocity_z_at_T"]["mean"],
                                                        cs[-1]["velocity_z_at_T"]["mean"]]
                                                 for name, cs in variants.items()}},
        "text_values_inside_intervals": {str(c["n"]): c["text_inside_interval"] for c in primary
                                         if c["n"] in TEXT_RATES},
        "beats_author_simulation": bool(max(c["author_criterion_rate"] for c in variants["post_swingup/text"])
                                        > AUTHOR_SIM_RATE),
        "best_variant_at_n_max": max(variants, key=lambda v: variants[v][-1]["catch_rate"]),
        "trial_failures_end_to_end_at_most_1pct": (None if fast else
                                                   bool(max(c["trial_failure_rate"] for c in primary) <= 0.01)),
        "no_campaign_crash": not errors,
    }
    drawn = [c for c, case in enumerate(cases) if case.n in (grid[0], grid[-1]) and case.support == "ch7"
             and case.choices == "ours"]
    traces = [(res.results[(c, r)]["trace"], cases[c]) for c in drawn
              for r in range(min(3, rollouts)) if (c, r) in res.results]
    figs = [_rate_figure(variants, out / "fig9_4_catch_rate.png"),
            _impact_figure(variants, out / "fig9_6_impact_velocity.png"),
            _rollout_figure(traces, designs, out / "catch_rollouts.png")]
    return {
        "fast": fast, "seed": seed, "cases": [c for cs in variants.values() for c in cs], "variants": variants,
        "primary": PRIMARY,
        "end_to_end": True, "epsilon": EPSILON, "n_grid": list(grid), "rollouts_per_case": rollouts,
        "swingup": {"status": str(traj.solution.status), "iterations": traj.solution.iterations,
                    "solve_time_s": traj.solution.solve_time_s},
        "E_tr": {f"{start}/{v}": [list(b) for b in kd.box_bounds(e)] for (start, v), e in e_trs.items()},
        "calibration_swingups": len(e_cal),
        "calibration_outside_bound": 4 / (len(e_cal) + 1),
        "calibration_confidence": {"epsilon": CALIBRATION_EPSILON, "beta": CALIBRATION_BETA,
                                   "tail": box_violation_tail(len(e_cal), CALIBRATION_EPSILON, 2),
                                   "what": "P(the box misses more than epsilon of the e_0) <= tail (scenario approach)"},
        "designs": {f"{_cell_name(kd.CatchCase(n, (), (), start, v, sup, ch))}/{n}": d.summary()
                    for (sup, ch, start, v, n), d in designs.items()},
        "qp": {"size": decl.size(), "build_s": build_s, "backend": type(solver).__name__, "builds": 1},
        "qp_latency_us": {"median": float(np.median(lat)) if len(lat) else None,
                          "p99": float(np.percentile(lat, 99)) if len(lat) else None, "solves": int(len(lat)),
                          "what": "controller step (solve and its Python call) in the loop, primary variant"},
        "qp_harness_us": harness,
        "campaign_time_s": campaign_s, "total_time_s": time.perf_counter() - t0, "backend": res.backend,
        "rollout_errors": errors, "choices": CHOICES, "claims": claims, "figures": figs,
    }


def _harness_latency(plant, plan, decl, design, codegen_dir, seed, rollouts) -> dict:
    """(9.12) in the stand-alone C harness along the sequences of real roll-outs (end to end)."""
    from casadi_rmpc.codegen.harness import RecordingSolver, build_harness, export_vectors, run_harness
    from casadi_rmpc.codegen.warm import generate_warm

    rec = RecordingSolver(compile_solver(decl, codegen_dir))
    rng = stream(seed, 77)
    for r in range(rollouts):
        dx0, gain = kd.swingup_perturbation(rng)
        kd.catch_rollout(plant, Camera(SIGMA, seed=seed_sequence(seed, 77, r)), rec, design, swingup=plan, swingup_x0=x_init() + dx0,
                         swingup_gain=gain)
    src = generate_warm(decl, codegen_dir)
    fresh = compile_solver(decl, codegen_dir)
    fresh.reset()
    vec = Path(codegen_dir) / "catch_sequence.vectors.txt"
    export_vectors(decl, fresh, [x for x, _ in rec.calls], vec, params=[p for _, p in rec.calls])
    h = run_harness(build_harness(src, codegen_dir), vec, 20)
    return {"median": h["median_us"], "p99": h["p99_us"], "cases": len(rec.calls),
            "self_check_passed": h["self_check_passed"], "what": f"{rollouts} end-to-end roll-outs' solves in order"}


def _case_summary(case, outs, requested, seed, design) -> dict:
    n_ok = len(outs)
    catches = sum(o["success"] for o in outs)
    r = rate(catches, n_ok, [seed, case.n], TEXT_RATES.get(case.n))
    a = rate(sum(o["author_success"] for o in outs), n_ok, [seed, case.n])
    trial_failures = sum(o["trial_failure"] for o in outs)
    steps = [o.get("failure_step") for o in outs if o["trial_failure"]]
    impact = [o["impact_velocity_z"] for o in outs if o["impact_velocity_z"] is not None]
    vz = [o["velocity_z_at_T"] for o in outs if o.get("velocity_z_at_T") is not None]
    beta = (1 - EPSILON) ** (kd.T - 1)
    summary = design.summary()
    return {"n": case.n, "support": case.support, "choices": case.choices, "variant": case.variant,
            "start": case.start, "rollouts": n_ok, "requested": requested, "catches": catches, "catch_rate": r["value"],
            "ci95": r["wilson95"], "text": r.get("text"), "text_inside_interval": r.get("text_inside_interval"),
            "author_criterion_rate": a["value"], "author_criterion_ci95": a["wilson95"],
            "trial_failures": trial_failures, "trial_failure_rate": trial_failures / n_ok if n_ok else None,
            "trial_failure_bound": 1 - beta,
            "trial_failure_steps": {"at_start": sum(s == 0 for s in steps), "later": sum(s is not None and s > 0 for s in steps),
                                    "no_state_exit": sum(s is None for s in steps)},
            "infeasible_steps": sum(o["infeasible_steps"] for o in outs),
            "rollout_errors": sum(bool(o["error"]) for o in outs),
            "impact_velocity_z": {"mean": float(np.mean(impact)) if impact else None,
                                  "std": float(np.std(impact)) if impact else None, "count": len(impact)},
            "velocity_z_at_T": {"mean": float(np.mean(vz)) if vz else None, "std": float(np.std(vz)) if vz else None,
                                "count": len(vz)},
            "design_feasible": design.feasible, "V_hat": [list(b) for b in kd.box_bounds(design.V_hat)],
            "U_bar": summary["U_bar_half_width"]}


def _cell_name(case) -> str:
    return (f"{case.start}/{case.variant}" + ("" if case.support == "ch7" else f"/{case.support}")
            + ("" if case.choices == "ours" else "/author_code"))


def _trend(cases) -> str:
    """"rises" / "falls": the rate at the largest n beyond the smallest n's Wilson interval (and
    it beyond the largest's) upwards / downwards, with McNemar's p < 0.05; else "flat"."""
    a, b = cases[0], cases[-1]
    if b["paired"]["p_value"] < 0.05:
        if b["ci95"][0] > a["ci95"][1]:
            return "rises"
        if b["ci95"][1] < a["ci95"][0]:
            return "falls"
    return "flat"


def _rises(cases) -> bool:
    """The rate rises from the smallest n to the largest (``_trend``)."""
    return _trend(cases) == "rises"


def _paired(reference: dict, case: dict) -> dict:
    """McNemar's exact test of a case against the cell's smallest n on the roll-outs both ran."""
    from scipy.stats import binomtest

    both = sorted(set(reference) & set(case))
    gained = sum(case[r]["success"] and not reference[r]["success"] for r in both)
    lost = sum(reference[r]["success"] and not case[r]["success"] for r in both)
    p = binomtest(gained, gained + lost, 0.5).pvalue if gained + lost else 1.0
    return {"pairs": len(both), "gained": int(gained), "lost": int(lost), "p_value": float(p)}


def _width_ratio(cases) -> list:
    """Per coordinate, V̂(n)'s width at the smallest n over its width at the largest."""
    w = [np.subtract(*np.array(c["V_hat"])[::-1]) for c in (cases[0], cases[-1])]
    return (w[0] / w[1]).tolist()


def _rate_figure(variants, path) -> str:
    fig, ax = plotting.new_axes("Fig. 9.4: successful catches vs sample size n", "n (noise samples)",
                                "successful catches [%]")
    for name, cs in variants.items():
        ns = [c["n"] for c in cs]
        p = np.array([c["catch_rate"] for c in cs]) * 100
        ci = np.array([c["ci95"] for c in cs]).T * 100
        ax.errorbar(ns, p, yerr=np.abs(ci - p), fmt="o-", capsize=3, label=name)
    ax.plot(list(TEXT_RATES), [v * 100 for v in TEXT_RATES.values()], "k*", ms=12, label="text (Fig. 9.4)")
    ax.set_xscale("log")
    ax.set_ylim(0, 100)
    ax.legend(fontsize=8)
    return plotting.save(fig, path)


def _impact_figure(variants, path) -> str:
    fig, ax = plotting.new_axes("Fig. 9.6 analogue: commanded z relative velocity before impact",
                                "n (noise samples)", "[u*_{T_im-1}]_z [m/s]")
    for name, cs in variants.items():
        ns = [c["n"] for c in cs]
        m = [c["impact_velocity_z"]["mean"] for c in cs]
        s = [c["impact_velocity_z"]["std"] for c in cs]
        if all(v is not None for v in m):
            ax.errorbar(ns, m, yerr=s, fmt="o-", capsize=3, label=name)
    ax.set_xscale("log")
    ax.legend(fontsize=8)
    return plotting.save(fig, path)


def _rollout_figure(traces, designs, path) -> str:
    import matplotlib.pyplot as plt

    plotting.new_axes()
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.8))
    for ax, start in zip(axes, ("end_to_end", "post_swingup")):
        drawn, shown = False, 0
        for trace, case in traces:
            if trace is None or case.start != start or case.variant != "text":
                continue
            e, y = np.array(trace["e"]), np.array(trace["y"])
            color = f"C{shown % 10}"  # the roll-out and its camera samples share one colour
            ax.plot(e[:, 0], e[:, 1], "-", lw=1.2, color=color, label=f"e, n = {case.n}")
            ax.plot(y[:kd.T, 0], y[:kd.T, 1], ".", ms=3, alpha=0.5, color=color,
                    label="camera y (same colour)" if shown == 0 else None)
            shown += 1
            d = designs[("ch7", "ours", start, case.variant, case.n)]
            if not drawn:
                d.E.plot(ax=ax, fill=False, ls="--", label="E (9.5)")
                if not d.sets.E_bar.is_empty:
                    d.sets.E_bar.plot(ax=ax, fill=False, ls=":", label="Ē(n) (9.9a)")
                d.E_tr.plot(ax=ax, fill=False, color="r", label="$E_{tr}$")
                drawn = True
        ax.set_title(f"{start}: relative position, dots = camera y")
        ax.set_xlabel("$x_{cup} - x_{ball}$ [m]")
        ax.set_ylabel("$z_{cup} - z_{ball}$ [m]")
        ax.legend(fontsize=6)
    return plotting.save(fig, path)
