"""Polytopes and the invariant / controllable sets of Chapter 2 (Definitions 2.1-2.9)."""

from .ellipsoid import Ellipsoid
from .invariant import (
    InvariantSetResult,
    controllable_sets,
    disturbance_reachable_sets,
    disturbance_support,
    is_robust_invariant,
    maximal_positive_invariant,
    maximal_robust_positive_invariant,
    minimal_rpi_lpv,
    minimal_rpi_outer,
    pre,
    robust_controllable_sets,
    rpi_in_template,
    state_input_constraint_set,
    succ,
)
from .polytope import TOL, Box, Polytope, as_bounded_polytope, as_polytope, convex_hull, irredundant_indices
from .probabilistic import PRS_KINDS, PRSTightening, error_covariances, noise_covariance, prs_quantile, prs_tightening
from .roa import GridROA, grid_points, grid_roa, share_inside, union_area
from .template import TerminalTemplate

__all__ = [
    "TerminalTemplate",
    "union_area",
    "share_inside",
    "Ellipsoid",
    "PRS_KINDS", "PRSTightening", "error_covariances", "noise_covariance", "prs_quantile", "prs_tightening",
    "Polytope", "Box", "as_polytope", "as_bounded_polytope", "convex_hull", "TOL", "irredundant_indices",
    "InvariantSetResult", "pre", "succ", "maximal_positive_invariant",
    "maximal_robust_positive_invariant", "minimal_rpi_outer", "minimal_rpi_lpv", "rpi_in_template", "robust_controllable_sets", "controllable_sets",
    "is_robust_invariant", "state_input_constraint_set", "disturbance_reachable_sets",
    "disturbance_support",
    "GridROA", "grid_points", "grid_roa",
]
