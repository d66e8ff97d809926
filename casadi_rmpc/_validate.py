"""The only place user input is coerced and checked.

Each helper takes the argument's *name* so that errors say which argument is wrong.
"""

from __future__ import annotations

import numbers
import os
from pathlib import Path

import numpy as np

from .errors import DimensionError, InvalidArgumentError, NonFiniteError, RunFolderError

__all__ = [
    "as_matrix",
    "as_vector",
    "as_square",
    "as_psd",
    "as_pd",
    "as_positive_int",
    "as_probability",
    "as_duration",
    "as_bounds",
    "reject_unknown",
    "writable_folder",
    "truth_value",
    "as_rng",
]


def _as_float_array(value, name: str) -> np.ndarray:
    if isinstance(value, (str, bytes)) or value is None:
        raise InvalidArgumentError(f"{name} must be numeric; got {type(value).__name__}")
    try:
        arr = np.array(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise InvalidArgumentError(f"{name} must be numeric; got {type(value).__name__}") from exc
    return arr


def _check_finite(arr: np.ndarray, name: str, allow_inf: bool = False) -> None:
    bad = np.isnan(arr) if allow_inf else ~np.isfinite(arr)
    if bad.any():
        what = "NaN" if np.isnan(arr).any() else "Inf"
        where = tuple(int(i) for i in np.argwhere(bad)[0])
        raise NonFiniteError(f"{name} contains {what} at index {where[0] if len(where) == 1 else where}")


def as_matrix(value, name: str, rows: int | None = None, cols: int | None = None,
              allow_inf: bool = False) -> np.ndarray:
    """Return ``value`` as a finite 2-D float array, checking the expected shape."""
    arr = _as_float_array(value, name)
    if arr.ndim == 0:
        arr = arr.reshape(1, 1)
    elif arr.ndim == 1 and cols == 1:
        arr = arr.reshape(-1, 1)
    elif arr.ndim == 1 and rows == 1:
        arr = arr.reshape(1, -1)
    if arr.ndim != 2:
        raise DimensionError(f"{name} must be a matrix; got an array with {arr.ndim} dimensions")
    if rows is not None and arr.shape[0] != rows:
        raise DimensionError(f"{name} has {arr.shape[0]} rows; expected {rows}")
    if cols is not None and arr.shape[1] != cols:
        raise DimensionError(f"{name} has {arr.shape[1]} columns; expected {cols}")
    _check_finite(arr, name, allow_inf)
    return arr


def as_vector(value, name: str, size: int | None = None, allow_inf: bool = False) -> np.ndarray:
    """Return ``value`` as a finite 1-D float array (a scalar becomes length 1)."""
    arr = _as_float_array(value, name)
    if arr.ndim == 0:
        arr = arr.reshape(1)
    elif arr.ndim == 2 and 1 in arr.shape:
        arr = arr.ravel()
    if arr.ndim != 1:
        raise DimensionError(f"{name} must be a vector; got shape {arr.shape}")
    if size is not None and arr.shape[0] != size:
        raise DimensionError(f"{name} has length {arr.shape[0]}; expected {size}")
    _check_finite(arr, name, allow_inf)
    return arr


def as_square(value, name: str, size: int | None = None) -> np.ndarray:
    """A finite square matrix of size n."""
    arr = as_matrix(value, name)
    if arr.shape[0] != arr.shape[1]:
        raise DimensionError(f"{name} must be square; got shape {arr.shape}")
    if size is not None and arr.shape[0] != size:
        raise DimensionError(f"{name} is {arr.shape[0]}x{arr.shape[0]}; expected {size}x{size}")
    return arr


def as_psd(value, name: str, size: int | None = None, tol: float = 1e-10) -> np.ndarray:
    """A symmetric positive semidefinite weight matrix (a scalar is accepted for size 1)."""
    arr = as_square(value, name, size)
    if not np.allclose(arr, arr.T, atol=1e-10 * max(1.0, np.abs(arr).max())):
        raise InvalidArgumentError(f"{name} must be symmetric")
    if np.linalg.eigvalsh(arr).min() < -tol:
        raise InvalidArgumentError(f"{name} must be positive semidefinite; "
                                   f"smallest eigenvalue {np.linalg.eigvalsh(arr).min():.3g}")
    return arr


def as_pd(value, name: str, size: int | None = None, tol: float = 1e-12) -> np.ndarray:
    """A symmetric positive definite matrix of size n (a scalar becomes 1 x 1)."""
    arr = as_psd(value, name, size)
    if np.linalg.eigvalsh(arr).min() <= tol:
        raise InvalidArgumentError(f"{name} must be positive definite")
    return arr


def as_positive_int(value, name: str, minimum: int = 1) -> int:
    """An int >= ``minimum`` (bools and non-integral floats are rejected)."""
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise InvalidArgumentError(f"{name} must be an integer; got {type(value).__name__}")
    if value < minimum:
        raise InvalidArgumentError(f"{name} must be >= {minimum}; got {value}")
    return int(value)


def as_probability(value, name: str) -> float:
    """A number strictly inside (0, 1)."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise InvalidArgumentError(f"{name} must be a real number; got {type(value).__name__}")
    if not (0.0 < float(value) < 1.0):
        raise InvalidArgumentError(f"{name} must lie in (0, 1); got {value}")
    return float(value)


def as_duration(value, name: str) -> float:
    """A positive, finite number of seconds (a sampling time, a control period)."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real) or not (0 < float(value) < np.inf):
        raise InvalidArgumentError(f"{name} must be a positive number of seconds; got {value!r}")
    return float(value)


def as_bounds(lower, upper, name: str, size: int | None = None) -> tuple[np.ndarray, np.ndarray]:
    """(lower, upper) as finite vectors of one size with lower <= upper, naming the argument."""
    lo = as_vector(lower, f"{name} lower bound", size)
    hi = as_vector(upper, f"{name} upper bound", lo.shape[0] if size is None else size)
    if (lo > hi).any():
        i = int(np.argmax(lo > hi))
        raise InvalidArgumentError(f"{name}: lower bound {lo[i]} > upper bound {hi[i]} at index {i}")
    return lo, hi


def reject_unknown(options: dict, allowed, where: str) -> None:
    """Options are checked at construction and list the valid values."""
    unknown = sorted(set(options) - set(allowed))
    if unknown:
        raise InvalidArgumentError(
            f"{where}: unknown option(s) {unknown}; valid options are {sorted(allowed)}")


def writable_folder(path, what: str) -> Path:
    """``path`` as a folder that exists and can be written (made if missing), or RunFolderError
    before any work: a file in its place, a parent that is a file, or no permission."""
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise RunFolderError(f"{what} {path} is a file, not a folder")
    try:
        path.mkdir(parents=True, exist_ok=True)
        probe = path / f".write-probe-{os.getpid()}"
        probe.write_text("")
        probe.unlink()
    except OSError as exc:
        raise RunFolderError(f"{what} {path} cannot be written ({exc.strerror or exc})") from None
    return path


def truth_value(value, name: str) -> bool:
    """A callback's answer that must be a truth value (bool or numpy bool, 0/1 integers too).
    Anything else, e.g. a bound method ``s.solve(x).is_optimal`` without its call (always truthy),
    is refused instead of being read as True."""
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, numbers.Integral) and value in (0, 1):
        return bool(value)
    hint = " (a method without its call? add the parentheses)" if callable(value) else ""
    raise InvalidArgumentError(f"{name} must return True or False; it returned {type(value).__name__} "
                               f"{value!r:.80}{hint}")


def as_rng(seed, name: str = "seed") -> np.random.Generator:
    """A numpy Generator from ``seed``: None (fresh entropy), a non-negative integer, a sequence of
    them, or a Generator (used as it is)."""
    if isinstance(seed, np.random.Generator):
        return seed
    try:
        return np.random.default_rng(seed)
    except (TypeError, ValueError) as exc:
        raise InvalidArgumentError(f"{name} must be None, a non-negative integer or a numpy Generator; got "
                                   f"{type(seed).__name__} {seed!r:.40}") from exc
