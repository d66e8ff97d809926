"""solvers/roa.py: Algorithm 2 (4.22), the direction LPs, against the QP's own feasibility."""

import numpy as np

from casadi_rmpc.formulations import shrinking_tube_mpc
from casadi_rmpc.scenarios.problems import p2_25
from casadi_rmpc.solvers import QPSolver, circle_directions, direction_roa

P = p2_25()
K, _ = P.system.lqr(P.Q, P.R)
D = shrinking_tube_mpc(P.system, K, P.W, P.X, P.U, N=4, Q=P.Q, R=P.R)


def test_extreme_points_are_feasible_and_just_beyond_them_is_not():
    dirs = circle_directions(12)
    pts, ok = direction_roa(D, dirs)
    assert ok.all()
    qp = QPSolver(D)
    for p, d in zip(pts, dirs):
        assert qp.solve(0.999 * p).success  # inside: feasible
        assert not qp.solve(p + 1e-3 * d / np.linalg.norm(d)).success  # just beyond the extreme point
