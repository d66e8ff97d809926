"""A bank of declarations: one family of problems that compiles and solves as a whole.

Chapter 3 declares (3.8) for every horizon N_t = 1..N and applies the cheapest feasible (3.9);
Algorithm 1 declares (4.14) for every N_t and picks one by the shrinking rule (4.8). A
``DeclarationBank`` is that family, inert like every declaration; ``solvers.SolverBank`` and
``codegen.compile_bank`` turn it into solvers.
"""

from __future__ import annotations

from dataclasses import dataclass

from ..errors import InvalidArgumentError

__all__ = ["DeclarationBank"]


@dataclass(frozen=True)
class DeclarationBank:
    """Declarations (index i: label ``labels[i]``, by default the horizon N_t = i + 1) and how a
    closed loop selects among them (a description; the selecting object is the controller)."""

    declarations: tuple
    selection: str = ""
    labels: tuple | None = None

    def __post_init__(self):
        decls = tuple(self.declarations)
        if not decls:
            raise InvalidArgumentError("a DeclarationBank needs at least one declaration")
        labels = tuple(range(1, len(decls) + 1)) if self.labels is None else tuple(self.labels)
        if len(labels) != len(decls):
            raise InvalidArgumentError(f"{len(labels)} labels for {len(decls)} declarations")
        object.__setattr__(self, "declarations", decls)
        object.__setattr__(self, "labels", labels)

    def __len__(self) -> int:
        return len(self.declarations)

    def __getitem__(self, i):
        return self.declarations[i]

    def __iter__(self):
        return iter(self.declarations)
