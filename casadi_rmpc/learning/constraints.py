"""Learning unknown state constraints from labelled closed-loop states (Chapter 8).

* ``SVMConstraintEstimate``: (8.10)-(8.11). A kernelized SVM (RBF kernel, scikit-learn: the
  ``learning`` extra) separates states that satisfied the true constraints from states that did
  not; the polytope is the convex hull of random test points it classifies feasible, intersected
  with the known constraints. Nothing here is 2-D: the test points are drawn in the known set's
  bounding box in any dimension, and the hull is taken there (the author's code evaluates the SVM
  on a 500 x 500 grid, which is 2-D only). ``extraction="template"`` replaces the hull by the
  supports of the same points along fixed normals (the known set's and ``n_directions`` more), so
  the estimate's rows never change and only its offsets do.
* ``convex_hull_estimate``: (8.13)-(8.14), conv(0, feasible states): an inner approximation of the
  true constraints (Prop. 8.2) because they are convex and contain the origin (Assumption 8.1).
* ``IterationCertificate``: Prop. 8.1, N_it >= ln(1/β)/ln(1/(1 - ε)) successive successful
  iterations certify P([IF]) <= ε with confidence 1 - β; it records every reset.

Fallbacks, never an empty set: without an infeasible sample the SVM has nothing to separate and
the estimate is the known set (``fallback = "known set: one class only"``); when no test point is
classified feasible the estimate is the hull of the feasible data (``"feasible data hull"``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .._optional import require
from .._validate import as_matrix, as_positive_int
from ..errors import DimensionError, InvalidArgumentError, UnboundedSetError
from ..sets import Polytope, as_polytope, convex_hull

__all__ = ["SVMConstraintEstimate", "convex_hull_estimate", "IterationCertificate", "iterations_required",
           "EXTRACTIONS"]

EXTRACTIONS = ("hull", "template")


def iterations_required(epsilon: float, beta: float) -> int:
    """N_it of Prop. 8.1: the smallest integer >= ln(1/β) / ln(1/(1 - ε))."""
    if not (0.0 < float(epsilon) < 1.0):
        raise InvalidArgumentError(f"epsilon = {epsilon}: Prop. 8.1 needs 0 < ε < 1 (ε = 0 is the hull's Prop. 8.2)")
    if not (0.0 < float(beta) < 1.0):
        raise InvalidArgumentError(f"beta = {beta}: the confidence parameter must lie in (0, 1)")
    return int(math.ceil(math.log(1.0 / beta) / math.log(1.0 / (1.0 - epsilon)) - 1e-12))


@dataclass
class IterationCertificate:
    """Prop. 8.1's count of successive Successful Iterations since the estimate last changed.

    ``record(j, success)`` after every iteration j: a failure resets the count (the estimate is
    then re-learned, Algorithm 6 lines 2-3) and is listed in ``resets``. ``certified`` once the
    count reaches ``required``."""

    epsilon: float
    beta: float
    count: int = 0
    resets: list = field(default_factory=list)

    @property
    def required(self) -> int:
        """N_it."""
        return iterations_required(self.epsilon, self.beta)

    @property
    def certified(self) -> bool:
        """P([IF]) <= ε holds with confidence 1 - β for the current estimate."""
        return self.count >= self.required

    def record(self, iteration: int, success: bool) -> None:
        """Count a successful iteration, or reset on a failure."""
        if success:
            self.count += 1
        else:
            self.count = 0
            self.resets.append(int(iteration))

    def to_dict(self) -> dict:
        """Plain JSON: ε, β, N_it, the count, whether certified, the resets."""
        return {"epsilon": self.epsilon, "beta": self.beta, "required": self.required, "count": self.count,
                "certified": self.certified, "resets": list(self.resets)}


def _known(known) -> Polytope:
    P = as_polytope(known, "known")
    if not P.is_bounded:
        raise UnboundedSetError("the known constraints must bound the state (test points are drawn inside them)")
    return P


def convex_hull_estimate(feasible_states, known=None) -> Polytope:
    """(8.13): conv(0, feasible states), optionally intersected with the known constraints (it is
    inside them already when the states satisfied them)."""
    X = np.atleast_2d(np.asarray(feasible_states, float))
    n = X.shape[1]
    P = convex_hull(np.vstack([np.zeros((1, n)), X]))
    return P if known is None else P.intersect(as_polytope(known, "known"))


class SVMConstraintEstimate:
    """(8.10)-(8.11): an RBF-kernel SVM on labelled states, turned into a polytope.

    ``fit(states, feasible)`` trains (the origin is added as a feasible sample: f(0) <= 0 by
    definition in §8.4.1). ``polytope(rng)`` draws ``n_test`` points uniformly in the known set
    (rejection in its bounding box), keeps those classified feasible and returns their convex hull
    (or template hull) intersected with the known set. ``fallback`` says which fallback produced
    the last polytope, or None. ``svm_options`` go to ``sklearn.svm.SVC`` (defaults: C = 1,
    gamma = 'scale')."""

    def __init__(self, known, n_test: int = 1000, extraction: str = "hull", n_directions: int = 16, **svm_options):
        self.known = _known(known)
        self.n = self.known.dim
        self.n_test = as_positive_int(n_test, "n_test")
        if extraction not in EXTRACTIONS:
            raise InvalidArgumentError(f"extraction {extraction!r} unknown; valid: {EXTRACTIONS}")
        self.extraction = extraction
        self.svm_options = {"kernel": "rbf", **svm_options}
        self.model = None
        self.fallback: str | None = None
        self._feasible_data = np.zeros((1, self.n))
        if extraction == "template":
            rng = np.random.default_rng(12345)  # fixed normals: the known rows plus spread directions
            D = rng.normal(size=(as_positive_int(n_directions, "n_directions"), self.n))
            if self.n == 2:
                ang = np.linspace(0, 2 * np.pi, n_directions, endpoint=False)
                D = np.column_stack([np.cos(ang), np.sin(ang)])
            self.normals = np.vstack([self.known.A, D / np.linalg.norm(D, axis=1, keepdims=True)])

    def fit(self, states, feasible) -> "SVMConstraintEstimate":
        """Train on states (k, n) with boolean feasibility flags (Assumption 8.2)."""
        X = as_matrix(states, "states", cols=self.n)
        y = np.asarray(feasible, bool).ravel()
        if len(y) != len(X):
            raise DimensionError(f"{len(y)} flags for {len(X)} states")
        self._feasible_data = np.vstack([np.zeros((1, self.n)), X[y]])
        if y.all():  # nothing to separate: the unknown constraints never showed
            self.model, self.fallback = None, "known set: one class only"
            return self
        svm = require("sklearn.svm", "learning", "the SVM constraint estimate (8.10)")
        X_all = np.vstack([X, np.zeros((1, self.n))])
        y_all = np.concatenate([y, [True]]).astype(int)
        self.model = svm.SVC(**self.svm_options).fit(X_all, y_all)
        self.fallback = None
        return self

    def classify(self, points) -> np.ndarray:
        """True where f(x) <= 0 (classified feasible)."""
        P = as_matrix(points, "points", cols=self.n)
        if self.model is None:
            return self.known.contains(P)
        return self.model.predict(P) == 1

    def test_points(self, rng) -> np.ndarray:
        """``n_test`` points uniform in the known set."""
        V = self.known.vertices
        lo, hi = V.min(axis=0), V.max(axis=0)
        out = np.zeros((0, self.n))
        while len(out) < self.n_test:
            cand = rng.uniform(lo, hi, size=(2 * self.n_test, self.n))
            out = np.vstack([out, cand[self.known.contains(cand)]])
        return out[: self.n_test]

    def polytope(self, rng) -> Polytope:
        """(8.10): the estimate as a bounded, non-empty polytope inside the known set."""
        if self.model is None:
            return self.known
        pts = self.test_points(rng)
        keep = pts[self.classify(pts)]
        if len(keep) < self.n + 1 or np.linalg.matrix_rank(keep - keep.mean(axis=0)) < self.n:
            self.fallback = "feasible data hull"
            keep = self._feasible_data
        if self.extraction == "template":
            return Polytope(self.normals, (keep @ self.normals.T).max(axis=0)).intersect(self.known)
        return convex_hull(keep).intersect(self.known)

    def offsets(self, rng) -> np.ndarray:
        """The template extraction's offsets on ``normals`` (a parameter update of one QP)."""
        if self.extraction != "template":
            raise InvalidArgumentError("offsets() belongs to extraction='template'")
        P = self.polytope(rng)
        return P.support(self.normals)
