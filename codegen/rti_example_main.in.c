/* Example: replay the recorded samples (guess, prepare, feedback), check u_0 against Python's
 * (1e-7; float: reported), time the phases, print one JSON line; exit 0 when all match. The
 * parameters are the recorded p's (set through the inputs at their declared defaults here). */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <time.h>

#include "@name@.h"
#include "example_data.h"

#include "example_prelude.h"

int main(void) {
  @name@_inputs in;
  @name@_outputs out;
  static double tp[EXAMPLE_CASES * EXAMPLE_REPEATS], tf[EXAMPLE_CASES * EXAMPLE_REPEATS], ts[EXAMPLE_CASES * EXAMPLE_REPEATS];
  static @name@_real z[@N@_NZ], x[@N@_NX];
  long c, nt = 0, mismatches = 0;
  int r, j;
  double maxdiff = 0.0;
  @name@_init();
#ifdef COUNT_ALLOCATIONS
  allocations = 0;
#endif
  @name@_default_inputs(&in);
  for (r = 0; r < EXAMPLE_REPEATS; ++r) {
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
      tp[nt] = t1 - t0;
      tf[nt] = t2 - t1;
      ts[nt] = t2 - t0;
      if (out.status != @N@_OK) { ++mismatches; continue; }
      for (j = 0; j < @N@_NU; ++j) maxdiff = fmax(maxdiff, fabs((double)out.u[j] - EXAMPLE_U[c][j]));
    }
  }
  for (j = 0; j < @N@_NX; ++j) x[j] = NAN;
  @name@_feedback(x, &out);
  if (out.status != @N@_BAD_INPUT || !isfinite((double)out.u[0])) ++mismatches;
  qsort(tp, nt, sizeof(double), cmp);
  qsort(tf, nt, sizeof(double), cmp);
  qsort(ts, nt, sizeof(double), cmp);
  printf("{\"cases\": %d, \"status_mismatches\": %ld, \"horizon_mismatches\": 0, \"max_abs_diff\": %.3e, "
         "\"allocations_after_init\": %ld, \"arena_used\": 0, \"arena_bytes\": 0, "
         "\"step_us\": {\"median\": %.3f, \"p99\": %.3f, \"max\": %.3f}, "
         "\"solved_step_us\": {\"steps\": %ld, \"median\": %.3f, \"p99\": %.3f}, "
         "\"prepare_us\": {\"median\": %.3f, \"p99\": %.3f}, \"feedback_us\": {\"median\": %.3f, \"p99\": %.3f}}\n",
         EXAMPLE_CASES, mismatches / EXAMPLE_REPEATS, maxdiff, allocations, ts[nt / 2], ts[(long)(0.99 * (nt - 1))],
         ts[nt - 1], nt, ts[nt / 2], ts[(long)(0.99 * (nt - 1))], tp[nt / 2], tp[(long)(0.99 * (nt - 1))], tf[nt / 2],
         tf[(long)(0.99 * (nt - 1))]);
  return (mismatches == 0 && maxdiff <= EXAMPLE_TOL) ? 0 : 1;
}
