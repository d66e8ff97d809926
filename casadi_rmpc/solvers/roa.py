"""Algorithm 2 (4.22): inner approximation of the ROA by extreme feasible initial states.

For each direction d, the initial-state rows of the declaration are relaxed to x_0 = s d and
s is maximized subject to all other constraints (in 2-D this is (4.22)'s (v⊥)^T x_0 = 0 with
v = -d). The convex hull of the optimal x_0 is an inner approximation of the feasible set.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from .._validate import as_matrix
from ..errors import InvalidArgumentError

__all__ = ["direction_roa", "circle_directions"]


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
