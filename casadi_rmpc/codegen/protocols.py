"""What ``codegen.export`` accepts besides declarations, solvers and banks, as protocols: the
layers above (``trajopt``, ``runtime``) implement them, and ``codegen`` imports nothing of theirs."""

from __future__ import annotations

from pathlib import Path
from typing import Protocol, runtime_checkable

__all__ = ["SelfExporting", "BankController"]


@runtime_checkable
class SelfExporting(Protocol):
    """Something that writes its own export folder with the export's folder rules
    (``trajopt.RTIScheme``: its real-time iteration, ``trajopt.export_rti``)."""

    declaration: object

    def export_folder(self, out_dir, name: str | None = None, *, records=None, force: bool = False,
                      states=None, part=None) -> Path:
        """Write ``out_dir/<name>/`` and return it (``part``: the Cortex-M4F of its runner)."""
        ...


@runtime_checkable
class BankController(Protocol):
    """A controller over a bank of solvers that keeps its own state between measurements
    (Algorithm 1's ``runtime.ShrinkingHorizonController``): the export replays it step by step."""

    solvers: list

    def horizon(self, t: int) -> int:
        """The horizon N_t used at time t."""
        ...

    def __call__(self, x, deadline_s=None):
        """One control step at measurement ``x``."""
        ...

    def reset(self) -> None:
        """A new run."""
        ...
