"""E17 — §7.4.1: scaling the convex hull of samples is not enough without a parametric family.

Samples Z = {-1, 0.5, 1, -0.2}, C^hull = [-1, 1], α = 0.1. For p1 = 0.4·1{|z|<=1} + 0.1·1{1<=|z|<=2}
the scaling 1.5 suffices; for p2 = 0.4·1{|z|<=1} + 0.01·1{1<=|z|<=11} it takes 6.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from casadi_rmpc import plotting
from casadi_rmpc.experiments.claims import Claim

SUMMARY = "§7.4.1: 1.5x vs 6x convex-hull scalings for the same failure probability (analytic)"
CLAIMS = (
    Claim("p1", "Example 7.1: the minimal scaling for p = 1 is 1.5", "minimal_scaling/p1", "equals", 1.5, tol=1e-6),
    Claim("p2", "Example 7.1: the minimal scaling for p = 2 is 6", "minimal_scaling/p2", "equals", 6.0, tol=1e-6),
)

SAMPLES = np.array([-1.0, 0.5, 1.0, -0.2])
ALPHA = 0.1
DENSITIES = {  # piecewise constant: (|z| from, |z| to, density)
    "p1": [(0.0, 1.0, 0.4), (1.0, 2.0, 0.1)],
    "p2": [(0.0, 1.0, 0.4), (1.0, 11.0, 0.01)],
}


def mass_outside(density, r: float) -> float:
    """P(|z| > r) for a symmetric piecewise-constant density."""
    return float(sum(2 * d * max(0.0, hi - max(lo, r)) for lo, hi, d in density))


def minimal_scaling(density, hull_radius: float, alpha: float) -> float:
    """The smallest s with P(z ∉ s·C^hull) <= α (bisection on a decreasing function)."""
    lo, hi = 0.0, 100.0
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if mass_outside(density, mid * hull_radius) > alpha else (lo, mid)
    return hi


def run(fast: bool, seed: int, out: Path) -> dict:
    radius = float(np.max(np.abs(SAMPLES)))  # C^hull = [-1, 1]
    scalings = {k: minimal_scaling(d, radius, ALPHA) for k, d in DENSITIES.items()}
    for k, d in DENSITIES.items():  # both densities integrate to one
        assert abs(mass_outside(d, 0.0) - 1.0) < 1e-12, k
    fig, ax = plotting.new_axes("§7.4.1: P(z ∉ s·C_hull) vs scaling s", "s", "failure probability")
    s = np.linspace(1, 8, 300)
    for k, d in DENSITIES.items():
        ax.plot(s, [mass_outside(d, x * radius) for x in s], label=k)
    ax.axhline(ALPHA, color="k", ls=":", label="α = 0.1")
    ax.legend()
    return {"hull": [-radius, radius], "alpha": ALPHA, "minimal_scaling": scalings,
            "text": {"p1": 1.5, "p2": 6.0}, "figures": [plotting.save(fig, out / "scaling.png")]}
