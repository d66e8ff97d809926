"""Moving-horizon estimation (trajopt.moving_horizon_estimator, runtime.MHEObserver) and the EKF:
exact without noise, consistent with the noise bounds, faults and bad input typed."""

import casadi as ca
import numpy as np
import pytest

from casadi_rmpc.errors import ArtifactMismatchError, CodegenUnsupportedError, DimensionError, InvalidArgumentError
from casadi_rmpc.runtime import ExtendedKalmanFilter, MHEObserver
from casadi_rmpc.solvers import NLPSolver
from casadi_rmpc.systems import NonlinearSystem
from casadi_rmpc.trajopt import MHERTIScheme, MHERTISolver, compile_mhe_rti, moving_horizon_estimator

DT = 0.05


def _pendulum():
    x, u = ca.SX.sym("x", 2), ca.SX.sym("u", 1)
    return NonlinearSystem(x, u, ca.vertcat(x[1], -9.81 * ca.sin(x[0]) - 0.2 * x[1] + u), name="pendulum")


def _run(noise, seed=0, steps=60, N=10, bounds=True, solver=None):
    sys_ = _pendulum()
    F = sys_.discretize(DT, "rk4")
    rng = np.random.default_rng(seed)
    C = np.array([[1.0, 0.0]])
    v_bar = np.array([noise]) if noise else np.array([1e-9])
    x = np.array([0.4, 0.0])
    X, U = [x], []
    for k in range(steps):
        u = np.array([np.sin(0.3 * k)])
        x = np.asarray(F(x, u, []), float).ravel()
        X.append(x)
        U.append(u)
    X = np.array(X)
    Y = X @ C.T + (rng.uniform(-noise, noise, (steps + 1, 1)) if noise else 0.0)
    lay = moving_horizon_estimator(sys_, N=N, dt=DT, measurement=C, Q_w=1e4 * np.eye(2), R_v=np.eye(1) / v_bar[0] ** 2
                                   if noise else np.eye(1), P_arrival=np.eye(2),
                                   v_bounds=(-v_bar, v_bar) if bounds and noise else None)
    if solver is None:
        obs = MHEObserver(NLPSolver(lay.declaration, options={"ipopt.print_level": 0, "print_time": False}), lay,
                          x0_hat=[0.3, 0.1])
    else:
        obs = MHEObserver(solver(lay), lay, x0_hat=[0.3, 0.1], accept_inaccurate=True)
    E = [obs.reset(Y[0])] + [obs.update(Y[k + 1], U[k]) for k in range(steps)]
    return X, np.array(E), Y, C, v_bar, obs


def test_without_noise_the_estimate_converges_to_the_state():
    """A wrong prior (0.3, 0.1) against the true (0.4, 0): once the window holds enough
    measurements of the angle, the velocity is recovered too (observability through the model)."""
    X, E, *_ , obs = _run(0.0)
    assert not obs.faults
    assert np.max(np.abs(E[-20:] - X[-20:])) < 1e-3


def test_a_bounded_mhe_explains_every_measurement_within_the_noise_bound():
    X, E, Y, C, v_bar, obs = _run(0.02, steps=80)
    resid = np.abs(Y - E @ C.T)
    assert not obs.faults and np.all(resid <= v_bar + 1e-6)
    assert np.sqrt(np.mean((E[20:, 0] - X[20:, 0]) ** 2)) < 0.02  # better than the raw measurement's bound


def test_the_ekf_tracks_the_same_run():
    sys_ = _pendulum()
    X, _, Y, C, v_bar, _ = _run(0.02, steps=80)
    ekf = ExtendedKalmanFilter(sys_, DT, C, 1e-6 * np.eye(2), (v_bar ** 2 / 3) * np.eye(1), np.eye(2), [0.3, 0.1])
    U = [np.array([np.sin(0.3 * k)]) for k in range(80)]
    E = np.array([ekf.reset(Y[0])] + [ekf.update(Y[k + 1], U[k]) for k in range(80)])
    assert np.sqrt(np.mean((E[20:] - X[20:]) ** 2)) < 0.05


def test_faults_and_bad_input_are_typed():
    sys_ = _pendulum()
    with pytest.raises(InvalidArgumentError, match="v_bounds must hold 0"):
        moving_horizon_estimator(sys_, N=5, dt=DT, measurement=[[1.0, 0.0]], Q_w=np.eye(2), R_v=np.eye(1),
                                 P_arrival=np.eye(2), v_bounds=([0.1], [0.2]))
    with pytest.raises(DimensionError):
        moving_horizon_estimator(sys_, N=5, dt=DT, measurement=[[1.0, 0.0, 0.0]], Q_w=np.eye(2), R_v=np.eye(1),
                                 P_arrival=np.eye(2))
    with pytest.raises(InvalidArgumentError, match="N must be >= 1"):
        moving_horizon_estimator(sys_, N=0, dt=DT, measurement=[[1.0, 0.0]], Q_w=np.eye(2), R_v=np.eye(1),
                                 P_arrival=np.eye(2))
    lay = moving_horizon_estimator(sys_, N=5, dt=DT, measurement=[[1.0, 0.0]], Q_w=np.eye(2), R_v=np.eye(1),
                                   P_arrival=np.eye(2))
    obs = MHEObserver(NLPSolver(lay.declaration, options={"ipopt.print_level": 0, "print_time": False}), lay, [0, 0])
    with pytest.raises(InvalidArgumentError, match="before reset"):
        obs.update([0.1], [0.0])
    x0 = obs.reset([0.1])
    x1 = obs.update([np.nan], [0.0])  # a NaN measurement: a logged fault, the model's prediction
    assert obs.faults and "nan_measurement" in obs.faults[0] and np.all(np.isfinite(x1))
    assert np.allclose(x1, np.asarray(lay.step(x0, [0.0]), float).ravel())
    with pytest.raises(DimensionError, match="ny = 1"):
        obs.update([0.1, 0.2], [0.0])


def test_a_sample_without_a_new_measurement_is_never_read():
    """update(y, u, fresh=False) (a camera's repeated frame): the sample enters the window
    unmeasured, so its y may be anything, NaN included (no fault), and the estimates are those of
    the same run with the true value there; with the value read, they differ."""
    sys_ = _pendulum()
    lay = moving_horizon_estimator(sys_, N=6, dt=DT, measurement=[[1.0, 0.0]], Q_w=1e4 * np.eye(2), R_v=np.eye(1) / 0.05 ** 2,
                                   P_arrival=np.eye(2), v_bounds=(-np.array([0.05]), np.array([0.05])))
    rng = np.random.default_rng(8)
    F = sys_.discretize(DT, "rk4")
    x, ys, us = np.array([0.4, 0.0]), [], []
    for k in range(15):
        u = np.array([np.sin(0.3 * k)])
        x = np.asarray(F(x, u, []), float).ravel()
        ys.append(x[:1] + rng.uniform(-0.05, 0.05, 1))
        us.append(u)

    def estimates(value_at_9, fresh_at_9):
        obs = MHEObserver(MHERTISolver(MHERTIScheme(lay, qp_solver="riccati")), lay, [0.3, 0.1],
                          accept_inaccurate=True)
        out = [obs.reset([0.4])]
        for k, (y, u) in enumerate(zip(ys, us)):
            out.append(obs.update(value_at_9 if k == 9 else y, u, fresh=fresh_at_9 or k != 9))
        return np.array(out), obs.faults

    reference, _ = estimates(ys[9], False)
    for value in ([1e3], [np.nan]):
        E, faults = estimates(value, False)
        assert not faults and np.array_equal(E, reference)
    measured, _ = estimates(ys[9], True)
    assert np.abs(measured[10:] - reference[10:]).max() > 1e-9


@pytest.mark.parametrize("qp_solver", ["daqp", "hpipm", "riccati"])
def test_mhe_by_rti_gives_ipopts_estimates_and_keeps_the_noise_bounds(qp_solver):
    """The real-time iteration (condensed DAQP, HPIPM or the stage kernel on the sparse QP) against IPOPT on the
    same bounded window: the same estimates (to the 1e-6 residuals both stop at), every one
    consistent with the bound, no fault."""
    X, E_ipopt, Y, C, v_bar, _ = _run(0.05, seed=3)
    solver = lambda lay: MHERTISolver(MHERTIScheme(lay, qp_solver=qp_solver))  # noqa: E731
    _, E, _, _, _, obs = _run(0.05, seed=3, solver=solver)
    assert not obs.faults
    assert np.max(np.abs(E - E_ipopt)) < 1e-4
    assert np.all(np.abs(Y - E @ C.T) <= v_bar + 1e-6)
    assert obs.last.status.value in ("optimal", "inaccurate") and obs.last.primal_residual <= 1e-6


def _interpreted(qp_solver):
    return lambda lay: MHERTISolver(MHERTIScheme(lay, qp_solver=qp_solver))


def _compiled(qp_solver, folder):
    """A builder of the estimator's RTI compiled into ``folder``."""
    def build(lay):
        scheme = MHERTIScheme(lay, qp_solver=qp_solver)
        return MHERTISolver(scheme, compile_mhe_rti(scheme, folder))
    return build


def test_compiled_mhe_rti_matches_the_interpreted_one(tmp_path):
    _, E_interp, *_ = _run(0.05, seed=4, steps=30, solver=_interpreted("daqp"))
    _, E_c, _, _, _, obs = _run(0.05, seed=4, steps=30, solver=_compiled("daqp", tmp_path))
    assert obs.solver.compiled and not obs.faults
    assert np.max(np.abs(E_c - E_interp)) < 1e-9


def test_the_compiled_stage_kernel_gives_the_condensed_daqps_estimates(tmp_path):
    """qp_solver="riccati" compiled (the stages' data, the kernel and the sample's driver in one
    library) against the condensed DAQP interpreted: the same QPs, so the same estimates to the
    QPs' rounding."""
    _, E_daqp, *_ = _run(0.05, seed=5, steps=40, solver=_interpreted("daqp"))
    _, E, _, _, _, obs = _run(0.05, seed=5, steps=40, solver=_compiled("riccati", tmp_path))
    assert obs.solver.compiled and not obs.faults
    assert np.max(np.abs(E - E_daqp)) < 1e-8
    assert "mhe-rti-riccati-compiled" == obs.last.solver


def test_the_compiled_sample_in_c_equals_the_python_loop_and_its_kkt_check(tmp_path):
    """The compiled riccati sample (one C call: QPs, steps, the residuals from the stages' data)
    against the same kernel driven from Python with the KKT function: the same estimates, and its
    residuals are the KKT function's at its answer."""
    _, E_py, *_ = _run(0.05, seed=6, steps=30, solver=_interpreted("riccati"))
    _, E_c, _, _, _, obs = _run(0.05, seed=6, steps=30, solver=_compiled("riccati", tmp_path))
    assert not obs.faults and np.max(np.abs(E_c - E_py)) < 1e-9
    s, sol = obs.solver, obs.last
    primal, dual = (float(v) for v in s.scheme.kkt_fn(sol.z, s._p, sol.lam_g, sol.lam_z))
    assert abs(primal - sol.primal_residual) <= 1e-12 + 1e-9 * primal
    assert abs(dual - sol.dual_residual) <= 1e-12 + 1e-9 * dual


def test_mhe_rti_bad_input_is_typed(tmp_path):
    lay = moving_horizon_estimator(_pendulum(), N=5, dt=DT, measurement=[[1.0, 0.0]], Q_w=np.eye(2), R_v=np.eye(1),
                                   P_arrival=np.eye(2))
    with pytest.raises(InvalidArgumentError, match="qp_solver"):
        MHERTIScheme(lay, qp_solver="osqp")
    auto = MHERTIScheme(lay).size()["choice"]  # the default: the stage kernel where a compiler is found
    assert auto["requested"] == "auto" and auto["qp_solver"] == "riccati"
    with pytest.raises(InvalidArgumentError, match="MHELayout"):
        MHERTIScheme(lay.declaration)
    with pytest.raises(InvalidArgumentError, match="primal_tol"):
        MHERTISolver(lay, primal_tol=0.0)
    with pytest.raises(CodegenUnsupportedError, match="daqp"):
        compile_mhe_rti(MHERTIScheme(lay, qp_solver="hpipm"), tmp_path)
    other = moving_horizon_estimator(_pendulum(), N=6, dt=DT, measurement=[[1.0, 0.0]], Q_w=np.eye(2),
                                     R_v=np.eye(1), P_arrival=np.eye(2))
    library = compile_mhe_rti(MHERTIScheme(other), tmp_path)
    with pytest.raises(ArtifactMismatchError, match="another declaration"):
        MHERTISolver(MHERTIScheme(lay), library)  # another estimator's library


def test_with_the_ekf_arrival_a_linear_mhe_without_bounds_is_the_kalman_filter():
    """arrival="ekf": the arrival cost summarizes the data before the window by an EKF step per
    sample leaving it, so on a linear model without bounds the MHE is the full-information
    estimate, which is the Kalman filter (same Q = Q_w⁻¹, R = R_v⁻¹, P_0 = P_arrival⁻¹); with the
    fixed weight it is not. Checked along 40 samples, long after the window (N = 4) slides."""
    x, u = ca.SX.sym("x", 2), ca.SX.sym("u", 1)
    sys_ = NonlinearSystem(x, u, ca.vertcat(x[1], -0.5 * x[0] - 0.1 * x[1] + u), name="oscillator")
    F = sys_.discretize(DT, "rk4")
    Qw, Rv, P0 = np.diag([400.0, 100.0]), np.array([[25.0]]), np.diag([4.0, 2.0])
    lay = moving_horizon_estimator(sys_, N=4, dt=DT, measurement=[[1.0, 0.0]], Q_w=Qw, R_v=Rv, P_arrival=P0)
    rng = np.random.default_rng(11)
    xt, ys, us = np.array([0.5, -0.2]), [], []
    for k in range(40):
        uk = np.array([np.cos(0.2 * k)])
        xt = np.asarray(F(xt, uk, []), float).ravel() + rng.normal(0, 0.05, 2)
        ys.append(xt[:1] + rng.normal(0, 0.2, 1))
        us.append(uk)
    y0 = np.array([0.45])
    kf = ExtendedKalmanFilter(sys_, DT, [[1.0, 0.0]], np.linalg.inv(Qw), np.linalg.inv(Rv), np.linalg.inv(P0),
                              [0.3, 0.0])
    E_kf = [kf.reset(y0)] + [kf.update(y, uk) for y, uk in zip(ys, us)]
    estimates = {}
    for arrival in ("ekf", "fixed"):
        obs = MHEObserver(MHERTISolver(MHERTIScheme(lay, qp_solver="riccati")), lay, [0.3, 0.0],
                          accept_inaccurate=True, arrival=arrival)
        estimates[arrival] = np.array([obs.reset(y0)] + [obs.update(y, uk) for y, uk in zip(ys, us)])
        assert not obs.faults
    assert np.abs(estimates["ekf"] - np.array(E_kf)).max() < 1e-8
    assert np.abs(estimates["fixed"] - np.array(E_kf)).max() > 1e-4
    with pytest.raises(InvalidArgumentError, match="arrival"):
        MHEObserver(MHERTISolver(MHERTIScheme(lay)), lay, [0.0, 0.0], arrival="smoothed")
