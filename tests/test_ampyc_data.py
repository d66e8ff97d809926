"""Our copies of ampyc's example problems equal ampyc's own parameters (when ampyc is installed:
an optional peer), so every side-by-side scenario compares on the same data."""

import numpy as np
import pytest

ampyc = pytest.importorskip("ampyc")


def _same(sys_params, prob, W=True):
    np.testing.assert_allclose(prob.system.A, sys_params.A, rtol=1e-12)
    np.testing.assert_allclose(prob.system.B, sys_params.B.reshape(prob.system.B.shape), rtol=1e-12)
    from casadi_rmpc.sets import Polytope

    X = Polytope(np.asarray(sys_params.A_x, float), np.asarray(sys_params.b_x, float).ravel())
    U = Polytope(np.asarray(sys_params.A_u, float), np.asarray(sys_params.b_u, float).ravel())
    assert X.equals(prob.X, tol=1e-12) and U.equals(prob.U, tol=1e-12)
    if W and getattr(sys_params, "A_w", None) is not None:
        assert Polytope(np.asarray(sys_params.A_w, float), np.asarray(sys_params.b_w, float).ravel()).equals(prob.W, tol=1e-12)


def test_problem_data_equals_ampycs_params():
    from ampyc.params import RMPCParams, RMPCSMPCParams, SFParams, SMPCParams

    from casadi_rmpc.formulations.problems import (
        PENDULUM_SMPC_NOISE_COV,
        pendulum_rmpc,
        pendulum_rmpc_smpc,
        pendulum_sf,
        pendulum_smpc,
    )

    _same(SFParams().sys, pendulum_sf(), W=False)  # ampyc's SF example has no W (ours is our choice)
    smpc = SMPCParams()
    _same(smpc.sys, pendulum_smpc())
    np.testing.assert_allclose(PENDULUM_SMPC_NOISE_COV, smpc.sys.covariance)
    rm = RMPCParams()
    _same(rm.sys, pendulum_rmpc())
    np.testing.assert_allclose(pendulum_rmpc().Q, rm.ctrl.Q)
    np.testing.assert_allclose(pendulum_rmpc().R, rm.ctrl.R)
    _same(RMPCSMPCParams().sys, pendulum_rmpc_smpc())


def test_robust_segway_equals_ampycs_rnmpc():
    from ampyc.params import NonlinearRMPCParams

    from casadi_rmpc.trajopt.problems import segway_robust_nmpc

    p = NonlinearRMPCParams().sys
    r = segway_robust_nmpc()
    for ours, theirs in zip(r.A_vertices, p.diff_A):
        np.testing.assert_allclose(ours, theirs, rtol=1e-12)
    np.testing.assert_allclose(r.B, p.diff_B[0])
    np.testing.assert_allclose(r.G, p.G)
    x, u = np.array([0.2, -0.3]), np.array([1.5])
    np.testing.assert_allclose(r.step(x, u, 0.0), np.asarray(p.f(x, u), float).ravel(), rtol=1e-12)
