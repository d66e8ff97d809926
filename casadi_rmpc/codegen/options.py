"""What an export is asked for (``ExportOptions``) and what it wrote (``description.json``).

``export(what, out_dir, name, options)`` takes one ``ExportOptions``; its keywords are accepted
as well (``export(d, out, backend="qrqp")``) and checked against the fields, so a misspelt
option is an error and not a silent default. The description is the export's record in the
folder beside ``export.hash``: the options, every member's sizes and digest, and the files, in
JSON that a build system or a later check reads without Python.
"""

from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass
from pathlib import Path

from .._validate import as_probability
from ..errors import InvalidArgumentError
from .cortex_m4 import DEFAULT_PART, part_of

__all__ = ["ExportOptions", "EXPORT_BACKENDS", "options_of", "description", "DESCRIPTION"]

#: the QP solvers an export can carry: DAQP's own sources, or CasADi's generated qrqp
EXPORT_BACKENDS = ("daqp", "qrqp")
#: the description's file name in an exported folder
DESCRIPTION = "description.json"


@dataclass(frozen=True)
class ExportOptions:
    """``backend``: "daqp" (its sources in the folder) or "qrqp"; ``states``: states recorded into
    the example (default 50 uniform in [-1, 1]^nx; Algorithm 1: episodes); ``reference``: the
    solver whose inputs the example must reproduce; ``residual_tol``: the certificate's primal
    tolerance; ``feasibility_cuts``: supporting half-spaces of each member's feasible set;
    ``learner``, ``learner_parameter``, ``trace``: Ch. 6's learner on the target and the closed
    loop it replays; ``records``: an RTI's recorded samples; ``force``: replace a stamped export
    of another declaration (never a folder the library did not write); ``part``: the Cortex-M4F
    whose flash and RAM the bare-metal runner links into (a name of ``codegen.PARTS`` or a
    ``codegen.Part``; one without an FPU is refused)."""

    backend: str = "daqp"
    states: object = None
    reference: object = None
    residual_tol: float = 1e-6
    feasibility_cuts: int = 64
    learner: object = None
    learner_parameter: str = "theta_offsets"
    trace: object = None
    records: object = None
    force: bool = False
    part: object = DEFAULT_PART

    def __post_init__(self):
        object.__setattr__(self, "part", part_of(self.part))
        if self.backend not in EXPORT_BACKENDS:
            raise InvalidArgumentError(f"export backend {self.backend!r}; supported: {EXPORT_BACKENDS}")
        as_probability(self.residual_tol, "residual_tol")
        if isinstance(self.feasibility_cuts, bool) or int(self.feasibility_cuts) != self.feasibility_cuts \
                or self.feasibility_cuts < 0:
            raise InvalidArgumentError(f"feasibility_cuts must be an integer >= 0; got {self.feasibility_cuts!r}")
        if self.learner is not None and self.trace is None:
            raise InvalidArgumentError("an export with a learner replays a closed loop: pass trace=(X, U)")


def options_of(options: ExportOptions | None, keywords: dict) -> ExportOptions:
    """``options`` with ``keywords`` on top; a keyword that is no field is refused, naming them."""
    if options is not None and not isinstance(options, ExportOptions):
        raise InvalidArgumentError(f"options must be an ExportOptions; got {type(options).__name__}")
    fields = {f.name for f in dataclasses.fields(ExportOptions)}
    unknown = sorted(set(keywords) - fields)
    if unknown:
        raise InvalidArgumentError(f"export got unknown option(s) {unknown}; ExportOptions has {sorted(fields)}")
    return dataclasses.replace(options or ExportOptions(), **keywords)


def description(plan, options: ExportOptions, digest: str, files) -> str:
    """The JSON text of ``description.json`` for an ``_export_c.ExportPlan``."""
    from .. import __version__

    def member(m):
        d = m.declaration
        state = d.mpc.state_parameter if d.mpc is not None else None  # the reconstruction LP has none
        return {"prefix": m.prefix, "label": m.label, "declaration": d.name, "fingerprint": d.fingerprint(),
                "n_z": d.n_z, "n_g": d.n_g, "n_p": d.n_p, "nx": d.nx if state else None, "nu": d.nu if state else None,
                "parameters": [{"name": n, "offset": sl.start, "size": sl.stop - sl.start}
                               for n, (sl, _) in sorted(d.parameters.items(), key=lambda kv: kv[1][0].start)],
                "state_parameter": state, "feasibility_cuts": 0 if m.cuts is None else len(m.cuts[1])}

    text = {"casadi_rmpc": __version__, "name": plan.name, "digest": digest, "backend": plan.backend,
            "rule": plan.rule, "residual_tol": plan.residual_tol, "part": dataclasses.asdict(options.part),
            "options": {"feasibility_cuts": int(options.feasibility_cuts), "learner": options.learner is not None,
                        "learner_parameter": options.learner_parameter if options.learner is not None else None},
            "members": [member(m) for m in plan.members],
            "reconstruction": None if plan.reconstruction is None else member(plan.reconstruction),
            "sources": sorted(str(Path(f)) for f in files)}
    return json.dumps(text, indent=1) + "\n"
