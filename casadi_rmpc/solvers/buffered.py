"""A CasADi Function evaluated on fixed numpy arrays through its buffer API: no conversion of the
inputs and outputs per call. A Python call of a Function converts every argument to a DM and
every result back, about 70 µs on this project's machines whatever the function computes; a
buffered call costs under 1 µs. The real-time loops (the RTI, the MHE, the few-iteration SQP)
evaluate through it."""

from __future__ import annotations

import contextlib

import casadi as ca

from .._capture import captured_output, first_line

__all__ = ["BufferedFunction"]


class BufferedFunction:
    """One function evaluated through CasADi's buffer API on fixed numpy arrays (no copies).
    ``quiet``: an interpreted function's C-level print is captured (a failed conic inside an MX
    function prints every input of its QP); ``message`` keeps the last failure's first line."""

    def __init__(self, fn: ca.Function, args: list, results: list, quiet: bool = False):
        self.buf, self._eval = fn.buffer()
        self.args, self.results = args, results
        self.quiet, self.message = quiet, ""
        for i, a in enumerate(args):
            self.buf.set_arg(i, memoryview(a))
        for i, r in enumerate(results):
            self.buf.set_res(i, memoryview(r))

    def __call__(self) -> bool:
        error = ""
        with contextlib.ExitStack() as stack:
            out = stack.enter_context(captured_output()) if self.quiet else None
            try:
                self._eval()
            except RuntimeError as exc:  # an interpreted conic with error_on_fail raises where C returns a flag
                error = str(exc)
        ok = not error and self.buf.ret() == 0
        self.message = "" if ok else first_line(error, out.text if out is not None else "") or "returned a failure flag"
        return ok
