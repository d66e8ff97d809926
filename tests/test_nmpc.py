"""The NMPC path: OCP.to_mpc, the SQP real-time iteration (interpreted, compiled, C harness),
NMPCController's fault contract, and the cart-pole swing-up against MuJoCo."""

import casadi as ca
import numpy as np
import pytest

from casadi_rmpc.errors import DimensionError, InvalidArgumentError
from casadi_rmpc.plants import ModelPlant
from casadi_rmpc.runtime import InputPlanFallback, NMPCController, Source, simulate
from casadi_rmpc.sets import Box
from casadi_rmpc.solvers import NLPSolver
from casadi_rmpc.systems import NonlinearSystem
from casadi_rmpc.trajopt import (
    OCP,
    SEGWAY_TRANSCRIPTION,
    DirectCollocation,
    MultipleShooting,
    PointCost,
    RTIScheme,
    RTISolver,
    SingleShooting,
    TrajectoryOptimizer,
    cartpole_swingup_ocp,
    compile_rti,
    segway_ocp,
    transcribe,
)
from casadi_rmpc.trajopt.rti import rti_harness

X0 = np.array([np.deg2rad(20.0), 0.0])


@pytest.fixture(scope="module")
def segway():
    ocp = segway_ocp()
    layout = ocp.to_mpc(SEGWAY_TRANSCRIPTION)
    return ocp, layout, NLPSolver(layout.declaration, warm_start=False)


def _pendulum(**kw):
    x, u = ca.SX.sym("x", 2), ca.SX.sym("u", 1)
    sys_ = NonlinearSystem(x, u, ca.vertcat(x[1], -ca.sin(x[0]) + u))
    kw.setdefault("stage_cost", lambda x, u, P: ca.sumsqr(x) + ca.sumsqr(u))
    return OCP(sys_, 8, 0.1, x_bounds=([-2, -2], [2, 2]), u_bounds=([-1], [1]), **kw)


def test_to_mpc_interface_and_shift(segway):
    ocp, layout, _ = segway
    d = layout.declaration
    assert d.mpc.state_parameter == "x_meas" and d.mpc.nx == 2 and d.mpc.nu == 1
    z = np.arange(d.n_z, dtype=float)
    shifted = z[d.mpc.shift]
    for k in range(ocp.N):  # every stage takes the next one's values; the last keeps its own
        assert np.array_equal(shifted[layout.x_index[k]], z[layout.x_index[k + 1]])
    for k in range(ocp.N - 1):
        assert np.array_equal(shifted[layout.u_index[k]], z[layout.u_index[k + 1]])
    assert np.array_equal(shifted[layout.x_index[-1]], z[layout.x_index[-1]])
    assert np.array_equal(shifted[layout.u_index[-1]], z[layout.u_index[-1]])


def test_bounds_apply_at_k0_as_in_the_linear_formulations():
    outside = np.array([2.03, -1.0])  # outside X = [-2, 2]^2, but x_1 can be inside it
    assert NLPSolver(_pendulum().to_mpc().declaration).solve(outside).status == "infeasible"
    assert NLPSolver(_pendulum(bound_initial_state=False).to_mpc().declaration).solve(outside).success
    # the offline transcription follows the same convention
    opt = TrajectoryOptimizer(_pendulum())
    assert opt.solve(outside).solution.status == "infeasible" and opt.declaration.info["x_bounds_at_k0"] is True


def test_terminal_equality_and_terminal_set():
    x = np.array([0.1, 0.0])
    sol = NLPSolver(_pendulum(terminal_state=[0.0, 0.0]).to_mpc().declaration).solve(x)
    lay = _pendulum(terminal_state=[0.0, 0.0]).to_mpc()
    assert sol.success and np.allclose(sol.z[lay.x_index[-1]], 0.0, atol=1e-8)
    Xf = Box([-0.01, -0.01], [0.01, 0.01])
    lay = _pendulum(terminal_set=Xf).to_mpc()
    sol = NLPSolver(lay.declaration).solve(x)
    assert sol.success and Xf.contains(sol.z[lay.x_index[-1]], tol=1e-7)


def test_bad_ocp_and_scheme_input(segway):
    with pytest.raises(DimensionError):
        _pendulum(terminal_set=Box([-1], [1]))
    with pytest.raises(DimensionError):
        _pendulum(terminal_state=[0.0, 0.0, 0.0])
    with pytest.raises(InvalidArgumentError, match="condenses multiple shooting"):
        RTIScheme(_pendulum().to_mpc(DirectCollocation(2)))
    with pytest.raises(InvalidArgumentError, match="receding-horizon"):
        RTIScheme(transcribe(_pendulum()))
    with pytest.raises(InvalidArgumentError, match="qp_solver"):
        RTIScheme(segway[1], qp_solver="osqp")
    with pytest.raises(InvalidArgumentError, match="TrajectoryLayout"):
        RTIScheme(segway[1].declaration)
    with pytest.raises(InvalidArgumentError, match="receding-horizon"):
        NMPCController(NLPSolver(transcribe(_pendulum()).declaration))
    rti = RTISolver(RTIScheme(segway[1]))
    with pytest.raises(DimensionError):
        rti.feedback(np.zeros(3))


@pytest.mark.parametrize("qp_solver", ["daqp", "qrqp"])
def test_rti_converges_to_the_nlp_solution(segway, qp_solver):
    """Full SQP steps from a perturbed guess at a fixed state reach IPOPT's KKT point: the
    iteration's fixed point is the NLP's solution (the Levenberg-Marquardt term changes none)."""
    _, layout, ipopt = segway
    ref = ipopt.solve(X0)
    rti = RTISolver(RTIScheme(layout, qp_solver=qp_solver))
    rti.set_guess(ref.z + 0.05 * np.random.default_rng(0).standard_normal(ref.z.size))
    statuses = []
    for _ in range(15):
        sol = rti.solve(X0, shift=False)
        statuses.append(sol.status)
        assert sol.status in ("optimal", "inaccurate")  # every QP solved; the early iterates are not solutions
    assert statuses[0] == "inaccurate" and sol.success  # the status is earned by the KKT residual
    primal, dual = rti.kkt_residual()
    assert np.allclose(sol.u, ref.u, atol=1e-7) and np.allclose(sol.z, ref.z, atol=1e-6)
    assert primal < 1e-9 and dual < 1e-6


def test_rti_reports_an_initial_state_outside_x_as_infeasible(segway):
    rti = RTISolver(RTIScheme(segway[1]))
    sol = rti.solve(np.array([1.0, 0.0]))  # θ = 57° > 45°
    assert sol.status == "infeasible" and np.isnan(sol.u).all()


def test_compiled_rti_matches_interpreted_and_the_c_harness(segway, tmp_path):
    ocp, layout, ipopt = segway
    scheme = RTIScheme(layout)
    lib = compile_rti(scheme, tmp_path)
    assert compile_rti(scheme, tmp_path) == lib  # built once, by hash
    interpreted, compiled = RTISolver(scheme), RTISolver(scheme, lib)
    z0 = ipopt.solve(X0).z
    interpreted.set_guess(z0)
    compiled.set_guess(z0)
    compiled.record = []
    step = ocp.system.discretize(ocp.dt, "euler")
    x = X0.copy()
    for _ in range(20):
        a, b = interpreted.solve(x, certify=False), compiled.solve(x, certify=False)  # the QPs, compared
        assert a.success and b.success and np.allclose(a.u, b.u, atol=1e-9)
        x = np.asarray(step(x, b.u, []), float).ravel()
    h = rti_harness(scheme, lib, compiled.record, tmp_path, repeats=3)
    assert h["self_check_passed"] and h["cases"] == 20 and h["failures"] == 0
    assert h["max_abs_diff"] <= 1e-8 and h["step_us"]["median"] > 0


def _faults_but_iterates(res) -> list:
    """The loop's faults other than the RTI's inaccurate samples (iterates applied by design)."""
    return [f for f in res.faults if f.kind != "inaccurate"]


def _only_transient_iterates(res, settled: int = 10) -> None:
    """No fault but inaccurate RTI samples, each with its residual, all before the loop settles:
    the last ``settled`` samples are optimal (their KKT residual within the solver's tolerance)."""
    assert not _faults_but_iterates(res)
    assert all("KKT residual primal" in f.detail for f in res.faults)
    assert all(s.status == "optimal" for s in res.steps[-settled:])


def test_nmpc_controller_ipopt_and_rti_close_the_loop(segway):
    ocp, layout, ipopt = segway
    res_ip = simulate(NMPCController(ipopt), ModelPlant(ocp.system, ocp.dt, "euler"), X0, 30)
    rti = RTISolver(RTIScheme(layout))
    ctrl = NMPCController(rti)
    ctrl.warm_start(ipopt.solve(X0).z)
    res = simulate(ctrl, ModelPlant(ocp.system, ocp.dt, "euler"), X0, 30)
    assert not res_ip.stopped_early and not res.stopped_early and not res_ip.faults
    _only_transient_iterates(res)
    assert np.max(np.abs(res.u - res_ip.u)) < 1e-2  # one SQP step per sample tracks the NLP's loop
    assert np.all(np.abs(res.u) <= 5 + 1e-9) and np.linalg.norm(res.x[-1]) < 1e-2
    assert all("preparation_s" in s.detail and "kkt" in s.detail for s in res.steps)


def test_rti_prepares_once_per_sample_with_parameters(monkeypatch):
    """With named parameters, the controller's preparation after each input is reused by the next
    feedback (one preparation per sample, none inside the timed feedback); a changed parameter
    or a second SQP iteration prepares again."""
    ocp = _pendulum(parameters={"ref": [0.0]}, stage_cost=lambda x, u, P: ca.sumsqr(x - ca.vertcat(P["ref"], 0))
                    + ca.sumsqr(u))
    rti = RTISolver(RTIScheme(ocp.to_mpc()))
    calls = []
    real = rti._prepare_packed
    monkeypatch.setattr(rti, "_prepare_packed", lambda p: calls.append(p.copy()) or real(p))
    ctrl = NMPCController(rti, ref=[0.1])
    res = simulate(ctrl, ModelPlant(ocp.system, ocp.dt, "rk4"), np.array([0.3, 0.0]), 5)
    assert not _faults_but_iterates(res) and len(calls) == 5 + 1  # the first sample's own, then one after each input
    assert all(c[rti.declaration.parameters["ref"][0]] == 0.1 for c in calls)
    rti.solve(np.array([0.3, 0.0]), ref=[0.1])
    assert len(calls) == 6  # prepared by the controller after its last input
    rti.solve(np.array([0.3, 0.0]), ref=[0.2])
    rti.solve(np.array([0.3, 0.0]), iterations=2, ref=[0.2])
    assert len(calls) == 9


def test_nmpc_controller_faults_fall_back_to_the_shifted_plan(segway):
    _, layout, ipopt = segway
    rti = RTISolver(RTIScheme(layout))
    ctrl = NMPCController(rti, u_bounds=([-5], [5]))
    ctrl.warm_start(ipopt.solve(X0).z)
    first = ctrl(X0)
    assert first.source is Source.SOLVER and first.solution.success
    plan = np.asarray(first.solution.plan["u"])
    nan = ctrl(np.array([np.nan, 0.0]))  # a NaN measurement: the plan's next input, logged
    assert nan.source is Source.FALLBACK and nan.fault.kind == "nan_measurement"
    assert np.allclose(nan.u, plan[1])
    out = ctrl(np.array([1.0, 0.0]))  # outside X: the RTI reports infeasible, the plan goes on
    assert out.source is Source.FALLBACK and out.fault.kind == "infeasible" and np.allclose(out.u, plan[2])
    assert [f.kind for f in ctrl.faults] == ["nan_measurement", "infeasible"]


def test_fatrop_detects_the_stages_and_agrees_with_ipopt():
    """FATROP gets structure detection for a to_mpc declaration; from the held first guess it
    reaches IPOPT's solution of the cart-pole swing-up's first sample."""
    from casadi_rmpc.runtime.nmpc import hold_guess, state_indices
    from casadi_rmpc.solvers.nlp import nlp_options

    layout = cartpole_swingup_ocp().to_mpc()
    d = layout.declaration
    opts = nlp_options("fatrop", declaration=d)
    assert opts["structure_detection"] == "auto" and sum(opts["equality"]) == d.n_g
    assert [list(i) for i in state_indices(d)] == [list(i) for i in layout.x_index]
    x = np.array([0.0, np.pi, 0.0, 0.0])
    z0 = hold_guess(d, x)
    fatrop, ipopt = NLPSolver(d, "fatrop").solve(x, z_init=z0), NLPSolver(d).solve(x, z_init=z0)
    assert fatrop.success and ipopt.success and np.allclose(fatrop.u, ipopt.u, atol=1e-5)


@pytest.mark.parametrize("transcription", [MultipleShooting("rk4", lifted=True), MultipleShooting("rk4", call_nodes=True),
                                           SingleShooting("rk4")], ids=["lifted", "call_nodes", "single_shooting"])
def test_lifted_and_call_node_shooting_solve_the_same_nlp(transcription):
    x = np.array([0.4, 0.0])
    ref = NLPSolver(_pendulum().to_mpc().declaration).solve(x)
    sol = NLPSolver(_pendulum().to_mpc(transcription).declaration).solve(x)
    assert ref.success and sol.success and np.allclose(sol.u, ref.u, atol=1e-6)
    assert abs(sol.objective - ref.objective) < 1e-8


def test_single_shooting_states_and_offline_solve():
    """Single shooting keeps x_0 and the inputs as variables: the layout computes the states, whose
    bounds are rows of g, and the offline optimizer gives multiple shooting's trajectory."""
    ms = TrajectoryOptimizer(_pendulum(), MultipleShooting("rk4")).solve([0.4, 0.0])
    ss = TrajectoryOptimizer(_pendulum(), SingleShooting("rk4")).solve([0.4, 0.0])
    assert ms.success and ss.success
    assert np.allclose(ss.x, ms.x, atol=1e-6) and np.allclose(ss.u, ms.u, atol=1e-6)
    lay = _pendulum().to_mpc(SingleShooting("rk4"))
    assert lay.declaration.n_z == 2 + 8 and lay.declaration.n_g == 2 + 8 * 2  # x_0 rows, x_1..x_8 bounds
    with pytest.raises(InvalidArgumentError, match="parameter vector"):
        lay.unpack(np.zeros(lay.declaration.n_z))


def _point_ocp(**kw):
    """The pendulum with a penalty on a point of its state (the tip of a unit rod)."""
    c = ca.SX.sym("c", 2)
    q = ca.SX.sym("q", 2)
    penalty = ca.Function("well", [q, c], [ca.exp(-ca.sumsqr(q - c)) + 0.1 * ca.sumsqr(q) ** 2])
    tip = PointCost(lambda x, P: [ca.vertcat(ca.sin(x[0]), -ca.cos(x[0])), 0.5 * x], penalty, ("centre",), **kw)
    return _pendulum(point_costs=(tip,), parameters={"centre": [0.3, -0.9]}, stage_cost_state="next")


def test_point_cost_declares_the_exact_hessian(rng):
    """A PointCost's structured Hessian and gradient (derivatives by AD, or given) are CasADi's AD
    Hessian and gradient of the cost, and stage_cost_state='next' penalizes x_1..x_N (the cost does not depend on x_0)."""
    d = _point_ocp().to_mpc(SingleShooting("rk4")).declaration
    ad = ca.Function("ad", [d.z, d.p], [ca.hessian(d.f, d.z)[0]])
    mine = ca.Function("mine", [d.z, d.p], [d.cost_hessian])
    ad_g = ca.Function("ad_g", [d.z, d.p], [ca.gradient(d.f, d.z)])
    mine_g = ca.Function("mine_g", [d.z, d.p], [d.cost_gradient])
    for _ in range(3):
        z, p = rng.normal(size=d.n_z), d.pack(rng.normal(size=2))
        H_ad = np.asarray(ad(z, p))
        assert np.abs(H_ad).max() > 0.1 and np.allclose(np.asarray(mine(z, p)), H_ad, atol=1e-10)
        assert np.allclose(np.asarray(mine_g(z, p)), np.asarray(ad_g(z, p)), atol=1e-10)
    # the cost depends on x_0 only through the dynamics: with the inputs fixed, x_0's gradient
    # through x_1 is the only one (zero input and x_0 = 0 is an equilibrium of the pendulum's model)
    sol = NLPSolver(_point_ocp().to_mpc().declaration).solve(np.array([0.3, 0.0]))
    ref = NLPSolver(d).solve(np.array([0.3, 0.0]))
    assert sol.success and ref.success and np.allclose(sol.u, ref.u, atol=1e-6)


def test_bad_point_cost_and_stage_cost_state():
    c, q = ca.SX.sym("c", 2), ca.SX.sym("q", 2)
    with pytest.raises(InvalidArgumentError, match="inputs"):
        PointCost(lambda x, P: [x], ca.Function("f", [c], [ca.sumsqr(c)]), ("centre",))
    with pytest.raises(InvalidArgumentError, match="does not declare"):
        _pendulum(point_costs=(PointCost(lambda x, P: [x], ca.Function("f", [c, q], [ca.sumsqr(c)]), ("nope",)),))
    with pytest.raises(InvalidArgumentError, match="stage_cost_state"):
        _pendulum(stage_cost_state="previous")
    with pytest.raises(InvalidArgumentError, match="PointCost"):
        _pendulum(point_costs=("not a point cost",))


def test_lifted_shooting_needs_one_rk4_step():
    with pytest.raises(InvalidArgumentError, match="lifted"):
        MultipleShooting("euler", lifted=True)
    with pytest.raises(InvalidArgumentError, match="condenses multiple shooting"):
        RTIScheme(_pendulum().to_mpc(MultipleShooting("rk4", lifted=True)))


def test_input_plan_fallback():
    fb = InputPlanFallback(1, ([-1.0], [1.0]), steps_per_stage=2)
    assert np.allclose(fb(None, 0)[0], 0.0)

    class Sol:
        plan = {"u": np.array([0.5, 2.0, -0.25])}

    fb.observe(Sol(), 3)
    assert [float(fb(None, k)[0][0]) for k in (3, 4, 5, 6, 7, 20)] == [0.5, 0.5, 1.0, 1.0, -0.25, -0.25]
    with pytest.raises(InvalidArgumentError):
        InputPlanFallback(1, steps_per_stage=0)


def test_cartpole_swing_up_against_mujoco():
    pytest.importorskip("mujoco")
    from casadi_rmpc.plants.cartpole import CartPolePlant
    from casadi_rmpc.runtime import run_loop

    ocp = cartpole_swingup_ocp()
    layout = ocp.to_mpc()
    ipopt = NLPSolver(layout.declaration)
    ctrl = NMPCController(RTISolver(RTIScheme(layout)), steps_per_stage=5, u_bounds=ocp.u_bounds)
    x0 = np.array([0.1, np.pi - 0.2, 0.0, 0.1])
    ctrl.warm_start(ipopt.solve(x0).z)
    res = run_loop(ctrl, CartPolePlant(), 250, 0.01, x0=x0)
    theta = np.arctan2(np.sin(res.x[-50:, 1]), np.cos(res.x[-50:, 1]))
    assert not res.stopped_early
    _only_transient_iterates(res)
    assert np.all(np.abs(theta) < 0.05) and np.all(np.abs(res.u) <= 80 + 1e-9)
