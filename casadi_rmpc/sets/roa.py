"""Region-of-attraction approximation by gridding + convex hull (Example 2.1, §3.4.1).

The feasibility oracle is injected (a callable x -> bool), so this module stays independent of
the solver layer (one-way data flow).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .._validate import as_positive_int, truth_value
from ..errors import EmptySetError, InvalidArgumentError
from .polytope import Polytope, as_polytope

__all__ = ["GridROA", "grid_points", "grid_roa", "union_area", "share_inside"]


def grid_points(box, n: int) -> np.ndarray:
    """n x n (x ... ) uniformly spaced points of a box, both ends included."""
    box = as_polytope(box, "box")
    n = as_positive_int(n, "n", minimum=2)
    V = box.vertices
    axes = [np.linspace(lo, hi, n) for lo, hi in zip(V.min(axis=0), V.max(axis=0))]
    return np.array(np.meshgrid(*axes, indexing="ij")).reshape(len(axes), -1).T


@dataclass
class GridROA:
    points: np.ndarray
    feasible: np.ndarray  # bool per point
    hull: Polytope | None  # conv of the feasible points (None if fewer than nx + 1)

    @property
    def n_feasible(self) -> int:
        return int(self.feasible.sum())

    def area(self) -> float:
        """Area (volume) of the hull of the feasible grid points."""
        return 0.0 if self.hull is None else self.hull.volume()


def grid_roa(is_feasible, box, n: int, progress=None) -> GridROA:
    """Evaluate ``is_feasible`` on an n-per-axis grid of ``box``; hull of the feasible points.
    ``is_feasible(x)`` must return a truth value (bool, numpy bool, 0 or 1): anything else, e.g.
    ``lambda x: s.solve(x).is_optimal`` without its call (a bound method, always truthy), is
    refused with InvalidArgumentError at the first point instead of counting every point feasible."""
    if not callable(is_feasible):
        raise InvalidArgumentError(f"is_feasible must be a function of x; got {type(is_feasible).__name__}")
    pts = grid_points(box, n)
    it = pts if progress is None else progress(pts)
    feas = np.array([truth_value(is_feasible(x), "is_feasible") for x in it], bool)
    hull = None
    good = pts[feas]
    if len(good) > pts.shape[1]:
        try:
            hull = Polytope.from_vertices(good)
        except EmptySetError:
            hull = None
    return GridROA(pts, feas, hull)


def union_area(polys, box, n: int = 400, within=None) -> float:
    """Area of the union of convex sets (anything with ``contains(points, tol)``: polygons,
    ellipsoids), optionally intersected with the union ``within``, by counting the points of an
    n x n grid of ``box``."""
    pts = grid_points(box, n)
    cell = box.volume() / len(pts)
    inside = np.zeros(len(pts), bool)
    for P in polys:
        if P is not None:
            inside |= P.contains(pts, tol=1e-9)
    if within is not None:
        mask = np.zeros(len(pts), bool)
        for P in within:
            if P is not None:
                mask |= P.contains(pts, tol=1e-9)
        inside &= mask
    return float(inside.sum() * cell)


def share_inside(inner, outer, box) -> float | None:
    """The share of the union ``inner`` that lies in the union ``outer`` (both on the same grid,
    so that the ratio does not mix exact and gridded areas)."""
    total = union_area(inner, box)
    return union_area(inner, box, within=outer) / total if total > 0 else None
