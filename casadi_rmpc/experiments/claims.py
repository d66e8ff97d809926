"""What each scenario claims, declared next to it, and checked against its own ``results.json``.

A scenario module lists its ``CLAIMS``: each a statement of the text (or a guarantee the text
proves), the place in the results where the measured value lives, the text's value and how the
two are compared; a path may point into the scenario's own ``results["claims"]`` booleans.
``casadi-rmpc run`` evaluates them after the scenario ran into ``results["claim_checks"]`` (per
claim: the measured and the text's value, and whether it holds); the report's verdict and
REPRODUCTIONS.md are built from those, never from numbers typed by hand.

Two kinds: a ``guarantee`` (no constraint violation in closed loop, an invariant set verified,
...) must hold in every mode, so the fast-mode tests assert it; a ``reproduction`` compares a
published number, which a fast run (fewer samples, coarser grids) is not expected to match, so it
is reported, not asserted, outside full mode.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from ..errors import InvalidArgumentError

__all__ = ["Claim", "evaluate_claims", "lookup", "CHECKS", "KINDS"]

CHECKS = ("true", "false", "within", "at_least", "at_most", "equals")
KINDS = ("guarantee", "reproduction")


def lookup(results: dict, path: str):
    """The value at ``path`` ("a/b/0/c": dict keys and list indices, "/"-separated because keys
    such as "alpha_0.05" hold dots); InvalidArgumentError naming the missing part."""
    value = results
    for part in path.split("/"):
        if isinstance(value, list) and part.lstrip("-").isdigit() and -len(value) <= int(part) < len(value):
            value = value[int(part)]
        elif isinstance(value, dict) and part in value:
            value = value[part]
        else:
            raise InvalidArgumentError(f"{path!r}: no {part!r}")
    return value


@dataclass(frozen=True)
class Claim:
    """One checked statement. ``check``:

    - "true" / "false": the value at ``path`` is that boolean;
    - "within": ``abs(measured / text - 1) <= tol`` (a relative tolerance);
    - "at_least" / "at_most": measured >= text - tol / measured <= text + tol;
    - "equals": ``abs(measured - text) <= tol`` for numbers (element-wise for lists), == otherwise.
    """

    name: str
    statement: str
    path: str
    check: str = "true"
    text: object = None
    tol: float = 0.0
    kind: str = "reproduction"

    def __post_init__(self):
        if self.check not in CHECKS:
            raise InvalidArgumentError(f"claim {self.name!r}: check {self.check!r} unknown; valid: {CHECKS}")
        if self.kind not in KINDS:
            raise InvalidArgumentError(f"claim {self.name!r}: kind {self.kind!r} unknown; valid: {KINDS}")
        if self.check in ("within", "at_least", "at_most", "equals") and self.text is None:
            raise InvalidArgumentError(f"claim {self.name!r}: check {self.check!r} needs the text's value")

    def holds(self, measured) -> bool | None:
        """True / False, or None when there is nothing to compare (a measured None)."""
        if measured is None:
            return None
        c, t = self.check, self.text
        if c in ("true", "false"):
            return measured is (c == "true")
        if c == "equals":
            if isinstance(t, (list, tuple)):
                return len(measured) == len(t) and all(_close(m, x, self.tol) for m, x in zip(measured, t))
            return _close(measured, t, self.tol)
        m = float(measured)
        if not math.isfinite(m):
            return False
        if c == "within":
            return abs(m / float(t) - 1.0) <= self.tol
        if c == "at_least":
            return m >= float(t) - self.tol
        return m <= float(t) + self.tol

    def evaluate(self, results: dict) -> dict:
        """{"name", "statement", "kind", "check", "text", "tol", "measured", "holds"}; a path
        that the results lack gives holds None and the error, so the report still completes."""
        entry = {"name": self.name, "statement": self.statement, "kind": self.kind, "check": self.check,
                 "text": self.text, "tol": self.tol}
        try:
            measured = lookup(results, self.path)
        except InvalidArgumentError as exc:
            return {**entry, "measured": None, "holds": None, "error": f"missing result {exc}"}
        try:
            holds = self.holds(measured)
        except (TypeError, ValueError) as exc:  # a value of the wrong kind (a dict where a number belongs)
            return {**entry, "measured": measured, "holds": None, "error": f"cannot compare: {exc}"}
        return {**entry, "measured": measured, "holds": holds}


def _close(m, t, tol: float) -> bool:
    if isinstance(t, (int, float)) and isinstance(m, (int, float)) and not isinstance(t, bool):
        return abs(float(m) - float(t)) <= tol
    return m == t


def evaluate_claims(claims, results: dict) -> list[dict]:
    """Every claim of a scenario evaluated on its results (see ``Claim.evaluate``)."""
    names = [c.name for c in claims]
    if len(set(names)) != len(names):
        raise InvalidArgumentError(f"claim names repeat: {names}")
    return [c.evaluate(results) for c in claims]
