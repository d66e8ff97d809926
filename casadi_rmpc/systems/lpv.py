"""Linear parameter-varying models, model (M2): x+ = (Ā + Δ_A) x + (B̄ + Δ_B) u + w.

Two forms of the text are supported:

* vertex form (2.12)-(2.13): Δ_A ∈ conv(Δ_A^(1..n_a)), Δ_B ∈ conv(Δ_B^(1..n_b)),
  independently of each other;
* affine-parameter form (2.15)-(2.16): (A(θ), B(θ)) = (A_0, B_0) + Σ_i (A_i, B_i) θ_i with θ in a
  parameter polytope Θ.

Both reduce to a list of *joint* vertex pairs (A_j, B_j): every closed-loop property that is
affine in (A, B) (invariance, constraint satisfaction) holds over the whole uncertainty set iff it
holds at these pairs.
"""

from __future__ import annotations

import itertools

import numpy as np

from .._validate import as_matrix
from ..errors import DimensionError, InvalidArgumentError
from .lti import LTISystem

__all__ = ["LPVSystem"]


class LPVSystem:
    """An LPV model with nominal (Ā, B̄) and a finite set of joint vertex pairs."""

    def __init__(self, A_bar, B_bar, delta_A, delta_B):
        """Vertex form (2.12)-(2.13).

        delta_A: list of n_a matrices (nx x nx); delta_B: list of n_b matrices (nx x nu).
        The n_a * n_b combinations are the vertices of P_AΔ ⊕ P_BΔ used in (3.5).
        """
        self.nominal = LTISystem(A_bar, B_bar)
        nx, nu = self.nominal.nx, self.nominal.nu
        self.delta_A = self._vertex_list(delta_A, "delta_A", nx, nx)
        self.delta_B = self._vertex_list(delta_B, "delta_B", nx, nu)
        self.form = "vertex"
        self.theta_set = None
        self._pairs = [(self.nominal.A + dA, self.nominal.B + dB)
                       for dA, dB in itertools.product(self.delta_A, self.delta_B)]

    @staticmethod
    def _vertex_list(vertices, name, rows, cols) -> list[np.ndarray]:
        if isinstance(vertices, np.ndarray) and vertices.ndim == 2:
            vertices = [vertices]
        try:
            items = list(vertices)
        except TypeError as exc:
            raise InvalidArgumentError(f"{name} must be a list of matrices") from exc
        if not items:
            raise InvalidArgumentError(f"{name} must contain at least one vertex matrix")
        return [as_matrix(v, f"{name}[{i}]", rows=rows, cols=cols) for i, v in enumerate(items)]

    @classmethod
    def affine(cls, A0, B0, A_list, B_list, theta_set) -> "LPVSystem":
        """Affine-parameter form (2.16): (A_0, B_0) + Σ_i (A_i, B_i) θ_i, θ ∈ ``theta_set``.

        ``theta_set`` is a bounded Polytope in R^p (or an array of its vertices, one per row); its
        vertices give the joint vertex pairs. The nominal model is the one at the vertex average.
        """
        # Duck-typed on ``.vertices`` so that systems never import sets (one-way data flow).
        A0 = as_matrix(A0, "A0")
        B0 = as_matrix(B0, "B0", rows=A0.shape[0])
        vertices = getattr(theta_set, "vertices", theta_set)
        vertices = as_matrix(vertices, "theta_set vertices")
        p = len(A_list)
        if len(B_list) != p:
            raise DimensionError(f"B_list has {len(B_list)} matrices; expected p = {p} (len(A_list))")
        if vertices.shape[1] != p:
            raise DimensionError(f"theta_set has dimension {vertices.shape[1]}; expected p = {p}")
        As = [as_matrix(Ai, f"A_list[{i}]", *A0.shape) for i, Ai in enumerate(A_list)]
        Bs = [as_matrix(Bi, f"B_list[{i}]", *B0.shape) for i, Bi in enumerate(B_list)]

        def model(theta):
            return (A0 + sum(a * t for a, t in zip(As, theta)),
                    B0 + sum(b * t for b, t in zip(Bs, theta)))

        A_bar, B_bar = model(vertices.mean(axis=0))
        self = cls.__new__(cls)
        self.nominal = LTISystem(A_bar, B_bar)
        self.form = "affine"
        self.theta_set = theta_set
        self._pairs = [model(v) for v in vertices]
        self.delta_A = [A - A_bar for A, _ in self._pairs]
        self.delta_B = [B - B_bar for _, B in self._pairs]
        return self

    @property
    def nx(self) -> int:
        return self.nominal.nx

    @property
    def nu(self) -> int:
        return self.nominal.nu

    @property
    def vertex_pairs(self) -> list[tuple[np.ndarray, np.ndarray]]:
        """Joint vertex pairs (A_j, B_j) of the uncertainty set."""
        return list(self._pairs)

    def closed_loop_vertices(self, K) -> list[np.ndarray]:
        """A_j + B_j K for every vertex pair: the vertices of P_AΔ ⊕ K P_BΔ (§3.2)."""
        K = as_matrix(K, "K", rows=self.nu, cols=self.nx)
        return [A + B @ K for A, B in self._pairs]
