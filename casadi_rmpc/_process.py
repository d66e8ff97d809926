"""Child processes (gcc, make, a C harness) that pass the user's Ctrl-C on.

Ctrl-C sends SIGINT to the whole foreground process group, so a compiler running under a solver's
build dies of it at the same moment as the Python that started it. ``run`` turns that death into
the ``KeyboardInterrupt`` it is: otherwise the build reports "gcc failed" and an interrupted run
is recorded as failed.
"""

from __future__ import annotations

import signal
import subprocess

__all__ = ["run"]


def run(cmd, **kwargs) -> subprocess.CompletedProcess:
    """``subprocess.run(cmd, **kwargs)``; KeyboardInterrupt when the child died of SIGINT."""
    res = subprocess.run(cmd, **kwargs)
    if res.returncode == -signal.SIGINT:
        raise KeyboardInterrupt
    return res
