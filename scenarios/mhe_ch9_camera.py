"""Moving-horizon estimation on Ch. 9's camera (beyond the text, issue 41): does a bounded MHE keep
the catch's estimation error inside the text's set R^est more often than the text's observer?

The catch's relative model (9.4), e⁺ = e + dt u, dt = 0.01 s, from e_0 uniform in the author's
initial-error box E_tr (``kendama.author_e_tr("text")``), the input u = K e on the true state
(the tube's gain K = -29.65 I, clipped to ±8 m/s: the nominal approach, the same for every
estimator), 1 s per roll-out. The camera (9.15): per axis a truncated normal, σ = 0.05/3 m,
k = 3 (support V = ±0.05 m, as ``s9_3_3_camera_noise_histogram``), y = e + v. Two frame rates:
one frame per control step (the model y_t = e_t + v_t that R^est is built on) and the text's
60 FPS read at 100 Hz (a step may see the previous step's frame: y_t = e_s + v_s, s < t).

Estimators on the same frames and inputs:

* the text's observer (§9.3.2): the prediction-form Luenberger observer with L = diag(0.25,
  0.267), ê_0 by (9.14) (``initial_estimate``): its error stays in R^est, the mRPI set of
  δ⁺ = (I - L) δ - L v, by construction;
* the Kalman filter of the same model (``runtime.ExtendedKalmanFilter``: linear here), R the
  truncated normal's variance, a process noise of 1e-10 (the model is exact), P_0 E_tr's variance;
* the bounded MHE (``trajopt.moving_horizon_estimator``, N = 10, w within ±1e-6, v within V, the
  arrival prior ê_0 with E_tr's inverse variance, R the inverse noise variance) by real-time
  iteration on the stage kernel (``MHERTISolver(..., qp_solver="riccati")``: the model is linear,
  so one QP is the MHE's exact answer), cross-checked against IPOPT on the first roll-outs; and
  the same MHE told which frames are new (``MHEObserver.update(..., fresh=False)`` for a
  repeated frame, which then enters its window unmeasured: the camera's frame stamp says so);
  and that one with its arrival prior set by an EKF on the samples leaving the window
  (``MHEObserver(..., arrival="ekf")``), where the others keep the fixed weight.

Reported per estimator and frame rate: the share of steps with e - ê ∈ R^est and the share of
roll-outs inside at every step (Wilson intervals), the RMSE per axis, and the share of new
frames whose estimate explains them within V.
"""

from __future__ import annotations

from pathlib import Path

import casadi as ca
import numpy as np

from casadi_rmpc import plotting
from casadi_rmpc.algorithms import kendama as kd
from casadi_rmpc.experiments.claims import Claim
from casadi_rmpc.experiments.montecarlo import rate
from casadi_rmpc.experiments.seeds import seed_sequence, stream
from casadi_rmpc.formulations.output_feedback import initial_estimate, output_feedback_tube_sets
from casadi_rmpc.plants import Camera
from casadi_rmpc.runtime import ExtendedKalmanFilter, LuenbergerObserver, MHEObserver
from casadi_rmpc.sets import Box
from casadi_rmpc.solvers import NLPSolver
from casadi_rmpc.systems import NonlinearSystem
from casadi_rmpc.trajopt import MHERTIScheme, MHERTISolver, moving_horizon_estimator

SUMMARY = ("MHE: a bounded moving-horizon estimator on Ch. 9's camera (the catch's relative model) against the "
           "text's Luenberger observer and a Kalman filter: the share of steps inside R^est")
CLAIMS = (
    Claim("luenberger_inside_R_est", "the text's observer keeps e - ê in R^est at every step of every roll-out "
          "(one frame per step: R^est is its error's RPI set, ê_0 from (9.14))", "inside_R_est/per_step/luenberger/value",
          "at_least", 1.0, kind="guarantee"),
    Claim("mhe_consistent_with_V", "the bounded MHE's estimate explains every frame within V (one frame per step)",
          "consistency/per_step/mhe", "at_least", 1.0, kind="guarantee"),
    Claim("mhe_kernel_equals_ipopt", "the MHE by the stage kernel gives IPOPT's estimates (the first roll-outs; "
          "largest difference <= 1e-6)", "mhe_max_abs_diff_to_ipopt", "at_most", 1e-6, kind="guarantee"),
)
SIGMA = np.array([0.05 / 3, 0.05 / 3])  # m per axis, k = 3: V = ±0.05 m (s9_3_3_camera_noise_histogram)
K_TRUNC = 3.0
HORIZON = 10
ROLLOUT_STEPS = int(round(kd.ROLLOUT_S / kd.DT))
RATES = {"per_step": 1.0 / kd.DT, "fps60": 60.0}
CHOICES = {
    "plant": "(9.4) e+ = e + dt u, dt = 0.01 s, exact (no model error: W = None as in (9.18)); e_0 uniform in E_tr",
    "input": "u = K e on the true state, K = -29.65 I, clipped to ±8 m/s, the same for every estimator",
    "camera": "truncated normal per axis, σ = 0.05/3 m, k = 3 (V = ±0.05 m); one frame per step, or 60 FPS read "
              "at 100 Hz",
    "luenberger": "prediction form, L = diag(0.25, 0.267), ê_0 by (9.14) from R^est and E_tr",
    "kalman": "ExtendedKalmanFilter on the linear model, R = the truncated normal's variance, Q = 1e-10 I, P_0 = "
              "E_tr's variance (uniform), x̂_0 = ê_0",
    "mhe": f"N = {HORIZON}, w within ±1e-6 with Q_w = 1e8 I, v within V with R_v = the inverse variance, arrival "
           "prior ê_0 with E_tr's inverse variance; by RTI on the stage kernel (one QP: the model is linear)",
    "mhe_fresh": "the same MHE, a repeated frame passed as no measurement (fresh=False)",
    "mhe_fresh_ekf_arrival": "mhe_fresh with its arrival weight moved by an EKF's covariance recursion along its "
                             "estimates (MHEObserver(arrival='ekf'))",
    "consistency": "the share of new frames y_t (taken at t) with |y_t - ê_t| <= v̄ + 1e-6 per axis",
}


def _truncated_variance(k: float) -> float:
    """Var of N(0, 1) truncated to [-k, k]: 1 - 2 k φ(k) / (2 Φ(k) - 1)."""
    from scipy.stats import norm

    return 1.0 - 2.0 * k * norm.pdf(k) / (2.0 * norm.cdf(k) - 1.0)


def _relative_system() -> NonlinearSystem:
    e, u = ca.SX.sym("e", 2), ca.SX.sym("u", 2)
    return NonlinearSystem(e, u, u, name="catch_relative")  # ė = u: its Euler step is (9.4) exactly


def _design():
    E_tr = kd.author_e_tr("text")
    sys_ = kd.system()
    V = Box(-K_TRUNC * SIGMA, K_TRUNC * SIGMA)
    E, U = kd.state_set(E_tr), Box(-kd.U_MAX * np.ones(2), kd.U_MAX * np.ones(2))
    sets = output_feedback_tube_sets(sys_, kd.K_GAIN, kd.L_GAIN, E, U, V)
    return E_tr, sets.R_est, initial_estimate(sets.R_est, E_tr)


def _estimators(e0_hat, E_tr):
    """The estimators (each ``reset`` per roll-out), the MHE's layout, and the same MHE by IPOPT."""
    lo, hi = E_tr.bounds()
    var_tr = ((hi - lo) / 2) ** 2 / 3  # a uniform e_0 in E_tr
    var_v = SIGMA ** 2 * _truncated_variance(K_TRUNC)
    system = _relative_system()
    layout = moving_horizon_estimator(system, N=HORIZON, dt=kd.DT, measurement=np.eye(2), Q_w=1e8 * np.eye(2),
                                      R_v=np.diag(1 / var_v), P_arrival=np.diag(1 / var_tr), method="euler",
                                      w_bounds=(-1e-6 * np.ones(2), 1e-6 * np.ones(2)),
                                      v_bounds=(-K_TRUNC * SIGMA, K_TRUNC * SIGMA), name="mhe_catch")
    scheme = MHERTIScheme(layout, qp_solver="riccati")  # one scheme: each solver keeps its own iterate
    mhe = lambda arrival: MHEObserver(MHERTISolver(scheme), layout, e0_hat, accept_inaccurate=True,  # noqa: E731
                                      arrival=arrival)
    ipopt = MHEObserver(NLPSolver(layout.declaration, options={"ipopt.print_level": 0, "print_time": False}), layout,
                        e0_hat)
    return {"luenberger": LuenbergerObserver(kd.system(), kd.L_GAIN, x0_hat=e0_hat, form="prediction"),
            "kalman": ExtendedKalmanFilter(system, kd.DT, np.eye(2), 1e-10 * np.eye(2), np.diag(var_v),
                                           np.diag(var_tr), e0_hat, method="euler"),
            "mhe": mhe("fixed"), "mhe_fresh": mhe("fixed"), "mhe_fresh_ekf_arrival": mhe("ekf")}, layout, ipopt


def _rollout(seed: int, E_tr, rate_hz: float):
    """True errors (T+1, 2), inputs (T, 2) and frames (T+1, 2) of one roll-out."""
    rng = stream(seed, "camera_rollout")
    lo, hi = E_tr.bounds()
    e = rng.uniform(lo, hi)
    cam = Camera(SIGMA, k=K_TRUNC, rate_hz=rate_hz, seed=int(seed_sequence(seed, "camera").generate_state(1)[0]))
    X, U, Y, F = [e], [], [cam.measure(0.0, e)], [True]
    for t in range(ROLLOUT_STEPS):
        u = np.clip(kd.K_GAIN @ e, -kd.U_MAX, kd.U_MAX)
        e = e + kd.DT * u
        X.append(e)
        U.append(u)
        Y.append(cam.measure((t + 1) * kd.DT, e))
        F.append(cam.stamp == (t + 1) * kd.DT)  # a new frame, taken now (not the previous step's)
    return np.array(X), np.array(U), np.array(Y), np.array(F)


def _replay(obs, U, Y, fresh=None) -> np.ndarray:
    """The estimates over a roll-out; ``fresh``: tell the (MHE) observer which frames are new."""
    est = [obs.reset(Y[0])]
    for k in range(len(U)):
        est.append(obs.update(Y[k + 1], U[k]) if fresh is None else obs.update(Y[k + 1], U[k], fresh=bool(fresh[k + 1])))
    return np.array(est)


def run(fast: bool, seed: int, out: Path) -> dict:
    rollouts = 20 if fast else 500
    checked = 2 if fast else 10  # roll-outs whose MHE is also solved by IPOPT
    E_tr, R_est, e0_hat = _design()
    names = ("luenberger", "kalman", "mhe", "mhe_fresh", "mhe_fresh_ekf_arrival")
    results = {"rollouts": rollouts, "steps_per_rollout": ROLLOUT_STEPS + 1, "choices": CHOICES,
               "R_est_half_width": ((R_est.bounds()[1] - R_est.bounds()[0]) / 2).tolist(),
               "e0_hat": e0_hat.tolist(), "inside_R_est": {}, "always_inside_R_est": {}, "rmse": {},
               "consistency": {}, "mhe_faults": {}}
    ipopt_diff, example = 0.0, None
    V_bar = K_TRUNC * SIGMA
    estimators, layout, ipopt = _estimators(e0_hat, E_tr)  # built once: reset per roll-out
    for label, rate_hz in RATES.items():
        inside = {n: 0 for n in names}
        always = {n: 0 for n in names}
        consistent = {n: 0 for n in names}
        sq = {n: [] for n in names}
        steps, frames, faults = 0, 0, {n: 0 for n in names if n.startswith("mhe")}
        for r in range(rollouts):
            X, U, Y, F = _rollout(seed * 100_000 + r, E_tr, rate_hz)
            steps += len(X)
            frames += int(F.sum())
            for name, obs in estimators.items():
                E = _replay(obs, U, Y, F if name.startswith("mhe_fresh") else None)
                err = X - E
                ok = np.array([R_est.contains(d, tol=1e-9) for d in err])
                inside[name] += int(ok.sum())
                always[name] += int(ok.all())
                consistent[name] += int(np.all(np.abs(Y - E) <= V_bar + 1e-6, axis=1)[F].sum())
                sq[name].append(err ** 2)
                if name.startswith("mhe"):
                    faults[name] += len(obs.faults)  # reset() clears them: counted per roll-out
                if name == "mhe" and label == "per_step" and r < checked:
                    ipopt_diff = max(ipopt_diff, float(np.abs(_replay(ipopt, U, Y) - E).max()))
                if label == "per_step" and r == 0:
                    example = example or {"X": X}
                    example[name] = E
        results["inside_R_est"][label] = {n: rate(inside[n], steps, [seed, label]) for n in names}
        results["always_inside_R_est"][label] = {n: rate(always[n], rollouts, [seed, label]) for n in names}
        results["rmse"][label] = {n: np.sqrt(np.mean(np.concatenate(sq[n]), axis=0)).tolist() for n in names}
        results["consistency"][label] = {n: consistent[n] / frames for n in names}
        results.setdefault("fresh_frame_share", {})[label] = frames / steps
        results["mhe_faults"][label] = faults
    results["mhe_max_abs_diff_to_ipopt"] = ipopt_diff
    results["figures"] = [_figure(example, R_est, out / "mhe_ch9_camera.png")]
    return results


def _figure(example, R_est, path) -> str:
    import matplotlib.pyplot as plt

    X = example["X"]
    t = np.arange(len(X)) * kd.DT
    lo, hi = R_est.bounds()
    fig, axes = plt.subplots(2, 1, figsize=(7.5, 5.0), sharex=True)
    for i, ax in enumerate(axes):
        for name in ("luenberger", "kalman", "mhe"):
            ax.plot(t, X[:, i] - example[name][:, i], lw=0.9, label=name)
        ax.axhline(lo[i], color="k", lw=0.6, ls="--")
        ax.axhline(hi[i], color="k", lw=0.6, ls="--", label="R^est" if i == 0 else None)
        ax.set_ylabel(f"e{'xz'[i]} - ê{'xz'[i]} [m]")
    axes[1].set_xlabel("time [s]")
    axes[0].legend(fontsize=7, ncol=4)
    axes[0].set_title("Ch. 9's camera, one frame per step: estimation errors against R^est")
    return plotting.save(fig, path)
