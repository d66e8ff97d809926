"""What a C or C++ library prints while a call runs, kept from the terminal.

CasADi writes its diagnostics (a failed ``conic`` called inside an MX function prints every input
of the QP, 70 lines at N = 20) through Python's ``sys.stderr``, and the C libraries it loads
(solvers' banners and warnings) to the process's file descriptors 1 and 2, below Python's streams.
``captured_output()`` swaps both for the length of a call and gives the text back, so a failure can carry its first useful line (``first_line``) in
a typed error or a Fault instead of flooding the user's terminal.

Python's streams and the descriptors belong to the process: a print from another thread while a
call is captured is captured with it (the solvers here are called from one thread).

Swapping Python's streams costs about 1 µs; the descriptors (``descriptors=True``) about 12 µs
more, so the hot paths capture only the streams. The descriptors' file is opened once per process.
"""

from __future__ import annotations

import contextlib
import ctypes
import io
import os
import sys
import tempfile

__all__ = ["captured_output", "Captured", "first_line"]

_LIBC = ctypes.CDLL(None)
_FILE = None  # the process's capture file (opened on first use)


class Captured:
    """The text a call printed (set when the ``with`` block ends)."""

    def __init__(self):
        self.text = ""


def _file():
    global _FILE
    if _FILE is None or _FILE.closed:
        _FILE = tempfile.TemporaryFile(mode="w+b")
    return _FILE


@contextlib.contextmanager
def captured_output(descriptors: bool = False):
    """``with captured_output() as out: call()``; ``out.text`` holds what the call printed through
    Python's streams (CasADi's messages) and, with ``descriptors``, on the C level too (a
    library's own printf). Nested use is safe (the inner one captures)."""
    out = Captured()
    streams = sys.stdout, sys.stderr
    text = io.StringIO()
    saved = []
    if descriptors:
        fh = _file()
        fh.seek(0)
        fh.truncate()
        for stream in streams:
            with contextlib.suppress(Exception):
                stream.flush()
        _LIBC.fflush(None)
        saved = [os.dup(1), os.dup(2)]
        os.dup2(fh.fileno(), 1)
        os.dup2(fh.fileno(), 2)
    sys.stdout = sys.stderr = text
    try:
        yield out
    finally:
        sys.stdout, sys.stderr = streams
        out.text = text.getvalue()
        if descriptors:
            _LIBC.fflush(None)
            os.dup2(saved[0], 1)
            os.dup2(saved[1], 2)
            for fd in saved:
                os.close(fd)
            fh.seek(0)
            out.text += fh.read().decode(errors="replace")


def first_line(*texts: str, limit: int = 200) -> str:
    """The first non-empty line of the first text that has one, that is not CasADi's location
    prefix ("Error in Function::..."), cut to ``limit`` characters; "" when none."""
    for text in texts:
        lines = [ln.strip() for ln in str(text).splitlines() if ln.strip()]
        useful = [ln for ln in lines if not ln.startswith(("Error in Function", "Function "))]
        for ln in useful or lines:
            # CasADi's messages begin with a source location ".../casadi/core/conic.cpp:599: ..."
            head, sep, tail = ln.partition(".cpp:")
            if sep:
                ln = tail.split(":", 1)[-1].strip() or ln
            return ln[:limit]
    return ""
