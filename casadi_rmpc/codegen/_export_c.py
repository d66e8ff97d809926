"""The C text of an exported controller (``codegen.export``): its API header, the step that packs
parameters, solves every member and applies the selection rule, the static arena DAQP allocates
from, the renaming of DAQP's symbols, the example and the build files.

Everything here is string generation from an ``ExportPlan`` (what ``export`` decided); the
numerical content (the QP data, the maps) comes from ``warm.warm_source`` and CasADi."""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import DimensionError
from ._templates import render
from .warm import FLOAT_RESIDUAL_TOL, daqp_constraints

_INF = 1e300  # a bound of ±inf in the certificate's constants


def c_name(name: str) -> str:
    c = re.sub(r"[^A-Za-z0-9_]", "_", name)
    if not c or c[0].isdigit():
        c = "c_" + c
    return c


def c_array(values, fmt="%.17g") -> str:
    vals = [(_INF if v == np.inf else -_INF if v == -np.inf else v) for v in np.asarray(values, float).ravel()]
    return "{" + ", ".join(fmt % v for v in vals) + "}" if vals else "{0}"


@dataclass
class Member:
    """One declaration of the controller: ``prefix`` of its C symbols, its parameter layout."""

    declaration: object
    prefix: str
    label: int
    maps_sizes: dict  # sz_arg, sz_res, sz_iw, sz_w of its CasADi functions (maps; qrqp's QP too)
    cuts: tuple | None = None  # (C, h): c_i'x <= h_i holds wherever the member is feasible

    @property
    def params(self):
        """(C name, offset, size) of every parameter but the measured state, in p's order."""
        return [(pn, o, n) for pn, o, n, _ in parameter_fields(self.declaration)]


def parameter_fields(d) -> list:
    """(C name, offset in p, size, default) of every parameter of ``d`` but the measured state, in
    p's order: the fields of an exported controller's inputs struct."""
    state = d.mpc.state_parameter
    return [(c_name(n), sl.start, sl.stop - sl.start, np.asarray(default, float).ravel())
            for n, (sl, default) in sorted(d.parameters.items(), key=lambda kv: kv[1][0].start) if n != state]


@dataclass
class ExportPlan:
    name: str
    members: list
    backend: str  # "daqp" or "qrqp"
    rule: str  # "single" or "cheapest" (3.9)
    residual_tol: float
    learner: object = None  # OffsetLearnerPlan: Ch. 6's set update in C
    reconstruction: object = None  # Member of formulations.disturbance_reconstruction (rule "shrinking")

    @property
    def N(self) -> str:
        return self.name.upper()

    @property
    def first(self):
        return self.members[0].declaration

    def inputs(self) -> list:
        """(C name, size, default) of the inputs struct's parameter fields: the union over members."""
        seen = {}
        for m in self.members:
            for cn, _, size, default in parameter_fields(m.declaration):
                if cn in seen and seen[cn][0] != size:
                    raise DimensionError(f"parameter {cn!r} has size {seen[cn][0]} in one member and {size} in another")
                seen.setdefault(cn, (size, default))
        return [(n, s, dft) for n, (s, dft) in seen.items()]

    def work_sizes(self) -> dict:
        keys = ("arg", "res", "iw", "w")
        ms = self.members + ([self.reconstruction] if self.reconstruction is not None else [])
        return {k: max([m.maps_sizes[k] for m in ms] + [2 if k in ("arg", "res") else 1]) for k in keys}


# --------------------------------------------------------------------------- config and DAQP glue
def config_header(plan: ExportPlan) -> str:
    """The folder's build configuration (``codegen/export_config.in.h``): float or double."""
    return render("export_config.in.h", name=plan.name, N=plan.N)


def daqp_names_header(plan: ExportPlan, symbols) -> str:
    """DAQP's external symbols renamed with the controller's prefix (``export_daqp_names.in.h``)."""
    lines = "\n".join(f"#define {s} {plan.name}_daqp_{s}" for s in sorted(symbols))
    return render("export_daqp_names.in.h", name=plan.name, N=plan.N, lines=lines)


def daqp_memory_header(plan: ExportPlan) -> str:
    """DAQP's malloc and free served by the static arena (``export_daqp_memory.in.h``)."""
    return render("export_daqp_memory.in.h", name=plan.name, N=plan.N)


def arena_source(plan: ExportPlan) -> str:
    """The arena: the bytes DAQP's setup_daqp allocates for each member (api.c of DAQP 0.5.1: the
    settings, the iterates of allocate_daqp_workspace, the LDP of setup_daqp_ldp; no soft or
    binary constraints), each block rounded to 8 bytes; m counts the constraints DAQP is given
    (``warm.daqp_constraints``)."""
    qps = plan.members + ([plan.reconstruction] if plan.reconstruction is not None else [])
    need = " + \\\n  ".join(f"NEED({m.declaration.n_z}, {daqp_constraints(m.declaration)})" for m in qps)
    return render("export_arena.in.c", name=plan.name, need=need)


# --------------------------------------------------------------------------- the API
def api_header(plan: ExportPlan) -> str:
    N, name = plan.N, plan.name
    d = plan.first
    fields = "\n".join(f"  {name}_real {pn}[{n}];  /* parameter {pn!r} */" for pn, n, _ in plan.inputs())
    nz_max = max(m.declaration.n_z for m in plan.members)
    labels = ", ".join(str(m.label) for m in plan.members)
    extra = learner_header(plan) if plan.learner is not None else ""
    if plan.rule == "shrinking":
        extra += ("/* Algorithm 1: transitions the least-norm reconstruction could not explain within W (a model "
                  f"mismatch). */\nlong {name}_model_mismatches(void);\n")
    return render("export_api.in.h", name=name, N=N, top=header_top(name, d.nx, d.nu), members=len(plan.members),
                  labels=labels, nz_max=nz_max, fields=fields, extra=extra)


def header_top(name: str, nx: int, nu: int) -> str:
    """The include guard, the real type and the sizes every exported API header opens with."""
    return render("export_header_top.in.h", name=name, N=name.upper(), nx=nx, nu=nu)


def _member_block(plan: ExportPlan, m: Member) -> str:
    """The static data and solve function of one member."""
    d, P = m.declaration, m.prefix.upper()
    defaults = np.zeros(d.n_p)
    for sl, default in d.parameters.values():
        defaults[sl] = default
    sx = d.state_slice
    packs = "\n".join(f"  for (i = 0; i < {n}; ++i) p[{o} + i] = in->{pn}[i];" for pn, o, n in m.params)
    policy = ""
    if plan.rule == "shrinking":  # the plan's ū and M_kj, stored for the backup (4.15)
        policy = render("export_member_policy.in.c", N=plan.N, prefix=m.prefix)
    if m.cuts is not None:
        Cm, hm = m.cuts
        cut_data = render("export_member_cuts.in.c", P=P, ncut=len(hm), plan_name=plan.name, d_nx=d.nx,
                          cut_c=", ".join(c_array(c) for c in Cm), cut_h=c_array(hm))
        qp_reset = (f"        {m.prefix}_qp_reset();  /* as after DAQP's own infeasible exit: next solve cold */\n"
                    if plan.backend == "daqp" else "")
        reject = render("export_member_reject.in.c", P=P, plan_name=plan.name, d_nx=d.nx, qp_reset=qp_reset, N=plan.N)
    else:
        cut_data, reject = "", ""
    if plan.backend == "daqp":
        solve = render("export_member_solve_daqp.in.c", m_prefix=m.prefix, plan_N=plan.N)
        ok_flag = "flag == 1 || flag == 2"
        extra_decl = f"  {plan.name}_real gq[{max(d.n_g, 1)}], obj;\n  int iters;\n"
        infeasible = f"  if (flag == -1) return {plan.N}_INFEASIBLE;  /* DAQP's dual certificate */\n"
    else:
        solve = render("export_member_solve_qrqp.in.c", m_prefix=m.prefix)
        ok_flag = "flag == 0"
        extra_decl = ""
        infeasible = ""
    return render("export_member.in.c", m_label=m.label, d_name=d.name, d_n_z=d.n_z, d_n_g=d.n_g, P=P, d_n_p=d.n_p,
                  plan_name=plan.name, defaults=c_array(defaults), lbz=c_array(d.lbz), ubz=c_array(d.ubz),
                  lbg=c_array(d.lbg), ubg=c_array(d.ubg), cut_data=cut_data, m_prefix=m.prefix,
                  infeasible=infeasible, ok_flag=ok_flag, plan_N=plan.N, extra_decl=extra_decl,
                  reject=reject, sx_start=sx.start, packs=packs, solve=solve, policy=policy)


def api_source(plan: ExportPlan) -> str:
    N, name = plan.N, plan.name
    inputs = plan.inputs()
    sets = "\n".join(f"  {{ static const {name}_real v[{n}] = {c_array(dft)};\n"
                     f"    for (i = 0; i < {n}; ++i) in->{pn}[i] = v[i]; }}" for pn, n, dft in inputs)
    finite = "\n".join(f"  for (i = 0; i < {n}; ++i) ok = ok && isfinite(in->{pn}[i]);" for pn, n, _ in inputs)
    same = "\n".join(f"  for (i = 0; i < {n}; ++i) same = same && in->{pn}[i] == d.{pn}[i];" for pn, n, _ in inputs)
    ws = plan.work_sizes()
    if plan.backend == "daqp":
        decls = "\n".join(render("export_member_decls_daqp.in.c", m_prefix=m.prefix, name=name, N=N)
                          for m in plan.members)
        qps = plan.members + ([plan.reconstruction] if plan.reconstruction is not None else [])
        init = "\n".join(f"  if ({m.prefix}_qp_init() < 0) return -1;" for m in qps)
        reset = "\n".join(f"  {m.prefix}_qp_reset();" for m in qps) + ("\n  clear_algorithm1_state();" if plan.rule == "shrinking" else "")
        includes = "#include \"daqp/rmpc_names.h\"\n"
    else:  # qrqp works in the static arrays below: no arena
        decls = (f"unsigned long {name}_arena_used(void) {{ return 0; }}\n"
                 f"unsigned long {name}_arena_bytes(void) {{ return 0; }}")
        init, reset, includes = "", "", ""
    maps_headers = "".join(f'#include "{m.prefix}_maps.h"\n' for m in plan.members
                           + ([plan.reconstruction] if plan.reconstruction is not None else []))
    blocks = "".join(_member_block(plan, m) for m in plan.members)
    at_defaults_call = "" if all(m.cuts is None for m in plan.members) else "  step_at_defaults = at_defaults(in);\n"
    defaults_check = "" if all(m.cuts is None for m in plan.members) else render("export_defaults_check.in.c",
                                                                                 name=name,
                                                                                 same=same)
    nz_max = max(m.declaration.n_z for m in plan.members)
    calls = []
    for i, m in enumerate(plan.members):
        calls.append(render("export_member_call.in.c", m_prefix=m.prefix, i=i, N=N,
                            m_declaration_n_z=m.declaration.n_z, m_label=m.label))
    rule = {"cheapest": "every member solved, the cheapest certified one applied: (3.9)",
            "shrinking": "Algorithm 1: the shrinking horizon (4.8), the backup (4.15) when infeasible",
            "single": "one declaration"}[plan.rule]
    extra_decls, shrinking = "", ""
    if plan.rule == "shrinking":
        extra_decls, shrinking = shrinking_source(plan)
        calls = [shrinking]
    return render("export_api_source.in.c", name=name, rule=rule, includes=includes, maps_headers=maps_headers,
                  decls=decls, N=N, residual_tol_float=repr(max(plan.residual_tol, FLOAT_RESIDUAL_TOL)),
                  residual_tol=repr(plan.residual_tol), iw=ws["iw"], w=ws["w"], arg=ws["arg"],
                  res=ws["res"], extra_decls=extra_decls, defaults_check=defaults_check, blocks=blocks,
                  init=init, reset=reset, sets=sets, nz_max=nz_max, finite=finite,
                  at_defaults_call=at_defaults_call, calls=chr(10).join(calls))


# --------------------------------------------------------------------------- example and build
def example_data(plan: ExportPlan, xs, oks, us, horizons, applied=None, starts=None) -> str:
    N = plan.N
    episodes = "" if starts is None else (
        "/* episodes: the controller is reset (<name>_reset) where a new one starts */\n#define EXAMPLE_EPISODES 1\n"
        f"static const int EXAMPLE_RESET[EXAMPLE_CASES] = {{{', '.join('1' if i in starts else '0' for i in range(len(xs)))}}};\n")
    trace = "" if applied is None else (
        "/* a closed loop: the inputs the Python controller applied (its learner learned from these) */\n"
        "#define EXAMPLE_LEARNS 1\n"
        f"static const double EXAMPLE_APPLIED[EXAMPLE_CASES][{N}_NU] = {{{', '.join(c_array(u) for u in applied)}}};\n")
    return f"""/* Recorded by casadi_rmpc.codegen.export: states, whether the Python solver found an input, the
 * input and the chosen label (horizon). */
#define EXAMPLE_CASES {len(xs)}
{trace}{episodes}
#define EXAMPLE_REPEATS 5
static const double EXAMPLE_X[EXAMPLE_CASES][{N}_NX] = {{{", ".join(c_array(x) for x in xs)}}};
static const int EXAMPLE_OK[EXAMPLE_CASES] = {{{", ".join(str(int(o)) for o in oks)}}};
static const double EXAMPLE_U[EXAMPLE_CASES][{N}_NU] = {{{", ".join(c_array(u) for u in us)}}};
static const int EXAMPLE_H[EXAMPLE_CASES] = {{{", ".join(str(int(h)) for h in horizons)}}};
"""


def example_prelude(N: str) -> str:
    """What every exported example shares (``codegen/example_prelude.in.h``): its tolerance, the
    heap-allocation counter (with -DCOUNT_ALLOCATIONS and ld's --wrap), a monotonic clock and the
    sort of the timings."""
    return render("example_prelude.in.h", N=N) + "\n"


def example_main(plan: ExportPlan) -> str:
    """The example of a QP export (``codegen/export_example_main.in.c``): solve the recorded
    states, check the inputs against Python's, time the step, print one JSON line."""
    return render("export_example_main.in.c", name=plan.name, N=plan.N, prelude=example_prelude(plan.N))


def build_files(plan: ExportPlan, sources: list, opt: str = "-O2") -> tuple[str, str]:
    """The folder's Makefile and CMakeLists.txt (``codegen/Makefile.export.in``,
    ``CMakeLists.export.in.txt``) for its C ``sources``."""
    values = {"name": plan.name, "N": plan.N, "sources": " ".join(sources)}
    return render("Makefile.export.in", opt=opt, **values), render("CMakeLists.export.in.txt", **values)


def readme(plan: ExportPlan) -> str:
    name, N = plan.name, plan.N
    d = plan.first
    rows = "\n".join(f"| `{pn}` | {n} | default {np.round(dft[:4], 6).tolist()}{' ...' if n > 4 else ''} |"
                     for pn, n, dft in plan.inputs()) or "| (none) | | |"
    members = "\n".join(f"| {m.label} | `{m.declaration.name}` | {m.declaration.n_z} | {m.declaration.n_g} |"
                        for m in plan.members)
    solver = ("DAQP 0.5.1 (D. Arnström, MIT licence: `daqp/LICENSE`), its own C sources, warm-started from the "
              "previous working set; its setup allocates from a static arena" if plan.backend == "daqp"
              else "CasADi's generated `qrqp`, inline, with static work arrays")
    arena_text = ("; DAQP's factors and iterates live in the arena of `" + name + "_arena.c`, sized exactly for its "
                  "setup (`" + name + "_arena_bytes()`)" if plan.backend == "daqp" else "")
    rule = {"cheapest": "Every member is solved and the cheapest certified one is applied, (3.9) of the dissertation; "
                        "`out.horizon` is its label.",
            "shrinking": "Algorithm 1: at step t the member N_t of (4.8) is solved; when it is infeasible, the backup "
                         "(4.15) of the latest feasible plan is applied (status `BACKUP`), its disturbances the "
                         "least-norm ones of the transitions since (`" + plan.name + "_rec`, DAQP). "
                         "`" + plan.name + "_reset()` starts a new run at t = 0.",
            "single": "One declaration."}[plan.rule]
    return render("README.export.in.md", name=name, N=N, solver=solver, rule=rule, members=members, nx=d.nx, nu=d.nu,
                  rows=rows, residual_tol=f"{plan.residual_tol:g}", arena_text=arena_text)


def write(folder: Path, files: dict) -> None:
    for rel, text in files.items():
        path = folder / rel
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text)


# --------------------------------------------------------------------------- Ch. 6 on the target
@dataclass
class OffsetLearnerPlan:
    """The template form of (6.6)-(6.7) on a box template with axis-aligned rows, in closed form:
    per axis an intersection of intervals (``OffsetParameterSet._hull``'s interval plan)."""

    parameter: str  # the declaration's parameter that takes the predicted offsets (6.12)
    horizon: int  # N: predicted offsets for k = t..t+N-1
    A: np.ndarray
    B: np.ndarray
    w_bar: np.ndarray
    nu_lo: np.ndarray
    nu_hi: np.ndarray
    rows_axis: np.ndarray  # per row of [T; Ω.A; -E; E]: its axis and coefficient
    rows_coef: np.ndarray
    t_axis: np.ndarray
    t_sign: np.ndarray
    rate_support: np.ndarray
    omega_b: np.ndarray
    offsets0: np.ndarray
    p: int
    n_prior: int  # rows of [T; Ω.A]: the prediction without data


def learner_source(plan: ExportPlan, L: OffsetLearnerPlan) -> str:
    name, N = plan.name, plan.N
    nt, nr, nx = len(L.t_axis), len(L.rows_axis), len(L.w_bar)
    ints = lambda v: "{" + ", ".join(str(int(a)) for a in v) + "}"  # noqa: E731
    data = f"""#define NT {nt}   /* template rows */
#define NR {nr}   /* rows of [T; Omega; -E; E] */
#define NPRIOR {L.n_prior}  /* rows of [T; Omega]: the prediction without the data pair */
#define NP_THETA {L.p}
#define HORIZON {L.horizon}
static const {name}_real AM[{nx}][{nx}] = {{{", ".join(c_array(r) for r in L.A)}}};
static const {name}_real BM[{nx}][{L.B.shape[1]}] = {{{", ".join(c_array(r) for r in L.B)}}};
static const {name}_real W_BAR[{nx}] = {c_array(L.w_bar)};
static const {name}_real NU_LO[{nx}] = {c_array(L.nu_lo)};
static const {name}_real NU_HI[{nx}] = {c_array(L.nu_hi)};
static const int ROW_AXIS[NR] = {ints(L.rows_axis)};
static const {name}_real ROW_COEF[NR] = {c_array(L.rows_coef)};
static const int T_AXIS[NT] = {ints(L.t_axis)};
static const int T_SIGN[NT] = {ints(L.t_sign)};
static const {name}_real RATE_SUPPORT[NT] = {c_array(L.rate_support)};
static const {name}_real OMEGA_B[NR - NT - 2 * {nx}] = {c_array(L.omega_b)};
static const {name}_real OFFSETS0[NT] = {c_array(L.offsets0)};"""
    return render("export_learner.in.c", name=name, N=N, nx=nx, parameter=L.parameter, data=data)


def learner_header(plan: ExportPlan) -> str:
    """The learner's part of the API header (``codegen/export_learner_api.in.h``)."""
    return render("export_learner_api.in.h", name=plan.name)


# --------------------------------------------------------------------------- Algorithm 1 in C
def shrinking_source(plan: ExportPlan) -> tuple[str, str]:
    """(declarations, step body) of Algorithm 1: horizon (4.8), the plan of the latest feasible
    step, the transitions since, their least-norm disturbances (``formulations.
    disturbance_reconstruction``, by DAQP) and the backup (4.15), as ``runtime.
    ShrinkingHorizonController`` with that reconstruction."""
    name, N = plan.name, plan.N
    n = len(plan.members)
    rec = plan.reconstruction
    dr = rec.declaration
    rp = rec.prefix
    P = rp.upper()
    packs = "\n".join(f"  for (i = 0; i < {sl.stop - sl.start}; ++i) p[{sl.start} + i] = {src}[i];"
                       for src, (sl, _) in (("x", dr.parameters["x_prev"]), ("u", dr.parameters["u_prev"]),
                                            ("xn", dr.parameters["x_next"])))
    w_sl = _output_slice(dr, "w")
    s_sl = _output_slice(dr, "slack")
    blocks = []
    for m in plan.members:
        pb = m.declaration.mpc.policy_blocks
        blocks.append("{" + ", ".join(f"{{{k}, {j}}}" for k, j in pb) + "}" if pb else "{{0, 0}}")
    nblk = [len(m.declaration.mpc.policy_blocks) for m in plan.members]
    decls = render("export_algorithm1_state.in.c", name=name, N=N, rp=rp, P=P, alg_n=n,
                   block_count=", ".join(str(b) for b in nblk),
                   blocks="".join(f"static const int BLOCKS_{i}[][2] = {b};\n" for i, b in enumerate(blocks)),
                   block_names=", ".join(f"BLOCKS_{i}" for i in range(n)), lbz=c_array(dr.lbz), ubz=c_array(dr.ubz),
                   lbg=c_array(dr.lbg), ubg=c_array(dr.ubg), np=dr.n_p, nz=dr.n_z, ng=dr.n_g, w_start=w_sl.start,
                   s_start=s_sl.start, packs=packs)
    cases = "\n".join(f"    case {m.label}: st = solve_{m.prefix}(in, z, u0, &f, &resid); nz = {m.declaration.n_z}; break;"
                       for m in plan.members)
    body = render("export_algorithm1_step.in.c", N=N, cases=cases)
    return decls, body


def _output_slice(d, name: str) -> slice:
    """The slice of z an output of ``d`` reads (the reconstruction's w and slack are variables)."""
    import casadi as ca

    expr = d.outputs[name]
    idx = [int(np.flatnonzero(np.asarray(ca.DM(ca.jacobian(expr, d.z)))[i])[0]) for i in range(expr.shape[0])]
    if idx != list(range(idx[0], idx[0] + len(idx))):
        raise DimensionError(f"output {name!r} is not a contiguous slice of z")
    return slice(idx[0], idx[-1] + 1)
