"""solvers/nlp.py: one declaration type for NLPs, IPOPT / sqpmethod+qrqp / FATROP, warm starts,
honest statuses, and NLP code generation with the QPs' equivalence standard (F5)."""

import shutil

import casadi as ca
import numpy as np
import pytest

from casadi_rmpc.codegen import compile_solver, generate
from casadi_rmpc.errors import CodegenUnsupportedError, InvalidArgumentError, NotAQPError, SolverError
from casadi_rmpc.formulations import DeclarationBuilder, ProblemKind
from casadi_rmpc.solvers import NLPSolver, QPSolver, Status, make_solver


def rosenbrock(name="rosenbrock"):
    """min (1 - z0)^2 + 100 (z1 - z0^2)^2 + a z0  s.t.  z0 + z1 <= c, z0^2 + z1^2 >= r2 (p = a, c, r2)."""
    b = DeclarationBuilder(name, kind="nlp")
    z = b.variable("z", 2, lb=-2.0, ub=2.0, init=[-1.0, 1.0])
    a, c, r2 = b.parameter("a", [0.0]), b.parameter("c", [1.5]), b.parameter("r2", [0.0])
    b.cost = (1 - z[0]) ** 2 + 100 * (z[1] - z[0] ** 2) ** 2 + a * z[0]
    b.leq(z[0] + z[1] - c, 0.0)
    b.leq(r2 - ca.sumsqr(z), 0.0)
    b.outputs["z"] = z
    return b.build({"what": "a parametric Rosenbrock NLP"})


D = rosenbrock()


@pytest.mark.parametrize("plugin", ["ipopt", "sqpmethod", "fatrop"])
def test_every_plugin_finds_the_constrained_optimum(plugin):
    s = NLPSolver(D, plugin, warm_start=False)
    sol = s.solve(a=0.1, c=1.5)
    ref = NLPSolver(D, "ipopt", warm_start=False).solve(a=0.1, c=1.5)
    assert sol.status is Status.OPTIMAL and sol.is_optimal(1e-6)
    assert sol.primal_residual <= 1e-6 and sol.dual_residual <= 1e-5
    assert np.allclose(sol.z, ref.z, atol=1e-6)
    assert sol.iterations > 0 and sol.solve_time_s > 0 and sol.solver == plugin
    # KKT checked independently: stationarity of the Lagrangian with the returned multipliers
    g = D.g
    lag = D.f + ca.dot(ca.DM(sol.lam_g), g) + ca.dot(ca.DM(sol.lam_z), D.z)
    grad = ca.Function("grad", [D.z, D.p], [ca.gradient(lag, D.z)])(sol.z, D.pack(a=0.1, c=1.5))
    assert np.max(np.abs(np.asarray(grad))) <= 1e-5


def test_unconstrained_optimum_is_the_known_one():
    sol = NLPSolver(D).solve()  # a = 0, c = 1.5, r2 = 0: the Rosenbrock minimum (1, 1) is infeasible
    assert sol.success and sol.z[0] + sol.z[1] == pytest.approx(1.5, abs=1e-7)
    sol = NLPSolver(D).solve(c=3.0)
    assert sol.success and np.allclose(sol.z, [1.0, 1.0], atol=1e-6)


def test_warm_start_from_the_previous_solution_saves_iterations():
    cold = NLPSolver(D, warm_start=False)
    warm = NLPSolver(D, warm_start=True)
    warm.solve(a=0.10)
    it_warm = warm.solve(a=0.11).iterations
    it_cold = cold.solve(a=0.11).iterations
    assert it_warm < it_cold
    warm.reset()
    assert warm.solve(a=0.11).iterations == it_cold  # reset: back to the declaration's guess


def test_given_initial_guess_is_used():
    s = NLPSolver(D, "sqpmethod", warm_start=False)
    opt = s.solve(a=0.1)
    again = s.solve(a=0.1, z_init=opt.z, lam_g_init=opt.lam_g, lam_z_init=opt.lam_z)
    assert again.success and again.iterations <= 1
    # the primal optimum with zero multipliers is not a KKT point: SQP stalls, and says so
    primal_only = s.solve(a=0.1, z_init=opt.z)
    assert primal_only.status is Status.FAILED and np.isnan(primal_only.u).all()


def test_infeasible_nlp_is_never_marked_solved():
    sol = NLPSolver(D).solve(c=-5.0, r2=1.0)  # z0 + z1 <= -5 with |z| <= 2 per coordinate... and |z|^2 >= 1
    assert sol.status in (Status.INFEASIBLE, Status.FAILED)
    assert not sol.success and np.all(np.isnan(sol.u))
    assert np.isnan(sol.objective)


def test_iteration_limit_is_failed_not_optimal():
    s = NLPSolver(D, options={"ipopt.max_iter": 2}, warm_start=False)
    sol = s.solve(a=0.1)
    assert sol.status is Status.FAILED and not sol.success


def test_solution_is_immutable():
    sol = NLPSolver(D).solve(a=0.1)
    with pytest.raises(AttributeError):
        sol.status = Status.FAILED
    with pytest.raises(TypeError):
        sol.plan["z"] = 0


def test_bad_declarations_and_options_raise_typed_errors():
    with pytest.raises(InvalidArgumentError, match="Declaration"):
        NLPSolver("decl")
    with pytest.raises(InvalidArgumentError, match="not supported"):
        NLPSolver(D, "snopt")
    with pytest.raises(SolverError, match="nlpsol"):
        NLPSolver(D, options={"no_such_option": 1})
    with pytest.raises(NotAQPError, match="nlp"):
        QPSolver(D)
    b = DeclarationBuilder("fake_qp", kind="qp")
    z = b.variable("z", 1)
    b.cost = ca.sin(z[0])
    with pytest.raises(NotAQPError, match="quadratic"):
        b.build()
    b = DeclarationBuilder("collide", kind="nlp")
    with pytest.raises(InvalidArgumentError, match="reserved"):
        b.parameter("x0", [0.0])
    with pytest.raises(InvalidArgumentError, match="unknown parameter"):
        NLPSolver(D).solve(b=1.0)


def test_make_solver_dispatches_on_kind():
    assert isinstance(make_solver(D), NLPSolver)
    assert D.kind is ProblemKind.NLP and D.size()["kind"] == "nlp"


@pytest.mark.skipif(shutil.which("gcc") is None, reason="needs gcc")
@pytest.mark.parametrize("plugin", ["ipopt", "sqpmethod", "fatrop"])
def test_generated_nlp_solver_matches_interpreted(plugin, tmp_path):
    """F5 for NLPs: generated C (linked against the solver inside the casadi package) gives the
    interpreted answer within 1e-8 and the same verdict over random parameters, infeasible ones
    included (the compiled solver says 'failed' where IPOPT says 'infeasible': its generated
    function reports only success or failure)."""
    compiled = compile_solver(D, tmp_path, plugin, warm_start=False)
    interpreted = NLPSolver(D, plugin, warm_start=False)
    rng = np.random.default_rng(4)
    verdicts, diff = set(), 0.0
    for a, c, r2 in zip(rng.uniform(-1, 1, 40), rng.uniform(-4.5, 2.0, 40), rng.uniform(0, 1.5, 40)):
        x, y = interpreted.solve(a=a, c=c, r2=r2), compiled.solve(a=a, c=c, r2=r2)
        assert x.success == y.success, (a, c, r2, x.status, y.status)
        verdicts.add(x.success)
        if x.success:
            diff = max(diff, float(np.max(np.abs(x.z - y.z))))
    assert diff <= 1e-8 and verdicts == {True, False}


def test_plugins_that_cannot_be_generated_are_refused_before_any_c(tmp_path):
    with pytest.raises(CodegenUnsupportedError, match="cannot be code generated"):
        generate(D, tmp_path, plugin="daqp")
    assert list(tmp_path.iterdir()) == []


def test_a_declared_cost_hessian_is_checked_and_used():
    """Declaration.cost_hessian: refused for a QP or with the wrong shape; NLPSolver hands it to
    IPOPT (hess_lag), and a deliberately wrong one changes the iterations, so it is really used."""
    import casadi as ca

    from casadi_rmpc.errors import DimensionError, InvalidArgumentError
    from casadi_rmpc.formulations import DeclarationBuilder
    from casadi_rmpc.solvers import NLPSolver

    def rosenbrock(hess):
        b = DeclarationBuilder("rosen_h", kind="nlp")
        z = b.variable("z", 2, init=[-1.2, 1.0])
        b.cost = (1 - z[0]) ** 2 + 100 * (z[1] - z[0] ** 2) ** 2
        b.cost_hessian = hess(z, b.cost)
        return b.build()

    exact = NLPSolver(rosenbrock(lambda z, f: ca.hessian(f, z)[0])).solve()
    plain = NLPSolver(rosenbrock(lambda z, f: None)).solve()
    wrong = NLPSolver(rosenbrock(lambda z, f: 1e3 * ca.SX.eye(2))).solve()
    assert exact.success and np.allclose(exact.z, [1, 1], atol=1e-6) and exact.iterations == plain.iterations
    assert wrong.iterations != exact.iterations
    with pytest.raises(DimensionError, match="shape"):
        rosenbrock(lambda z, f: ca.SX.eye(3))
    b = DeclarationBuilder("q", kind="qp")
    z = b.variable("z", 1)
    b.cost = z[0] ** 2
    b.cost_hessian = 2 * ca.SX.eye(1)
    with pytest.raises(InvalidArgumentError, match="NLP"):
        b.build()


def test_a_declared_cost_gradient_is_checked_and_used():
    """Declaration.cost_gradient: refused with the wrong shape or without its cost_hessian; the
    SQP and IPOPT (grad_f) read it: with it they agree, and a deliberately wrong one moves both."""
    import dataclasses

    import casadi as ca

    from casadi_rmpc.errors import DimensionError, InvalidArgumentError
    from casadi_rmpc.solvers import ConvexSQPSolver
    from casadi_rmpc.trajopt.leader import leader_nmpc

    d = leader_nmpc(capacity=4)
    x = np.array([2.95, 0.0, 3.9, 0.0, 0.05, 0.0])  # near the target: the inputs inside their bounds
    exact = ConvexSQPSolver(d, max_iterations=30, tol=1e-9).solve(x)
    ipopt = NLPSolver(d).solve(x)
    assert np.max(np.abs(exact.u)) < 0.4 and exact.success and ipopt.success
    assert np.max(np.abs(exact.u - ipopt.u)) <= 1e-5
    wrong = dataclasses.replace(d, cost_gradient=d.cost_gradient + 1.0)
    # the wrong gradient's stationary point is elsewhere: neither solver stops at the true optimum
    for sol in (ConvexSQPSolver(wrong, max_iterations=30).solve(x), NLPSolver(wrong).solve(x)):
        assert not (sol.success and np.max(np.abs(sol.u - exact.u)) <= 1e-2)
    with pytest.raises(DimensionError, match="shape"):
        dataclasses.replace(d, cost_gradient=ca.SX.zeros(2, 1))
    with pytest.raises(InvalidArgumentError, match="cost_hessian"):
        dataclasses.replace(d, cost_hessian=None)
