"""Algorithm 2 (4.22): inner approximation of the ROA by extreme feasible initial states.

For each direction d, the initial-state rows of the declaration are relaxed to x_0 = s d and
s is maximized subject to all other constraints (in 2-D this is (4.22)'s (v⊥)^T x_0 = 0 with
v = -d). The convex hull of the optimal x_0 is an inner approximation of the feasible set.

``support_roa`` bounds the ROA from both sides: with the initial state free, max d'x_0 over the
feasible set gives its support function h(d) and a maximizer. The feasible set of a QP
declaration is convex and so is its projection on x_0 (the ROA), hence the hull of the
maximizers lies inside it and ∩_d {x : d'x <= h(d)} contains it: a certified inner and outer
approximation, equal in the limit of many directions.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from .._validate import as_matrix
from ..errors import InvalidArgumentError

__all__ = ["direction_roa", "direction_hull", "support_roa", "certified_roa", "circle_directions"]


def circle_directions(n: int) -> np.ndarray:
    """n unit vectors evenly spaced on the circle."""
    ang = np.linspace(0, 2 * np.pi, n, endpoint=False)
    return np.column_stack([np.cos(ang), np.sin(ang)])


def direction_roa(declaration, directions, plugin: str = "highs", params: dict | None = None):
    """Returns (points, ok) with the extreme feasible initial state along each direction.

    The LP is declared once with the direction as a parameter and solved per direction.
    """
    d = declaration
    D = as_matrix(directions, "directions", cols=d.nx)
    if plugin not in ("highs", "daqp", "osqp", "qrqp", "qpoases"):
        raise InvalidArgumentError(f"plugin {plugin!r} is not supported for Algorithm 2")
    s = ca.SX.sym("s")
    dirp = ca.SX.sym("direction", d.nx)
    z = ca.vertcat(d.z, s)
    sv = d.mpc.state_variable
    x0 = d.z[sv.start:sv.stop]
    keep = np.setdiff1d(np.arange(d.n_g), d.mpc.state_rows)
    g = ca.vertcat(d.g[keep.tolist()], x0 - s * dirp)
    lbg = np.concatenate([d.lbg[keep], np.zeros(d.nx)])
    ubg = np.concatenate([d.ubg[keep], np.zeros(d.nx)])
    # a pure LP: HiGHS's simplex is robust on it; a tiny quadratic regularization sent the larger
    # problems (Ch. 3 N_t >= 3) to its QP solver, which failed on most directions
    f = -s
    from .qp import PLUGINS

    opts = {"error_on_fail": False, **PLUGINS[plugin]}
    lp = ca.qpsol(f"{d.name}_alg2", plugin, {"x": z, "p": ca.vertcat(d.p, dirp), "f": f, "g": g}, opts)
    p0 = d.pack(None, **(params or {}))
    lbz = np.concatenate([d.lbz, [0.0]])
    ubz = np.concatenate([d.ubz, [1e6]])
    pts, ok = [], []
    for di in D:
        di = di / np.linalg.norm(di)
        r = lp(p=np.concatenate([p0, di]), lbg=lbg, ubg=ubg, lbx=lbz, ubx=ubz)
        success = bool(lp.stats()["success"])
        zz = np.asarray(r["x"]).ravel()
        ok.append(success)
        pts.append(zz[-1] * di if success else np.full(d.nx, np.nan))
    return np.array(pts), np.array(ok)


def direction_hull(declaration, n_directions: int, params: dict | None = None, plugin: str = "highs"):
    """Algorithm 2's inner approximation of a 2-state ROA: the convex hull of the extreme feasible
    initial states along ``n_directions`` evenly spaced directions (None when fewer than three
    directions are feasible)."""
    from ..sets import convex_hull

    pts, ok = direction_roa(declaration, circle_directions(n_directions), plugin, params)
    return convex_hull(pts[ok]) if ok.sum() > 2 else None


def support_roa(declaration, directions, plugin: str = "highs", params: dict | None = None):
    """(points, h, ok): for each unit direction d a feasible initial state maximizing d'x_0 and
    the value h(d) = d'x_0 (NaN where the LP failed). See the module docstring."""
    d = declaration
    D = as_matrix(directions, "directions", cols=d.nx)
    if plugin not in ("highs", "daqp", "osqp", "qrqp", "qpoases"):
        raise InvalidArgumentError(f"plugin {plugin!r} is not supported for Algorithm 2")
    from .qp import PLUGINS

    dirp = ca.SX.sym("direction", d.nx)
    sv = d.mpc.state_variable
    x0 = d.z[sv.start:sv.stop]
    keep = np.setdiff1d(np.arange(d.n_g), d.mpc.state_rows).tolist()
    lp = ca.qpsol(f"{d.name}_support", plugin, {"x": d.z, "p": ca.vertcat(d.p, dirp), "f": -ca.dot(dirp, x0),
                                               "g": d.g[keep]}, {"error_on_fail": False, **PLUGINS[plugin]})
    p0 = d.pack(None, **(params or {}))
    pts, h, ok = [], [], []
    for di in D:
        di = di / np.linalg.norm(di)
        r = lp(p=np.concatenate([p0, di]), lbg=d.lbg[keep], ubg=d.ubg[keep], lbx=d.lbz, ubx=d.ubz)
        success = bool(lp.stats()["success"])
        x = np.asarray(r["x"]).ravel()[sv.start:sv.stop]
        ok.append(success)
        pts.append(x if success else np.full(d.nx, np.nan))
        h.append(float(di @ x) if success else np.nan)
    return np.array(pts), np.array(h), np.array(ok)


_NO_GRID = object()


def certified_roa(declaration, n_directions: int, X, params: dict | None = None, grid_hull=_NO_GRID) -> dict:
    """The ROA of a 2-state MPC declaration between two polytopes: ``inner`` (hull of the
    support maximizers, inside the ROA) and ``outer`` (the supporting half-planes, intersected
    with X; contains it), from ``support_roa`` over ``n_directions`` evenly spaced directions
    (None for a set that could not be formed). ``record``: their areas, the number of failed LPs
    and, given the hull of a grid's feasible states (None: no feasible grid state, the empty set),
    its area and whether it lies inside ``outer`` (it must: its points are feasible and the ROA
    is convex), for results.json."""
    from ..sets import Polytope, convex_hull

    D = circle_directions(n_directions)
    pts, h, ok = support_roa(declaration, D, params=params)
    inner = convex_hull(pts[ok]) if ok.sum() > 2 else None
    outer = Polytope(D[ok], h[ok]).intersect(X) if ok.all() else None
    record = {"directions": int(n_directions), "failed_lps": int((~ok).sum()),
              "inner_area": None if inner is None else inner.volume(),
              "outer_area": None if outer is None else outer.volume()}
    if grid_hull is None:
        record.update(grid_hull_area=0.0, grid_hull_inside_outer=True)
    elif grid_hull is not _NO_GRID:
        record["grid_hull_area"] = grid_hull.volume()
        record["grid_hull_inside_outer"] = None if outer is None else bool(outer.contains(grid_hull.vertices,
                                                                                            tol=1e-6).all())
    return {"inner": inner, "outer": outer, "record": record}
