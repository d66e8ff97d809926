"""Optional dependencies (the extras): import on first use, or say which extra to install."""

from __future__ import annotations

import importlib

from .errors import MissingDependencyError

__all__ = ["require", "check_extras", "EXTRA_MODULES"]

#: the module each extra of setup.cfg provides (what ``check_extras`` looks for)
EXTRA_MODULES = {"sdp": "cvxpy", "learning": "sklearn", "mujoco": "mujoco", "dist": "distributed"}


def require(module: str, extra: str, what: str):
    """``importlib.import_module(module)``, or MissingDependencyError naming the extra."""
    try:
        return importlib.import_module(module)
    except ImportError:
        raise MissingDependencyError(f"{what} needs {module}: pip install 'casadi_rmpc[{extra}]'") from None


def check_extras(extras, what: str) -> None:
    """MissingDependencyError naming the pip command when a needed extra is not installed
    (checked before any work starts, without importing the module)."""
    import importlib.util

    missing = [e for e in extras if importlib.util.find_spec(EXTRA_MODULES[e]) is None]
    if missing:
        names = ",".join(missing)
        raise MissingDependencyError(f"{what} needs the extra(s) {names} "
                                     f"({', '.join(EXTRA_MODULES[e] for e in missing)}): pip install 'casadi_rmpc[{names}]'")
