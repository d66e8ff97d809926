"""Generate -> build -> load: a declaration compiled to C.

* ``compile_solver(declaration, out_dir)`` is the default path: for LP/QP the real-time backend
  (``casadi_rmpc.codegen.warm``: the QP's matrices as constants, DAQP set up once and warm-started,
  learned sets updated in place), for NLP CasADi's generated ``nlpsol`` (IPOPT, ``sqpmethod`` with
  ``qrqp``, or FATROP).
* ``generate(declaration, out_dir, plugin)`` writes C through CasADi's code generation: for QPs
  the qpsol and its phase-1 problem (``<name>_phase1``: p -> s, the smallest uniform relaxation
  of the inequalities that makes the QP feasible; a compiled QP only reports pass/fail, so s > tol
  certifies *infeasible* versus *failed*); for NLPs the nlpsol with its initial guess as inputs.
  Plugins CasADi cannot generate (qpOASES, HiGHS, ...) raise ``CodegenUnsupportedError`` first.
* ``build(sources)`` compiles a shared library with gcc ``-O3 -Wall -Werror``, linking the
  solver's library from the CasADi package (daqp, osqp, ipopt, fatrop + blasfeo; qrqp: none).
* ``load(library, declaration)`` returns a compiled solver whose ``solve(x, **params)`` has the
  interpreted solver's signature and returns the same ``Solution`` type, with the same fallback.
  ``compile_casadi_solver`` is generate + build + load on this path (it re-sets a QP up at every
  call: slower than the real-time backend on every QP measured here).

``export(what, dir)`` writes a self-contained C99 folder of a controller: a QP or a bank of them
(DAQP's own sources, static memory, the parameter packing, selection and certificate in C, an
example, Makefile and CMake), Ch. 6's learner with it, or a nonlinear MPC's real-time iteration
(``trajopt.export_rti``, through ``SelfExporting``); ``verify_export`` builds it with only a C compiler and checks it.

Library names carry a hash of the declaration, the plugin and its options; an
unchanged declaration is not rebuilt, and loading a library built for another declaration raises
``ArtifactMismatchError``. Nothing is unpickled: the hash is a C string compiled into the library.
"""

from .compile import (
                      CODEGEN_PLUGINS,
                      NLP_CODEGEN_PLUGINS,
                      CompiledNLPSolver,
                      CompiledSolver,
                      GeneratedSources,
                      build,
                      compile_casadi_solver,
                      compile_sqp,
                      generate,
                      load,
                      load_sqp,
)
from .cortex_m4 import PARTS, Part, cortex_m4_report, cortex_m4_sizes, emulate
from .df_kernel import compile_df_riccati
from .export import export, verify_export
from .options import ExportOptions
from .protocols import BankController, SelfExporting
from .warm import WarmDaqpSolver, compile_bank, compile_solver, compile_warm_solver

__all__ = ["compile_solver", "compile_bank", "generate", "build", "load", "compile_casadi_solver", "CompiledSolver",
           "CompiledNLPSolver", "GeneratedSources", "CODEGEN_PLUGINS", "NLP_CODEGEN_PLUGINS", "WarmDaqpSolver",
           "compile_warm_solver", "compile_sqp", "load_sqp", "export", "ExportOptions", "SelfExporting", "BankController", "verify_export", "cortex_m4_sizes",
           "cortex_m4_report", "emulate", "Part", "PARTS", "compile_df_riccati"]
