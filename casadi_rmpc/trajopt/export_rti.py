"""A self-contained C99 export of a nonlinear MPC's real-time iteration (``trajopt.RTIScheme``).

It lives beside the RTI, above ``codegen``, whose folder rules, C helpers and build files it uses:
``codegen.export(scheme, ...)`` reaches it through ``RTIScheme.export_folder`` (the
``codegen.SelfExporting`` protocol), so ``codegen`` imports nothing of ``trajopt``.

``export_rti(scheme, out_dir, name, records)`` writes ``out_dir/<name>/`` as ``codegen.export``
does for QPs: CasADi's generated C of the preparation (linearize and condense along the guess,
before the measurement) and of the feedback, behind the API

* ``<name>_init()``: the guess at the declaration's initial guess; ``<name>_set_guess(z)``
  (e.g. a converged IPOPT solution);
* ``<name>_prepare(&in)``: the preparation at the current guess with the inputs' parameters
  (with DAQP also the factorization of the condensed QP's H and A, which do not depend on x);
* ``<name>_feedback(x, &out)``: the QP for the measured state, the input u_0 to apply and a
  status; the guess moves to the new iterate shifted one stage (``MPCInterface.shift``), as
  ``RTISolver.solve`` does (with DAQP the whole step is computed by the next ``prepare`` or
  ``guess``: the feedback computes u_0's rows only, ``RTIScheme.first_input_function``);
* ``<name>_step(&in, &out)``: both, for a loop that does not split them.

The feedback's QP (``EXPORT_QP_SOLVERS``): with ``RTIScheme(layout)`` (DAQP) the generated C gives
the condensed QP's data, u_0 and the step from its solution, and DAQP's own C (``daqp/``, as a QP export
ships it; its workspace in a static arena) solves it from a cold start at every sample, as the host
RTI's CasADi DAQP does: the same answers in double, and float keeps every status (DAQP with the
tolerances float reaches, ``rti_qp_daqp.in.c``). With ``qp_solver="qrqp"`` CasADi's generated qrqp
runs inline (no solver sources at all; its float build loses statuses). The example replays
``RTISolver.record``'s samples (z̄, p, x, u_0): guess, prepare, feedback, and checks u_0 (1e-7)
and the time of each phase. Status codes as ``codegen.export``.
"""

from __future__ import annotations

import dataclasses
import os
import re
import tempfile
from pathlib import Path

import casadi as ca
import numpy as np

from ..codegen import _export_c as C
from ..codegen._folder import claim_folder, replace_folder
from ..codegen._templates import render
from ..codegen.compile import library_hash
from ..codegen.cortex_m4 import DEFAULT_PART, part_of, runner_files
from ..codegen.daqp_sources import daqp_sources
from ..codegen.export import PRAGMA, _write_daqp
from ..errors import CodegenUnsupportedError, InvalidArgumentError

__all__ = ["export_rti", "FLOAT_QRQP_OPTIONS", "EXPORT_QP_SOLVERS"]

#: the feedback QP's solvers of the export: DAQP's own C (default: it keeps float's statuses), or
#: CasADi's generated qrqp inline (no library at all)
EXPORT_QP_SOLVERS = ("daqp", "qrqp")

#: qrqp's tolerances in the float build (its defaults, 1e-8, are below float's epsilon: the
#: cart-pole RTI lost all 30 samples, 15 with these). The qrqp backend of a QP export loses every
#: float status with or without them (its generated factorization fails in float): DAQP serves there.
FLOAT_QRQP_OPTIONS = {"constr_viol_tol": 1e-5, "dual_inf_tol": 1e-5}


def export_rti(scheme, out_dir, name: str | None = None, records=None, *, force: bool = False,
               part=DEFAULT_PART) -> Path:
    """Write the folder of ``scheme`` (an ``RTIScheme``; see the module docstring) with
    ``records`` (``RTISolver.record``'s samples) as its example; ``RTIScheme.export_folder`` is
    the entry point, which records samples itself when none are given. ``part``: the Cortex-M4F
    of the bare-metal runner (``codegen.cortex_m4``)."""
    part = part_of(part)
    if scheme.qp_solver not in EXPORT_QP_SOLVERS:
        raise CodegenUnsupportedError(f"the RTI export solves its QP by {' or '.join(EXPORT_QP_SOLVERS)}; this scheme "
                                      f"uses {scheme.qp_solver!r}: build RTIScheme(layout, qp_solver='daqp')")
    recs = [r for r in (records or []) if len(r) == 4 and np.all(np.isfinite(r[3]))]
    if not recs:
        raise InvalidArgumentError("export_rti needs recorded samples for its example: set rti.record = [] on an "
                                   "RTISolver, run it, and pass records=rti.record (or states= to record at)")
    d = scheme.declaration
    name = C.c_name(name or f"{d.name}_rti")
    digest = library_hash(d, f"export-rti-{scheme.qp_solver}", {"regularization": scheme.regularization,
                                                                "layout": "rti-v6", "part": dataclasses.asdict(part)})
    folder = claim_folder(out_dir, name, digest, force)
    with tempfile.TemporaryDirectory(dir=out_dir) as tmp:
        tmp = Path(tmp) / name
        tmp.mkdir()
        sizes = _generate(scheme, name, tmp)
        plan = C.ExportPlan(name, [], scheme.qp_solver, "single", 0.0)
        sources = [f"{name}.c", f"{name}_rti.c"]
        if scheme.qp_solver == "daqp":  # DAQP's own C, its workspace in a static arena sized for the QP
            arena = render("export_arena.in.c", name=name, need=f"NEED({scheme.nq}, {scheme.nq + scheme.m})")
            sources += _write_daqp(plan, tmp, daqp_sources(), arena)
        C.write(tmp, {f"{name}_config.h": C.config_header(plan), f"{name}.h": _header(scheme, name, sizes),
                      f"{name}.c": _source(scheme, name, sizes), f"{name}_rti_data.h": _data_header(scheme, name, sizes),
                      "example_data.h": _example_data(name, recs), "example_main.c": _example_main(name),
                      "example_prelude.h": C.example_prelude(name.upper())})
        C.write(tmp, runner_files(part))  # m4/: the bare-metal runner
        makefile, cmake = C.build_files(plan, sources)
        C.write(tmp, {"Makefile": makefile, "CMakeLists.txt": cmake, "README.md": _readme(scheme, name, sizes)})
        return replace_folder(tmp, folder, digest)


def _renamed(fn: ca.Function, name: str) -> ca.Function:
    """``fn`` under another name, its body inlined (so no symbol of the old name is generated)."""
    args = fn.mx_in()
    return ca.Function(name, args, fn.call(args, True, False), fn.name_in(), fn.name_out())


def _generate(scheme, name: str, folder: Path) -> dict:
    """CasADi's C of the preparation and of the feedback: for qrqp the whole feedback (its QP
    inline) in double and with float's tolerances; for DAQP the QP's data and the step from its
    solution, around DAQP's own C (``rti_qp_daqp.in.c``)."""
    # the condensing as loops over the stages (RTIScheme.prepare_loops_function): the straight-line
    # products of the host library took 711 KB of a Cortex-M4's flash and 3 minutes to build
    fns = [_renamed(scheme.prepare_loops_function(), f"{name}_prepare_fn")]
    if scheme.qp_solver == "daqp":
        fns += [scheme.qp_data_function(f"{name}_qp_data_fn"), scheme.first_input_function(f"{name}_u0_fn"),
                scheme.recover_function(f"{name}_recover_fn")]
    else:
        fns += [_renamed(scheme.feedback_fn, f"{name}_feedback_fn"),
                _renamed(scheme.feedback_function(FLOAT_QRQP_OPTIONS), f"{name}_feedback_fn_single")]
    cwd = os.getcwd()
    try:
        os.chdir(folder)
        cg = ca.CodeGenerator(f"{name}_rti.c", {"with_header": True, "casadi_int": "int"})
        for fn in fns:
            cg.add(fn)
        cg.generate()
    finally:
        os.chdir(cwd)
    c_file = folder / f"{name}_rti.c"
    c_file.write_text(PRAGMA + f'#include "{name}_config.h"\n' + _float_math(name) + _typed_literals(c_file.read_text()))
    return {k: max(int(getattr(f, f"sz_{k}")()) for f in fns) for k in ("arg", "res", "iw", "w")} | {
        "data": scheme.n_data}


#: the <math.h> functions CasADi's generated C calls, by their float names in a float build
_MATH = ("sin", "cos", "tan", "asin", "acos", "atan", "atan2", "sinh", "cosh", "tanh", "exp", "log", "sqrt", "pow",
         "fabs", "floor", "ceil", "fmod", "fmin", "fmax", "erf", "copysign", "log1p", "expm1")
#: a floating literal of the generated C (CasADi writes 1.0000000000000000e-08, 0., 2.)
_LITERAL = re.compile(r"(?<![\w.])(\d+\.\d*(?:[eE][-+]?\d+)?|\d+[eE][-+]?\d+)(?![\w.])")


def _float_math(name: str) -> str:
    """In a float build, the generated C's sin(x), sqrt(x), ... call sinf, sqrtf: on a Cortex-M4F
    a double function is software (about 1500 instructions for a sine), and the cart-pole's
    preparation spent most of its 600 000 instructions in 320 of them."""
    lines = "\n".join(f"#define {f}(...) {f}f(__VA_ARGS__)" for f in _MATH)
    return f"#include <math.h>\n#ifdef {name.upper()}_SINGLE_PRECISION\n{lines}\n#endif\n"


def _typed_literals(text: str) -> str:
    """Every floating literal of the generated C as a casadi_real (a float in a float build: an
    untyped 1e-08 makes its product a double one, in software on a Cortex-M4F)."""
    return _LITERAL.sub(lambda m: f"((casadi_real){m.group(1)})", text)


def _header(scheme, name: str, sizes: dict) -> str:
    d = scheme.declaration
    fields = "\n".join(f"  {name}_real {pn}[{n}];  /* parameter {pn!r} */" for pn, _, n, _ in C.parameter_fields(d))
    return render("rti_api.in.h", name=name, N=name.upper(), top=C.header_top(name, d.nx, d.nu), nz=d.n_z,
                  nq=scheme.nq, fields=fields)


def _source(scheme, name: str, sizes: dict) -> str:
    solve = render(f"rti_qp_{scheme.qp_solver}.in.c", name=name, N=name.upper())
    return render("rti_api.in.c", name=name, N=name.upper(), qp_solve=solve)


def _data_header(scheme, name: str, sizes: dict) -> str:
    """The constants of one export (sizes, defaults, guess, shift, x_0's bounds) and its named
    inputs' packing, one line per parameter: what ``rti_api.in.c`` includes."""
    d, N = scheme.declaration, name.upper()
    params = C.parameter_fields(d)
    sv = d.mpc.state_variable

    def macro(head, lines):
        return f"#define {N}_{head} " + (" \\\n  ".join(lines) if lines else "do {} while (0)") + "\n"

    return "".join([
        f"/* {name}: the constants of its real-time iteration (written by trajopt.export_rti) */\n",
        f"#define {N}_NP {d.n_p}\n#define {N}_NDATA {sizes['data']}\n#define {N}_STATE_START {d.state_slice.start}\n",
        f"#define {N}_IW {max(sizes['iw'], 1)}\n#define {N}_W {max(sizes['w'], 1)}\n",
        f"#define {N}_ARG {max(sizes['arg'], 4)}\n#define {N}_RES {max(sizes['res'], 7)}\n",
        f"#define {N}_NA {scheme.m}  /* the condensed QP's rows */\n",
        f"static const {name}_real P_DEFAULT[{N}_NP] = {C.c_array(d.pack())};\n",
        f"static const {name}_real Z_INIT[{N}_NZ] = {C.c_array(d.z_init)};\n",
        f"static const int SHIFT[{N}_NZ] = {{{', '.join(str(int(i)) for i in scheme.shift)}}};\n",
        f"static const {name}_real X0_LO[{N}_NX] = {C.c_array(d.lbz[sv])};\n",
        f"static const {name}_real X0_HI[{N}_NX] = {C.c_array(d.ubz[sv])};\n",
        macro("SET_DEFAULTS(in)", [f"for (i = 0; i < {n}; ++i) (in)->{pn}[i] = P_DEFAULT[{o} + i];"
                                   for pn, o, n, _ in params]),
        macro("CHECK_FINITE(in, ok)", [f"for (i = 0; i < {n}; ++i) (ok) = (ok) && isfinite((in)->{pn}[i]);"
                                       for pn, _, n, _ in params]),
        macro("PACK(in, p)", [f"for (i = 0; i < {n}; ++i) (p)[{o} + i] = (in)->{pn}[i];" for pn, o, n, _ in params]),
    ])


def _example_data(name: str, recs) -> str:
    z, p, x, u = (np.array([r[i] for r in recs]) for i in range(4))
    N = name.upper()
    return f"""/* Recorded by RTISolver.record: per sample the guess z̄, the parameters p, the state x, u_0. */
#define EXAMPLE_CASES {len(recs)}
#define EXAMPLE_REPEATS 5
#define EXAMPLE_NP {p.shape[1]}
static const double EXAMPLE_Z[EXAMPLE_CASES][{N}_NZ] = {{{", ".join(C.c_array(v) for v in z)}}};
static const double EXAMPLE_P[EXAMPLE_CASES][EXAMPLE_NP] = {{{", ".join(C.c_array(v) for v in p)}}};
static const double EXAMPLE_X[EXAMPLE_CASES][{N}_NX] = {{{", ".join(C.c_array(v) for v in x)}}};
static const double EXAMPLE_U[EXAMPLE_CASES][{N}_NU] = {{{", ".join(C.c_array(v) for v in u)}}};
"""


def _example_main(name: str) -> str:
    return render("rti_example_main.in.c", name=name, N=name.upper())


def _readme(scheme, name: str, sizes: dict) -> str:
    d, N = scheme.declaration, name.upper()
    solver = ("DAQP 0.5.1's own C (D. Arnström, MIT licence: `daqp/LICENSE`), its workspace in the static arena of "
              f"`{name}_arena.c`" if scheme.qp_solver == "daqp" else "CasADi's generated qrqp, inline")
    return f"""# {name}: an exported nonlinear MPC (real-time iteration)

Generated by `casadi_rmpc.trajopt.export_rti` from `{d.name}` ({d.n_z} NLP variables; condensed QP:
{scheme.nq} variables, {scheme.m} rows, solved by {solver}). Self-contained C99.

```
make && ./example      # replays recorded samples, checks u_0 against Python's, prints JSON
```

```c
{name}_inputs in;  {name}_outputs out;
{name}_init();  {name}_default_inputs(&in);
{name}_set_guess(z_ipopt);            /* optional: a converged solution to start from */
for (;;) {{
  {name}_prepare(&in);                /* before the measurement (with DAQP: its factorization too) */
  read_state(in.x);
  {name}_feedback(in.x, &out);        /* after it: one QP; apply out.u at once */
}}
```

Status: `{N}_OK`, `{N}_FAILED` (the QP failed, or feedback without prepare), `{N}_BAD_INPUT`,
`{N}_INFEASIBLE` (x outside x_0's bounds). After a fault `out.u` is the last good input. No
heap: CasADi's work arrays ({sizes["w"]} reals, {sizes["iw"]} ints), the QP's data and the guess are static.
"""
