"""Moving-horizon estimation (MHE) from a model and a measurement description.

``moving_horizon_estimator(system, N=..., dt=..., measurement=...)`` declares, once, the NLP of
the estimate over the last N intervals:

    min  (x_0 - x̄)' P (x_0 - x̄) + Σ_{k<N} w_k' Q w_k + Σ_{k<=N} m_k v_k' R v_k
    s.t. x_{k+1} = x_k + a_k (F(x_k, u_k) - x_k + w_k),   v_k = y_k - h(x_k),
         x_lo <= x_k <= x_hi,  w_lo <= w_k <= w_hi,  v_lo <= m_k v_k <= v_hi,

F the RK4 (or Euler) step of ``system`` over ``dt``, h the measurement (a matrix C or a function of
x). Everything that changes per sample is a parameter: the measurements ``y`` (N+1 rows), the
inputs ``u`` (N rows), the prior ``x_bar`` of the arrival cost and its weight ``arrival_weight``
(P in (x_0 - x̄)' P (x_0 - x̄), default ``P_arrival``), and two masks that let one NLP
serve the first samples too, before the window is full: ``measured`` m_k (1 where y_k is a real
measurement) and ``active`` a_k (1 where interval k is a real transition; 0 holds x_k, so the
prior reaches the first real sample unchanged). The estimate is x_N (output ``"x_hat"``).

Bounds on w and v make it a bounded MHE: with noise known to lie in a box, every estimate it
returns is consistent with the model and the bounds, which a Kalman filter does not promise.
``runtime.MHEObserver`` runs it in a loop (the arrival prior moves with the window).
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from .._validate import as_matrix, as_positive_int, as_psd, as_vector
from ..errors import DimensionError, InvalidArgumentError
from ..formulations.declaration import Declaration, DeclarationBuilder
from ..systems.nonlinear import NonlinearSystem

__all__ = ["MHELayout", "moving_horizon_estimator"]


@dataclass(frozen=True)
class MHELayout:
    """The estimator's declaration and where x_k and w_k sit in z."""

    declaration: Declaration
    N: int
    nx: int
    nu: int
    ny: int
    x_index: np.ndarray
    w_index: np.ndarray
    #: y = h(x)
    measure: ca.Function
    #: the model's step x⁺ = F(x, u) (the parameters at their defaults)
    step: ca.Function
    #: the weights the estimator was declared with (inverse covariances of w, v and the prior)
    Q_w: np.ndarray | None = None
    R_v: np.ndarray | None = None
    P_arrival: np.ndarray | None = None
    #: (x, u) -> (∂F/∂x, ∂h/∂x, h) at the point: the arrival prior's update (``MHEObserver(arrival="ekf")``)
    jacobians: ca.Function | None = None


def _bounds(value, n, name):
    if value is None:
        return -np.inf * np.ones(n), np.inf * np.ones(n)
    lo, hi = (as_vector(v, f"{name}[{i}]", n, allow_inf=True) for i, v in enumerate(value))
    if np.any(lo > hi):
        raise InvalidArgumentError(f"{name}: lower > upper at index {int(np.argmax(lo > hi))}")
    return lo, hi


def moving_horizon_estimator(system: NonlinearSystem, *, N: int, dt: float, measurement, Q_w, R_v, P_arrival,
                             x_bounds=None, w_bounds=None, v_bounds=None, method: str = "rk4",
                             name: str = "mhe") -> MHELayout:
    """The MHE NLP of the module docstring. ``measurement``: an (ny, nx) matrix C or a function
    x -> y of CasADi symbols; ``Q_w`` (nx x nx), ``R_v`` (ny x ny), ``P_arrival`` (nx x nx): the
    weights (inverse covariances); bounds as (lower, upper) pairs."""
    if not isinstance(system, NonlinearSystem):
        raise InvalidArgumentError(f"moving_horizon_estimator needs a NonlinearSystem; got {type(system).__name__}")
    N = as_positive_int(N, "N")
    nx, nu = system.nx, system.nu
    xs = ca.SX.sym("x", nx)
    if callable(measurement):
        y_expr = ca.SX(measurement(xs))
    else:
        C = as_matrix(measurement, "measurement", cols=nx)
        y_expr = ca.mtimes(ca.DM(C), xs)
    if y_expr.shape[1] != 1:
        raise DimensionError(f"the measurement must be a column; got shape {y_expr.shape}")
    ny = y_expr.shape[0]
    h = ca.Function(f"{name}_h", [xs], [y_expr], ["x"], ["y"])
    Qw, Rv, P0 = as_psd(Q_w, "Q_w", nx), as_psd(R_v, "R_v", ny), as_psd(P_arrival, "P_arrival", nx)
    F = system.discretize(dt, method)
    xlo, xhi = _bounds(x_bounds, nx, "x_bounds")
    wlo, whi = _bounds(w_bounds, nx, "w_bounds")
    vlo, vhi = _bounds(v_bounds, ny, "v_bounds")
    if np.any(vlo > 0) or np.any(vhi < 0):
        raise InvalidArgumentError("v_bounds must hold 0 (an unmeasured sample has v = 0)")

    b = DeclarationBuilder(name, kind="nlp")
    x_bar = b.parameter("x_bar", np.zeros(nx))
    Y = b.parameter("y", np.zeros((N + 1) * ny))
    U = b.parameter("u", np.zeros(N * nu))
    active = b.parameter("active", np.ones(N))
    measured = b.parameter("measured", np.ones(N + 1))
    p_model = ca.DM(system.p_default)
    x = [b.variable(f"x_{k}", nx, xlo, xhi) for k in range(N + 1)]
    w = [b.variable(f"w_{k}", nx, wlo, whi) for k in range(N)]
    # the arrival weight is a parameter (default P_arrival), so that an observer may move it
    # with the window (``MHEObserver(arrival="ekf")``); column-major, as CasADi reshapes
    P_par = ca.reshape(b.parameter("arrival_weight", P0.ravel(order="F")), nx, nx)
    e0 = x[0] - x_bar
    b.cost += ca.mtimes([e0.T, P_par, e0])
    for k in range(N):
        uk = U[k * nu:(k + 1) * nu]
        b.equal(x[k + 1] - x[k] - active[k] * (F(x[k], uk, p_model) - x[k] + w[k]))
        b.cost += ca.mtimes([w[k].T, ca.DM(Qw), w[k]])
    for k in range(N + 1):
        v = Y[k * ny:(k + 1) * ny] - h(x[k])
        b.cost += measured[k] * ca.mtimes([v.T, ca.DM(Rv), v])
        finite = np.flatnonzero(np.isfinite(vlo) | np.isfinite(vhi))
        if finite.size:
            b.between(vlo[finite], (measured[k] * v)[finite.tolist()], vhi[finite])
    b.outputs["x_hat"] = x[N]
    b.outputs["x"] = ca.vertcat(*x)
    at = lambda n: np.arange(b.variable_slices[n].start, b.variable_slices[n].stop)  # noqa: E731
    decl = b.build({"formulation": "moving-horizon estimation", "N": N, "dt": float(dt), "method": method,
                    "bounded": bool(np.isfinite(np.r_[wlo, whi, vlo, vhi]).any())})
    us = ca.SX.sym("u", nu)
    xn = F(xs, us, p_model)
    step = ca.Function(f"{name}_step", [xs, us], [xn], ["x", "u"], ["x_next"])
    jac = ca.Function(f"{name}_jacobians", [xs, us], [ca.densify(ca.jacobian(xn, xs)), ca.densify(ca.jacobian(y_expr, xs)),
                                                        ca.densify(y_expr)], ["x", "u"], ["F_x", "h_x", "h"])
    return MHELayout(decl, N, nx, nu, ny, np.array([at(f"x_{k}") for k in range(N + 1)]),
                     np.array([at(f"w_{k}") for k in range(N)]), h, step, Qw, Rv, P0, jac)
