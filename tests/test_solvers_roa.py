"""solvers/roa.py: Algorithm 2 (4.22), the direction LPs, against the QP's own feasibility."""

import numpy as np

from casadi_rmpc.formulations import shrinking_tube_mpc
from casadi_rmpc.formulations.problems import p2_25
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


def test_certified_roa_brackets_the_feasible_set():
    """support_roa/certified_roa: every inner vertex is feasible; a point just beyond a facet of
    the outer polytope is not; the inner polytope lies inside the outer one."""
    from casadi_rmpc.solvers import support_roa
    from casadi_rmpc.solvers.roa import certified_roa

    dirs = circle_directions(16)
    pts, h, ok = support_roa(D, dirs)
    assert ok.all() and np.allclose(np.einsum("ij,ij->i", pts, dirs), h)
    qp = QPSolver(D)
    c = certified_roa(D, 16, P.X)
    assert c["record"]["failed_lps"] == 0 and c["record"]["inner_area"] <= c["record"]["outer_area"] + 1e-9
    assert c["outer"].contains(c["inner"].vertices, tol=1e-7).all()
    for v in c["inner"].vertices:
        assert qp.solve(v + 1e-7 * (c["inner"].chebyshev_center()[0] - v)).success
    for p, d, hd in zip(pts, dirs, h):  # beyond the supporting line d'x = h(d): infeasible
        assert not qp.solve(p + 1e-3 * d).success
