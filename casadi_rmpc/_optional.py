"""Optional dependencies (the extras): import on first use, or say which extra to install."""

from __future__ import annotations

import importlib

from .errors import MissingDependencyError

__all__ = ["require"]


def require(module: str, extra: str, what: str):
    """``importlib.import_module(module)``, or MissingDependencyError naming the extra."""
    try:
        return importlib.import_module(module)
    except ImportError:
        raise MissingDependencyError(f"{what} needs {module}: pip install 'casadi_rmpc[{extra}]'") from None
