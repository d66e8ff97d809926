"""Probabilistic reachable sets (PRS) of the error of a linear tube controller and the constraint
tightenings they give a stochastic MPC (Hewing & Zeilinger 2018; Kouvaritakis & Cannon 2016).

With x = z + e, u = K e + v and i.i.d. w of mean 0 and covariance Σ_w, the error e_{k+1} =
(A + BK) e_k + w_k from e_0 = 0 has the covariance Σ_{k+1} = A_K Σ_k A_K' + Σ_w. A set
{e : e' Σ_k^{-1} e <= q²} (joint) or each half-space {h'e <= q sqrt(h'Σ_k h)} (per constraint
row) contains e_k with probability at least 1 - p when q is

| kind | q | holds for |
|---|---|---|
| ``gaussian_halfspace`` | Φ^{-1}(1 - p) | Gaussian w, each row of X and U on its own |
| ``cantelli_halfspace`` | sqrt((1 - p) / p) | any w with covariance Σ_w (Cantelli's one-sided bound), each row |
| ``gaussian_ellipsoid`` | sqrt(χ²_n^{-1}(1 - p)) | Gaussian w, all rows at once (ampyc's ``compute_prs``) |
| ``chebyshev_ellipsoid`` | sqrt(n / p) | any w with covariance Σ_w (multivariate Chebyshev), all rows at once |

so the nominal z_k ∈ X ⊖ PRS_k, v_k ∈ U ⊖ K PRS_k keep x_k ∈ X, u_k ∈ U with that probability.
The tightening of row h is q sqrt(h'Σ_k h) (the support of the ellipsoid, or the half-space's
back-off). ``p`` here is the allowed probability of violation (ampyc's p is 1 - ours).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .._validate import as_matrix, as_positive_int, as_probability
from ..errors import DimensionError, InconsistentDataError, InvalidArgumentError
from .polytope import as_polytope

__all__ = ["PRS_KINDS", "PRSTightening", "error_covariances", "prs_quantile", "prs_tightening", "noise_covariance"]

PRS_KINDS = ("gaussian_halfspace", "cantelli_halfspace", "gaussian_ellipsoid", "chebyshev_ellipsoid")
#: a Gaussian PRS refuses samples whose normality test (D'Agostino-Pearson, per coordinate) has a
#: p-value below this
NORMALITY_LEVEL = 1e-3


def prs_quantile(kind: str, p: float, n: int) -> float:
    """The q of the module docstring for violation probability ``p`` in n dimensions."""
    from scipy.stats import chi2, norm

    p = as_probability(p, "p")
    if not 0.0 < p < 1.0:
        raise InvalidArgumentError(f"p = {p}: the violation probability must lie in (0, 1)")
    if kind == "gaussian_halfspace":
        return float(norm.ppf(1.0 - p))
    if kind == "cantelli_halfspace":
        return float(np.sqrt((1.0 - p) / p))
    if kind == "gaussian_ellipsoid":
        return float(np.sqrt(chi2.ppf(1.0 - p, n)))
    if kind == "chebyshev_ellipsoid":
        return float(np.sqrt(n / p))
    raise InvalidArgumentError(f"PRS kind {kind!r} unknown; valid: {PRS_KINDS}")


def error_covariances(system, K, cov_w, T: int) -> list[np.ndarray]:
    """[Σ_0 = 0, Σ_1, ..., Σ_T] of e_{k+1} = (A + BK) e_k + w_k."""
    T = as_positive_int(T, "T")
    n = system.nx
    S_w = as_matrix(cov_w, "cov_w", rows=n, cols=n)
    if not np.allclose(S_w, S_w.T) or np.min(np.linalg.eigvalsh(S_w)) < -1e-12:
        raise InvalidArgumentError("cov_w must be a symmetric positive semidefinite matrix")
    AK = system.A + system.B @ np.atleast_2d(K)
    out = [np.zeros((n, n))]
    for _ in range(T):
        out.append(AK @ out[-1] @ AK.T + S_w)
    return out


@dataclass
class PRSTightening:
    """Per time k = 0..T: the tightening of each row of X (``state``, (T+1, rows of X)) and of U
    (``input``: the rows applied to K e); ``window(t, N)`` is what a stochastic MPC at time t
    passes for its stages k = 0..N-1 (times t..t+N-1). A window past T is refused: the PRS grows
    with k, so repeating time T's tightening past it would under-tighten and break the chance
    constraint (at T = 3 a 10 % constraint was violated at 21 % of the steps)."""

    kind: str
    p: float
    quantile: float
    covariances: list
    state: np.ndarray
    input: np.ndarray

    def window(self, t: int, N: int) -> dict:
        """The parameters ``state_tightening`` and ``input_tightening`` of stages t..t+N-1."""
        t, N = int(t), int(N)
        T = len(self.state) - 1
        if t < 0 or N < 1:
            raise InvalidArgumentError(f"window(t={t}, N={N}): t must be >= 0 and N >= 1")
        if t + N - 1 > T:
            raise InvalidArgumentError(
                f"the tightening covers times 0..{T}; stages t..t+N-1 = {t}..{t + N - 1} need T >= {t + N - 1}: build "
                f"it with prs_tightening(..., T=the run's steps + N - 1 or more)")
        idx = np.arange(t, t + N)
        return {"state_tightening": self.state[idx].ravel(), "input_tightening": self.input[idx].ravel()}


def prs_tightening(system, K, X, U, cov_w, p: float, T: int, kind: str = "gaussian_halfspace") -> PRSTightening:
    """The tightenings of the module docstring for times 0..T (see ``PRSTightening``)."""
    X, U = as_polytope(X, "X"), as_polytope(U, "U")
    K = np.atleast_2d(np.asarray(K, float))
    if K.shape != (system.nu, system.nx):
        raise DimensionError(f"K has shape {K.shape}; expected ({system.nu}, {system.nx})")
    q = prs_quantile(kind, p, system.nx)
    covs = error_covariances(system, K, cov_w, T)
    GU = U.A @ K
    state = np.array([q * np.sqrt(np.maximum(np.einsum("ij,jk,ik->i", X.A, S, X.A), 0.0)) for S in covs])
    inp = np.array([q * np.sqrt(np.maximum(np.einsum("ij,jk,ik->i", GU, S, GU), 0.0)) for S in covs])
    return PRSTightening(kind, float(p), q, covs, state, inp)


def noise_covariance(samples, kind: str = "gaussian_halfspace") -> np.ndarray:
    """Σ_w estimated from disturbance samples (rows); for a Gaussian PRS the samples must pass a
    normality test per coordinate (``NORMALITY_LEVEL``), else InconsistentDataError says to use a
    distribution-free kind (Cantelli or Chebyshev) instead of certifying with a wrong model."""
    from scipy.stats import normaltest

    W = np.atleast_2d(np.asarray(samples, float))
    if W.shape[0] < 20:
        raise InvalidArgumentError(f"{W.shape[0]} samples: at least 20 are needed to estimate a covariance")
    if kind.startswith("gaussian"):
        pv = normaltest(W, axis=0).pvalue
        if np.any(pv < NORMALITY_LEVEL):
            raise InconsistentDataError(f"the samples are not Gaussian (normality p-values {np.round(pv, 6).tolist()}); "
                                        "a Gaussian PRS would not hold: use kind='cantelli_halfspace' or "
                                        "'chebyshev_ellipsoid'")
    return np.atleast_2d(np.cov(W, rowvar=False))
