"""The predictive safety filter of a nonlinear system, declared from any OCP: its model, bounds,
path and terminal constraints are kept; its cost is replaced by ‖u_0 − u_L‖², with the proposal
u_L the parameter ``u_learn`` (Wabersich & Zeilinger's nonlinear predictive safety filter).

Safety is the OCP's own terminal constraint: a terminal state or set that is control invariant for
the model (an equilibrium with its input inside U, as in ampyc's segway: x_N = 0 with u = 0) makes
the filter recursively feasible (the shifted plan, completed by the equilibrium input, stays
feasible), so every filtered input keeps the model inside its bounds. As for the linear filter
(``formulations.safety_filter``) a proposal that some feasible plan starts with is returned
unchanged; IPOPT, whose inertia correction handles the singular Hessian (the cost weighs u_0
only), returns it to its own tolerance.
"""

from __future__ import annotations

import dataclasses

import casadi as ca
import numpy as np

from ..errors import InvalidArgumentError
from .ocp import OCP

__all__ = ["safety_filter_nlp", "MARGIN"]


#: how far inside the OCP's state and input bounds the filter plans (an NLP solver meets its
#: bounds to its own tolerance: IPOPT relaxes them by 1e-8, and a filtered input on the bound
#: came out 5e-8 beyond it)
MARGIN = 1e-6


def _inner(bounds, margin):
    if bounds is None:
        return None
    lo, hi = (np.asarray(b, float) for b in bounds)
    return (np.where(np.isfinite(lo), lo + margin, lo), np.where(np.isfinite(hi), hi - margin, hi))


def safety_filter_nlp(ocp: OCP, transcription=None, weight=None, margin: float = MARGIN):
    """The filter's receding-horizon NLP: ``ocp.to_mpc(transcription)`` with the cost
    ‖u_0 − u_L‖²_weight (``weight`` default I), the extra parameter ``u_learn`` and the bounds
    moved inward by ``margin``. Returns the ``TrajectoryLayout`` (its ``declaration`` is what
    ``NLPSolver``/``compile_solver`` take)."""
    if not isinstance(ocp, OCP):
        raise InvalidArgumentError(f"safety_filter_nlp needs an OCP; got {type(ocp).__name__}")
    if ocp.terminal_state is None and ocp.terminal_set is None and ocp.terminal_constraints is None:
        raise InvalidArgumentError(f"{ocp.name}: a safety filter needs a terminal constraint (an invariant terminal "
                                   "state or set): without one nothing certifies the plan beyond the horizon")
    nu = ocp.system.nu
    free = dataclasses.replace(ocp, stage_cost=lambda x, u, P: 0.0, terminal_cost=None, point_costs=(),
                               x_bounds=_inner(ocp.x_bounds, margin), u_bounds=_inner(ocp.u_bounds, margin),
                               parameters={**ocp.parameters, "u_learn": np.zeros(nu)}, name=f"{ocp.name}_safety_filter")
    layout = free.to_mpc(transcription)
    d = layout.declaration
    sl = d.parameters["u_learn"][0]
    Wt = np.eye(nu) if weight is None else np.atleast_2d(np.asarray(weight, float))
    du = d.outputs["u0"] - d.p[sl.start:sl.stop]
    decl = dataclasses.replace(d, f=ca.dot(du, ca.mtimes(Wt, du)), cost_hessian=None, cost_gradient=None, semidefinite_cost=True,
                               mpc=dataclasses.replace(d.mpc, proposal_parameter="u_learn"),
                               info={**d.info, "formulation": "nonlinear predictive safety filter"})
    return dataclasses.replace(layout, declaration=decl)
