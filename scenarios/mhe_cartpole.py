"""Moving-horizon estimation on the cart-pole (beyond the text): MHE against an EKF and a
Luenberger observer on the same noisy measurements.

The cart-pole swings up under the compiled-path NMPC (the RTI of ``nmpc_cartpole_swingup``,
interpreted here) acting on the true state, at 100 Hz on the RK4 model with a bounded process
disturbance on the velocities; the position p and the angle θ are measured with bounded uniform
noise. Three estimators replay the same measurements and inputs:

* ``trajopt.moving_horizon_estimator`` + ``runtime.MHEObserver``: N = 20 intervals (0.2 s), the
  noise bounds as bounds on w and v (a bounded MHE), weights from the noise variances, solved by
  IPOPT (interpreted; compiled in full mode);
* the same estimator by real-time iteration (``trajopt.MHERTISolver``: Gauss-Newton QPs kept
  sparse and solved by the stage kernel, ``qp_solver="riccati"``: a Riccati recursion and a dual
  active set in C, repeated until the NLP's residual is 1e-6), its stages' data interpreted in the
  trials and compiled in full mode for its latency; beside it the same iteration on the QPs
  condensed onto (w, x_0) and solved by DAQP, which must give the same
  estimates, and whose compiled latency is the baseline of the kernel's;
* ``runtime.ExtendedKalmanFilter`` with the same model and the noises' variances;
* ``runtime.LuenbergerObserver`` on the model linearized at the upright state (the observer the
  library had), its gain the steady-state Kalman gain of that linearization.

Reported per estimator: the RMSE of each state over the run and over its last second (upright),
how often the estimate explains the measurement within the known noise bound (|y - C x̂| <= v̄:
consistency), and the time per update.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from casadi_rmpc import plotting
from casadi_rmpc.experiments.claims import Claim
from casadi_rmpc.experiments.seeds import stream
from casadi_rmpc.runtime import ExtendedKalmanFilter, LuenbergerObserver, MHEObserver, NMPCController
from casadi_rmpc.solvers import NLPSolver
from casadi_rmpc.systems import LTISystem
from casadi_rmpc.timing import stats_us
from casadi_rmpc.trajopt import (
    CARTPOLE_TRANSCRIPTION,
    MHERTIScheme,
    MHERTISolver,
    RTIScheme,
    RTISolver,
    cartpole_swingup_ocp,
    compile_mhe_rti,
    moving_horizon_estimator,
)

SUMMARY = "MHE: a bounded moving-horizon estimator on the cart-pole against an EKF and a Luenberger observer"
CLAIMS = (
    Claim("mhe_consistent_with_bounds", "the bounded MHE's estimate explains every measurement within the noise bound",
          "consistency/mhe", "at_least", 1.0, kind="guarantee"),
    Claim("mhe_not_worse_than_ekf", "the MHE's angle RMSE is at most the EKF's (same model, same data)",
          "rmse_ratio_theta_mhe_over_ekf", "at_most", 1.0),
    Claim("mhe_rti_equals_ipopt", "the MHE by RTI gives IPOPT's estimates (largest difference over the trials "
          "<= 1e-4)", "mhe_rti/max_abs_diff_to_ipopt", "at_most", 1e-4),
    Claim("mhe_within_budget", "MHE by RTI: at most 100 µs per update in C (full mode: the compiled library "
          "through runtime.MHEObserver)", "latency_us/rti_c_median", "at_most", 100.0),
    Claim("stage_kernel_equals_condensed", "the stage kernel's step equals the condensed DAQP's on every QP the "
          "RTI solved (the same QP sparse and condensed), to DAQP's primal tolerance (1e-6: a row it leaves "
          "violated by less counts as met; the kernel's is 1e-10)",
          "mhe_rti/max_qp_step_diff_to_condensed_daqp", "at_most", 1e-6, kind="guarantee"),
)
DT = 0.01
HORIZON = 20
C = np.array([[1.0, 0.0, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0]])
V_BOUND = np.array([0.02, 0.05])  # m, rad: uniform measurement noise
W_BOUND = np.array([0.0, 0.0, 0.02, 0.05])  # m/s, rad/s per step: uniform process disturbance
CHOICES = {
    "plant": "RK4 cart-pole at 100 Hz, w uniform in ±(0, 0, 0.02, 0.05) per step on the velocities",
    "measurement": "y = (p, θ) + v, v uniform in ±(0.02 m, 0.05 rad)",
    "controller": "the swing-up RTI (N = 20, 50 ms stages, 5 samples per stage) on the true state",
    "mhe": f"N = {HORIZON}, Q_w = 3 / w̄² (per state, w̄ >= 1e-3), R_v = 3 / v̄² (the uniform variances' inverses), "
           "P_arrival = 10 I, w and v bounded by their boxes; prior x̄ the previous window's second node",
    "mhe_rti": "the same NLP by Gauss-Newton RTI (trajopt.MHERTISolver, the sparse QP by the stage kernel: Riccati "
               "recursion and a dual active set), iterated from the shifted window until its primal residual is "
               "<= 1e-6 (at most 3 QPs); its estimates are used when the stationarity residual is still above 1e-6 "
               "(accept_inaccurate); the same iteration on the QP condensed onto (w, x_0) by DAQP as the cross-check "
               "and the latency's baseline",
    "ekf": "Q = w̄² / 3, R = v̄² / 3, P_0 = 0.1 I",
    "luenberger": "predictor-corrector on the upright linearization, L the steady-state Kalman gain (same Q, R)",
    "consistency": "the share of steps with |y_k - C x̂_k| <= v̄ + 1e-6 in every component",
}


def _trajectory(seed: int, steps: int):
    """A swing-up on the true state: states (T+1, 4), inputs (T, 1), measurements (T+1, 2)."""
    ocp = cartpole_swingup_ocp()
    layout = ocp.to_mpc(CARTPOLE_TRANSCRIPTION)
    rti = RTISolver(RTIScheme(layout))
    ctrl = NMPCController(rti, steps_per_stage=5, u_bounds=ocp.u_bounds)
    rng = stream(seed, "mhe_trajectory")
    x = np.array([0.0, np.pi, 0.0, 0.0]) + rng.uniform(-1, 1, 4) * np.array([0.05, 0.1, 0.05, 0.1])
    ctrl.warm_start(NLPSolver(layout.declaration).solve(x).z)
    F = ocp.system.discretize(DT, "rk4")
    X, U = [x], []
    for _ in range(steps):
        u = np.asarray(ctrl(x).u, float)
        x = np.asarray(F(x, u, []), float).ravel() + rng.uniform(-W_BOUND, W_BOUND)
        X.append(x)
        U.append(u)
    X = np.array(X)
    Y = X @ C.T + rng.uniform(-V_BOUND, V_BOUND, (steps + 1, 2))
    return ocp.system, X, np.array(U), Y


X0_HAT = np.array([0.0, np.pi, 0.0, 0.0])


def _layout(system):
    w = np.maximum(W_BOUND, 1e-3)
    return moving_horizon_estimator(system, N=HORIZON, dt=DT, measurement=C, Q_w=np.diag(3 / w ** 2),
                                    R_v=np.diag(3 / V_BOUND ** 2), P_arrival=10 * np.eye(4),
                                    w_bounds=(-w, w), v_bounds=(-V_BOUND, V_BOUND))


def _rti_estimator(layout, library=None, qp_solver="riccati") -> MHEObserver:
    scheme = MHERTIScheme(layout, qp_solver=qp_solver)
    return MHEObserver(MHERTISolver(scheme, library), layout, X0_HAT, accept_inaccurate=True)


def _estimators(system, compiled_dir=None):
    w = np.maximum(W_BOUND, 1e-3)
    x0_hat = X0_HAT
    layout = _layout(system)
    options = {"ipopt.print_level": 0, "print_time": False}
    if compiled_dir is None:
        solver = NLPSolver(layout.declaration, options=options)
    else:
        from casadi_rmpc.codegen import compile_casadi_solver

        solver = compile_casadi_solver(layout.declaration, compiled_dir, "ipopt", options=options)
    Q, R = np.diag(w ** 2 / 3), np.diag(V_BOUND ** 2 / 3)
    lin = system.linearize(np.zeros(4), np.zeros(1), dt=DT)
    # the predictor-corrector's steady-state Kalman gain L = P C'(C P C' + R)^-1, P the prediction
    # covariance of the upright linearization (its Riccati equation, by duality with LQR)
    P = _dare(lin.A, C, Q, R)
    L = P @ C.T @ np.linalg.inv(C @ P @ C.T + R)
    luen = LuenbergerObserver(LTISystem(lin.A, lin.B, C, dt=DT), L, x0_hat=x0_hat - np.array([0, 2 * np.pi, 0, 0]))
    return {"mhe": MHEObserver(solver, layout, x0_hat), "mhe_rti": _rti_estimator(layout),
            "mhe_rti_condensed": _rti_estimator(layout, qp_solver="daqp"),
            "ekf": ExtendedKalmanFilter(system, DT, C, Q, R, 0.1 * np.eye(4), x0_hat),
            "luenberger": luen}


def _dare(A, C, Q, R):
    from scipy.linalg import solve_discrete_are

    return solve_discrete_are(A.T, C.T, Q, R)


def _replay(obs, X, U, Y, wrap: bool):
    """The estimator over the recorded run; the Luenberger observer works in the upright
    linearization's coordinates (θ measured from upright, wrapped to (-π, π])."""
    Yo = Y.copy()
    if wrap:
        Yo[:, 1] = np.angle(np.exp(1j * Y[:, 1]))
    est, times = [obs.reset(Yo[0])], []
    for k in range(len(U)):
        t = time.perf_counter()
        est.append(obs.update(Yo[k + 1], U[k]))
        times.append(time.perf_counter() - t)
    E = np.array(est)
    if wrap:  # back to the run's angle (the same branch as the true θ)
        E[:, 1] += np.round((X[:, 1] - E[:, 1]) / (2 * np.pi)) * 2 * np.pi
    return E, times


def run(fast: bool, seed: int, out: Path) -> dict:
    trials, steps = (1, 150) if fast else (10, 300)
    names = ("mhe", "mhe_rti", "mhe_rti_condensed", "ekf", "luenberger")
    sq = {n: [] for n in names}
    sq_last = {n: [] for n in names}
    consistent = {n: [] for n in names}
    times = {n: [] for n in names}
    faults, rti_faults, rti_diff, condensed_diff, step_diff, qps = 0, 0, 0.0, 0.0, 0.0, 0
    example = None
    for trial in range(trials):
        system, X, U, Y = _trajectory(seed * 1000 + trial, steps)
        if trial == 0:
            example = (X, {})
        estimators = _estimators(system)
        estimators["mhe_rti"].solver.record = []  # every QP the kernel solves: (z̄, p)
        for name, obs in estimators.items():
            E, t = _replay(obs, X, U, Y, wrap=name == "luenberger")
            err = E - X
            sq[name].append(err ** 2)
            sq_last[name].append(err[-int(1 / DT):] ** 2)
            resid = np.abs(Y - E @ C.T)
            consistent[name].append(np.all(resid <= V_BOUND + 1e-6, axis=1))
            times[name] += t
            if name == "mhe":
                faults += len(obs.faults)
                E_ipopt = E
            if name == "mhe_rti":
                rti_faults += len(obs.faults)
                rti_diff = max(rti_diff, float(np.abs(E - E_ipopt).max()))
                E_rti = E
            if name == "mhe_rti_condensed":
                # the estimates agree to the iteration's stopping rule (a sample may stop one QP
                # apart); the QPs themselves must agree: each recorded one solved by both
                condensed_diff = max(condensed_diff, float(np.abs(E - E_rti).max()))
                kernel = estimators["mhe_rti"].solver
                for z_bar, p in kernel.record:
                    step_diff = max(step_diff, float(np.abs(kernel.step_at(z_bar, p) - obs.solver.step_at(z_bar, p)).max()))
                qps += len(kernel.record)
            if trial == 0 and name != "mhe_rti_condensed":  # the kernel's estimates, drawn once
                example[1][name] = E
    rmse = {n: np.sqrt(np.mean(np.concatenate(sq[n]), axis=0)).tolist() for n in names}
    rmse_last = {n: np.sqrt(np.mean(np.concatenate(sq_last[n]), axis=0)).tolist() for n in names}
    latency = stats_us(times["mhe"])
    latency.update({"ekf": stats_us(times["ekf"]), "luenberger": stats_us(times["luenberger"]),
                    "mhe_rti_interpreted": stats_us(times["mhe_rti"]),
                    "mhe_rti_condensed_interpreted": stats_us(times["mhe_rti_condensed"]), "rti_c_median": None})
    # the contract's rmse holds the three estimators compared; the RTI's figures sit under mhe_rti
    rti = {"max_abs_diff_to_ipopt": rti_diff, "faults": rti_faults,
           "qp_solver": "riccati (the stage kernel on the sparse QP)", "max_abs_diff_to_condensed_daqp": condensed_diff,
           "max_qp_step_diff_to_condensed_daqp": step_diff, "qps_compared": qps,
           "rmse": rmse.pop("mhe_rti"), "rmse_last_second": rmse_last.pop("mhe_rti")}
    for table in (rmse, rmse_last):
        table.pop("mhe_rti_condensed")
    if not fast:
        system, X, U, Y = _trajectory(seed * 1000, steps)
        compiled = _estimators(system, out / "codegen")["mhe"]
        _, t = _replay(compiled, X, U, Y, wrap=False)
        latency["mhe_compiled"] = stats_us(t)
        layout = _layout(system)
        # the kernel and the condensed DAQP compiled, replayed in turn on the same run (the baseline
        # in the same process)
        for name, qp_solver in (("mhe_rti_compiled", "riccati"), ("mhe_rti_condensed_compiled", "daqp")):
            library = compile_mhe_rti(MHERTIScheme(layout, qp_solver=qp_solver), out / "codegen")
            observer = _rti_estimator(layout, library, qp_solver)
            _, t = _replay(observer, X, U, Y, wrap=False)
            latency[name] = stats_us(t)
            rti[f"{name}_faults"] = len(observer.faults)
        latency["rti_c_median"] = latency["mhe_rti_compiled"]["median"]
        rti["speedup_over_condensed_compiled"] = (latency["mhe_rti_condensed_compiled"]["median"]
                                                  / latency["mhe_rti_compiled"]["median"])
    results = {
        "rmse": rmse, "rmse_last_second": rmse_last, "state_names": ["p", "θ", "v", "ω"],
        "rmse_ratio_theta_mhe_over_ekf": rmse["mhe"][1] / rmse["ekf"][1],
        "consistency": {n: float(np.mean(np.concatenate(consistent[n]))) for n in names},
        "latency_us": latency, "mhe_faults": faults, "mhe_rti": rti, "trials": trials, "steps": steps, "choices": CHOICES,
    }
    results["figures"] = [_figure(example, out / "mhe_cartpole.png")]
    return results


def _figure(example, path) -> str:
    import matplotlib.pyplot as plt

    X, est = example
    t = np.arange(len(X)) * DT
    fig, axes = plt.subplots(2, 1, figsize=(7.5, 5.5), sharex=True)
    for name, E in est.items():
        axes[0].plot(t, E[:, 1] - X[:, 1], lw=0.8, label=name)
        axes[1].plot(t, E[:, 3] - X[:, 3], lw=0.8, label=name)
    axes[0].set_ylabel("θ̂ - θ [rad]")
    axes[1].set_ylabel("ω̂ - ω [rad/s]")
    axes[1].set_xlabel("time [s]")
    axes[0].set_ylim(-0.2, 0.2)
    axes[1].set_ylim(-2, 2)
    axes[0].legend(fontsize=7)
    axes[0].set_title("Estimation errors during a swing-up: MHE (IPOPT, RTI), EKF, Luenberger")
    return plotting.save(fig, path)
