"""Set-membership learning of parameter sets (Chapter 6).

Two models, two representations each.

* ``OffsetParameterSet``: the additive offset of (6.1), x+ = A x + B u + E θ_t + w, with a rate
  of change Δθ ∈ 𝒫 (Assumption 6.1) inside Ω (Assumption 6.2).
* ``LPVParameterSet``: the LPV model of §6.7, x+ = A(θ) x + B(θ) u + w with
  (A(θ), B(θ)) = (A_0, B_0) + Σ θ_i (A_i, B_i). The text cites [12, §3.1] without equations; this is
  the standard update Θ_{t+1} = Θ_t ∩ {θ : x_{t+1} - A(θ) x_t - B(θ) u_t ∈ W}, affine in θ.

Representations (``form``):

* ``"growing"``: the text's. Every measurement appends its rows ((6.7): 2n rows per step for the
  offset model, the text's "r_t = r_0 + 2t" counts one row pair per step), so the QP that uses
  Θ_t changes size every step.
* ``"template"``: fixed facet normals T (default: the box ±e_i), offsets refreshed after every
  measurement to the template hull max{T_i θ : θ ∈ (new set)}, by one LP per row, or in closed
  form when every row involved is axis-aligned. The hull of a superset of the true set, so the
  truth stays inside (Prop. 6.1 carries over), and the predicted sets stay nested (Prop. 6.3: the
  support of hull(A) ⊕ 𝒫 equals that of A ⊕ 𝒫 on the template normals). One declared QP serves
  the whole run with the offsets as parameters.

A measurement inconsistent with every parameter (the new set is empty: the model, the noise bound
W or the rate bound 𝒫 is violated) is never passed on as an empty set: the update keeps the
prediction without the new rows, records status ``"inconsistent"`` and counts it.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from functools import lru_cache
from itertools import combinations, product
from math import comb

import numpy as np

from .._validate import as_matrix, as_vector
from ..errors import DimensionError, EmptySetError, InvalidArgumentError, NonFiniteError, UnboundedSetError
from ..sets import Polytope, as_bounded_polytope, as_polytope
from ..sets._lp import infeasibility_margin, support_lp

__all__ = ["rate_bounds", "box_template", "UpdateRecord", "OffsetParameterSet", "LPVParameterSet",
           "lms_estimate", "FORMS"]

FORMS = ("growing", "template")
_TOL = 1e-9
_MAX_BASES = 4096  # vertex enumeration instead of LPs up to this many row bases


@lru_cache(maxsize=64)
def _bases(m: int, p: int) -> np.ndarray:
    """All p-subsets of m rows, as an index array (k, p)."""
    return np.array(list(combinations(range(m), p)), dtype=int).reshape(-1, p)


def rate_bounds(E, rate_set) -> tuple[np.ndarray, np.ndarray]:
    """(ν̲, ν̄) of (6.5): the element-wise min and max of E ν over ν ∈ 𝒫, one LP per row."""
    E = as_matrix(E, "E")
    P = as_polytope(rate_set, "rate_set")
    if P.dim != E.shape[1]:
        raise DimensionError(f"rate_set has dimension {P.dim}; E has {E.shape[1]} columns")
    if P.is_empty:
        raise EmptySetError("the rate set 𝒫 of (6.3) is empty")
    hi = np.array([support_lp(P.A, P.b, e) for e in E])
    lo = -np.array([support_lp(P.A, P.b, -e) for e in E])
    if not (np.all(np.isfinite(hi)) and np.all(np.isfinite(lo))):
        raise UnboundedSetError("the rate set 𝒫 is unbounded along a row of E: (6.5) has no finite bound")
    return lo, hi


def box_template(p: int) -> np.ndarray:
    """The box template [I; -I] in R^p."""
    return np.vstack([np.eye(p), -np.eye(p)])


@dataclass(frozen=True)
class UpdateRecord:
    """What one measurement did: ``status`` "ok" or "inconsistent" (Θ would be empty), the number
    of facets after the update and the update's wall time."""

    status: str
    facets: int
    time_s: float


class _ParameterSet:
    """Shared machinery: Ω, the representation, the history of updates."""

    def __init__(self, Omega, p: int, form: str, template, rate_set):
        Omega = as_bounded_polytope(Omega, "Omega", p)  # Assumption 6.2
        if form not in FORMS:
            raise InvalidArgumentError(f"form {form!r} unknown; valid: {FORMS}")
        self.p, self.form, self.Omega = p, form, Omega
        self.rate_set = None if rate_set is None else as_polytope(rate_set, "rate_set")
        if self.rate_set is not None and self.rate_set.dim != p:
            raise DimensionError(f"rate_set has dimension {self.rate_set.dim}; expected p = {p}")
        self.T = box_template(p) if template is None else as_matrix(template, "template", cols=p)
        self._box = _is_box(self.T)
        self._t_axis = np.argmax(np.abs(self.T), axis=1)
        self._t_sign = np.sign(self.T[np.arange(len(self.T)), self._t_axis])
        self.history: list[UpdateRecord] = []
        if form == "template":
            if not Polytope(self.T, np.ones(len(self.T))).is_bounded:
                raise UnboundedSetError("the template's normals do not bound a polytope")
            self._rate_support = (np.zeros(len(self.T)) if self.rate_set is None
                                  else self.rate_set.support(self.T))
            self.offsets = Omega.support(self.T)

    @property
    def inconsistent_steps(self) -> int:
        """How many measurements were inconsistent with every parameter (a fault of the model)."""
        return sum(r.status == "inconsistent" for r in self.history)

    def _hull(self, A: np.ndarray, b: np.ndarray) -> np.ndarray | None:
        """Template offsets max{T_i θ : A θ <= b}; None if the set is empty. Closed form when the
        template is the box and every row of A is axis-aligned (an intersection of intervals)."""
        plan = self._interval_plan(A)
        if plan is not None:
            rows_up, rows_dn, coef = plan
            bound = b / coef
            hi = np.array([bound[r].min(initial=np.inf) for r in rows_up])
            lo = np.array([bound[r].max(initial=-np.inf) for r in rows_dn])
            if np.any(lo > hi + _TOL):
                return None
            return np.where(self._t_sign > 0, hi[self._t_axis], -lo[self._t_axis])
        if self.p <= 4 and comb(len(A), self.p) <= _MAX_BASES:
            return self._hull_by_vertices(A, b)
        if infeasibility_margin(A, b) > _TOL:
            return None
        return np.array([support_lp(A, b, t) for t in self.T])

    def _hull_by_vertices(self, A: np.ndarray, b: np.ndarray) -> np.ndarray | None:
        """Exact for a bounded set in few dimensions: every basis of p rows gives a candidate
        vertex, the feasible ones are the vertices, the template offsets are their maxima (one
        vectorized pass instead of one LP per template row). None if no vertex is feasible."""
        bases = _bases(len(A), self.p)
        sub = A[bases]
        ok = np.abs(np.linalg.det(sub)) > 1e-12
        V = np.linalg.solve(sub[ok], b[bases[ok]][..., None])[..., 0]
        feasible = np.all(V @ A.T <= b + _TOL * (1.0 + np.abs(b)), axis=1)
        if not feasible.any():
            return None
        return (self.T @ V[feasible].T).max(axis=1)

    def _interval_plan(self, A: np.ndarray):
        """For a box template and axis-aligned rows: per axis, the rows bounding it from above and
        below, and each row's coefficient (cached by the rows' shape and bytes)."""
        key = A.tobytes()
        cache = self.__dict__.setdefault("_plans", {})
        if key in cache:
            return cache[key]
        plan = None
        if self._box and np.all(np.count_nonzero(np.abs(A) > 1e-14, axis=1) == 1):
            idx = np.argmax(np.abs(A), axis=1)
            coef = A[np.arange(len(A)), idx]
            plan = ([np.flatnonzero((idx == i) & (coef > 0)) for i in range(self.p)],
                    [np.flatnonzero((idx == i) & (coef < 0)) for i in range(self.p)], coef)
        if len(cache) < 64:  # the offset model has one row set; the LPV model's rows change with data
            cache[key] = plan
        return plan

    def _record(self, status: str, t0: float) -> UpdateRecord:
        rec = UpdateRecord(status, self.facets, time.perf_counter() - t0)
        self.history.append(rec)
        return rec

    @property
    def facets(self) -> int:
        """Rows of the current set's H-representation."""
        return len(self.T) if self.form == "template" else len(self._H)

    def contains(self, theta, tol: float = 1e-9) -> bool:
        """θ ∈ Θ_t."""
        th = as_vector(theta, "theta", self.p)
        if self.form == "template":
            return bool(np.all(self.T @ th <= self.offsets + tol))
        return bool(np.all(self._H @ th <= self._h + tol))

    def vertices(self) -> np.ndarray:
        """Θ_t's vertices (for the box template: the 2^p corners, without an enumeration)."""
        if self.form == "template" and self._box:
            hi = self.offsets[self._t_sign > 0][np.argsort(self._t_axis[self._t_sign > 0])]
            lo = -self.offsets[self._t_sign < 0][np.argsort(self._t_axis[self._t_sign < 0])]
            return np.array(list(product(*zip(lo, hi))))
        return self.set.vertices


class OffsetParameterSet(_ParameterSet):
    """The Feasible Parameter Set Θ_t of the offset model (6.1), updated by (6.6)-(6.7).

    ``W_bar``: the half-widths w̄ of the box W (6.2). ``rate_set``: 𝒫 of (6.3), from which ν̲, ν̄
    come by the LPs (6.5); or give ``nu_bounds=(ν̲, ν̄)`` directly (the growing form needs only
    those). ``Theta0`` defaults to Ω; a given Θ_0 must lie inside Ω.
    """

    def __init__(self, A, B, E, W_bar, Omega, *, rate_set=None, nu_bounds=None, Theta0=None,
                 form: str = "growing", template=None):
        self.A = as_matrix(A, "A")
        n = self.A.shape[0]
        self.B = as_matrix(B, "B", rows=n)
        self.E = as_matrix(E, "E", rows=n)
        p = self.E.shape[1]
        self.w_bar = as_vector(W_bar, "W_bar", n)
        if np.any(self.w_bar < 0):
            raise InvalidArgumentError("W_bar: the half-widths of W (6.2) must be >= 0")
        if rate_set is None and nu_bounds is None:
            raise InvalidArgumentError("give the rate set 𝒫 (rate_set) or its bounds nu_bounds = (ν̲, ν̄)")
        if nu_bounds is not None:
            lo, hi = (as_vector(v, name, n) for v, name in zip(nu_bounds, ("nu_lower", "nu_upper")))
            if np.any(lo > hi):
                raise InvalidArgumentError(f"nu_bounds: ν̲ > ν̄ in rows {np.flatnonzero(lo > hi).tolist()}")
        else:
            lo, hi = rate_bounds(self.E, rate_set)
        if form == "template" and rate_set is None:
            raise InvalidArgumentError("the template form inflates by the rate set 𝒫 itself: pass rate_set")
        self.nu_lo, self.nu_hi = lo, hi
        super().__init__(Omega, p, form, template, rate_set)
        start = self.Omega if Theta0 is None else as_polytope(Theta0, "Theta0")
        if not start.issubset(self.Omega):
            raise InvalidArgumentError("Theta0 must lie inside Omega (Assumption 6.2: Θ_0 = Ω or a subset)")
        if Theta0 is not None and rate_set is None:
            raise InvalidArgumentError("a Theta0 other than Omega grows by the rate set 𝒫 each step: pass rate_set")
        # rows of Ω are never inflated (θ_t ∈ Ω always); rows of a given Θ_0 and of data grow by 𝒫
        self._H = np.vstack([self.Omega.A] + ([start.A] if Theta0 is not None else []))
        self._h = np.concatenate([self.Omega.b] + ([start.b] if Theta0 is not None else []))
        self._delta = np.concatenate([np.zeros(self.Omega.n_constraints)]
                                     + ([self.rate_set.support(start.A)] if Theta0 is not None else []))
        if form == "template":
            self.offsets = start.support(self.T)
            self._rows = np.vstack([self.T, self.Omega.A, -self.E, self.E])  # prior, Ω, the data pair

    # ------------------------------------------------------------------ the set
    @property
    def set(self) -> Polytope:
        """Θ_t as a Polytope (growing: the text's rows; template: T θ <= offsets)."""
        if self.form == "template":
            return Polytope(self.T, self.offsets)
        return Polytope(self._H, self._h)

    def update(self, x, u, x_next) -> UpdateRecord:
        """Θ_{t+1} from the measurement x_{t+1} of x_t, u_t: (6.7)."""
        t0 = time.perf_counter()
        x, x_next = np.asarray(x, float).ravel(), np.asarray(x_next, float).ravel()
        u = np.asarray(u, float).ravel()
        if x.shape != self.w_bar.shape or x_next.shape != self.w_bar.shape or u.shape != (self.B.shape[1],):
            raise DimensionError(f"update: x, x_next must have {len(self.w_bar)} entries and u {self.B.shape[1]}")
        if not (np.isfinite(x).all() and np.isfinite(x_next).all() and np.isfinite(u).all()):
            raise NonFiniteError("update: a measurement or input is NaN/inf; Θ_t is left unchanged")
        r = x_next - self.A @ x - self.B @ u  # E θ_{t+1} lies in r + [-w̄ + ν̲, w̄ + ν̄]
        H_new = np.vstack([-self.E, self.E])
        h_new = np.concatenate([-r + self.w_bar - self.nu_lo, r + self.w_bar + self.nu_hi])
        if self.form == "template":
            A = self._rows
            b = np.concatenate([self.offsets + self._rate_support, self.Omega.b, h_new])
            new = self._hull(A, b)
            if new is None:  # keep the prediction Θ_t ⊕ 𝒫 ∩ Ω, without the inconsistent rows
                self.offsets = self._hull(A[: -len(h_new)], b[: -len(h_new)])
                return self._record("inconsistent", t0)
            self.offsets = new
            return self._record("ok", t0)
        h_pred = self._h + self._delta  # (6.7): previous data rows inflated by Δh_t
        H = np.vstack([self._H, H_new])
        h = np.concatenate([h_pred, h_new])
        if infeasibility_margin(H, h) > _TOL:
            self._h = h_pred
            return self._record("inconsistent", t0)
        self._H, self._h = H, h
        self._delta = np.concatenate([self._delta, -self.nu_lo, self.nu_hi])
        return self._record("ok", t0)

    def predicted(self, N: int) -> list[Polytope]:
        """Θ_{k|t} for k = t..t+N-1 by (6.12); Θ_{t+N|t} = Ω (6.13) is appended last."""
        return [Polytope(self.T, o) if self.form == "template" else Polytope(self._H, o)
                for o in self.predicted_offsets(N)] + [self.Omega]

    def predicted_offsets(self, N: int) -> np.ndarray:
        """Right-hand sides of Θ_{k|t}, k = t..t+N-1, one row each (6.12b); the normals are the
        template's (template form) or the current rows (growing form)."""
        if self.form == "growing":
            return np.array([self._h + j * self._delta for j in range(N)])
        out = [self.offsets]
        A = self._rows[: len(self.T) + self.Omega.n_constraints]
        for j in range(1, N):
            out.append(self._hull(A, np.concatenate([self.offsets + j * self._rate_support, self.Omega.b])))
        return np.array(out)


class LPVParameterSet(_ParameterSet):
    """Θ_t of the LPV model of §6.7, with a time-invariant parameter (the text's example):
    Θ_{t+1} = Θ_t ∩ {θ : H_W (x_{t+1} - A_0 x_t - B_0 u_t - D_t θ) <= h_W},
    D_t = [A_1 x_t + B_1 u_t, ..., A_p x_t + B_p u_t]. This form is inferred (the text cites
    [12, §3.1] without equations). ``Theta0`` is the initial set (Ω)."""

    def __init__(self, A0, B0, A_list, B_list, W, Theta0, *, form: str = "growing", template=None):
        self.A0 = as_matrix(A0, "A0")
        n = self.A0.shape[0]
        self.B0 = as_matrix(B0, "B0", rows=n)
        if len(A_list) != len(B_list) or not A_list:
            raise DimensionError(f"A_list and B_list must have the same non-zero length; got {len(A_list)}, {len(B_list)}")
        self.As = [as_matrix(a, f"A_list[{i}]", *self.A0.shape) for i, a in enumerate(A_list)]
        self.Bs = [as_matrix(b, f"B_list[{i}]", *self.B0.shape) for i, b in enumerate(B_list)]
        self.W = as_polytope(W, "W")
        if self.W.dim != n:
            raise DimensionError(f"W has dimension {self.W.dim}; expected nx = {n}")
        super().__init__(Theta0, len(self.As), form, template, None)
        self._H, self._h = self.Omega.A.copy(), self.Omega.b.copy()

    @property
    def set(self) -> Polytope:
        """Θ_t as a Polytope."""
        if self.form == "template":
            return Polytope(self.T, self.offsets)
        return Polytope(self._H, self._h)

    def model(self, theta) -> tuple[np.ndarray, np.ndarray]:
        """(A(θ), B(θ))."""
        th = as_vector(theta, "theta", self.p)
        return (self.A0 + sum(t * a for t, a in zip(th, self.As)), self.B0 + sum(t * b for t, b in zip(th, self.Bs)))

    def update(self, x, u, x_next) -> UpdateRecord:
        """Intersect Θ_t with the parameters consistent with (x_t, u_t, x_{t+1})."""
        t0 = time.perf_counter()
        n = self.A0.shape[0]
        x, x_next = as_vector(x, "x", n), as_vector(x_next, "x_next", n)
        u = as_vector(u, "u", self.B0.shape[1])
        D = np.column_stack([a @ x + b @ u for a, b in zip(self.As, self.Bs)])
        r = x_next - self.A0 @ x - self.B0 @ u
        H_new = -self.W.A @ D
        h_new = self.W.b - self.W.A @ r
        keep = np.linalg.norm(H_new, axis=1) > 1e-12  # a zero regressor row carries no information
        H_new, h_new = H_new[keep], h_new[keep]
        if self.form == "template":
            new = self._hull(np.vstack([self.T, H_new]), np.concatenate([self.offsets, h_new]))
            if new is None:
                return self._record("inconsistent", t0)
            self.offsets = new
            return self._record("ok", t0)
        H, h = np.vstack([self._H, H_new]), np.concatenate([self._h, h_new])
        if infeasibility_margin(H, h) > _TOL:
            return self._record("inconsistent", t0)
        self._H, self._h = H, h
        return self._record("ok", t0)

    def vertex_models(self) -> list[tuple[np.ndarray, np.ndarray]]:
        """(A(θ_v), B(θ_v)) at every vertex θ_v of Θ_t: the joint vertex pairs of §3.2."""
        dA, dB = self.vertex_perturbations()
        return [(self.A0 + a, self.B0 + b) for a, b in zip(dA, dB)]

    def vertex_perturbations(self) -> tuple[np.ndarray, np.ndarray]:
        """(Σ θ_v,i A_i, Σ θ_v,i B_i) at every vertex θ_v, as arrays (k, nx, nx) and (k, nx, nu)."""
        V = self.vertices()
        if not hasattr(self, "_stacks"):
            self._stacks = (np.array(self.As), np.array(self.Bs))
        return np.einsum("vi,ijk->vjk", V, self._stacks[0]), np.einsum("vi,ijk->vjk", V, self._stacks[1])


def lms_estimate(theta_bar, E, x, x_pred, mu: float, Omega) -> np.ndarray:
    """Remark 6.1's point estimate: θ̃ = θ̄ + μ E'(x_t - x̄_{t|t-1}) (6.10a), projected on Ω (6.10b).

    μ must satisfy 1/μ > ||E||² (Prop. 6.2). The projection is the Euclidean one; for a box Ω it
    is a clip, otherwise a small QP."""
    E = as_matrix(E, "E")
    if not (mu > 0 and 1.0 / mu > np.linalg.norm(E, 2) ** 2):
        raise InvalidArgumentError(f"mu = {mu}: Remark 6.1 needs 0 < μ < 1/||E||² = {1 / np.linalg.norm(E, 2) ** 2:.4g}")
    Omega = as_polytope(Omega, "Omega")
    raw = as_vector(theta_bar, "theta_bar", E.shape[1]) + mu * E.T @ (as_vector(x, "x") - as_vector(x_pred, "x_pred"))
    if _is_box(Omega.A):
        hi, lo = Omega.support(np.eye(E.shape[1])), -Omega.support(-np.eye(E.shape[1]))
        return np.clip(raw, lo, hi)
    from scipy.optimize import minimize

    res = minimize(lambda th: 0.5 * np.sum((th - raw) ** 2), Omega.chebyshev_center()[0], jac=lambda th: th - raw,
                   constraints=[{"type": "ineq", "fun": lambda th: Omega.b - Omega.A @ th, "jac": lambda th: -Omega.A}],
                   method="SLSQP", options={"ftol": 1e-12})
    return res.x


def _is_box(T: np.ndarray) -> bool:
    """Are the rows exactly ±e_i, with every +e_i and -e_i present?"""
    p = T.shape[1]
    if np.any(np.count_nonzero(np.abs(T) > 1e-14, axis=1) != 1):
        return False
    signs = {(int(np.argmax(np.abs(t))), float(np.sign(t[np.argmax(np.abs(t))]))) for t in T}
    return len(signs) == 2 * p and all(np.isclose(np.abs(t).max(), 1.0) for t in T)
