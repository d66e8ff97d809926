"""E22 — §9.2: the cup-and-ball swing-up NLP (9.3), solved with IPOPT, applied in MuJoCo (Fig. 9.2).

1. The cart-pendulum model (9.1) is derived from its energies (``systems.cart_pendulum``): the
   cup's string anchor (x_a, z_a) as a point mass, the ball on a rigid string of length l at angle
   φ from hanging down; masses read from the MJCF cup-and-ball (``plants.CupBallPlant``).
2. NLP (9.3) is declared once (``trajopt``) with x_init and the terminal angle/rate as parameters
   and solved with IPOPT: x̄_N has φ = 2.44 rad, φ̇ = 4.18 rad/s (where the string goes slack), and
   the ball's predicted free fall from x̄_N meets the cup's target point after a free time t_c with
   the cup held at its position of step N (the text's condition). The cup's terminal velocity is
   free: with it fixed to zero the free-fall condition has no solution for these φ, φ̇.
3. F* is applied open loop to the MuJoCo plant from 100 perturbed initial states (and with the
   time-varying LQR feedback along the plan); the relative cup-ball position at i = N is recorded,
   its bounding box E_tr compared with the text's, and the share of rollouts inside the text's box
   reported with its Wilson interval.
4. Model consistency: the CasADi model and the MuJoCo plant over one control step along the plan
   and over the whole horizon (taut-string phase).

Choices the text leaves open are in ``CHOICES`` and in results.json.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from casadi_rmpc import plotting
from casadi_rmpc.algorithms.kendama import swingup_perturbation, swingup_rollout
from casadi_rmpc.codegen import build, generate, load
from casadi_rmpc.experiments.claims import Claim
from casadi_rmpc.experiments.montecarlo import rate
from casadi_rmpc.experiments.seeds import stream
from casadi_rmpc.plants import CupBallPlant
from casadi_rmpc.plants.cup_ball import ANCHOR_OFFSET
from casadi_rmpc.trajopt import DirectCollocation, MultipleShooting, TrajectoryOptimizer, transcribe
from casadi_rmpc.trajopt.problems import SWINGUP, hover_guess, swingup_ocp, x_init  # noqa: F401 - re-exported (E24)

SUMMARY = "§9.2: cup-and-ball swing-up NLP (9.3) with IPOPT, 100 open-loop MuJoCo roll-outs (Fig. 9.2, E_tr)"
CLAIMS = (
    Claim("rollouts_in_e_tr", "Fig. 9.2: every open-loop roll-out of F* ends in E_tr = [-0.316, 0.349] x [-0.2095, 0.2457] m", "share_in_e_tr/open_loop/value", "at_least", 1.0),
)
USES_MUJOCO = True
TEXT_E_TR = ([-0.316, -0.2095], [0.349, 0.2457])  # §9.4.1: [x lo, z lo], [x hi, z hi] in m
# §9.2's swing-up data, declared with its OCP in the library (trajopt.problems)
PHI_F, PHIDOT_F = SWINGUP["phi_f"], SWINGUP["phidot_f"]
L, G, DT, N = SWINGUP["L"], SWINGUP["G"], SWINGUP["DT"], SWINGUP["N"]
TARGET_ABOVE_ANCHOR = SWINGUP["target_above_anchor"]
#: CasADi model vs MuJoCo, taut-string phase: max |Δx| over one control step, |Δφ| over the horizon
MISMATCH_TOL = {"one_step": 5e-3, "horizon_phi_rad": 0.02}
CHOICES = {
    "model": "cart-pendulum (9.1) from T and V, point masses from the MJCF (cup subtree, ball), l = 0.43 m",
    "discretization": "RK4 at T_s = 0.01 s (the text: one-step Euler; its model mismatch is reported too)",
    "transcription": "multiple shooting (direct collocation solves the same problem: see benchmarks)",
    "N": N, "T_s": DT,
    "x_init": "hanging at rest below the anchor at (0, 0.51) m (Fig. 9.1's configuration)",
    "Q_s": "diag(1, 1, 1e-3, 0.1, 0.1, 1e-3) on x̄ - x_init", "R_s": "diag(1e-3, 1e-3) on F - F_weight",
    "X": "anchor within ±0.35 m (x) and ±0.25 m (z) of x_init, cup speed <= 2 m/s per axis (UR5e reach)",
    "F": "|F_x| <= 20 N, |F_z - (m_c + m_b) g| <= 20 N",
    "x_f": "φ = 2.44 rad, φ̇ = 4.18 rad/s, and the ball's free fall meets the cup's target point "
           "(0.04 m above the anchor) after t_c ∈ [0.05, 1] s with the cup held at its step-N position; "
           "cup position and velocity at N free within X",
    "perturbation": "φ_0 ~ U(±0.05 rad), φ̇_0 ~ U(±0.1 rad/s), anchor ~ U(±2 mm), per-rollout input gain "
                    "~ U(1 ± 0.02) (command mismatch, the text's uncertainty (iv))",
    "relative_position": "e = cup body position - ball centre (x, z), at i = N",
    "tvlqr": "Q = diag(10, 10, 10, 1, 1, 1), R = 1e-2 I, gains from the RK4 linearization along the plan",
    "actuation": "forces on the cup (motors); the author's model uses velocity servos: both MJCF files ship",
    "string": "tendon limit solreflimit = (0.004, 1): with MuJoCo's default (0.02, 1) the limit is soft and the "
              "string stretched ~2 mm under the swing's tension (φ off by 0.07 rad over the horizon); the "
              "text's model is an inextensible string",
}


def model_mismatch(ocp, plant, traj) -> dict:
    """CasADi model vs MuJoCo along the plan: one step from each planned state, and the whole
    horizon open loop from x_init (RK4 and the text's Euler)."""
    out = {}
    substeps = int(round(DT / plant.dt))
    for method in ("rk4", "euler"):
        step = ocp.system.discretize(DT, method)
        one = 0.0
        for k in range(0, ocp.N, 5):
            plant.reset(traj.x[k])
            for _ in range(substeps):
                xm = plant.step(traj.u[k])
            pred = np.asarray(step(traj.x[k], traj.u[k], []), float).ravel()
            one = max(one, float(np.max(np.abs(xm - pred))))
        model_x = ocp.system.simulate(traj.x[0], traj.u, DT, method=method)
        mj, _, _ = swingup_rollout(plant, traj.x[0], traj.u)
        dev = np.abs(mj - model_x).max(axis=0)
        out[method] = {"one_step_max_abs": one, "horizon_max_abs_per_state": dev.tolist(),
                       "horizon_max_abs_phi_rad": float(dev[2]), "horizon_max_abs_phidot_rad_s": float(dev[5]),
                       "horizon_max_abs_anchor_m": float(dev[:2].max())}
    out["tolerance"] = MISMATCH_TOL
    out["within_tolerance"] = bool(out["rk4"]["one_step_max_abs"] <= MISMATCH_TOL["one_step"]
                                   and out["rk4"]["horizon_max_abs_phi_rad"] <= MISMATCH_TOL["horizon_phi_rad"])
    return out


def _solve_times(ocp, opt, traj, plant, repeat: int) -> dict:
    """Median IPOPT times of the RK4 NLP, cold (from the hover guess, no warm start) and warm (the
    previous optimal primal-dual solution, x_init moved by up to 0.03 rad), interleaved so both
    see the same machine load."""
    cold_opt = TrajectoryOptimizer(ocp, MultipleShooting("rk4"), warm_start=False)
    rng = stream(0, "timing")
    cold, warm = [], []
    for _ in range(repeat):
        cold.append(cold_opt.solve(x_init(), us=hover_guess(plant.cup_mass, plant.ball_mass)).solution.solve_time_s)
        opt.solve(x_init(), guess=traj)
        dx = np.array([0.0, 0.0, rng.uniform(-0.03, 0.03), 0.0, 0.0, 0.0])
        warm.append(opt.solve(x_init() + dx).solution.solve_time_s)
    return {"cold_solve_time_s": float(np.median(cold)), "warm_solve_time_s": float(np.median(warm)),
            "solve_time_repeats": repeat}


def _compiled_solve_times(ocp, plant, build_dir: Path, repeat: int) -> dict:
    """The RK4 NLP generated with its step function as a call node and compiled (IPOPT in C):
    median cold (from the hover guess) and warm (previous solution, x_init moved by up to
    0.03 rad) times, interleaved, and what the build cost."""
    layout = transcribe(ocp, MultipleShooting("rk4", call_nodes=True))
    t0 = time.perf_counter()
    src = generate(layout.declaration, build_dir)
    solver = load(build(src, extra_flags=("-O1",)), layout.declaration)
    build_s = time.perf_counter() - t0
    guess = layout.pack_guess(us=hover_guess(plant.cup_mass, plant.ball_mass))
    rng = stream(0, "timing")
    cold, warm, status = [], [], []
    for _ in range(repeat):
        solver.reset()
        c = solver.solve(x_init=x_init(), z_init=guess)
        cold.append(c.solve_time_s)
        dx = np.array([0.0, 0.0, rng.uniform(-0.03, 0.03), 0.0, 0.0, 0.0])
        w = solver.solve(x_init=x_init() + dx)
        warm.append(w.solve_time_s)
        status += [str(c.status), str(w.status)]
        solver.solve(x_init=x_init(), z_init=c.z)
    return {"cold_solve_time_s": float(np.median(cold)), "warm_solve_time_s": float(np.median(warm)),
            "all_optimal": all(st == "optimal" for st in status), "build_s": build_s,
            "c_source_mb": src.c_file.stat().st_size / 1e6, "transcription": layout.transcription.describe()}


def run(fast: bool, seed: int, out: Path) -> dict:
    plant = CupBallPlant("force", seed=seed)
    ocp = swingup_ocp(plant.cup_mass, plant.ball_mass)
    opt = TrajectoryOptimizer(ocp, MultipleShooting("rk4"))
    x0 = x_init()
    traj = opt.solve(x0, us=hover_guess(plant.cup_mass, plant.ball_mass))
    sol = traj.solution
    nlp = {"solver": "ipopt", "status": str(sol.status), "iterations": sol.iterations, "solve_time_s": sol.solve_time_s,
           "transcription": opt.layout.transcription.describe(), "N": ocp.N, "size": opt.declaration.size(),
           "t_c_s": float(traj.extras["t_c"][0]), "terminal_state": traj.x[-1].tolist(),
           "primal_residual": sol.primal_residual, "dual_residual": sol.dual_residual}
    if not traj.success:
        return {"nlp": nlp, "choices": CHOICES, "claims": {"reproduced": False, "reason": "the NLP was not solved"}}
    nlp.update(_solve_times(ocp, opt, traj, plant, 3 if fast else 7))
    # full mode: the same NLP compiled (the RK4 step as a call node; the build takes ~2 min)
    nlp["compiled"] = None if fast else _compiled_solve_times(ocp, plant, out / "codegen", 7)
    rng = stream(seed)
    # a neighbouring initial state, warm-started from this solution, then the plan itself again
    warm = opt.solve(x0 + np.array([0.002, 0.0, 0.03, 0.0, 0.0, 0.05]))
    opt.solve(x0)
    collocation = TrajectoryOptimizer(ocp, DirectCollocation(3, "radau")).solve(x0, guess=traj)

    gains = opt.tvlqr_gains(traj, np.diag([10.0, 10.0, 10.0, 1.0, 1.0, 1.0]), 1e-2 * np.eye(2))
    n_roll = 20 if fast else 100
    e_open, e_fb, balls_end, first_balls = [], [], [], None
    for r in range(n_roll):
        dx0, gain = swingup_perturbation(rng)
        xs, e, balls = swingup_rollout(plant, x0 + dx0, traj.u, gain)
        e_open.append(e)
        balls_end.append(balls[-1])
        first_balls = balls if first_balls is None else first_balls
        _, e2, _ = swingup_rollout(plant, x0 + dx0, traj.u, gain, feedback=gains, plan=traj.x, u_bounds=ocp.u_bounds)
        e_fb.append(e2)
    e_open, e_fb = np.array(e_open), np.array(e_fb)
    lo, hi = np.array(TEXT_E_TR[0]), np.array(TEXT_E_TR[1])
    inside = lambda E: int(np.sum(np.all((E >= lo) & (E <= hi), axis=1)))  # noqa: E731
    mismatch = model_mismatch(ocp, plant, traj)
    _, e_nominal, balls_nominal = swingup_rollout(plant, x0, traj.u)
    figs = [_figure(traj, balls_nominal, np.array(balls_end), e_open, e_fb, out / "fig9_2_swingup.png")]
    box = [e_open.min(axis=0).tolist(), e_open.max(axis=0).tolist()]
    # where x_f itself puts the ball relative to the cup (taut string): e = (-l sin φ, 0.09 + l cos φ)
    e_xf = [-L * np.sin(PHI_F), -ANCHOR_OFFSET[1] + L * np.cos(PHI_F)]
    e_xf_in_text_box = bool(np.all((np.array(e_xf) >= lo) & (np.array(e_xf) <= hi)))
    return {
        "nlp": nlp,
        "warm_resolve_time_s": warm.solution.solve_time_s, "warm_resolve_iterations": warm.solution.iterations,
        "warm_resolve_status": str(warm.solution.status),
        "collocation_check": {"status": str(collocation.solution.status),
                              "max_abs_input_difference_N": float(np.max(np.abs(collocation.u - traj.u))),
                              "transcription": "direct collocation, radau, degree 3"},
        "rollouts": {"count": n_roll, "seed": seed, "perturbation": CHOICES["perturbation"],
                     "relative_position_at_N_nominal": e_nominal.tolist()},
        "e_tr_box": box, "e_tr_box_text": [list(TEXT_E_TR[0]), list(TEXT_E_TR[1])],
        "e_at_x_f": {"value": e_xf, "inside_text_e_tr": e_xf_in_text_box,
                     "why": "φ = 2.44 rad on a taut 0.43 m string with the anchor 0.09 m below the cup body"},
        "e_tr_box_tvlqr": [e_fb.min(axis=0).tolist(), e_fb.max(axis=0).tolist()],
        "share_in_e_tr": {"open_loop": rate(inside(e_open), n_roll, seed),
                          "tvlqr": rate(inside(e_fb), n_roll, seed)},
        "model_mismatch": mismatch,
        "choices": CHOICES,
        "claims": {"text": "100 open-loop roll-outs of F* end with the relative position in "
                           "E_tr = [-0.316, 0.349] x [-0.2095, 0.2457] m (Fig. 9.2)",
                   "reproduced": bool(traj.success and inside(e_open) == n_roll),
                   "note": "E_tr is the text's bounding box of its own (hardware) roll-outs; ours is reported as "
                           "measured. The text's x_f puts the ball at e = (-0.278, -0.239) m, below the text's "
                           "E_tr in z (-0.2095): for this geometry the two statements of the text do not agree"},
        "figures": figs,
    }


def _figure(traj, balls, balls_end, e_open, e_fb, path):
    import matplotlib.pyplot as plt

    plotting.new_axes()  # selects the Agg backend
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(11, 4.8))
    cup = traj.x[:, :2] - np.array([0.0, -0.09])
    ax1.plot(cup[:, 0], cup[:, 1], "r-", label="cup (end-effector) during swing-up")
    ax1.plot(balls[::3, 0], balls[::3, 1], "b.", ms=3, label="ball during swing-up (nominal, MuJoCo)")
    ax1.plot(balls_end[:, 0], balls_end[:, 1], ".", color="violet", ms=5, label="ball at i = N (roll-outs)")
    ax1.set_xlabel("x [m]")
    ax1.set_ylabel("z [m]")
    ax1.set_aspect("equal")
    ax1.set_title("Fig. 9.2: swing-up in MuJoCo")
    ax1.legend(fontsize=7, loc="upper left")
    lo, hi = TEXT_E_TR
    ax2.add_patch(plt.Rectangle(lo, hi[0] - lo[0], hi[1] - lo[1], fill=False, ls="--", color="k",
                                label="text's $E_{tr}$"))
    ax2.plot(e_open[:, 0], e_open[:, 1], "o", ms=4, mfc="none", label="open loop $F^*$")
    ax2.plot(e_fb[:, 0], e_fb[:, 1], "x", ms=4, label="with TVLQR")
    ax2.set_xlabel("$x_{cup} - x_{ball}$ [m]")
    ax2.set_ylabel("$z_{cup} - z_{ball}$ [m]")
    ax2.set_title("relative position at the start of the catch (i = N)")
    ax2.legend(fontsize=7)
    return plotting.save(fig, path)
