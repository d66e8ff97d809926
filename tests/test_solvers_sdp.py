"""solvers/sdp.py and solvers/lmi.py: SDPs solved with an honest status; the LMI baselines."""

import numpy as np
import pytest

cp = pytest.importorskip("cvxpy")

from casadi_rmpc.solvers import Status  # noqa: E402
from casadi_rmpc.solvers.sdp import solve_sdp  # noqa: E402


def test_statuses_of_small_sdps():
    X = cp.Variable((2, 2), symmetric=True)
    ok = cp.Problem(cp.Minimize(cp.trace(X)), [X >> np.eye(2)])
    res = solve_sdp(ok)
    assert res.status is Status.OPTIMAL and res.success and X.value == pytest.approx(np.eye(2), abs=1e-6)
    bad = cp.Problem(cp.Minimize(cp.trace(X)), [X >> np.eye(2), cp.trace(X) <= 1])
    res = solve_sdp(bad)
    assert res.status is Status.INFEASIBLE and not res.success
