"""The stagewise QP kernel (trajopt.stage_qp, codegen/stage_qp.c): Riccati recursion and a dual
active set. Its answers are checked by their own KKT conditions and against DAQP on the same QP
written dense; the structures it cannot serve are refused with the index that breaks them."""

import casadi as ca
import numpy as np
import pytest

from casadi_rmpc.errors import InvalidArgumentError
from casadi_rmpc.formulations.declaration import DeclarationBuilder
from casadi_rmpc.trajopt.stage_qp import StageLayout, StageQPKernel, build_stage_qp_kernel


def _random_qp(seed, N=6, nx=3, nu=2, tight=0.5):
    """A QP declared stage by stage: random dynamics and convex stage costs, boxes on u, two rows
    on each x_k (the terminal one too), a box on x_0; ``tight`` sets how many bind."""
    rng = np.random.default_rng(seed)
    b = DeclarationBuilder(f"stage_qp_test_{seed}", kind="nlp")
    x = [b.variable(f"x_{k}", nx, -5 * np.ones(nx) if k == 0 else -np.inf * np.ones(nx),
                    5 * np.ones(nx) if k == 0 else np.inf * np.ones(nx)) for k in range(N + 1)]
    u = [b.variable(f"u_{k}", nu, -tight * np.ones(nu), tight * np.ones(nu)) for k in range(N)]
    for k in range(N):
        A = np.eye(nx) + 0.3 * rng.standard_normal((nx, nx))
        B = rng.standard_normal((nx, nu))
        b.equal(x[k + 1] - ca.mtimes(ca.DM(A), x[k]) - ca.mtimes(ca.DM(B), u[k]) - ca.DM(0.2 * rng.standard_normal(nx)))
    for k in range(N + 1):
        M = rng.standard_normal((nx + nu, nx + nu))
        H = M @ M.T + 0.1 * np.eye(nx + nu)
        zk = ca.vertcat(x[k], u[k]) if k < N else x[k]
        Hk = H if k < N else H[:nx, :nx]
        g = rng.standard_normal(zk.shape[0])
        b.cost += 0.5 * ca.mtimes([zk.T, ca.DM(Hk), zk]) + ca.dot(ca.DM(g), zk)
        D = rng.standard_normal((2, nx))
        b.between(-tight * np.ones(2), ca.mtimes(ca.DM(D), x[k]), tight * np.ones(2))
    d = b.build({"formulation": "test"})
    at = lambda n: np.arange(b.variable_slices[n].start, b.variable_slices[n].stop)  # noqa: E731
    xi = np.array([at(f"x_{k}") for k in range(N + 1)])
    ui = np.array([at(f"u_{k}") for k in range(N)])
    return d, xi, ui, np.arange(N * nx).reshape(N, nx)


def _kernel_solve(d, xi, ui, dyn, z_bar, tmp_path):
    layout = StageLayout.of(d, xi, ui, dyn, regularization=0.0)
    kernel = StageQPKernel(layout, build_stage_qp_kernel(layout.nx, layout.nu, tmp_path))
    data = np.asarray(layout.data_function(z_bar, d.pack()), float).ravel()
    kernel.bind(data)
    z, lam_g, lam_z = np.zeros(d.n_z), np.zeros(d.n_g), np.zeros(d.n_z)
    status = kernel.solve(z_bar, z, lam_g, lam_z)
    return status, z, lam_g, lam_z, kernel


@pytest.mark.parametrize("seed", range(6))
def test_the_kernel_meets_the_qps_kkt_conditions_and_daqps_answer(seed, tmp_path):
    d, xi, ui, dyn = _random_qp(seed)
    z_bar = np.random.default_rng(100 + seed).standard_normal(d.n_z)  # the QP's point: any z̄ (the NLP is a QP)
    status, z, lam_g, lam_z, kernel = _kernel_solve(d, xi, ui, dyn, z_bar, tmp_path)
    assert status == 0
    f = ca.Function("f", [d.z], [ca.gradient(d.f, d.z), ca.jacobian(d.g, d.z), d.g])
    grad, J, g = (np.asarray(v, float) for v in f(z))
    grad, g = grad.ravel(), g.ravel()
    lbz, ubz, lbg, ubg = (np.asarray(v, float).ravel() for v in (d.lbz, d.ubz, d.lbg, d.ubg))
    # stationarity, feasibility, the multipliers' signs and complementarity (CasADi's conventions)
    assert np.abs(grad + J.T @ lam_g + lam_z).max() < 1e-8
    assert np.all(g >= lbg - 1e-9) and np.all(g <= ubg + 1e-9) and np.all(z >= lbz - 1e-9) and np.all(z <= ubz + 1e-9)
    for lam, val, lo, hi in ((lam_z, z, lbz, ubz), (lam_g, g, lbg, ubg)):
        assert np.all((lam <= 1e-12) | (np.abs(val - hi) < 1e-8))
        assert np.all((lam >= -1e-12) | (np.abs(val - lo) < 1e-8))
    active = int((np.abs(lam_z) > 1e-9).sum() + (np.abs(lam_g[dyn.size:]) > 1e-9).sum())
    assert active >= 1  # the bounds bind: the dual active set did work
    # DAQP on the same QP, dense
    H = ca.Function("H", [d.z], [ca.hessian(d.f, d.z)[0]])(z)
    g0 = np.asarray(ca.Function("g0", [d.z], [ca.gradient(d.f, d.z)])(np.zeros(d.n_z)), float).ravel()
    Jz = np.asarray(ca.Function("J", [d.z], [ca.jacobian(d.g, d.z)])(np.zeros(d.n_z)), float)
    c0 = np.asarray(ca.Function("c", [d.z], [d.g])(np.zeros(d.n_z)), float).ravel()
    qp = ca.conic("q", "daqp", {"h": ca.Sparsity.dense(d.n_z, d.n_z), "a": ca.Sparsity.dense(d.n_g, d.n_z)})
    r = qp(h=H, g=g0, a=Jz, lba=lbg - c0, uba=ubg - c0, lbx=lbz, ubx=ubz)
    assert np.abs(np.asarray(r["x"]).ravel() - z).max() < 1e-7


def test_an_infeasible_qp_is_reported(tmp_path):
    d, xi, ui, dyn = _random_qp(0, tight=1e-3)
    status, *_ = _kernel_solve(d, xi, ui, dyn, np.zeros(d.n_z), tmp_path)
    # tiny input boxes and rows around 0 against the dynamics' offsets: no feasible point
    assert status == 2


def test_a_kernel_built_for_another_shape_refuses(tmp_path):
    d, xi, ui, dyn = _random_qp(1)
    layout = StageLayout.of(d, xi, ui, dyn)
    kernel = StageQPKernel(layout, build_stage_qp_kernel(layout.nx + 1, layout.nu, tmp_path))
    kernel.bind(np.asarray(layout.data_function(np.zeros(d.n_z), d.pack()), float).ravel())
    assert kernel.solve(np.zeros(d.n_z), np.zeros(d.n_z), np.zeros(d.n_g), np.zeros(d.n_z)) == 5


def _chain(dynamics, extra_cost=0, row=None):
    """x_{k+1} from x_k and u_k over two intervals, one state and one input a stage."""
    b = DeclarationBuilder("chain", kind="nlp")
    x = [b.variable(f"x_{k}", 1, [-1.0], [1.0]) for k in range(3)]
    u = [b.variable(f"u_{k}", 1, [-1.0], [1.0]) for k in range(2)]
    for k in range(2):
        b.equal(dynamics(x[k + 1], x[k], u[k]))
    if row is not None:
        b.between([-1.0], row(x), [1.0])
    b.cost += sum(v ** 2 for v in x + u) + extra_cost * x[0] * x[2]
    return b.build({}), np.array([[0], [1], [2]]), np.array([[3], [4]]), np.array([[0], [1]])


def test_structures_it_cannot_serve_are_refused():
    d, xi, ui, dyn = _random_qp(2, N=3)
    with pytest.raises(InvalidArgumentError, match="outside stages 0 and 1"):
        StageLayout.of(d, xi, ui, dyn[::-1].copy())  # the rows of stage 2 named as stage 0's
    with pytest.raises(InvalidArgumentError, match="identity"):
        StageLayout.of(*_chain(lambda xn, x, u: 2 * xn - x - u))
    with pytest.raises(InvalidArgumentError, match="stagewise cost"):
        StageLayout.of(*_chain(lambda xn, x, u: xn - x - u, extra_cost=1.0))
    with pytest.raises(InvalidArgumentError, match="within one stage"):
        StageLayout.of(*_chain(lambda xn, x, u: xn - x - u, row=lambda x: x[0] + x[2]))
    with pytest.raises(InvalidArgumentError, match="N \\+ 1"):
        StageLayout.of(d, xi[:-1], ui, dyn)
