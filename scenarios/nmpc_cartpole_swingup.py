"""NMPC path (beyond the text): the pendulum-on-cart swing-up of acados' getting-started example,
from one OCP to a compiled real-time iteration in closed loop against MuJoCo.

1. ``trajopt.cartpole_swingup_ocp()`` (cart 1 kg, pole 0.1 kg, l = 0.8 m, |F| <= 80 N, RK4,
   N = 20 over 1 s) -> ``OCP.to_mpc()``: one NLP declaration with the measured state as parameter.
2. Its SQP real-time iteration (``trajopt.RTIScheme``: Gauss-Newton, condensed onto the 20
   inputs, DAQP) compiled into one C library; IPOPT and FATROP (its stage structure detected)
   on the same declaration, warm-started from the shifted previous solution, in the same loop.
3. 100 perturbed initial states around hanging (p, θ - π, v, ω uniform in ±(0.2, 0.3, 0.2, 0.3)),
   each started from a converged IPOPT solution at x_0 (before the loop, as a robot at rest
   would be), then ``NMPCController`` at 100 Hz (5 samples per 50 ms stage) against the MuJoCo
   cart-pole for 3 s through ``runtime.run_loop`` with its deadline of 10 ms.
4. Side by side (when rockit, PyPI ``rockit-meco``, is installed): rockit's own declaration of
   the same OCP (``_rockit_peer``) with IPOPT and FATROP, timed against our IPOPT on states of the
   first trial, all from the same primal guess.
5. Success: over the last second the pole stays within 0.1 rad of upright (|ω| <= 1 rad/s);
   input violations |F| > 80 N; a missed deadline is a sample whose feedback and preparation
   together exceed 10 ms. Latency: the feedback and the whole step from Python (every sample of
   every trial) and in the C harness (the samples of the first trial replayed without Python).
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from casadi_rmpc import plotting
from casadi_rmpc.experiments.claims import Claim
from casadi_rmpc.experiments.montecarlo import rate
from casadi_rmpc.experiments.seeds import stream
from casadi_rmpc.plants.cartpole import CartPolePlant
from casadi_rmpc.runtime import NMPCController, run_loop
from casadi_rmpc.runtime.nmpc import hold_guess
from casadi_rmpc.solvers import NLPSolver
from casadi_rmpc.timing import stats_us
from casadi_rmpc.trajopt import CARTPOLE_TRANSCRIPTION, RTIScheme, RTISolver, cartpole_swingup_ocp, compile_rti
from casadi_rmpc.trajopt.rti import rti_harness

from ._rockit_peer import rockit_cartpole

SUMMARY = "NMPC: cart-pole swing-up (acados' example) by a compiled SQP-RTI at 100 Hz against MuJoCo, 100 starts"
CLAIMS = (
    Claim("no_input_violations", "the RTI's inputs never leave |F| <= 80 N", "closed_loop/input_violations", "equals", 0,
          kind="guarantee"),
    Claim("rti_matches_in_c", "the C harness reproduces the loop's inputs (1e-8)", "latency/c_harness_self_check",
          kind="guarantee"),
    Claim("all_swing_up", "every perturbed start swings up and stays upright (goal 100/100)",
          "closed_loop/success_rate", "at_least", 1.0),
    Claim("no_missed_deadlines", "no sample misses its 10 ms deadline (feedback + preparation)",
          "closed_loop/missed_deadlines", "equals", 0),
)
USES_MUJOCO = True
CONTROL_DT = 0.01
STEPS_PER_STAGE = 5  # 50 ms stages, 10 ms samples
SIM_STEPS = 300
PERTURBATION = np.array([0.2, 0.3, 0.2, 0.3])
HANGING = np.array([0.0, np.pi, 0.0, 0.0])
CHOICES = {
    "ocp": "acados getting_started: M = 1 kg, m = 0.1 kg, l = 0.8 m, |F| <= 80 N, RK4, N = 20 over 1 s, "
           "½Σ(x'Qx + u'Ru) + ½x_N'Qx_N, Q = diag(1e3, 1e3, 1e-2, 1e-2), R = 1e-2",
    "rti": "one Gauss-Newton SQP step per sample, condensed (20 variables), DAQP through CasADi's conic, "
           "Levenberg-Marquardt 1e-8; guess shifted one stage every 5 samples",
    "initialization": "IPOPT to convergence at x_0 before the loop (not on the clock)",
    "rate": "100 Hz control, MuJoCo RK4 at 2 ms",
    "success": "the last second of 3 s within 0.1 rad of upright and |ω| <= 1 rad/s",
    "perturbation": "uniform in ±(0.2 m, 0.3 rad, 0.2 m/s, 0.3 rad/s) around hanging at rest",
}



def _upright(x) -> bool:
    last = x[-int(1.0 / CONTROL_DT):]
    theta = np.arctan2(np.sin(last[:, 1]), np.cos(last[:, 1]))
    return bool(np.all(np.abs(theta) <= 0.1) and np.all(np.abs(last[:, 3]) <= 1.0))


def run(fast: bool, seed: int, out: Path) -> dict:
    ocp = cartpole_swingup_ocp()
    layout = ocp.to_mpc(CARTPOLE_TRANSCRIPTION)
    decl = layout.declaration
    scheme = RTIScheme(layout)
    t0 = time.perf_counter()
    library = compile_rti(scheme, out / "codegen")
    compile_s = time.perf_counter() - t0
    rti = RTISolver(scheme, library)
    ipopt = NLPSolver(decl)
    controller = NMPCController(rti, steps_per_stage=STEPS_PER_STAGE, u_bounds=ocp.u_bounds)
    plant = CartPolePlant(seed=seed)
    rng = stream(seed)
    trials = 10 if fast else 100
    feedback_s, step_s, kkt, init = [], [], [], []
    successes = violations = misses = faults = inaccurate = samples = 0
    examples = []
    for trial in range(trials):
        x0 = HANGING + rng.uniform(-PERTURBATION, PERTURBATION)
        ipopt.reset()
        start = ipopt.solve(x0)
        init.append({"status": str(start.status), "iterations": start.iterations, "time_s": start.solve_time_s})
        controller.warm_start(start.z)
        rti.record = [] if trial == 0 else None
        res = run_loop(controller, plant, SIM_STEPS, CONTROL_DT, x0=x0)
        if trial == 0:
            records = rti.record
        rti.record = None
        fb = np.array([s.latency_s for s in res.steps])
        whole = fb + np.array([s.detail.get("preparation_s", 0.0) for s in res.steps])
        feedback_s += fb.tolist()
        step_s += whole.tolist()
        kkt += [s.detail["kkt"] for s in res.steps if "kkt" in s.detail]
        misses += int(np.sum(whole > CONTROL_DT))
        violations += int(np.sum(np.abs(res.u) > ocp.u_bounds[1] + 1e-9))
        # the RTI's inaccurate samples (KKT residual above kkt_tol: an iterate, applied by design) are
        # counted apart from the faults that took the fallback
        inaccurate += sum(f.kind == "inaccurate" for f in res.faults)
        faults += sum(f.kind != "inaccurate" for f in res.faults)
        samples += len(res.steps)
        ok = not res.stopped_early and _upright(res.x)
        successes += ok
        if len(examples) < 8:
            examples.append((res.x, res.u, ok))
    c = rti_harness(scheme, library, records, out / "codegen")
    # IPOPT and FATROP (stage structure detected) on the same declaration in the same loop, each
    # sample warm-started from the shifted previous solution: time per sample, and the swing-up
    nlp_paths = {name: _nlp_loop(NLPSolver(decl, plugin), ocp, plant, 100 if fast else SIM_STEPS)
                 for name, plugin in (("ipopt_warm_ms", "ipopt"), ("fatrop_warm_ms", "fatrop"))}
    peers = _rockit_side_by_side(layout, examples[0][0][::10][:30])
    kkt = np.array(kkt) if kkt else np.zeros((0, 2))
    success = rate(successes, trials, seed)
    figure = _figure(examples, ocp, out / "cartpole_swingup.png")
    return {
        "closed_loop": {"trials": trials, "successes": successes, "success_rate": success["value"],
                        "ci95": success["wilson95"], "input_violations": violations, "missed_deadlines": misses,
                        "rate_hz": 1.0 / CONTROL_DT, "faults": faults,
                        "inaccurate_samples": {"count": inaccurate, "fraction": inaccurate / max(samples, 1),
                                               "kkt_tol": rti.kkt_tol},
                        "seconds_per_trial": SIM_STEPS * CONTROL_DT,
                        "ipopt_initialization": {"all_optimal": all(i["status"] == "optimal" for i in init),
                                                 "median_time_s": float(np.median([i["time_s"] for i in init]))}},
        "latency": {"rti_feedback_c_us": c["feedback_us"], "rti_prepare_c_us": c["prepare_us"],
                    "rti_step_c_us": c["step_us"], "rti_feedback_python_us": stats_us(feedback_s),
                    "rti_step_python_us": stats_us(step_s),
                    **nlp_paths,
                    "c_harness_self_check": bool(c["self_check_passed"]), "c_harness_cases": c["cases"],
                    "c_harness_max_abs_diff": c["max_abs_diff"]},
        "kkt": {"primal_median": float(np.median(kkt[:, 0])) if len(kkt) else None,
                "dual_median": float(np.median(kkt[:, 1])) if len(kkt) else None,
                "final_primal_median": None},
        "rti": {**scheme.size(), "library": library.name, "compile_time_s": compile_s},
        "rockit": peers,
        "nlp_size": decl.size(), "choices": CHOICES, "figures": [figure],
        "claims": {"all_swing_up": successes == trials, "no_input_violations": violations == 0},
    }


def _rockit_side_by_side(layout, states) -> dict:
    """rockit's own declaration of the same OCP (``_rockit_peer``), IPOPT and FATROP, against our
    IPOPT on the same states from the same primal guess (our solution there): time per solve and
    the largest input difference. ``installed`` False without rockit."""
    solvers = {name: rockit_cartpole(name) for name in ("ipopt", "fatrop")}
    if solvers["ipopt"] is None:
        return {"installed": False}
    d = layout.declaration
    ours, ours_fatrop = NLPSolver(d, warm_start=False), NLPSolver(d, "fatrop", warm_start=False)
    out = {"installed": True, "states": int(len(states))}
    times, diffs, own, own_fatrop = {k: [] for k in solvers}, {k: [] for k in solvers}, [], []
    for x in states:
        ref = ours.solve(x, z_init=hold_guess(d, x))
        if not ref.success:
            continue
        again = ours.solve(x, z_init=ref.z)
        own.append(again.solve_time_s)
        own_fatrop.append(ours_fatrop.solve(x, z_init=ref.z).solve_time_s)
        for name, solve in solvers.items():
            u, _, t = solve(x, ref.z[layout.u_index].ravel(), ref.z[layout.x_index])
            times[name].append(t)
            diffs[name].append(float(np.max(np.abs(u[0] - again.u))))
    for name in solvers:
        out[name] = {"median_ms": float(np.median(times[name]) * 1e3), "max_abs_du0": float(max(diffs[name]))}
    out["ours_ipopt_same_guess_ms"] = float(np.median(own) * 1e3)
    out["ours_fatrop_same_guess_ms"] = float(np.median(own_fatrop) * 1e3)
    return out


def _nlp_loop(solver, ocp, plant, steps: int) -> dict:
    """An NLP solver in the NMPC loop from hanging at rest (first guess: x_0 held), its median and
    p99 solve time per sample in ms, faults, and whether it swung up (full runs only)."""
    res = run_loop(NMPCController(solver, steps_per_stage=STEPS_PER_STAGE, u_bounds=ocp.u_bounds), plant, steps,
                   CONTROL_DT, x0=HANGING, budget_s=np.inf)
    ms = [s.solution.solve_time_s * 1e3 for s in res.steps if s.solution is not None]
    return {"median": float(np.median(ms)), "p99": float(np.percentile(ms, 99)), "samples": len(ms),
            "faults": len(res.faults), "swing_up": _upright(res.x) if steps >= SIM_STEPS else None}


def _figure(examples, ocp, path) -> str:
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(3, 1, figsize=(7, 7), sharex=True)
    for i, (x, u, ok) in enumerate(examples):
        t = np.arange(len(x)) * CONTROL_DT
        style = dict(color=f"C{i % 10}", lw=1, label=f"start {i + 1}" + ("" if ok else " (failed)"))
        axes[0].plot(t, np.unwrap(x[:, 1]), **style)
        axes[1].plot(t, x[:, 0], **style)
        axes[2].step(t[:-1], u[:, 0], where="post", **style)
    axes[0].axhline(0.0, color="k", ls=":", lw=0.8)
    axes[2].axhline(ocp.u_bounds[1][0], color="r", ls="--", lw=0.8, label="|F| = 80 N")
    axes[2].axhline(ocp.u_bounds[0][0], color="r", ls="--", lw=0.8)
    axes[0].set_ylabel("pole angle θ [rad] (0 = upright)")
    axes[1].set_ylabel("cart position p [m]")
    axes[2].set_ylabel("force F [N]")
    axes[2].set_xlabel("time [s]")
    axes[0].legend(fontsize=7, ncol=2)
    axes[2].legend(fontsize=7, loc="upper right", handles=axes[2].get_lines()[-2:-1])
    axes[0].set_title("Cart-pole swing-up: compiled SQP-RTI at 100 Hz against MuJoCo")
    return plotting.save(fig, path)


def export_controllers() -> dict:
    """`casadi-rmpc export`: the swing-up's real-time iteration (its QP by DAQP's own C) with 60
    recorded samples of an interpreted RTISolver on the nominal model from near the hanging state."""
    layout = cartpole_swingup_ocp().to_mpc(CARTPOLE_TRANSCRIPTION)
    d = layout.declaration
    scheme = RTIScheme(layout)
    rti = RTISolver(scheme)
    x = HANGING + PERTURBATION / 2
    rti.set_guess(NLPSolver(d).solve(x).z)
    rti.record = []
    rng = stream(0, "export_samples")
    for _ in range(60):
        if not rti.solve(x, certify=False).success:  # the QP's success: what the example replays
            break
        x = rti.guess[d.mpc.state_variable] + rng.normal(0, 1e-3, d.nx)
    return {"cartpole_rti": {"what": scheme, "records": rti.record}}
