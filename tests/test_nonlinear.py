"""Nonlinear models (systems.nonlinear, systems.lagrangian), trajectory optimization (trajopt) and
the MuJoCo cup-and-ball (plants.cup_ball): energy, linearization, transcriptions, TVLQR, bad input."""

import casadi as ca
import numpy as np
import pytest

from casadi_rmpc.errors import DimensionError, InvalidArgumentError, NonFiniteError
from casadi_rmpc.systems import NonlinearSystem, cart_pendulum, lagrangian_system
from casadi_rmpc.trajopt import OCP, DirectCollocation, MultipleShooting, TrajectoryOptimizer, tvlqr

MODEL = cart_pendulum(1.0, 0.005, 0.43)
SYS = MODEL.system


def test_energy_is_conserved_without_input_and_derived_terms_are_the_textbook_ones():
    x0 = np.array([0.1, 0.5, 1.2, 0.3, -0.2, 0.5])
    xs = SYS.simulate(x0, np.zeros((300, 2)), 0.01, method="rk4", substeps=4)
    E = [float(MODEL.energy(x[:3], x[3:], [])) for x in xs]
    assert max(E) - min(E) < 1e-8 * max(1.0, abs(E[0]))
    # M(q) of a cart-pendulum: [[m_c + m_b, 0, m_b l cos φ], [0, m_c + m_b, m_b l sin φ], [.., .., m_b l²]]
    phi = 0.7
    M = np.asarray(MODEL.M([0, 0, phi], [0, 0, 0], []))
    mb, l, mt = 0.005, 0.43, 1.005
    assert np.allclose(M, [[mt, 0, mb * l * np.cos(phi)], [0, mt, mb * l * np.sin(phi)],
                           [mb * l * np.cos(phi), mb * l * np.sin(phi), mb * l * l]])
    assert np.allclose(np.asarray(MODEL.G([0, 0, phi], [0, 0, 0], [])).ravel(), [0, mt * 9.81, mb * 9.81 * l * np.sin(phi)])


def test_pendulum_with_fixed_pivot_swings_at_the_small_angle_period():
    """Holding the cup still (F = weight, the cup never moves) the ball swings with ω = sqrt(g/l)."""
    F = np.tile([0.0, 1.005 * 9.81], (400, 1))
    xs = SYS.simulate([0, 0, 0.01, 0, 0, 0], F, 0.005, method="rk4")
    phi = xs[:, 2]
    crossings = np.flatnonzero(np.diff(np.sign(phi)) != 0)
    period = 2 * np.mean(np.diff(crossings)) * 0.005
    assert period == pytest.approx(2 * np.pi * np.sqrt(0.43 / 9.81), rel=5e-3)


def test_linearization_matches_finite_differences():
    x, u = np.array([0.0, 0.5, 0.9, 0.1, 0.0, 1.0]), np.array([0.3, 10.0])
    for dt in (None, 0.01):
        lin = SYS.linearize(x, u, dt=dt)
        step = (lambda z, v: SYS.derivative(z, v)) if dt is None else \
            (lambda z, v: np.asarray(SYS.discretize(dt)(z, v, []), float).ravel())
        h = 1e-6
        Afd = np.column_stack([(step(x + h * e, u) - step(x - h * e, u)) / (2 * h) for e in np.eye(6)])
        Bfd = np.column_stack([(step(x, u + h * e) - step(x, u - h * e)) / (2 * h) for e in np.eye(2)])
        assert np.allclose(lin.A, Afd, atol=1e-6) and np.allclose(lin.B, Bfd, atol=1e-6)
        assert lin.dt == dt
    assert len(SYS.linearize_along(np.zeros((4, 6)), np.zeros((3, 2)), dt=0.01)) == 3


def test_euler_is_the_text_discretization_and_rk4_is_more_accurate():
    x0, F = np.array([0, 0, 2.0, 0, 0, 0]), np.tile([0.0, 1.005 * 9.81], (100, 1))
    ref = SYS.simulate(x0, F, 0.01, method="rk4", substeps=20)
    e = SYS.simulate(x0, F, 0.01, method="euler")
    r = SYS.simulate(x0, F, 0.01, method="rk4")
    assert np.abs(r - ref).max() < 1e-3 < np.abs(e - ref).max()
    step = SYS.discretize(0.01, "euler")
    assert np.allclose(np.asarray(step(x0, F[0], [])).ravel(), x0 + 0.01 * SYS.derivative(x0, F[0]))


def test_bad_models_raise_typed_errors_before_any_solve():
    q, qd = ca.SX.sym("q", 2), ca.SX.sym("qd", 2)
    with pytest.raises(InvalidArgumentError, match="singular"):
        lagrangian_system(q, qd, 0.5 * qd[0] ** 2, 9.81 * q[1])  # q[1] has no inertia
    with pytest.raises(DimensionError, match="qdot"):
        lagrangian_system(q, ca.SX.sym("qd", 3), 0.5 * ca.sumsqr(qd), 0)
    with pytest.raises(InvalidArgumentError, match="m_ball"):
        cart_pendulum(1.0, float("nan"), 0.43)
    x, u = ca.SX.sym("x", 2), ca.SX.sym("u", 1)
    with pytest.raises(DimensionError, match="xdot"):
        NonlinearSystem(x, u, ca.vertcat(x[1], u, u))
    with pytest.raises(InvalidArgumentError, match="symbols"):
        NonlinearSystem(x, u, ca.vertcat(x[1], ca.SX.sym("free")))
    p = ca.SX.sym("p", 1)
    with pytest.raises(NonFiniteError):
        NonlinearSystem(x, u, ca.vertcat(x[1], p * u), p=p, p_default=[np.nan])
    with pytest.raises(InvalidArgumentError, match="method"):
        SYS.discretize(0.01, "leapfrog")
    with pytest.raises(InvalidArgumentError, match="dt"):
        OCP(SYS, N=10, dt=0.0)
    with pytest.raises(InvalidArgumentError, match="lower > upper"):
        OCP(SYS, N=10, dt=0.01, u_bounds=([1, 1], [0, 0]))


def _swing_ocp(N=80, phi_f=1.5):
    g = 1.005 * 9.81

    def stage(x, u, P):
        return 1e-3 * ((u[0]) ** 2 + (u[1] - g) ** 2) + 0.1 * ca.sumsqr(x[3:5])

    def terminal(x, P, E):
        return [(x[2] - P["phi_f"], 0.0, 0.0), (x[5], 0.0, 0.0)]

    return OCP(SYS, N=N, dt=0.01, stage_cost=stage, terminal_constraints=terminal,
               u_bounds=([-20, g - 20], [20, g + 20]), x_bounds=([-0.5, 0.0, -10, -2, -2, -30], [0.5, 1.0, 10, 2, 2, 30]),
               parameters={"phi_f": [phi_f]})


X0 = np.array([0.0, 0.5, 0.0, 0.0, 0.0, 0.0])


@pytest.mark.parametrize("tr", [MultipleShooting("rk4"), MultipleShooting("euler"), DirectCollocation(3, "legendre"),
                                DirectCollocation(3, "radau")], ids=lambda t: t.describe())
def test_every_transcription_reaches_the_target_and_its_dynamics_hold(tr):
    opt = TrajectoryOptimizer(_swing_ocp(), tr)
    traj = opt.solve(X0, us=np.tile([0.0, 1.005 * 9.81], (80, 1)))
    assert traj.success and traj.x.shape == (81, 6) and traj.u.shape == (80, 2)
    assert traj.x[-1][2] == pytest.approx(1.5, abs=1e-6) and abs(traj.x[-1][5]) < 1e-6
    assert np.allclose(traj.x[0], X0)
    if isinstance(tr, MultipleShooting):  # the plan is exactly a trajectory of its own integrator
        assert np.abs(SYS.simulate(X0, traj.u, 0.01, method=tr.method) - traj.x).max() < 1e-6
    if not (isinstance(tr, MultipleShooting) and tr.method == "euler"):  # and close to the true flow
        assert np.abs(SYS.simulate(X0, traj.u, 0.01, method="rk4", substeps=10) - traj.x).max() < 2e-3


def test_same_nlp_resolves_for_a_new_initial_state_warm_and_for_a_new_target():
    opt = TrajectoryOptimizer(_swing_ocp(), MultipleShooting())
    first = opt.solve(X0, us=np.tile([0.0, 1.005 * 9.81], (80, 1)))
    again = opt.solve(X0 + [0.0, 0.0, 0.05, 0.0, 0.0, 0.0])
    assert again.success and again.solution.iterations < first.solution.iterations
    other = opt.solve(X0, phi_f=[1.2])
    assert other.success and other.x[-1][2] == pytest.approx(1.2, abs=1e-6)


def test_an_unreachable_target_is_never_marked_solved():
    opt = TrajectoryOptimizer(_swing_ocp(N=5, phi_f=3.0), MultipleShooting(), options={"ipopt.max_iter": 200})
    traj = opt.solve(X0)
    assert not traj.success and traj.solution.status in ("infeasible", "failed")


def test_tvlqr_stabilizes_the_plan_against_a_perturbation():
    opt = TrajectoryOptimizer(_swing_ocp(), MultipleShooting())
    traj = opt.solve(X0, us=np.tile([0.0, 1.005 * 9.81], (80, 1)))
    K = opt.tvlqr_gains(traj, np.diag([10, 10, 10, 1, 1, 1]), 1e-2 * np.eye(2))
    assert len(K) == 80 and K[0].shape == (2, 6)
    step = SYS.discretize(0.01)
    x_open = x_fb = X0 + np.array([0.0, 0.0, 0.05, 0.0, 0.0, 0.0])
    for k in range(80):
        x_open = np.asarray(step(x_open, traj.u[k], []), float).ravel()
        x_fb = np.asarray(step(x_fb, traj.u[k] + K[k] @ (x_fb - traj.x[k]), []), float).ravel()
    assert np.linalg.norm(x_fb - traj.x[-1]) < 0.3 * np.linalg.norm(x_open - traj.x[-1])
    with pytest.raises(InvalidArgumentError):
        tvlqr(SYS.linearize_along(traj.x[:-1], traj.u, dt=0.01), np.eye(6), -np.eye(2))


def test_cup_ball_plant_agrees_with_the_model_in_the_taut_phase():
    pytest.importorskip("mujoco")
    from casadi_rmpc.plants import CupBallPlant

    plant = CupBallPlant("force")
    model = cart_pendulum(plant.cup_mass, plant.ball_mass, 0.43)
    x0 = np.array([0.0, 0.51, 0.8, 0.1, 0.0, 1.0])
    assert np.allclose(plant.reset(x0), x0, atol=1e-12)
    F = np.array([0.5, (plant.cup_mass + plant.ball_mass) * 9.81])
    step = model.system.discretize(0.01, "rk4")
    xm, errs = x0.copy(), []
    for _ in range(50):
        for _ in range(5):
            xp = plant.step(F)
        xm = np.asarray(step(xm, F, []), float).ravel()
        errs.append(np.abs(xp - xm).max())
    assert errs[0] < 2e-3 and errs[-1] < 2e-2
    assert abs(plant.string_length() - 0.43) < 1e-3
    assert CupBallPlant("velocity").model.nu == 3
