"""The world of Ch. 10's transport: box obstacles in a room (the author's randomized layout), the
robots' lidar and the rod's collision check by geometry, and the text's model (10.3) as a plant.

``RodPlant`` is the interface both rod plants share (``RodModelPlant`` here, ``MujocoRodPlant`` in
MuJoCo): reset, state, advance(u, v, h), scan, collides, swap. The leader-follower episode
(``algorithms.leader_follower``) drives either.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np

from ..systems.rod import RodParameters, rod_transport, swap_roles

__all__ = ["Layout", "random_layout", "lidar_scan", "rod_hits", "RodPlant", "RodModelPlant"]


class RodPlant(Protocol):
    """The physical rod with its two robots, as the episode sees it."""

    def reset(self, S) -> np.ndarray:
        """Set the joint state S (from the current leader's side)."""

    def state(self) -> np.ndarray:
        """The joint state S seen from the current leader."""

    def advance(self, u, v, h: float) -> None:
        """Apply the leader's u and the follower's v for h seconds."""

    def scan(self, p, rays: int = 100, reach: float = 1.2) -> np.ndarray:
        """The lidar's point cloud from p."""

    def collides(self) -> bool:
        """Whether the rod meets an obstacle now."""

    def swap(self) -> None:
        """The follower becomes the leader."""


@dataclass(frozen=True)
class Layout:
    """Axis-aligned box obstacles (x_lo, x_hi, y_lo, y_hi) in a room [0, size]²."""

    boxes: tuple
    size: float = 10.0

    def contains(self, p) -> bool:
        """Whether point p lies inside (or on) an obstacle."""
        x, y = float(p[0]), float(p[1])
        return any(a <= x <= b and c <= y <= d for a, b, c, d in self.boxes)


def random_layout(rng) -> Layout:
    """The author's randomized layout (see ``CHOICES``)."""
    a, b = rng.uniform(0, 0.2), rng.uniform(0, 0.5)
    c, e = rng.uniform(0, 0.4), rng.uniform(0, 0.2)
    return Layout(((3.8 + a, 3.9 + a, 6.0 - b, 7.0 - b), (5.1 - c, 5.8 - c, 4.5 + e, 5.0 + e), (6.5, 8.0, 3.0, 6.0)))


def lidar_scan(p, layout: Layout, rays: int = 100, reach: float = 1.2) -> np.ndarray:
    """First hits of ``rays`` rays from p within ``reach`` (slab method): an (k, 2) point cloud."""
    p = np.asarray(p, float)
    ang = np.linspace(0.0, 2 * np.pi, rays, endpoint=False)
    d = np.c_[np.cos(ang), np.sin(ang)]
    best = np.full(rays, np.inf)
    with np.errstate(divide="ignore", invalid="ignore"):
        inv = 1.0 / d
        for a, b, c, e in layout.boxes:
            t1, t2 = (a - p[0]) * inv[:, 0], (b - p[0]) * inv[:, 0]
            t3, t4 = (c - p[1]) * inv[:, 1], (e - p[1]) * inv[:, 1]
            tmin = np.maximum(np.nan_to_num(np.minimum(t1, t2), nan=-np.inf), np.nan_to_num(np.minimum(t3, t4), nan=-np.inf))
            tmax = np.minimum(np.nan_to_num(np.maximum(t1, t2), nan=np.inf), np.nan_to_num(np.maximum(t3, t4), nan=np.inf))
            hit = (tmax >= np.maximum(tmin, 0.0))
            t = np.where(tmin >= 0, tmin, 0.0)  # inside a box: distance 0
            best = np.where(hit & (t < best), t, best)
    ok = best <= reach
    return p + d[ok] * best[ok, None]


def rod_hits(S, layout: Layout, params: RodParameters = RodParameters()) -> bool:
    """Whether the rod segment (both robots included) meets an obstacle (Liang-Barsky clipping)."""
    lead = np.array([S[0], S[2]])
    fol = lead - params.length * np.array([np.cos(S[4]), np.sin(S[4])])
    d = lead - fol
    for a, b, c, e in layout.boxes:
        t0, t1 = 0.0, 1.0
        ok = True
        for pk, qk in ((-d[0], fol[0] - a), (d[0], b - fol[0]), (-d[1], fol[1] - c), (d[1], e - fol[1])):
            if abs(pk) < 1e-15:
                if qk < 0:
                    ok = False
                    break
                continue
            r = qk / pk
            if pk < 0:
                t0 = max(t0, r)
            else:
                t1 = min(t1, r)
            if t0 > t1:
                ok = False
                break
        if ok:
            return True
    return False


class RodModelPlant:
    """The text's model (10.3) as the plant: Euler over each sub-interval, the geometric lidar and
    collision check of this module. A ``RodPlant``, like ``MujocoRodPlant``."""

    def __init__(self, layout: Layout, params: RodParameters = RodParameters()):
        self.layout, self.params, self._model = layout, params, rod_transport(params)
        self.S = np.zeros(6)  # until reset

    def reset(self, S) -> np.ndarray:
        """Set the joint state."""
        self.S = np.asarray(S, float).copy()
        return self.S.copy()

    def state(self) -> np.ndarray:
        """The joint state S seen from the current leader."""
        return self.S.copy()

    def advance(self, u, v, h: float) -> None:
        """One Euler step of length h under (u, v)."""
        self.S = self.S + h * np.asarray(self._model.f(self.S, np.r_[u, v], []), float).ravel()

    def scan(self, p, rays: int = 100, reach: float = 1.2) -> np.ndarray:
        """``lidar_scan`` from p."""
        return lidar_scan(p, self.layout, rays, reach)

    def collides(self) -> bool:
        """``rod_hits`` at the current state."""
        return rod_hits(self.S, self.layout, self.params)

    def swap(self) -> None:
        """The follower becomes the leader."""
        self.S = swap_roles(self.S, self.params)
