"""rockit (KU Leuven's rapid optimal-control kit, PyPI ``rockit-meco``, an optional peer): the
cart-pole swing-up OCP of ``trajopt.cartpole_swingup_ocp`` written in rockit's own API, turned
into one CasADi function by ``Ocp.to_function`` (rockit's advice for repeated solves), solved by
IPOPT or FATROP. Used side by side in ``nmpc_cartpole_swingup``; None when rockit is missing."""

from __future__ import annotations

import time

import numpy as np


def rockit_cartpole(solver: str = "ipopt", N: int = 20, horizon_s: float = 1.0, f_max: float = 80.0):
    """(solve(x0, u_guess, x_guess) -> (u plan, x plan, seconds)) or None without rockit."""
    try:
        import casadi as ca
        from rockit import MultipleShooting, Ocp
    except ImportError:
        return None
    M, m, l, g = 1.0, 0.1, 0.8, 9.81
    ocp = Ocp(T=horizon_s)
    x = ocp.state(4)
    F = ocp.control()
    s, c = ca.sin(x[1]), ca.cos(x[1])
    den = M + m - m * c ** 2
    ocp.set_der(x, ca.vertcat(x[2], x[3], (F + m * g * s * c - m * l * s * x[3] ** 2) / den,
                              (F * c + (M + m) * g * s - m * l * s * c * x[3] ** 2) / (l * den)))
    Q = ca.DM(np.diag([1e3, 1e3, 1e-2, 1e-2]))
    ocp.add_objective(ocp.sum(0.5 * (ca.mtimes([x.T, Q, x]) + 1e-2 * F ** 2)))
    ocp.add_objective(ocp.at_tf(0.5 * ca.mtimes([x.T, Q, x])))
    x0 = ocp.parameter(4)
    ocp.set_value(x0, [0.0, np.pi, 0.0, 0.0])  # a value to build with; every solve passes its own
    ocp.subject_to(ocp.at_t0(x) == x0)
    ocp.subject_to(-f_max <= (F <= f_max))
    options = {"expand": True, "print_time": False}
    options.update({"ipopt.print_level": 0, "ipopt.sb": "yes"} if solver == "ipopt" else
                   {"structure_detection": "auto", "fatrop.print_level": 0})
    ocp.solver(solver, options)
    ocp.method(MultipleShooting(N=N, M=1, intg="rk"))
    fn = ocp.to_function("rockit_cartpole", [ocp.value(x0), ocp.sample(F, grid="control-")[1],
                                             ocp.sample(x, grid="control")[1]],
                         [ocp.sample(F, grid="control-")[1], ocp.sample(x, grid="control")[1]])

    def solve(x_meas, u_guess, x_guess):
        t = time.perf_counter()
        u, xs = fn(x_meas, np.asarray(u_guess).reshape(1, -1), np.asarray(x_guess).T)
        return np.asarray(u).ravel(), np.asarray(xs).T, time.perf_counter() - t

    return solve
