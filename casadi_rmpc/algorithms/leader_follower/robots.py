"""What each robot of Algorithm 7 knows and infers: the obstacle memory (10.16), the follower's
critical point (10.6) and reaction (10.8)/(10.13), the leader's inference of φ̂, d̂ (10.20) and the
critical point (10.15); the start, the target and the choices the text leaves open."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ...systems.rod import RodParameters

__all__ = ["STRATEGIES", "S0", "S_TAR", "CHOICES", "ObstacleMemory", "Config", "follower_reaction",
           "infer_critical_point"]


STRATEGIES = ("no_learning", "no_switching", "algorithm7")
S0 = np.array([7.5, 0.0, 7.2, 0.0, 0.1, 0.0])
S_TAR = np.array([3.0, 0.0, 3.95, 0.0, 0.0, 0.0])
CHOICES = {
    "d_cr": "1.1 m (prose, author's code); Table 10.1 says 1.4 m, beyond the 1.2 m lidar range",
    "reaction_sign": "(10.8)'s reaction pushes the follower away from its critical point (φ + π, as the author's code)",
    "K1": "diag(F̄_a (1 - K_2) / d_cr, F̄_p (1 - K_2) / d_cr, 0) (the text's; the author's code uses 0.75 F̄ / d_cr)",
    "discretization": "Euler, as the author's code: [t, t + δ) with (u_t, v_prev), [t + δ, t + T_s) with (u_t, v_t)",
    "leader_inference": "at t + T_s from the step over [t + δ, t + T_s) (μ = T_s - δ; t + 2δ > t + T_s for δ = 0.02)",
    "inference_threshold": "the leader infers a critical point when |v̂ - K_2 u| >= 0.05 N (the author's code: 1 N)",
    "obstacle_cost": "ℓ(d) = 150 max(0, 0.3 - d)² / (d + 0.01), summed over the cloud (smooth; the author's is not)",
    "buffer": "the NLP sees the 96 stored points nearest the rod within 1 m (points on a 2 cm grid)",
    "layout": "the author's code: Obs1 [3.8+a, 3.9+a] x [6-b, 7-b], Obs2 [5.1-c, 5.8-c] x [4.5+e, 5+e], "
              "Obs3 [6.5, 8] x [3, 6]; a ~ U(0, 0.2), b ~ U(0, 0.5), c ~ U(0, 0.4), e ~ U(0, 0.2)",
    "lidar": "100 rays at 3.6° (endpoint excluded), range 1.2 m, first hit per ray",
    "success": "no collision (the rod segment meets no obstacle) and the initial leader within 0.5 m of S_tar "
               "within 90 steps",
    "solver": "IPOPT, warm-started from the shifted previous solution",
}


class ObstacleMemory:
    """Stored obstacle points (a 2 cm grid: one point per cell), and the buffer an NLP sees."""

    def __init__(self, cell: float = 0.02):
        self.cell, self._cells = cell, {}

    def add(self, points) -> int:
        """Store finite points; returns how many non-finite ones were dropped (a NaN lidar return)."""
        pts = np.asarray(points, float).reshape(-1, 2)
        finite = np.all(np.isfinite(pts), axis=1)
        for q in pts[finite]:
            self._cells.setdefault((int(np.floor(q[0] / self.cell)), int(np.floor(q[1] / self.cell))), q)
        return int(np.sum(~finite))

    @property
    def points(self) -> np.ndarray:
        """The stored points (k, 2)."""
        return np.array(list(self._cells.values())).reshape(-1, 2)

    def __len__(self) -> int:
        return len(self._cells)

    def union(self, *others) -> "ObstacleMemory":
        """A new memory holding this one's points and the others'."""
        out = ObstacleMemory(self.cell)
        out._cells = dict(self._cells)
        for o in others:
            out._cells.update(o._cells)
        return out

    def buffer(self, S, capacity: int, params: RodParameters, radius: float = 1.0):
        """(obstacles, mask, overflow): the points nearest the rod within ``radius``."""
        obs, mask = np.zeros((capacity, 2)), np.zeros(capacity)
        P = self.points
        if len(P) == 0:
            return obs.ravel(), mask, 0
        lead = np.array([S[0], S[2]])
        fol = lead - params.length * np.array([np.cos(S[4]), np.sin(S[4])])
        d = lead - fol
        t = np.clip(((P - fol) @ d) / (d @ d), 0.0, 1.0)
        dist = np.linalg.norm(P - (fol + t[:, None] * d), axis=1)
        near = np.flatnonzero(dist <= radius)
        near = near[np.argsort(dist[near])]
        keep = near[:capacity]
        obs[:len(keep)], mask[:len(keep)] = P[keep], 1.0
        return obs.ravel(), mask, int(max(0, len(near) - capacity))


@dataclass(frozen=True)
class Config:
    """Table 10.1 and §10.4.1 (see ``CHOICES`` for what the text leaves open)."""

    dt: float = 0.03
    delta: float = 0.02
    K2: float = 0.5
    d_cr: float = 1.1
    d_thr: float = 0.8
    F_a: float = 5.0
    F_p: float = 5.0
    tau: float = 0.5
    steps: int = 90
    reach: float = 1.2
    rays: int = 100
    goal_radius: float = 0.5
    infer_threshold: float = 0.05
    params: RodParameters = RodParameters()

    @property
    def K1(self) -> np.ndarray:
        """§10.3.1's K_1 = diag(F̄_a (1 - K_2) / d_cr, F̄_p (1 - K_2) / d_cr, 0)."""
        return np.diag([self.F_a * (1 - self.K2) / self.d_cr, self.F_p * (1 - self.K2) / self.d_cr, 0.0])


def _critical_point(R, Rdot, cloud, d_cr):
    """(10.6): the nearest point within d_cr (ties: the largest velocity component toward it)."""
    if len(cloud) == 0:
        return None
    dist = np.linalg.norm(cloud - R, axis=1)
    inside = np.flatnonzero(dist <= d_cr)
    if len(inside) == 0:
        return None
    dmin = dist[inside].min()
    ties = inside[dist[inside] <= dmin + 1e-9]
    if len(ties) > 1 and np.linalg.norm(Rdot) > 0:
        score = [(Rdot @ (cloud[i] - R)) / (np.linalg.norm(Rdot) * dist[i]) for i in ties]
        return cloud[ties[int(np.argmax(score))]]
    return cloud[ties[0]]


def follower_reaction(R, lead, crit, cfg: Config) -> tuple[np.ndarray, float]:
    """(10.8)'s reaction K_1 (d_cr - d)[cos ψ, -sin ψ, 0] in the rod frame, ψ = φ + π (away from
    the critical point; see ``CHOICES``), φ the angle from (lead - R) to (crit - R); and d."""
    to_obs, to_lead = np.asarray(crit) - R, np.asarray(lead) - R
    d = float(np.linalg.norm(to_obs))
    phi = np.arctan2(to_obs[0] * to_lead[1] - to_obs[1] * to_lead[0], to_obs @ to_lead)
    psi = phi + np.pi
    return cfg.K1 @ ((cfg.d_cr - d) * np.array([np.cos(psi), -np.sin(psi), 0.0])), d


def infer_critical_point(S, diff, cfg: Config) -> tuple[np.ndarray, float]:
    """The leader's (10.20a)-(10.20b) and (10.14)-(10.15): from the follower's inferred extra force
    ``diff`` = (v̂ - K_2 u)[:2] at joint state S, the critical point Ĉ and its distance d̂."""
    mag = float(np.linalg.norm(diff))
    psi = -np.arctan2(diff[1], diff[0])  # (10.20a): the reaction's angle ψ = φ + π
    k1a, k1p = cfg.K1[0, 0], cfg.K1[1, 1]
    d_hat = cfg.d_cr - mag / np.sqrt((k1a * np.cos(psi)) ** 2 + (k1p * np.sin(psi)) ** 2)  # (10.20b)
    phi_hat, th = psi - np.pi, S[4]
    R = np.array([S[0], S[2]]) - cfg.params.length * np.array([np.cos(th), np.sin(th)])  # (10.14)
    return R + d_hat * np.array([np.cos(th - phi_hat), np.sin(th - phi_hat)]), d_hat  # (10.15)
