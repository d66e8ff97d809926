"""E02 — Example 2.2: the LP-duality reformulation of disturbance feedback on x+ = x + u + w."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from casadi_rmpc import plotting
from casadi_rmpc.experiments.claims import Claim
from casadi_rmpc.formulations import disturbance_feedback_mpc
from casadi_rmpc.sets import Box
from casadi_rmpc.solvers import QPSolver
from casadi_rmpc.systems import LTISystem

SUMMARY = "Example 2.2: dualized disturbance feedback; feasible x0 are exactly [-1, 1]"
CLAIMS = (
    Claim("feasible_interval", "Example 2.2: (2.30) is feasible exactly for x_0 in [-1, 1]", "feasible_interval", "equals", [-1.0, 1.0], tol=1e-9),
    Claim("M_1_0", "Example 2.2: M_{1,0} = -1 at x_0 = 0.5", "M_at_x0_0.5/M_1_0", "equals", -1.0, tol=1e-6),
    Claim("M_2_1", "Example 2.2: M_{2,1} = -1 at x_0 = 0.5", "M_at_x0_0.5/M_2_1", "equals", -1.0, tol=1e-6),
    Claim("M_2_0", "Example 2.2: M_{2,0} = 0 at x_0 = 0.5", "M_at_x0_0.5/M_2_0", "equals", 0.0, tol=1e-6),
)


def declaration():
    """(2.30) with U = W = X_N = [-1, 1], N = 3 and no state constraints along the horizon.

    The example has no cost; unit weights are used (they do not affect feasibility).
    """
    sys_ = LTISystem([[1.0]], [[1.0]])
    # the text's X_N = [-1, 1] is not robust invariant under the LQR K (0.38 + |w| > 1): Example 2.2
    # demonstrates the dual reformulation's feasible set, not recursive feasibility
    return disturbance_feedback_mpc(sys_, None, Box([-1.0], [1.0]), None, Box([-1.0], [1.0]), N=3, Q=1.0, R=1.0, P=1.0,
                                    terminal_set=Box([-1.0], [1.0]), verify_terminal_set=False)


def run(fast: bool, seed: int, out: Path) -> dict:
    d = declaration()
    solver = QPSolver(d)
    xs = np.linspace(-1.5, 1.5, 61 if fast else 301)
    sols = [solver.solve([x]) for x in xs]
    feas = np.array([s.success for s in sols])
    inside = sols[int(np.argmin(np.abs(xs - 0.5)))]
    M = inside.plan["M"]  # blocks in the order (1,0), (2,0), (2,1)
    fig, ax = plotting.new_axes("Example 2.2: feasibility of the dualized problem", "$x_0$", "feasible")
    ax.plot(xs, feas.astype(int), drawstyle="steps-mid")
    figs = [plotting.save(fig, out / "feasibility.png")]
    return {
        "feasible_interval": [float(xs[feas].min()), float(xs[feas].max())],
        "expected_interval": [-1.0, 1.0],
        "M_at_x0_0.5": {"M_1_0": float(M[0]), "M_2_0": float(M[1]), "M_2_1": float(M[2])},
        "v_at_x0_0.5": inside.plan["v"].tolist(),
        "qp_size": d.size(),
        "choices": {"cost": "unit weights (the example has none)", **d.info},
        "figures": figs,
    }
