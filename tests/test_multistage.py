"""Multi-stage (scenario-tree) NMPC (trajopt.multistage): the tree's size, non-anticipative
inputs, robustness over the realizations, and typed refusals of bad trees."""

import casadi as ca
import numpy as np
import pytest

from casadi_rmpc.errors import DimensionError, InvalidArgumentError
from casadi_rmpc.solvers import NLPSolver
from casadi_rmpc.systems import NonlinearSystem
from casadi_rmpc.trajopt import OCP
from casadi_rmpc.trajopt.multistage import multistage_mpc, realization_grid, scenario_tree


def _uncertain_integrator(N=6):
    """ẋ = a x + b u with uncertain (a, b): a tree a robust controller must respect."""
    x, u, p = ca.SX.sym("x", 1), ca.SX.sym("u", 1), ca.SX.sym("p", 2)
    sys_ = NonlinearSystem(x, u, p[0] * x + p[1] * u, p, p_default=[0.5, 1.0], name="scalar")
    return OCP(sys_, N=N, dt=0.1, stage_cost=lambda x, u, P: ca.sumsqr(x) + 0.1 * ca.sumsqr(u),
               terminal_cost=lambda x, P, E: 10 * ca.sumsqr(x), x_bounds=([-1.0], [1.0]), u_bounds=([-2.0], [2.0]),
               name="scalar")


REAL = realization_grid({"a": [0.5, 1.0, 0.0], "b": [1.0, 0.8]}, ("a", "b"))


def test_the_tree_has_the_nodes_of_its_robust_horizon():
    ocp = _uncertain_integrator()
    for R, scenarios in ((1, 6), (2, 36)):
        lay = multistage_mpc(ocp, REAL, robust_horizon=R)
        tree = lay.tree
        assert tree.scenarios == scenarios and lay.declaration.info["scenarios"] == scenarios
        nodes = [len(tree.nodes(k)) for k in range(ocp.N + 1)]
        assert nodes == [6 ** min(k, R) for k in range(ocp.N + 1)]
        # one x per node of stages 0..N, one u per node of stages 0..N-1: the variables of the tree
        assert lay.declaration.n_z == sum(nodes) * 1 + sum(nodes[:-1]) * 1


def test_inputs_are_non_anticipative_and_every_branch_stays_feasible():
    """u_0 is one vector for all scenarios; each scenario's predicted states respect the bounds
    under its own realization, which a nominal MPC does not promise."""
    ocp = _uncertain_integrator()
    lay = multistage_mpc(ocp, REAL, robust_horizon=1)
    sol = NLPSolver(lay.declaration).solve(np.array([0.9]))
    assert sol.success and sol.u.shape == (1,)
    F = ocp.system.discretize(ocp.dt, "rk4")
    for j, p in enumerate(REAL):  # replay the branch's inputs under its realization
        x = np.array([0.9])
        node = ()
        for k in range(ocp.N):
            u = sol.z[lay.u_index[k][node]]
            x = np.asarray(F(x, u, p)).ravel()
            node = lay.tree.child(node, j)
            assert np.allclose(x, sol.z[lay.x_index[k + 1][node]], atol=1e-8)
            assert -1 - 1e-7 <= x[0] <= 1 + 1e-7


def test_bad_trees_are_refused_with_typed_errors():
    ocp = _uncertain_integrator()
    with pytest.raises(InvalidArgumentError, match="at least one realization"):
        multistage_mpc(ocp, np.zeros((0, 2)))
    with pytest.raises(DimensionError, match="n_p = 2"):
        multistage_mpc(ocp, [[1.0, 2.0, 3.0]])
    with pytest.raises(InvalidArgumentError, match="robust_horizon = 7 is longer than the horizon N = 6"):
        multistage_mpc(ocp, REAL, robust_horizon=7)
    with pytest.raises(InvalidArgumentError, match="NaN or Inf"):
        multistage_mpc(ocp, [[np.nan, 1.0]])
    with pytest.raises(InvalidArgumentError, match="sum to 1"):
        scenario_tree(REAL, 1, 6, probabilities=np.full(6, 0.5))
    with pytest.raises(InvalidArgumentError, match="no values for parameter 'b'"):
        realization_grid({"a": [1.0]}, ("a", "b"))
    x, u = ca.SX.sym("x", 1), ca.SX.sym("u", 1)
    certain = OCP(NonlinearSystem(x, u, -x + u), N=3, dt=0.1, stage_cost=lambda x, u, P: ca.sumsqr(x))
    with pytest.raises(InvalidArgumentError, match="no parameters p"):
        multistage_mpc(certain, [[1.0]])


def test_the_cstr_tree_is_do_mpcs():
    """do-mpc's robust CSTR: 9 scenarios at robust horizon 1 and N = 20; its NLP holds 1296
    variables, 56 of them slots of the scenarios a stage does not have yet (x, u and a slack of
    scenarios 1-8 at k = 0): the tree's own 1240 are ours."""
    from casadi_rmpc.trajopt.problems import cstr_multistage

    pr = cstr_multistage()
    lay = multistage_mpc(pr.ocp, pr.realizations, robust_horizon=pr.robust_horizon,
                         input_rate_weight=pr.input_rate_weight, soft_constraints=pr.soft_constraints)
    assert lay.tree.scenarios == 9 and lay.declaration.n_z == 1240
    assert 1296 - 8 * (4 + 2 + 1) == 1240
