"""A self-contained C99 export of a nonlinear MPC's real-time iteration (``trajopt.RTIScheme``).

It lives beside the RTI, above ``codegen``, whose folder rules, C helpers and build files it uses:
``codegen.export(scheme, ...)`` reaches it through ``RTIScheme.export_folder`` (the
``codegen.SelfExporting`` protocol), so ``codegen`` imports nothing of ``trajopt``.

``export_rti(scheme, out_dir, name, records)`` writes ``out_dir/<name>/`` as ``codegen.export``
does for QPs: CasADi's generated C of the preparation (linearize and condense along the guess,
before the measurement) and of the feedback (the condensed QP by CasADi's generated ``qrqp``,
inline and static, and the full step), behind the API

* ``<name>_init()``: the guess at the declaration's initial guess; ``<name>_set_guess(z)``
  (e.g. a converged IPOPT solution);
* ``<name>_prepare(&in)``: the preparation at the current guess with the inputs' parameters;
* ``<name>_feedback(x, &out)``: the QP for the measured state, the input u_0 to apply and a
  status; the guess moves to the new iterate shifted one stage (``MPCInterface.shift``), as
  ``RTISolver.solve`` does;
* ``<name>_step(&in, &out)``: both, for a loop that does not split them.

The scheme's QP must be ``qrqp`` (DAQP's CasADi interface sets DAQP up at every call, on the
heap). The example replays ``RTISolver.record``'s samples (z̄, p, x, u_0): guess, prepare,
feedback, and checks u_0 (1e-7) and the time of each phase. Status codes as ``codegen.export``.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

import casadi as ca
import numpy as np

from ..codegen import _export_c as C
from ..codegen._folder import claim_folder, replace_folder
from ..codegen.compile import library_hash
from ..codegen.export import PRAGMA
from ..errors import CodegenUnsupportedError, InvalidArgumentError

__all__ = ["export_rti"]


def export_rti(scheme, out_dir, name: str | None = None, records=None, *, force: bool = False) -> Path:
    """Write the folder of ``scheme`` (an ``RTIScheme``; see the module docstring) with
    ``records`` (``RTISolver.record``'s samples) as its example; ``RTIScheme.export_folder`` is
    the entry point, which records samples itself when none are given."""
    if scheme.qp_solver != "qrqp":
        raise CodegenUnsupportedError("the RTI export solves its QP by CasADi's generated qrqp (static memory); "
                                      f"this scheme uses {scheme.qp_solver!r}: build RTIScheme(layout, qp_solver='qrqp')")
    recs = [r for r in (records or []) if len(r) == 4 and np.all(np.isfinite(r[3]))]
    if not recs:
        raise InvalidArgumentError("export_rti needs recorded samples for its example: set rti.record = [] on an "
                                   "RTISolver, run it, and pass records=rti.record (or states= to record at)")
    d = scheme.declaration
    name = C.c_name(name or f"{d.name}_rti")
    digest = library_hash(d, "export-rti-qrqp", {"regularization": scheme.regularization, "layout": "rti-v1"})
    folder = claim_folder(out_dir, name, digest, force)
    with tempfile.TemporaryDirectory(dir=out_dir) as tmp:
        tmp = Path(tmp) / name
        tmp.mkdir()
        sizes = _generate(scheme, name, tmp)
        plan = C.ExportPlan(name, [], "qrqp", "single", 0.0)
        C.write(tmp, {f"{name}_config.h": C.config_header(plan), f"{name}.h": _header(scheme, name, sizes),
                      f"{name}.c": _source(scheme, name, sizes), "example_data.h": _example_data(name, recs),
                      "example_main.c": _example_main(name)})
        # -O1: the condensing's long straight-line C builds several times faster than at -O2 and
        # runs as fast (as trajopt.compile_rti found)
        makefile, cmake = C.build_files(plan, [f"{name}.c", f"{name}_rti.c"], opt="-O1")
        C.write(tmp, {"Makefile": makefile, "CMakeLists.txt": cmake, "README.md": _readme(scheme, name, sizes)})
        return replace_folder(tmp, folder, digest)


def _renamed(fn: ca.Function, name: str) -> ca.Function:
    """``fn`` under another name, its body inlined (so no symbol of the old name is generated)."""
    args = fn.mx_in()
    return ca.Function(name, args, fn.call(args, True, False), fn.name_in(), fn.name_out())


def _generate(scheme, name: str, folder: Path) -> dict:
    prepare = _renamed(scheme.prepare_fn, f"{name}_prepare_fn")
    feedback = _renamed(scheme.feedback_fn, f"{name}_feedback_fn")
    cwd = os.getcwd()
    try:
        os.chdir(folder)
        cg = ca.CodeGenerator(f"{name}_rti.c", {"with_header": True, "casadi_int": "int"})
        cg.add(prepare)
        cg.add(feedback)
        cg.generate()
    finally:
        os.chdir(cwd)
    c_file = folder / f"{name}_rti.c"
    c_file.write_text(PRAGMA + f'#include "{name}_config.h"\n' + c_file.read_text())
    return {k: max(int(getattr(f, f"sz_{k}")()) for f in (prepare, feedback)) for k in ("arg", "res", "iw", "w")} | {
        "data": scheme.n_data}


def _header(scheme, name: str, sizes: dict) -> str:
    d, N = scheme.declaration, name.upper()
    fields = "\n".join(f"  {name}_real {pn}[{n}];  /* parameter {pn!r} */" for pn, _, n, _ in C.parameter_fields(d))
    return f"""/* {name}: the real-time iteration of a nonlinear MPC, exported by casadi_rmpc (C99, static memory). */
#ifndef {N}_H
#define {N}_H

#ifdef {N}_SINGLE_PRECISION
typedef float {name}_real;
#else
typedef double {name}_real;
#endif

#define {N}_NX {d.nx}
#define {N}_NU {d.nu}
#define {N}_NZ {d.n_z}  /* the NLP's variables: the guess */
#define {N}_NQ {scheme.nq}  /* the condensed QP's variables */
#define {N}_OK 0
#define {N}_FAILED 1
#define {N}_BAD_INPUT 3
#define {N}_INFEASIBLE 4

typedef struct {{
  {name}_real x[{N}_NX];  /* the measured state (used by step; prepare ignores it) */
{fields}
}} {name}_inputs;

typedef struct {{
  {name}_real u[{N}_NU];  /* u_0 of the new iterate, or the last good input after a fault */
  {name}_real x0_violation;  /* how far x is outside x_0's bounds (0 inside) */
  int status;
}} {name}_outputs;

int {name}_init(void);
void {name}_default_inputs({name}_inputs* in);
void {name}_set_guess(const {name}_real* z);
const {name}_real* {name}_guess(void);
int {name}_prepare(const {name}_inputs* in);
int {name}_feedback(const {name}_real* x, {name}_outputs* out);
int {name}_step(const {name}_inputs* in, {name}_outputs* out);
unsigned long {name}_arena_used(void);
unsigned long {name}_arena_bytes(void);

#endif
"""


def _source(scheme, name: str, sizes: dict) -> str:
    d, N = scheme.declaration, name.upper()
    params = C.parameter_fields(d)
    defaults = d.pack()
    sx = d.state_slice
    sv = d.mpc.state_variable
    lo, hi = d.lbz[sv], d.ubz[sv]
    packs = "\n".join(f"  for (i = 0; i < {n}; ++i) p[{o} + i] = in->{pn}[i];" for pn, o, n, _ in params)
    finite = "\n".join(f"  for (i = 0; i < {n}; ++i) ok = ok && isfinite(in->{pn}[i]);" for pn, _, n, _ in params)
    sets = "\n".join(f"  for (i = 0; i < {n}; ++i) in->{pn}[i] = P_DEFAULT[{o} + i];" for pn, o, n, _ in params)
    return f"""/* {name}: prepare / feedback of the real-time iteration (see {name}.h and README.md). */
#include "{name}_config.h"
#include <math.h>
#include <string.h>

#include "{name}.h"
#include "{name}_rti.h"

#define NP {d.n_p}
#define NDATA {sizes["data"]}
static const {name}_real P_DEFAULT[NP] = {C.c_array(defaults)};
static const {name}_real Z_INIT[{N}_NZ] = {C.c_array(d.z_init)};
static const int SHIFT[{N}_NZ] = {{{", ".join(str(int(i)) for i in scheme.shift)}}};
static const {name}_real X0_LO[{N}_NX] = {C.c_array(lo)};
static const {name}_real X0_HI[{N}_NX] = {C.c_array(hi)};

static casadi_int iwork[{max(sizes["iw"], 1)}];
static casadi_real rwork[{max(sizes["w"], 1)}];
static const casadi_real* arg[{max(sizes["arg"], 3)}];
static casadi_real* res[{max(sizes["res"], 6)}];
static {name}_real zbar[{N}_NZ], znew[{N}_NZ], p[NP], data[NDATA > 0 ? NDATA : 1], u_last[{N}_NU];
static int prepared = 0;

int {name}_init(void) {{
  memcpy(zbar, Z_INIT, sizeof zbar);
  memcpy(p, P_DEFAULT, sizeof p);
  memset(u_last, 0, sizeof u_last);
  prepared = 0;
  return 0;
}}

void {name}_default_inputs({name}_inputs* in) {{
  int i;
  for (i = 0; i < {N}_NX; ++i) in->x[i] = 0;
{sets}
  (void)i;
}}

void {name}_set_guess(const {name}_real* z) {{
  memcpy(zbar, z, sizeof zbar);
  prepared = 0;
}}

const {name}_real* {name}_guess(void) {{ return zbar; }}

unsigned long {name}_arena_used(void) {{ return 0; }}
unsigned long {name}_arena_bytes(void) {{ return 0; }}

int {name}_prepare(const {name}_inputs* in) {{
  int i, ok = 1;
  (void)in;
{finite}
  if (!ok) return {N}_BAD_INPUT;
  /* the state slot keeps the last measurement, as RTISolver does */
  {{ {name}_real keep[{N}_NX];
    for (i = 0; i < {N}_NX; ++i) keep[i] = p[{sx.start} + i];
    memcpy(p, P_DEFAULT, sizeof p);
{packs}
    for (i = 0; i < {N}_NX; ++i) p[{sx.start} + i] = keep[i]; }}
  arg[0] = zbar;
  arg[1] = p;
  res[0] = data;
  if ({name}_prepare_fn(arg, res, iwork, rwork, 0) != 0) return {N}_FAILED;
  prepared = 1;
  return {N}_OK;
}}

static int keep_last({name}_outputs* out, int status) {{
  memcpy(out->u, u_last, sizeof u_last);
  return out->status = status;
}}

int {name}_feedback(const {name}_real* x, {name}_outputs* out) {{
  {name}_real u0[{N}_NU], viol = 0;
  int i, ok = 1;
  for (i = 0; i < {N}_NX; ++i) ok = ok && isfinite(x[i]);
  out->x0_violation = 0;
  if (!ok) return keep_last(out, {N}_BAD_INPUT);
  for (i = 0; i < {N}_NX; ++i) {{
    if (X0_LO[i] - x[i] > viol) viol = X0_LO[i] - x[i];
    if (x[i] - X0_HI[i] > viol) viol = x[i] - X0_HI[i];
  }}
  out->x0_violation = viol;
  if (viol > 1e-9) {{ prepared = 0; return keep_last(out, {N}_INFEASIBLE); }}
  if (!prepared) return keep_last(out, {N}_FAILED);  /* call prepare first */
  arg[0] = data;
  arg[1] = zbar;
  arg[2] = x;
  res[0] = u0;
  res[1] = znew;
  res[2] = res[3] = res[4] = 0;
  res[5] = &viol;
  prepared = 0;
  for (i = 0; i < {N}_NX; ++i) p[{sx.start} + i] = x[i];
  if ({name}_feedback_fn(arg, res, iwork, rwork, 0) != 0) return keep_last(out, {N}_FAILED);
  for (i = 0; i < {N}_NZ; ++i) zbar[i] = znew[SHIFT[i]];  /* the next sample's guess: one stage on */
  memcpy(out->u, u0, sizeof u0);
  memcpy(u_last, u0, sizeof u0);
  return out->status = {N}_OK;
}}

int {name}_step(const {name}_inputs* in, {name}_outputs* out) {{
  int st = {name}_prepare(in);
  if (st != {N}_OK) return keep_last(out, st);
  return {name}_feedback(in->x, out);
}}
"""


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
    N = name.upper()
    return f"""/* Example: replay the recorded samples (guess, prepare, feedback), check u_0 against Python's
 * (1e-7; float: reported), time the phases, print one JSON line; exit 0 when all match. The
 * parameters are the recorded p's (set through the inputs at their declared defaults here). */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <time.h>

#include "{name}.h"
#include "example_data.h"

{C.example_prelude(N)}int main(void) {{
  {name}_inputs in;
  {name}_outputs out;
  static double tp[EXAMPLE_CASES * EXAMPLE_REPEATS], tf[EXAMPLE_CASES * EXAMPLE_REPEATS], ts[EXAMPLE_CASES * EXAMPLE_REPEATS];
  static {name}_real z[{N}_NZ], x[{N}_NX];
  long c, nt = 0, mismatches = 0;
  int r, j;
  double maxdiff = 0.0;
  {name}_init();
#ifdef COUNT_ALLOCATIONS
  allocations = 0;
#endif
  {name}_default_inputs(&in);
  for (r = 0; r < EXAMPLE_REPEATS; ++r) {{
    for (c = 0; c < EXAMPLE_CASES; ++c, ++nt) {{
      double t0, t1, t2;
      for (j = 0; j < {N}_NZ; ++j) z[j] = ({name}_real)EXAMPLE_Z[c][j];
      for (j = 0; j < {N}_NX; ++j) x[j] = in.x[j] = ({name}_real)EXAMPLE_X[c][j];
      {name}_set_guess(z);
      t0 = now_us();
      {name}_prepare(&in);
      t1 = now_us();
      {name}_feedback(x, &out);
      t2 = now_us();
      tp[nt] = t1 - t0;
      tf[nt] = t2 - t1;
      ts[nt] = t2 - t0;
      if (out.status != {N}_OK) {{ ++mismatches; continue; }}
      for (j = 0; j < {N}_NU; ++j) maxdiff = fmax(maxdiff, fabs((double)out.u[j] - EXAMPLE_U[c][j]));
    }}
  }}
  for (j = 0; j < {N}_NX; ++j) x[j] = NAN;
  {name}_feedback(x, &out);
  if (out.status != {N}_BAD_INPUT || !isfinite((double)out.u[0])) ++mismatches;
  qsort(tp, nt, sizeof(double), cmp);
  qsort(tf, nt, sizeof(double), cmp);
  qsort(ts, nt, sizeof(double), cmp);
  printf("{{\\"cases\\": %d, \\"status_mismatches\\": %ld, \\"horizon_mismatches\\": 0, \\"max_abs_diff\\": %.3e, "
         "\\"allocations_after_init\\": %ld, \\"arena_used\\": 0, \\"arena_bytes\\": 0, "
         "\\"step_us\\": {{\\"median\\": %.3f, \\"p99\\": %.3f, \\"max\\": %.3f}}, "
         "\\"solved_step_us\\": {{\\"steps\\": %ld, \\"median\\": %.3f, \\"p99\\": %.3f}}, "
         "\\"prepare_us\\": {{\\"median\\": %.3f, \\"p99\\": %.3f}}, \\"feedback_us\\": {{\\"median\\": %.3f, \\"p99\\": %.3f}}}}\\n",
         EXAMPLE_CASES, mismatches / EXAMPLE_REPEATS, maxdiff, allocations, ts[nt / 2], ts[(long)(0.99 * (nt - 1))],
         ts[nt - 1], nt, ts[nt / 2], ts[(long)(0.99 * (nt - 1))], tp[nt / 2], tp[(long)(0.99 * (nt - 1))], tf[nt / 2],
         tf[(long)(0.99 * (nt - 1))]);
  return (mismatches == 0 && maxdiff <= EXAMPLE_TOL) ? 0 : 1;
}}
"""


def _readme(scheme, name: str, sizes: dict) -> str:
    d, N = scheme.declaration, name.upper()
    return f"""# {name}: an exported nonlinear MPC (real-time iteration)

Generated by `casadi_rmpc.trajopt.export_rti` from `{d.name}` ({d.n_z} NLP variables; condensed QP:
{scheme.nq} variables, {scheme.m} rows, solved by CasADi's generated qrqp). Self-contained C99.

```
make && ./example      # replays recorded samples, checks u_0 against Python's, prints JSON
```

```c
{name}_inputs in;  {name}_outputs out;
{name}_init();  {name}_default_inputs(&in);
{name}_set_guess(z_ipopt);            /* optional: a converged solution to start from */
for (;;) {{
  {name}_prepare(&in);                /* before the measurement */
  read_state(in.x);
  {name}_feedback(in.x, &out);        /* after it: one QP; apply out.u at once */
}}
```

Status: `{N}_OK`, `{N}_FAILED` (the QP failed, or feedback without prepare), `{N}_BAD_INPUT`,
`{N}_INFEASIBLE` (x outside x_0's bounds). After a fault `out.u` is the last good input. No
heap: CasADi's work arrays ({sizes["w"]} reals, {sizes["iw"]} ints) and the guess are static.
"""
