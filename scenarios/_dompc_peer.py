"""do-mpc (TU Dortmund's robust multi-stage NMPC, PyPI ``do-mpc``, an optional peer): its robust
CSTR example (``examples/CSTR/template_mpc.py``) set up through do-mpc's own API, with the model
handed to it as a discrete-time map (the same RK4 step of ``systems.cstr`` that our multi-stage
NMPC uses: compared are the trees and the solutions, not two discretizations). Used side by side in
``nmpc_multistage_vs_dompc``; None when do-mpc is missing."""

from __future__ import annotations

import contextlib
import io
import warnings

import casadi as ca
import numpy as np

STATES = ("C_a", "C_b", "T_R", "T_K")
INPUTS = ("F", "Q_dot")


def dompc_cstr(problem, tol: float):
    """do-mpc's MPC of ``problem`` (``trajopt.cstr_multistage()``) and the number of variables of
    its NLP, or None without do-mpc."""
    try:
        with warnings.catch_warnings():  # its optional features (ONNX, OPC UA, PyTorch) say they are missing
            warnings.simplefilter("ignore")
            import do_mpc
    except ImportError:
        return None
    ocp = problem.ocp
    step = ocp.system.discretize(ocp.dt, "rk4")
    model = do_mpc.model.Model("discrete", "SX")
    x = [model.set_variable("_x", n) for n in STATES]
    u = [model.set_variable("_u", n) for n in INPUTS]
    p = [model.set_variable("_p", n) for n in ("alpha", "beta")]
    x_next = step(ca.vertcat(*x), ca.vertcat(*u), ca.vertcat(*p))
    for i, n in enumerate(STATES):
        model.set_rhs(n, x_next[i])
    model.setup()
    mpc = do_mpc.controller.MPC(model)
    mpc.settings.n_horizon = ocp.N
    mpc.settings.n_robust = problem.robust_horizon
    mpc.settings.t_step = ocp.dt
    mpc.settings.store_full_solution = False
    mpc.settings.nlpsol_opts = {"ipopt.tol": tol, "ipopt.print_level": 0, "print_time": False}
    for name, value in problem.scaling.items():
        mpc.scaling["_x" if name in STATES else "_u", name] = value
    target = (model.x["C_b"] - 0.6) ** 2
    mpc.set_objective(mterm=target, lterm=target)
    mpc.set_rterm(F=0.1, Q_dot=1e-3)
    for i, n in enumerate(STATES):
        mpc.bounds["lower", "_x", n] = ocp.x_bounds[0][i]
        if np.isfinite(ocp.x_bounds[1][i]):
            mpc.bounds["upper", "_x", n] = ocp.x_bounds[1][i]
    for i, n in enumerate(INPUTS):
        mpc.bounds["lower", "_u", n] = ocp.u_bounds[0][i]
        mpc.bounds["upper", "_u", n] = ocp.u_bounds[1][i]
    mpc.set_nl_cons("T_R", model.x["T_R"], ub=140, soft_constraint=True, penalty_term_cons=1e2)
    mpc.set_uncertainty_values(alpha=np.array([1.0, 1.05, 0.95]), beta=np.array([1.0, 1.1, 0.9]))
    with contextlib.redirect_stdout(io.StringIO()), warnings.catch_warnings():
        warnings.simplefilter("ignore")
        mpc.setup()
    return mpc


def dompc_step(mpc, x) -> np.ndarray:
    """do-mpc's ``make_step`` at state ``x`` (its own warm start and stored previous input)."""
    with contextlib.redirect_stdout(io.StringIO()):
        return np.asarray(mpc.make_step(np.asarray(x, float).reshape(-1, 1)), float).ravel()
