"""Observers: measurements -> the state estimate the controller sees (output feedback): the
Luenberger observer of an LTI model, the extended Kalman filter and moving-horizon estimation
(``trajopt.moving_horizon_estimator``) of a nonlinear one."""

from __future__ import annotations

import inspect

import numpy as np

from .._validate import as_matrix, as_vector
from ..errors import DimensionError, InvalidArgumentError, UnstableSystemError
from ..solvers.buffered import BufferedFunction
from ..solvers.solution import Status
from ..systems.lti import spectral_radius

__all__ = ["LuenbergerObserver", "ExtendedKalmanFilter", "MHEObserver"]


class LuenbergerObserver:
    """A Luenberger observer for an LTISystem with output matrix C, in one of two forms.

    - ``"predictor_corrector"`` (default): x̂⁺ = A x̂ + B u + L (y⁺ - C (A x̂ + B u)), the
      innovation uses the measurement taken after the input was applied; error dynamics (I - LC)A.
    - ``"prediction"`` (§9.3.2, [46]): x̂⁺ = A x̂ + B u + L (y - C x̂), the innovation uses the
      measurement of the step the input was computed at; error dynamics A - LC. The estimate the
      controller sees at step t then depends on y_0..y_{t-1} only.

    Raises UnstableSystemError unless the error dynamics are Schur. ``x0_hat`` is the initial
    estimate (default: the least-squares state of the first y); (9.14) chooses it a priori."""

    FORMS = ("predictor_corrector", "prediction")

    def __init__(self, system, L, x0_hat=None, form: str = "predictor_corrector"):
        if form not in self.FORMS:
            raise InvalidArgumentError(f"form {form!r} unknown; valid: {', '.join(self.FORMS)}")
        self.system, self.form = system, form
        self.L = as_matrix(L, "L", rows=system.nx, cols=system.C.shape[0])
        E = (system.A - self.L @ system.C if form == "prediction"
             else (np.eye(system.nx) - self.L @ system.C) @ system.A)
        rho = spectral_radius(E)
        if rho >= 1:
            raise UnstableSystemError(f"L: the estimation error dynamics ({form}) have spectral radius {rho:.4g} >= 1")
        self._x0 = None if x0_hat is None else as_vector(x0_hat, "x0_hat", system.nx)
        self.x_hat, self._y_prev = None, None

    def reset(self, y0) -> np.ndarray:
        """The first estimate: ``x0_hat`` if given, else C⁺ y0."""
        y0 = as_vector(y0, "y0", self.system.C.shape[0])
        self.x_hat = self._x0.copy() if self._x0 is not None else np.linalg.pinv(self.system.C) @ y0
        self._y_prev = y0
        return self.x_hat.copy()

    def update(self, y, u_prev) -> np.ndarray:
        """The estimate for the next step, after input ``u_prev`` and the new measurement ``y``."""
        s = self.system
        y = as_vector(y, "y", s.C.shape[0])
        pred = s.A @ self.x_hat + s.B @ np.atleast_1d(np.asarray(u_prev, float))
        if self.form == "prediction":
            self.x_hat = pred + self.L @ (self._y_prev - s.C @ self.x_hat)
        else:
            self.x_hat = pred + self.L @ (y - s.C @ pred)
        self._y_prev = y
        return self.x_hat.copy()


class ExtendedKalmanFilter:
    """The discrete-time EKF of x⁺ = F(x, u) + w, y = h(x) + v (w ~ N(0, Q), v ~ N(0, R)) for a
    ``NonlinearSystem`` discretized over ``dt``: predictor-corrector, as the predictor-corrector
    Luenberger observer (the innovation uses the measurement taken after the input)."""

    def __init__(self, system, dt: float, measurement, Q, R, P0, x0_hat=None, method: str = "rk4"):
        import casadi as ca

        from .._validate import as_psd

        nx = system.nx
        xs, us = ca.SX.sym("x", nx), ca.SX.sym("u", system.nu)
        y = ca.SX(measurement(xs)) if callable(measurement) else ca.mtimes(ca.DM(as_matrix(measurement, "measurement",
                                                                                             cols=nx)), xs)
        F = system.discretize(dt, method)
        xn = F(xs, us, ca.DM(system.p_default))
        self.ny = ny = y.shape[0]
        # the model's step and the measurement with their Jacobians, on fixed arrays (buffered: a
        # Python call of a CasADi Function costs about 70 µs in conversions, which was most of an update)
        self._fx, self._fu = np.zeros(nx), np.zeros(system.nu)
        self._fxn, self._fA, self._hy, self._hH = np.zeros(nx), np.zeros(nx * nx), np.zeros(ny), np.zeros(ny * nx)
        self._f = BufferedFunction(ca.Function("ekf_f", [xs, us], [xn, ca.densify(ca.jacobian(xn, xs))]),
                                   [self._fx, self._fu], [self._fxn, self._fA])
        self._h = BufferedFunction(ca.Function("ekf_h", [xs], [ca.densify(y), ca.densify(ca.jacobian(y, xs))]),
                                   [self._fx], [self._hy, self._hH])
        self.Q, self.R = as_psd(Q, "Q", nx), as_psd(R, "R", self.ny)
        self.P0 = as_psd(P0, "P0", nx)
        self._x0 = None if x0_hat is None else as_vector(x0_hat, "x0_hat", nx)
        self.nx = nx
        self.x_hat, self.P = None, None

    def reset(self, y0) -> np.ndarray:
        """The first estimate: ``x0_hat`` (required unless h is invertible at the origin's
        linearization), corrected by y0."""
        y0 = as_vector(y0, "y0", self.ny)
        if self._x0 is None:
            H = self._measure(np.zeros(self.nx))[1]
            self.x_hat = np.linalg.pinv(H) @ y0
        else:
            self.x_hat = self._x0.copy()
        self.P = self.P0.copy()
        self._correct(y0)
        return self.x_hat.copy()

    def _measure(self, x) -> tuple:
        """(h(x), ∂h/∂x) as arrays."""
        self._fx[:] = x
        self._h()
        return self._hy.copy(), self._hH.reshape(self.nx, self.ny).T.copy()

    def _correct(self, y) -> None:
        y_hat, H = self._measure(self.x_hat)
        S = H @ self.P @ H.T + self.R
        K = np.linalg.solve(S, H @ self.P).T
        self.x_hat = self.x_hat + K @ (y - y_hat.ravel())
        self.P = (np.eye(self.nx) - K @ H) @ self.P

    def update(self, y, u_prev) -> np.ndarray:
        """Predict with the input applied, correct with the measurement after it."""
        y = as_vector(y, "y", self.ny)
        self._fx[:], self._fu[:] = self.x_hat, np.atleast_1d(np.asarray(u_prev, float))
        self._f()
        A = self._fA.reshape(self.nx, self.nx).T  # CasADi's column-major storage
        self.x_hat, self.P = self._fxn.copy(), A @ self.P @ A.T + self.Q
        self._correct(y)
        return self.x_hat.copy()


class MHEObserver:
    """``trajopt.moving_horizon_estimator``'s NLP as a runtime Observer, solved by ``solver``
    (an ``NLPSolver`` of its declaration, or a compiled one).

    The window keeps the last N+1 measurements and N inputs; before it is full the data sit at its
    end and the masks (``measured``, ``active``) hold the prior through the empty part. The
    arrival prior x̄ is ``x0_hat`` at first; once the window slides, the previous solution's
    estimate of the state now at its start (its second node), the usual choice with a fixed
    arrival weight. A sample without a new measurement (``update(y, u, fresh=False)``, e.g. a
    camera's repeated frame) enters the window unmeasured. ``arrival="ekf"`` sets the arrival
    prior instead by an EKF that takes each sample as it leaves the window (``_arrival_update``:
    mean and weight), so that the arrival cost summarizes the data before the window (for a
    linear model without bounds the MHE is then the Kalman filter); "fixed" keeps P_arrival.
    Each solve starts from the previous solution shifted one interval. A solve that fails keeps
    the model's prediction from the last estimate, and is counted in ``faults``;
    a measurement with NaN is skipped the same way (the estimator keeps its last estimate)."""

    #: how the arrival weight moves with the window
    ARRIVAL = ("fixed", "ekf")

    def __init__(self, solver, layout, x0_hat, *, accept_inaccurate: bool = False, arrival: str = "fixed"):
        self.solver, self.layout = solver, layout
        if arrival not in self.ARRIVAL:
            raise InvalidArgumentError(f"arrival {arrival!r} unknown; valid: {', '.join(self.ARRIVAL)}")
        if arrival == "ekf":
            if layout.jacobians is None or "arrival_weight" not in layout.declaration.parameters:
                raise InvalidArgumentError("arrival='ekf' needs the layout of moving_horizon_estimator (its arrival "
                                           "weight a parameter, its Jacobians)")
            if np.linalg.eigvalsh(layout.Q_w).min() <= 0:
                raise InvalidArgumentError("arrival='ekf' needs a positive definite Q_w (its inverse is the process "
                                           "noise covariance the weight propagates)")
        self.arrival = arrival
        #: take an inaccurate answer as an estimate: a real-time iteration's (``trajopt.MHERTISolver``)
        #: is consistent with the model and the bounds, only not yet the NLP's minimizer
        self.accepted = (Status.OPTIMAL, Status.INACCURATE) if accept_inaccurate else (Status.OPTIMAL,)
        self.x0_hat = as_vector(x0_hat, "x0_hat", layout.nx)
        self.faults: list[str] = []
        self.last = None
        self._Y = None  # the window's measurements, from reset on
        # a solver whose solve_packed takes the guess (trajopt.MHERTISolver) gets the parameter
        # vector packed here: the five parameters on their slices, without Declaration.pack's
        # checks at every update
        d = layout.declaration
        packs = "z_init" in inspect.signature(solver.solve_packed).parameters if hasattr(solver, "solve_packed") \
            else False
        self._packed = d.pack() if packs else None
        names = ("x_bar", "y", "u", "active", "measured") + (("arrival_weight",) if arrival == "ekf" else ())
        self._slices = {name: d.parameters[name][0] for name in names}
        # the model's step x⁺ = F(x, u) on fixed arrays (a Python call of a CasADi Function costs
        # about 70 µs in conversions, a buffered one under 1 µs; it runs at every update)
        self._step_x, self._step_u, self._step_out = np.zeros(layout.nx), np.zeros(layout.nu), np.zeros(layout.nx)
        self._step = BufferedFunction(layout.step, [self._step_x, self._step_u], [self._step_out])
        if arrival == "ekf":  # ∂F/∂x, ∂h/∂x and h at the dropped node, buffered
            nx, ny = layout.nx, layout.ny
            self._jac_out = (np.zeros(nx * nx), np.zeros(ny * nx), np.zeros(ny))
            self._jac = BufferedFunction(layout.jacobians, [self._step_x, self._step_u], list(self._jac_out))
            self._Q_cov = np.linalg.inv(layout.Q_w)
        # the shifted guess as one gather: x_k <- x_{k+1}, w_k <- w_{k+1}; the rest stays
        self._shift = np.arange(layout.declaration.n_z)
        self._shift[layout.x_index[:-1].ravel()] = layout.x_index[1:].ravel()
        self._shift[layout.w_index[:-1].ravel()] = layout.w_index[1:].ravel()
        self._full_active = np.ones(layout.N)

    def reset(self, y0) -> np.ndarray:
        """A new run from the first measurement ``y0``."""
        L = self.layout
        # the window as fixed arrays, the real samples at their end (n of them)
        self._Y, self._U = np.zeros((L.N + 1, L.ny)), np.zeros((L.N, L.nu))
        self._Y[-1] = as_vector(y0, "y0", L.ny)
        self._fresh = np.ones(L.N + 1)  # 0 where a sample brought no new measurement (update(fresh=False))
        self._n = 1
        self._x_bar = self.x0_hat.copy()
        self._W = None if self.layout.P_arrival is None else self.layout.P_arrival.copy()  # the arrival weight
        self._z = None
        self.faults, self.x_hat = [], self.x0_hat.copy()
        return self._solve()

    def update(self, y, u_prev, fresh: bool = True) -> np.ndarray:
        """The estimate after input ``u_prev`` and measurement ``y``. ``fresh=False``: ``y`` is no
        new measurement (a camera's repeated frame): the sample enters the window unmeasured, and
        its y is only stored."""
        L = self.layout
        if self._Y is None:
            raise InvalidArgumentError("MHEObserver.update before reset(y0): the window has no first measurement")
        y = np.asarray(y, float).ravel()
        u = np.atleast_1d(np.asarray(u_prev, float)).ravel()
        if u.shape != (L.nu,):
            raise DimensionError(f"u_prev has shape {u.shape}; the model has nu = {L.nu}")
        if y.shape != (L.ny,):
            raise DimensionError(f"y has shape {y.shape}; the estimator measures ny = {L.ny}")
        if not fresh:  # no measurement: its value is never read
            y = np.nan_to_num(y)
        if not (np.isfinite(y).all() and np.isfinite(u).all()):
            self.faults.append("nan_measurement: the estimate is the model's prediction")
            self.x_hat = self._predict(self.x_hat, np.nan_to_num(u))
            return self.x_hat.copy()
        if self._n == L.N + 1 and self._z is not None:  # the window slides: the prior moves to the new first state
            if self.arrival == "ekf":
                self._x_bar, self._W = self._arrival_update()
            else:
                self._x_bar = self._z[L.x_index[1]].copy()
        self._Y[:-1] = self._Y[1:]
        self._Y[-1] = y
        self._U[:-1] = self._U[1:]
        self._U[-1] = u
        self._fresh[:-1] = self._fresh[1:]
        self._fresh[-1] = 1.0 if fresh else 0.0
        self._n = min(self._n + 1, L.N + 1)
        return self._solve()

    def _solve(self) -> np.ndarray:
        L = self.layout
        pad = L.N + 1 - self._n
        if pad:
            measured = np.r_[np.zeros(pad), self._fresh[pad:]]
            active = np.r_[np.zeros(pad), np.ones(self._n - 1)]
        else:  # a full window (every update after the first N)
            measured, active = self._fresh, self._full_active
        guess = self._guess(pad)
        params = {"x_bar": self._x_bar, "y": self._Y.ravel(), "u": self._U.ravel(), "active": active,
                  "measured": measured}
        if self.arrival == "ekf":
            params["arrival_weight"] = self._W.ravel(order="F")
        if self._packed is not None:  # the solver takes the vector: packed here, on fixed slices
            p = self._packed
            for name, sl in self._slices.items():
                p[sl] = params[name]
            sol = self.solver.solve_packed(p, z_init=guess)
        else:
            sol = self.solver.solve(z_init=guess, **params)
        self.last = sol
        if sol.status in self.accepted:
            self._z = sol.z.copy()
            self.x_hat = sol.z[L.x_index[-1]].copy()
        else:
            self.faults.append(f"{sol.status}: {sol.solver_status}")
            self.x_hat = self._predict(self.x_hat, self._U[-1]) if self._n > 1 else self.x_hat
        return self.x_hat.copy()

    def _arrival_update(self) -> tuple[np.ndarray, np.ndarray]:
        """The arrival prior of the new first node (mean, weight): one EKF step on the node that
        leaves the window, from its own prior (x̄, W): the correction by its measurement (if it
        had one), x̂ = x̄ + (W + C'R C)⁻¹ C'R (y - h(x̄)), Σ = (W + C'R C)⁻¹, then the prediction
        x̄⁺ = F(x̂, u), Σ⁺ = A Σ A' + Q_w⁻¹, W⁺ = Σ⁺⁻¹. The arrival cost then summarizes exactly the
        data before the window: for a linear model without bounds the MHE is the Kalman filter."""
        L = self.layout
        x_bar, W = self._x_bar, self._W
        self._step_x[:], self._step_u[:] = x_bar, self._U[0]
        if not self._jac():
            return self._z[L.x_index[1]].copy(), W
        C = self._jac_out[1].reshape(L.nx, L.ny).T  # CasADi's column-major storage
        info = W.copy()
        x_hat = x_bar.copy()
        if self._fresh[0]:
            info += C.T @ L.R_v @ C
            innovation = self._Y[0] - self._jac_out[2]
            x_hat = x_bar + np.linalg.solve(info, C.T @ L.R_v @ innovation)
        self._step_x[:] = x_hat
        if not self._jac():
            return self._z[L.x_index[1]].copy(), W
        A = self._jac_out[0].reshape(L.nx, L.nx).T
        cov = A @ np.linalg.solve(info, A.T) + self._Q_cov
        W_next = np.linalg.inv(0.5 * (cov + cov.T))
        return self._predict(x_hat, self._U[0]), 0.5 * (W_next + W_next.T)

    def _guess(self, pad: int) -> np.ndarray:
        L = self.layout
        if self._z is None:
            z = np.zeros(L.declaration.n_z)
            for idx in L.x_index:
                z[idx] = self._x_bar
            return z
        if pad:
            return self._z.copy()
        # the window slid one interval: every node one on (one gather), the last predicted
        z = self._z[self._shift]
        z[L.x_index[-1]] = self._predict(self._z[L.x_index[-1]], self._U[-1])
        return z

    def _predict(self, x, u) -> np.ndarray:
        """F(x, u), the model's step (a copy)."""
        self._step_x[:], self._step_u[:] = x, u
        self._step()
        return self._step_out.copy()
