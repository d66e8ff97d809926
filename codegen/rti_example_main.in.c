/* Example: replay the recorded samples (guess, prepare, feedback), check u_0 against Python's
 * (1e-7; float: reported), time the phases, print one JSON line; exit 0 when all match. The
 * parameters are the recorded p's (set through the inputs at their declared defaults here). On a
 * Cortex-M4F (-DEXAMPLE_CORTEX_M4) the phases are counted in instructions (example_prelude.h). */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>

#include "@name@.h"
#include "example_data.h"

#include "example_prelude.h"

int main(void) {
  @name@_inputs in;
  @name@_outputs out;
  static example_time tp[EXAMPLE_CASES * EXAMPLE_RUNS], tf[EXAMPLE_CASES * EXAMPLE_RUNS], ts[EXAMPLE_CASES * EXAMPLE_RUNS];
  static @name@_real z[@N@_NZ], x[@N@_NX];
  long c, nt = 0, mismatches = 0;
  int r, j;
  double maxdiff = 0.0, maxrel = 0.0;
#ifdef EXAMPLE_CORTEX_M4
  m4_calibrate();
#endif
  @name@_init();
#ifdef COUNT_ALLOCATIONS
  allocations = 0;
#endif
  @name@_default_inputs(&in);
  for (r = 0; r < EXAMPLE_RUNS; ++r) {
    for (c = 0; c < EXAMPLE_CASES; ++c, ++nt) {
      double t0, t1, t2;
      for (j = 0; j < @N@_NZ; ++j) z[j] = (@name@_real)EXAMPLE_Z[c][j];
      for (j = 0; j < @N@_NX; ++j) x[j] = in.x[j] = (@name@_real)EXAMPLE_X[c][j];
      @name@_set_guess(z);
      t0 = now_us();
      @name@_prepare(&in);
      t1 = now_us();
      @name@_feedback(x, &out);
      t2 = now_us();
      tp[nt] = (example_time)(t1 - t0);
      tf[nt] = (example_time)(t2 - t1);
      ts[nt] = (example_time)(t2 - t0);
      if (out.status != @N@_OK) { ++mismatches; continue; }
      for (j = 0; j < @N@_NU; ++j) {
        double du = fabs((double)out.u[j] - EXAMPLE_U[c][j]);
        maxdiff = fmax(maxdiff, du);
        maxrel = fmax(maxrel, du / fmax(1.0, fabs(EXAMPLE_U[c][j])));  /* relative above |u| = 1 */
      }
    }
  }
  for (j = 0; j < @N@_NX; ++j) x[j] = NAN;
  @name@_feedback(x, &out);
  if (out.status != @N@_BAD_INPUT || !isfinite((double)out.u[0])) ++mismatches;
  qsort(tp, nt, sizeof(example_time), cmp);
  qsort(tf, nt, sizeof(example_time), cmp);
  qsort(ts, nt, sizeof(example_time), cmp);
  printf("{\"cases\": %d, \"status_mismatches\": %ld, \"horizon_mismatches\": 0, \"max_abs_diff\": %.3e, "
         "\"max_rel_diff\": %.3e, \"allocations_after_init\": %ld, \"arena_used\": 0, \"arena_bytes\": 0, "
         "\"" EXAMPLE_TIME_KEY "\": {\"median\": %.3f, \"p99\": %.3f, \"max\": %.3f}, "
         "\"solved_" EXAMPLE_TIME_KEY "\": {\"steps\": %ld, \"median\": %.3f, \"p99\": %.3f}, "
         "\"prepare_" EXAMPLE_PHASE_UNIT "\": {\"median\": %.3f, \"p99\": %.3f}, "
         "\"feedback_" EXAMPLE_PHASE_UNIT "\": {\"median\": %.3f, \"p99\": %.3f, \"max\": %.3f}}\n",
         EXAMPLE_CASES, mismatches / EXAMPLE_RUNS, maxdiff, maxrel, allocations, (double)ts[nt / 2],
         (double)ts[(long)(0.99 * (nt - 1))], (double)ts[nt - 1], nt, (double)ts[nt / 2],
         (double)ts[(long)(0.99 * (nt - 1))], (double)tp[nt / 2], (double)tp[(long)(0.99 * (nt - 1))],
         (double)tf[nt / 2], (double)tf[(long)(0.99 * (nt - 1))], (double)tf[nt - 1]);
#ifdef EXAMPLE_CORTEX_M4
  printf("{\"stack_used_bytes\": %lu}\n", m4_stack_used());
#endif
  return (mismatches == 0 && maxdiff <= EXAMPLE_TOL) ? 0 : 1;
}
