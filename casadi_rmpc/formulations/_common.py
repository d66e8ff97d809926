"""Input checks and pieces shared by the formulations."""

from __future__ import annotations

import numpy as np

from .._validate import as_matrix, as_pd, as_positive_int, as_psd
from ..errors import DimensionError, InvalidArgumentError, UnverifiedSetError
from ..sets import as_polytope, is_robust_invariant, maximal_robust_positive_invariant
from ..systems import LTISystem, dlqr
from ..systems.lti import spectral_radius


def check_lti(system) -> LTISystem:
    if not isinstance(system, LTISystem):
        raise InvalidArgumentError(f"system must be an LTISystem; got {type(system).__name__}")
    return system


def check_weights(system, N, Q, R, P=None):
    """Horizon and weights; P defaults to the LQR Riccati matrix (a Lyapunov terminal cost)."""
    N = as_positive_int(N, "N")
    Q = as_psd(Q, "Q", system.nx)
    R = as_pd(R, "R", system.nu)
    if P is None:
        _, P = dlqr(system.A, system.B, Q, R)
    P = as_psd(P, "P", system.nx)
    return N, Q, R, P


def check_gain(system, K, name="K") -> np.ndarray:
    K = as_matrix(K, name, rows=system.nu, cols=system.nx)
    rho = spectral_radius(system.A + system.B @ K)
    if rho >= 1:
        from ..errors import UnstableSystemError

        raise UnstableSystemError(f"{name}: A + B {name} has spectral radius {rho:.4g} >= 1")
    return K


def tightened(S, h, name: str):
    """``S`` with each row's bound lowered by ``h`` ({x : a_i'x <= b_i - h_i}); EmptySetError named
    after the tightened set (``name``, e.g. "X ⊖ E"), not after S, when nothing of S is left."""
    from ..errors import EmptySetError

    h = np.asarray(h, float).ravel()
    if h.shape != (S.n_constraints,):
        raise DimensionError(f"{name}: {h.size} tightenings for the {S.n_constraints} rows of the set")
    T = S.tighten(h)
    if T.is_empty:
        raise EmptySetError(f"{name} is empty: the tightening (up to {h.max():.3g} per row) removes all of the set")
    return T


def check_set(S, name: str, dim: int, allow_none: bool = False):
    if S is None and allow_none:
        return None
    S = as_polytope(S, name)
    if S.dim != dim:
        raise DimensionError(f"{name} has dimension {S.dim}; expected {dim}")
    from ..errors import EmptySetError, UnboundedSetError

    if S.is_empty:
        raise EmptySetError(f"{name} is empty")
    if name == "W" and not S.is_bounded:
        raise UnboundedSetError(f"{name} is unbounded")
    return S


def stage_cost(x, u, Q, R):
    from .declaration import quad

    return quad(x, Q) + quad(u, R)


def terminal_set_for(system, K, W, X, U, terminal_set, *, verify: bool = True, where: str = "terminal_set"):
    """(X_N, what was checked) for a tube or disturbance-feedback MPC: the maximal RPI set under
    u = K x in {x ∈ X : K x ∈ U} when none is given; a given one is checked the same way, by LP
    containment (robust invariance under u = K x with W, X_N ⊆ X, K X_N ⊆ U: what the recursive
    feasibility argument needs), and refused with UnverifiedSetError unless ``verify`` is False."""
    if terminal_set is None:
        return maximal_robust_positive_invariant(system, K, X=X, U=U, W=W).set, "maximal RPI under u = Kx"
    XN = check_set(terminal_set, "terminal_set", system.nx)
    if not verify:
        return XN, "given; not checked (verify_terminal_set=False)"
    if not is_robust_invariant(XN, system, K=K, W=W, X=X, U=U):
        raise UnverifiedSetError(f"{where}: the given terminal_set is not robust positively invariant under u = Kx with W "
                                 "(or it leaves X, or K X_N leaves U), which recursive feasibility needs; pass "
                                 "verify_terminal_set=False to use it anyway")
    return XN, "given; checked robust positively invariant under u = Kx, inside X, K X_N inside U (LP containment)"
