"""A self-contained C99 export of an LP/QP controller: a folder an embedded engineer builds with
nothing but a C compiler.

``export(what, out_dir, name=None)`` takes a Declaration, a DeclarationBank or list of them (Ch. 3's
horizons, solved as a whole with the cheapest certified one applied, (3.9)), or a solver or
SolverBank built from them, and writes ``out_dir/<name>/``:

* the solver: by default DAQP 0.5.1's own C sources (``daqp/``, with DAQP's LICENSE; the solver
  the real-time backend links, fetched once from its sdist, ``codegen.daqp_sources``) and, per
  member, ``<name>_m<i>_qp.c``: the warm-started setup of ``codegen.warm`` (the QP data as
  constants, DAQP set up once, warm-started from the previous working set, a cold retry before
  any failure is reported). DAQP's setup allocates from a static arena sized exactly for it
  (``<name>_arena.c``): no heap at all. ``backend="qrqp"``: CasADi's generated qrqp instead;
* ``<name>_m<i>_maps.c``: CasADi's generated C of each member's constraint map, applied input and
  cost at (z, p): the residual certificate of the Python solvers, in C;
* ``<name>.h/.c``: the API. ``<name>_inputs`` holds the measured state and every other named
  parameter (learned offsets, references) with its default; ``<name>_step(&in, &out)`` packs each
  member's parameter vector in C, solves, certifies, selects and returns the input to apply and a
  status. Sizes are ``#define``s; ``-D<NAME>_SINGLE_PRECISION`` builds everything in float;
* every external symbol carries the ``<name>_`` prefix (DAQP's are renamed ``<name>_daqp_*``), so
  several controllers link into one program;
* ``example_main.c`` and ``example_data.h``: recorded states and the Python solver's inputs and
  chosen horizons; the example solves each, checks them (1e-7), prints its timing and exits 0;
* ``Makefile``, ``CMakeLists.txt`` and a ``README.md`` (API, status codes, memory).

Status codes: ``<NAME>_OK`` (0); ``_FAILED`` (1); ``_INACCURATE`` (2: solved, the certificate
failed); ``_BAD_INPUT`` (3: a non-finite input); ``_INFEASIBLE`` (4: DAQP's infeasibility
certificate for every member). On any status but OK the output holds the last certified input
(zero before the first): never NaN.

The CasADi-generated files start with a ``#pragma`` that silences ``-Wunused-parameter`` (their
helpers take parameters they do not use), and so do DAQP's files (``setup_daqp`` ignores its
timing argument without PROFILING): the only warnings gcc gives with ``-std=c99 -Wall -Wextra
-pedantic``. The controller's own files need none.
"""

from __future__ import annotations

import dataclasses
import json
import os
import re
import shutil
import subprocess
import tempfile
from pathlib import Path

import casadi as ca
import numpy as np

from .._process import run as run_process
from ..errors import BackendError, CodegenUnsupportedError, InvalidArgumentError
from ..formulations.bank import DeclarationBank
from ..formulations.declaration import Declaration, ProblemKind
from ..solvers.qp import definite_cost, is_large_qp
from . import _export_c as C
from ._folder import claim_folder, replace_folder
from .compile import library_hash
from .cortex_m4 import runner_files
from .daqp_sources import DAQP_VERSION, daqp_sources
from .options import DESCRIPTION, EXPORT_BACKENDS, ExportOptions, description, options_of
from .protocols import BankController, SelfExporting
from .warm import warm_source

__all__ = ["export", "export_members", "verify_export", "EXPORT_LAYOUT", "EXPORT_BACKENDS",
           "ExportOptions"]

#: what an exported folder holds (part of its hash: a change of layout regenerates)
EXPORT_LAYOUT = "static-v3"  # v3: the m4/ runner
_QRQP = {"error_on_fail": True, "print_iter": False, "print_header": False, "print_info": False}
PRAGMA = ("/* Built into casadi_rmpc's export: its functions take parameters they do not use, the one warning of\n"
           "   gcc -std=c99 -Wall -Wextra -pedantic here. */\n"
           "#if defined(__GNUC__) || defined(__clang__)\n#pragma GCC diagnostic ignored \"-Wunused-parameter\"\n#endif\n")


def export_members(what):
    """(declarations, labels, rule) of what is exported; typed errors before anything is written."""
    from ..solvers.bank import SolverBank
    from ..solvers.df_riccati import RiccatiDFSolver

    if isinstance(what, RiccatiDFSolver):  # its .declaration is only its nominal QP: exporting that would be silent
        raise CodegenUnsupportedError(
            "RiccatiDFSolver does not export yet (its descent runs in Python around a compiled nominal QP; its "
            ".declaration alone is the shrinking tube's QP): export disturbance_feedback_mpc(...)'s declaration "
            "(the exact QP, dense DAQP, for small problems) or a tube formulation")
    if isinstance(what, SelfExporting):  # e.g. an RTIScheme: it writes its own folder
        return [what.declaration], [1], "self"
    if isinstance(what, BankController):  # Algorithm 1's controller: its solvers' declarations, N_t = 1..N
        return _checked_members([s.declaration for s in what.solvers], list(range(1, len(what.solvers) + 1)),
                                "shrinking")
    if isinstance(what, SolverBank):
        decls, labels = [s.declaration for s in what.solvers], list(what.labels)
    elif isinstance(what, DeclarationBank):
        decls, labels = list(what.declarations), list(what.labels)
        if "4.8" in what.selection:
            return _checked_members(decls, labels, "shrinking")
    elif isinstance(what, (list, tuple)):
        decls, labels = list(what), list(range(1, len(what) + 1))
    elif hasattr(what, "declaration") and not isinstance(what, Declaration):
        decls, labels = [what.declaration], [1]
    else:
        decls, labels = [what], [1]
    return _checked_members(decls, labels, "cheapest" if len(decls) > 1 else "single")


def _checked_members(decls, labels, rule):
    if not decls:
        raise InvalidArgumentError("export needs at least one declaration")
    for d in decls:
        if not isinstance(d, Declaration):
            raise InvalidArgumentError(f"export needs a Declaration, a DeclarationBank or a solver of one; got "
                                       f"{type(d).__name__}")
        if d.kind is ProblemKind.NLP:
            raise CodegenUnsupportedError(
                f"{d.name}: export serves LP/QP declarations (DAQP or CasADi's qrqp, generated); an NLP exports "
                "through its real-time iteration (trajopt.compile_rti) or compile_casadi_solver, which link their "
                "solvers")
        if d.semidefinite_cost:
            raise CodegenUnsupportedError(f"{d.name}: a semidefinite cost (a safety filter) needs DAQP's proximal "
                                          "iterations, which the export does not set up; supported: QPs whose cost "
                                          "is definite once x_0 is pinned")
        if d.mpc is None:
            raise InvalidArgumentError(f"{d.name}: export needs an MPC declaration (a measured state and an input u0)")
        if is_large_qp(d):
            raise CodegenUnsupportedError(
                f"{d.name}: n_z = {d.n_z}, n_g = {d.n_g} is above the dense size (solvers.qp.DENSE_MAX_ENTRIES): the "
                "export holds DAQP's dense matrices and does not serve the sparse form yet (a disturbance-feedback "
                "QP beyond the plane); export a tube formulation (shrinking or rigid) of the same plant, or a shorter N")
    if len({(d.nx, d.nu) for d in decls}) > 1:
        raise InvalidArgumentError("the members of an exported bank must share nx and nu")
    if not all(isinstance(lab, (int, np.integer)) for lab in labels):
        labels = list(range(1, len(decls) + 1))
    if rule == "shrinking" and labels != list(range(1, len(decls) + 1)):
        raise InvalidArgumentError("Algorithm 1's bank must hold N_t = 1..N in order")
    return decls, [int(lab) for lab in labels], rule


def export(what, out_dir, name: str | None = None, options: ExportOptions | None = None, **keywords) -> Path:
    """Write the self-contained folder of ``what`` (see the module docstring) and return it.

    ``options``: an ``ExportOptions``; its fields may be given as keywords too (a keyword that is
    no field is refused). The folder's ``description.json`` records the options, the members'
    sizes and fingerprints, and the files.

    ``states``: states recorded into the example (default: 50 uniform in [-1, 1]^nx); ``reference``:
    a solver (or SolverBank) whose inputs the example must reproduce (default: the real-time
    backend of the same declarations for DAQP, built in ``out_dir/.reference``; the interpreted
    QPSolver for qrqp; the bank's (3.9) choice among them). ``reference.json`` in the folder says
    how far the interpreted, cold-started solvers' inputs are from those (DAQP's tolerance).

    ``feasibility_cuts``: per member, that many supporting half-spaces c'x <= h(c) of its feasible
    set of states (``solvers.roa.support_roa``: one LP each, offline; h inflated by 1e-6 (1 + abs(h))
    for the LP's tolerance), so a state outside is reported infeasible without a solve (infeasibility
    detection is a bank's slowest step). They hold for the declared defaults of the other
    parameters; a step with other values solves every member. 0: none.

    ``learner``: Chapter 6's ``OffsetParameterSet`` in its template form on a box template (every
    row axis-aligned) runs on the target too (``<name>_learn``, ``<name>_learned_inputs``: (6.6)-
    (6.7) and (6.12) in closed form), starting from the learner's current set. Its example replays
    ``trace = (X, U)``, a closed loop's states (T+1, nx) and applied inputs (T, nu): at every step it
    learns from the last transition, solves at the recorded state and checks the input against the
    Python controller's on the same data.

    Algorithm 1 exports as its controller, ``ShrinkingHorizonController(solvers, system, W,
    reconstruction=solver)`` with a solver of ``formulations.disturbance_reconstruction``, whose
    least-norm disturbance the backup (4.15) feeds the stored policy; the controller is also the
    example's reference (built on ``compile_solver``'s solvers, the C walks its working sets).
    ``states`` are then episodes (a list of measurement sequences), replayed in order.

    An ``RTIScheme`` (a nonlinear MPC) exports its real-time iteration instead
    (``trajopt.export_rti``; ``records``: ``RTISolver.record``'s samples for its example, or
    recorded from ``states`` when none are given). A folder that holds the
    export of another declaration is refused (``ArtifactMismatchError``) unless ``force``; a folder
    the library did not write is never replaced (``codegen._folder``)."""
    opt = options_of(options, keywords)
    backend, states, reference, learner, trace = opt.backend, opt.states, opt.reference, opt.learner, opt.trace
    if isinstance(what, SelfExporting):  # a nonlinear MPC: its real-time iteration (trajopt.export_rti)
        return what.export_folder(out_dir, name, records=opt.records, force=opt.force, states=states, part=opt.part)
    decls, labels, rule = export_members(what)
    learner_plan = None if learner is None else _learner_plan(learner, opt.learner_parameter, decls)
    if backend == "qrqp" and len(decls) > 1:
        raise CodegenUnsupportedError("the qrqp export serves one declaration; banks export with backend='daqp'")
    if rule == "shrinking":
        ctl = what if isinstance(what, BankController) else reference
        rec = getattr(getattr(ctl, "reconstruction", None), "declaration", None)
        if not isinstance(ctl, BankController) or not isinstance(rec, Declaration):
            raise InvalidArgumentError(
                "Algorithm 1 exports as its controller: ShrinkingHorizonController(solvers, system, W, "
                "reconstruction=a solver of formulations.disturbance_reconstruction(system, W)), whose least-norm "
                "disturbances its backup (4.15) feeds the stored policy; pass it as what (or as reference)")
        reference, reconstruction = ctl, rec
    name = C.c_name(name or decls[-1].name)
    digest = _export_hash(decls + ([reconstruction] if rule == "shrinking" else []), labels + [0] * (rule == "shrinking"),
                          backend, opt.residual_tol, opt.feasibility_cuts, opt.part)
    if learner_plan is not None:  # the learner's data and the trace are part of what the folder holds
        import hashlib

        h = hashlib.sha256(digest.encode())
        for v in (learner_plan.offsets0, learner_plan.A, learner_plan.rate_support, *trace):
            h.update(np.ascontiguousarray(v, float).tobytes())
        digest = h.hexdigest()[:16]
    folder = claim_folder(out_dir, name, digest, opt.force)
    sources = daqp_sources() if backend == "daqp" else None
    with tempfile.TemporaryDirectory(dir=out_dir) as tmp:
        tmp = Path(tmp) / name
        tmp.mkdir()
        members = [C.Member(d, f"{name}_m{i}", lab, {}, _feasibility_cuts(d, opt.feasibility_cuts))
                   for i, (d, lab) in enumerate(zip(decls, labels))]
        plan = C.ExportPlan(name, members, backend, rule, float(opt.residual_tol), learner_plan)
        files = [f"{name}.c"]
        if rule == "shrinking":
            plan.reconstruction = C.Member(reconstruction, f"{name}_rec", 0, {})
            files += _write_reconstruction(plan, tmp, digest)
        if learner_plan is not None:
            C.write(tmp, {f"{name}_learner.c": C.learner_source(plan, learner_plan)})
            files.append(f"{name}_learner.c")
        for m in members:
            files += _write_member(plan, m, tmp, digest)
        if backend == "daqp":
            files += _write_daqp(plan, tmp, sources)
        C.write(tmp, {f"{name}_config.h": C.config_header(plan), f"{name}.h": C.api_header(plan),
                      f"{name}.c": C.api_source(plan)})
        against_interpreted = _write_example(plan, tmp, states, reference, Path(out_dir) / ".reference", learner, trace)
        C.write(tmp, runner_files(opt.part))  # m4/: the bare-metal runner (codegen.cortex_m4)
        makefile, cmake = C.build_files(plan, files)
        C.write(tmp, {"Makefile": makefile, "CMakeLists.txt": cmake, "README.md": C.readme(plan),
                      "reference.json": json.dumps(against_interpreted, indent=1) + "\n",
                      DESCRIPTION: description(plan, opt, digest, files)})
        return replace_folder(tmp, folder, digest)


def _learner_plan(learner, parameter: str, decls):
    from ..learning.set_membership import OffsetParameterSet

    if not isinstance(learner, OffsetParameterSet) or learner.form != "template":
        raise CodegenUnsupportedError("the learner on the target is OffsetParameterSet in its template form ((6.6)-(6.7) "
                                      "with fixed normals); the growing form and the LPV model need LPs")
    plan = learner._interval_plan(learner._rows)
    if plan is None:
        raise CodegenUnsupportedError("the learner's rows are not all axis-aligned on a box template: its update is an "
                                      "LP, not interval arithmetic; the export runs the closed form only")
    for d in decls:
        if parameter not in d.parameters:
            raise InvalidArgumentError(f"{d.name} has no parameter {parameter!r} for the learned offsets")
    sizes = {d.parameters[parameter][0].stop - d.parameters[parameter][0].start for d in decls}
    nt = len(learner.T)
    if len(sizes) != 1 or next(iter(sizes)) % nt:
        raise InvalidArgumentError(f"{parameter!r} must hold N x {nt} predicted offsets in every member")
    rows = learner._rows
    axis = np.argmax(np.abs(rows), axis=1)
    return C.OffsetLearnerPlan(parameter, next(iter(sizes)) // nt, learner.A, learner.B, learner.w_bar, learner.nu_lo,
                               learner.nu_hi, axis, rows[np.arange(len(rows)), axis], learner._t_axis,
                               learner._t_sign.astype(int), learner._rate_support, learner.Omega.b,
                               learner.offsets.copy(), learner.p, nt + learner.Omega.n_constraints)


def _feasibility_cuts(d, n: int):
    """(C, h): rows c_i and bounds h_i with c_i'x <= h_i for every state x the QP is feasible at
    (the other parameters at their defaults); None when n is 0 or no LP bounded the set."""
    from ..solvers.roa import circle_directions, support_roa

    if n <= 0:
        return None
    if d.nx == 2:
        D = circle_directions(n)
    else:
        eye = np.eye(d.nx)
        extra = np.random.default_rng(0).normal(size=(max(n - 2 * d.nx, 0), d.nx))
        D = np.vstack([eye, -eye, extra / np.linalg.norm(extra, axis=1, keepdims=True)])
    D = D / np.linalg.norm(D, axis=1, keepdims=True)
    _, h, ok = support_roa(d, D)
    ok = np.asarray(ok, bool) & np.isfinite(h)
    if not ok.any():
        return None
    h = np.asarray(h, float)[ok]
    return D[ok], h + 1e-6 * (1 + np.abs(h))


def _export_hash(decls, labels, backend, residual_tol, cuts, part) -> str:
    parts = [library_hash(d, f"export-{backend}", {"layout": EXPORT_LAYOUT, "residual_tol": residual_tol,
                                                     "label": lab, "daqp": DAQP_VERSION, "cuts": cuts,
                                                     "part": dataclasses.asdict(part)})
             for d, lab in zip(decls, labels)]
    return parts[0] if len(parts) == 1 else library_hash(decls[0], "export-bank", {"members": parts})


def _generate(functions, c_file: Path, config: str) -> None:
    cwd = os.getcwd()
    try:
        os.chdir(c_file.parent)
        cg = ca.CodeGenerator(c_file.name, {"with_header": True, "casadi_int": "int"})
        for fn in functions:
            cg.add(fn)
        cg.generate()
    finally:
        os.chdir(cwd)
    c_file.write_text(PRAGMA + f'#include "{config}"\n' + c_file.read_text())


def _write_reconstruction(plan, folder: Path, digest: str) -> list:
    """Algorithm 1's disturbance reconstruction: its maps (z, p -> g) and its DAQP solver."""
    m = plan.reconstruction
    d, pre = m.declaration, m.prefix
    z, ps = ca.SX.sym("z", d.n_z), ca.SX.sym("p", d.n_p)
    maps = ca.Function(f"{pre}_maps", [z, ps], [ca.Function("o", [d.z, d.p], [d.g])(z, ps)], ["z", "p"], ["g"])
    m.maps_sizes.update({k: int(getattr(maps, f"sz_{k}")()) for k in ("arg", "res", "iw", "w")})
    _generate([maps], folder / f"{pre}_maps.c", f"{plan.name}_config.h")
    (folder / f"{pre}_qp.c").write_text(warm_source(d, f"{pre}_qp", f"{pre}_qp_library_hash", digest, include="daqp/",
                                                    preamble='#include "daqp/rmpc_names.h"\n'))
    return [f"{pre}_maps.c", f"{pre}_qp.c"]


def _write_member(plan, m, folder: Path, digest: str) -> list:
    """The member's maps (CasADi: z, p -> g, u0, f) and its QP solver; the .c files written."""
    d, pre = m.declaration, m.prefix
    z, ps = ca.SX.sym("z", d.n_z), ca.SX.sym("p", d.n_p)
    outs = ca.Function("o", [d.z, d.p], [d.g, d.outputs[d.mpc.input_output], d.f])(z, ps)
    maps = ca.Function(f"{pre}_maps", [z, ps], outs, ["z", "p"], ["g", "u0", "f"])
    functions = [maps]
    if plan.rule == "shrinking":  # the plan's ū and M_kj, for the backup (4.15)
        pol = ca.Function("o", [d.z, d.p], [d.outputs["v"], d.outputs.get("M", ca.SX(0, 1))])(z, ps)
        functions.append(ca.Function(f"{pre}_policy", [z, ps], pol, ["z", "p"], ["v", "M"]))
    if plan.backend == "qrqp":
        qp = ca.qpsol(f"{pre}_qrqp", "qrqp", {"x": d.z, "p": d.p, "f": definite_cost(d), "g": d.g}, _QRQP)
        p = ca.MX.sym("p", d.n_p)
        r = qp(p=p, lbg=d.lbg, ubg=d.ubg, lbx=d.lbz, ubx=d.ubz)
        functions.append(ca.Function(f"{pre}_qp", [p], [r["x"]], ["p"], ["z"]))
    keys = ("arg", "res", "iw", "w")
    m.maps_sizes.update({k: max(int(getattr(fn, f"sz_{k}")()) for fn in functions) for k in keys})
    _generate(functions, folder / f"{pre}_maps.c", f"{plan.name}_config.h")
    files = [f"{pre}_maps.c"]
    if plan.backend == "daqp":
        qp_c = warm_source(d, f"{pre}_qp", f"{pre}_qp_library_hash", digest, include="daqp/",
                           preamble='#include "daqp/rmpc_names.h"\n')
        (folder / f"{pre}_qp.c").write_text(qp_c)
        files.append(f"{pre}_qp.c")
    return files


#: DAQP's external functions, found in its sources (definitions at file scope that are not static)
_DEF = re.compile(r"^(?!static\b)(?:[A-Za-z_]\w*[\s*]+)+([A-Za-z_]\w*)\s*\([^;{]*\)\s*\{", re.M)


def _daqp_symbols(c_texts) -> set:
    out = set()
    for text in c_texts:
        text = re.sub(r"/\*.*?\*/", "", text, flags=re.S)
        text = re.sub(r"//[^\n]*", "", text)
        out |= set(_DEF.findall(text))
    return out


def _write_daqp(plan, folder: Path, sources, arena: str | None = None) -> list:
    """DAQP's sources into ``daqp/``: each .c file starts with the renaming header and the unused-
    parameter pragma, and takes malloc/free from the arena after its own includes. ``arena``: the
    arena's source (default: sized for the plan's members, ``_export_c.arena_source``)."""
    target = folder / "daqp"
    target.mkdir()
    texts = {p.name: p.read_text() for p in sources.c_files}
    for h in sources.headers:
        shutil.copy2(h, target / h.name)
    shutil.copy2(sources.license, target / "LICENSE")
    for fname, text in texts.items():
        lines = text.splitlines(keepends=True)
        last = max((i for i, ln in enumerate(lines) if ln.lstrip().startswith("#include")), default=-1)
        lines.insert(last + 1, '#include "rmpc_memory.h"\n')
        (target / fname).write_text(PRAGMA + '#include "rmpc_names.h"\n' + "".join(lines))
    C.write(target, {"rmpc_names.h": C.daqp_names_header(plan, _daqp_symbols(texts.values())),
                     "rmpc_memory.h": C.daqp_memory_header(plan)})
    C.write(folder, {f"{plan.name}_arena.c": arena if arena is not None else C.arena_source(plan)})
    return [f"{plan.name}_arena.c"] + [f"daqp/{f}" for f in texts]


def _reference(plan, build_dir: Path, interpreted: bool = False):
    """The Python solver the example must reproduce: for DAQP the real-time backend of the same
    declarations (``compile_solver``: the same C and the same working-set sequence, so the inputs
    agree to rounding), for qrqp the interpreted QPSolver; no fallback in either, as in C.
    (Algorithm 1's reference is its controller, given to ``export``: a runtime object, above
    this layer.)"""
    from ..solvers.bank import SolverBank
    from ..solvers.qp import QPSolver
    from .warm import compile_solver

    def make(d):
        if plan.backend == "daqp" and not interpreted:
            s = compile_solver(d, build_dir, fallback=None)
            s.reset()
            return s
        return QPSolver(d, fallback=None)

    return SolverBank([make(m.declaration) for m in plan.members], [m.label for m in plan.members])


def _record(ref, xs, labels, nu, params=None, starts=frozenset({0})):
    if isinstance(ref, BankController):  # sequences: the controller's own steps
        steps = []
        for i, x in enumerate(xs):
            if i in starts:  # a new episode: as <name>_reset() in C, the working sets too
                ref.reset()
                for s in ref.solvers + [ref.reconstruction]:
                    getattr(s, "reset", lambda: None)()
            steps.append(ref(x))
        oks = [(1 if s.source == "solver" else 5) if np.all(np.isfinite(s.u)) else 0 for s in steps]
        us = [np.asarray(s.u, float) if o else np.zeros(nu) for s, o in zip(steps, oks)]
        return np.array(oks), np.array(us), np.array([int(s.horizon) if o else 0 for s, o in zip(steps, oks)])
    oks, us, hs = [], [], []
    for i, x in enumerate(xs):
        sol = ref.solve(x, **(params[i] if params is not None else {}))
        ok = bool(sol.success)
        oks.append(int(ok))
        us.append(np.asarray(sol.u, float) if ok else np.zeros(nu))
        h = getattr(sol, "horizon", labels[0])
        hs.append(int(h) if ok and h is not None else 0)
    return np.array(oks), np.array(us), np.array(hs)


def _learned_parameters(plan, learner, trace):
    """The parameters of every step of the trace: the learner (a copy) updated by the recorded
    transitions, its predicted offsets (6.12) at each state."""
    import copy

    X, U = (np.atleast_2d(np.asarray(v, float)) for v in trace)
    if len(X) < len(U) or len(U) == 0:
        raise InvalidArgumentError(f"trace: {len(X)} states for {len(U)} inputs; give X (T+1, nx) and U (T, nu)")
    bad = ~np.all(np.isfinite(U), axis=1) | ~np.all(np.isfinite(X[: len(U)]), axis=1)
    U = U[: int(np.argmax(bad)) if bad.any() else len(U)]  # up to the first step without an input
    L = copy.deepcopy(learner)
    out = []
    for t in range(len(U)):
        if t > 0:
            L.update(X[t - 1], U[t - 1], X[t])
        out.append({plan.learner.parameter: L.predicted_offsets(plan.learner.horizon).ravel()})
    return X[: len(U)], U, out


def _write_example(plan, folder: Path, states, reference, build_dir: Path, learner=None, trace=None) -> dict:
    """example_data.h and example_main.c; returns how far the interpreted (cold) solvers' inputs
    are from the recorded ones (DAQP's tolerance: warm and cold active sets may stop apart)."""
    d = plan.first
    labels = [m.label for m in plan.members]
    params, applied, starts = None, None, frozenset({0})
    if learner is not None:
        xs, applied, params = _learned_parameters(plan, learner, trace)
    elif plan.rule == "shrinking" and states is not None and (np.ndim(states) == 3 or isinstance(states, list)):
        episodes = [np.atleast_2d(np.asarray(e, float)) for e in states]  # Algorithm 1: episodes of measurements
        starts = frozenset(np.cumsum([0] + [len(e) for e in episodes[:-1]]).tolist())
        xs = np.vstack(episodes)
    else:
        xs = (np.random.default_rng(0).uniform(-1, 1, (50, d.nx)) if states is None
              else np.atleast_2d(np.asarray(states, float)))
    oks, us, hs = _record(reference or _reference(plan, build_dir), xs, labels, d.nu, params, starts)
    C.write(folder, {"example_data.h": C.example_data(plan, xs, oks, us, hs, applied, starts if len(starts) > 1 else None),
                     "example_main.c": C.example_main(plan)})
    if reference is not None or plan.backend != "daqp":
        return {}
    oks_c, us_c, _ = _record(_reference(plan, build_dir, interpreted=True), xs, labels, d.nu, params, starts)
    both = (oks > 0) & (oks_c > 0)
    return {"interpreted_status_mismatches": int(np.sum(oks != oks_c)),
            "interpreted_max_abs_diff": float(np.max(np.abs(us[both] - us_c[both]), initial=0.0))}


def _run(cmd, cwd) -> subprocess.CompletedProcess:
    return run_process(cmd, cwd=cwd, capture_output=True, text=True)


def verify_export(folder, compiler: str = "gcc", single: bool = True) -> dict:
    """Copy the folder to a clean temporary directory, build the example there with only the C
    compiler (``-std=c99 -Wall -Wextra -Werror -pedantic``, no include or library path from
    Python or CasADi), run it, build and run the allocation-counting variant and (``single``) the
    float build: the ``host`` entry of export.json (cases, max_abs_diff, status_mismatches,
    horizon_mismatches, allocations_after_init, arena bytes, step_us; ``single``: the float
    build's max_abs_diff, status mismatches and step_us)."""
    folder = Path(folder).resolve()
    if shutil.which(compiler) is None:
        raise BackendError(f"compiler {compiler!r} not found")
    targets = ("example", "example_counted") + (("example_single",) if single else ())
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp) / folder.name
        shutil.copytree(folder, work)
        env = {"PATH": os.environ.get("PATH", "/usr/bin:/bin")}
        out = {}
        for target in targets:
            res = run_process(["make", "-s", target, f"CC={compiler}"], cwd=work, capture_output=True, text=True,
                                 env=env)
            if res.returncode != 0:
                raise BackendError(f"the exported {folder.name} did not build ({target}):\n{res.stderr[-3000:]}")
            if res.stderr.strip():
                raise BackendError(f"the exported {folder.name} built with warnings:\n{res.stderr[-3000:]}")
            run = _run([str(work / target)], work)
            try:
                out[target] = {**json.loads(run.stdout.strip().splitlines()[-1]), "exit_code": run.returncode}
            except (IndexError, json.JSONDecodeError) as exc:
                raise BackendError(f"the exported example printed no result: {run.stdout} {run.stderr}") from exc
    host = dict(out["example"])
    host["allocations_after_init"] = out["example_counted"]["allocations_after_init"]
    host["compiler"] = f"{compiler} " + next(ln.split("?=", 1)[1].strip() for ln in (folder / "Makefile").read_text()
                                             .splitlines() if ln.startswith("CFLAGS ?="))
    if (folder / "reference.json").exists():
        host.update(json.loads((folder / "reference.json").read_text()))
    if single:
        s = out["example_single"]
        host["single"] = {k: s[k] for k in ("max_abs_diff", "max_rel_diff", "status_mismatches", "horizon_mismatches",
                                            "step_us", "solved_step_us", "arena_bytes")}
    return host
