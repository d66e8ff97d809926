import numpy as np
import pytest

from casadi_rmpc.errors import DimensionError
from casadi_rmpc.formulations.problems import p2_54
from casadi_rmpc.sets import Box
from casadi_rmpc.systems import LPVSystem, LTISystem, dlqr


def test_lqr_of_p2_25_is_stabilizing_and_solves_the_riccati_equation():
    A = np.array([[1, 0.05], [0, 1]])
    B = np.array([[0], [1.1]])
    K, P = dlqr(A, B, 10 * np.eye(2), 2.0)
    Acl = A + B @ K
    assert np.max(np.abs(np.linalg.eigvals(Acl))) < 1
    # P = Q + K'RK + Acl' P Acl (closed-loop Lyapunov form of the DARE)
    np.testing.assert_allclose(P, 10 * np.eye(2) + 2.0 * K.T @ K + Acl.T @ P @ Acl, atol=1e-8)


def test_lpv_vertex_form_enumerates_all_pairs():
    sys_ = p2_54().system
    assert len(sys_.vertex_pairs) == 16
    # the true (A, B) of (2.54) sits at a vertex
    A_true, B_true = np.array([[1, 0.05], [0, 1]]), np.array([[0], [1.1]])
    assert any(np.allclose(A, A_true) and np.allclose(B, B_true) for A, B in sys_.vertex_pairs)


def test_lpv_affine_form_matches_vertex_form():
    # (2.16) with θ in a box reproduces the vertex form of a single uncertain entry
    A0, B0 = np.array([[1.0, 0.1], [0.0, 1.0]]), np.array([[0.0], [1.0]])
    A1 = np.array([[0.0, 0.0], [0.0, 1.0]])
    lpv = LPVSystem.affine(A0, B0, [A1], [np.zeros((2, 1))], Box([-0.2], [0.2]))
    ref = LPVSystem(A0, B0, [-0.2 * A1, 0.2 * A1], [np.zeros((2, 1))])
    got = sorted(float(A[1, 1]) for A, _ in lpv.vertex_pairs)
    want = sorted(float(A[1, 1]) for A, _ in ref.vertex_pairs)
    np.testing.assert_allclose(got, want)
    np.testing.assert_allclose(lpv.nominal.A, A0)


def test_lti_step():
    s = LTISystem([[1, 1], [0, 1]], [0, 1])
    assert s.nu == 1
    np.testing.assert_allclose(s.step([1, 2], [3], [0.5, 0.5]), [3.5, 5.5])
    with pytest.raises(DimensionError, match="K has 3 columns"):
        s.closed_loop([[1, 2, 3]])
