"""solvers/bank.py: a bank of horizons solved as a whole, (3.9)'s choice, every member's status."""

import numpy as np
import pytest

from casadi_rmpc.errors import InvalidArgumentError
from casadi_rmpc.formulations import DeclarationBank, simple_robust_mpc
from casadi_rmpc.formulations.problems import K_CH3, p2_54
from casadi_rmpc.solvers import QPSolver, SolverBank, Status

P = p2_54()
CH3 = simple_robust_mpc(P.system, K_CH3, P.W, P.X, P.U, N=3, Q=P.Q, R=P.R)


def test_bank_chooses_the_cheapest_feasible_horizon_and_reports_all():
    bank = SolverBank.interpreted(CH3.bank)
    x = np.array([1.0, 0.5])
    sol = bank.solve(x)
    members = [QPSolver(d).solve(x) for d in CH3.declarations]
    feasible = [i for i, m in enumerate(members) if m.success]
    best = min(feasible, key=lambda i: members[i].objective)
    assert sol.success and sol.horizon == best + 1
    assert np.allclose(sol.u, members[best].u, atol=1e-8)
    assert sol.objective == pytest.approx(members[best].objective)
    assert set(sol.statuses()) == {1, 2, 3}
    assert sol.solve_time_s >= max(m.solve_time_s for m in sol.members)


def test_bank_without_a_feasible_member_is_not_optimal():
    sol = SolverBank.interpreted(CH3.declarations).solve([7.9, 7.9])
    assert not sol.success and sol.horizon is None and np.all(np.isnan(sol.u))
    assert sol.status in (Status.INFEASIBLE, Status.FAILED)
    assert all(s != "optimal" for s in sol.statuses().values())


def test_bank_checks_its_arguments():
    with pytest.raises(InvalidArgumentError):
        SolverBank([])
    with pytest.raises(InvalidArgumentError):
        DeclarationBank(CH3.declarations, labels=(1, 2))
    assert len(CH3.bank) == 3 and CH3.bank.labels == (1, 2, 3)


def test_a_bank_compiles_as_a_whole(tmp_path):
    from casadi_rmpc.codegen import compile_bank

    compiled = compile_bank(CH3.bank, tmp_path)
    interpreted = SolverBank.interpreted(CH3.bank)
    for x in ([1.0, 0.5], [-3.0, 2.0], [7.9, 7.9]):
        a, b = interpreted.solve(x), compiled.solve(x)
        assert a.statuses() == b.statuses() and a.horizon == b.horizon
        if a.success:
            assert np.allclose(a.u, b.u, atol=1e-6)
