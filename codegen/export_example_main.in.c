/* Example: solve the recorded states, check the inputs against Python's, time the step, print one
 * JSON line. Exit 0 when every status and input matches (1e-7; EXAMPLE_TOL in a float build).
 * Built with -DCOUNT_ALLOCATIONS and -Wl,--wrap=malloc,--wrap=calloc,--wrap=realloc it counts the
 * heap allocations made after init (there are none: the memory is static). Built with
 * -DEXAMPLE_CORTEX_M4 (make m4-run) it runs bare-metal on a Cortex-M4F, once over the states,
 * and counts instructions per step instead of timing them (m4/m4_clock.h). */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>

#include "@name@.h"
#include "example_data.h"

@prelude@int main(void) {
  @name@_inputs in;
  @name@_outputs out;
  static example_time times[EXAMPLE_CASES * EXAMPLE_RUNS], times_ok[EXAMPLE_CASES * EXAMPLE_RUNS];
  long c, nt = 0, nok = 0, mismatches = 0, horizon_mismatches = 0;
  int r, j, got;
  double maxdiff = 0.0, maxrel = 0.0;
#ifdef EXAMPLE_CORTEX_M4
  m4_calibrate();
#endif
  if (@name@_init() != 0) return 2;
#ifdef COUNT_ALLOCATIONS
  allocations = 0;  /* count from here: after init */
#endif
  @name@_default_inputs(&in);
  for (r = 0; r < EXAMPLE_RUNS; ++r) {
    @name@_reset();  /* each repeat from the working sets Python's recording started from */
#ifdef EXAMPLE_LEARNS
    @name@_learner_reset();
#endif
    for (c = 0; c < EXAMPLE_CASES; ++c) {
      double t0;
#ifdef EXAMPLE_EPISODES
      if (EXAMPLE_RESET[c] && c > 0) @name@_reset();
#endif
#ifdef EXAMPLE_LEARNS
      if (c > 0) {  /* learn from the last transition of the recorded closed loop, on the target */
        @name@_real xp[@N@_NX], up[@N@_NU], xn[@N@_NX];
        for (j = 0; j < @N@_NX; ++j) { xp[j] = (@name@_real)EXAMPLE_X[c - 1][j]; xn[j] = (@name@_real)EXAMPLE_X[c][j]; }
        for (j = 0; j < @N@_NU; ++j) up[j] = (@name@_real)EXAMPLE_APPLIED[c - 1][j];
        @name@_learn(xp, up, xn);
      }
      @name@_learned_inputs(&in);
#endif
      for (j = 0; j < @N@_NX; ++j) in.x[j] = (@name@_real)EXAMPLE_X[c][j];
      t0 = now_us();
      @name@_step(&in, &out);
      times[nt] = (example_time)(now_us() - t0);
      if (out.status == @N@_OK || out.status == @N@_BACKUP) times_ok[nok++] = times[nt];
      ++nt;
      got = out.status == @N@_OK ? 1 : out.status == @N@_BACKUP ? 5 : 0;  /* 5: Algorithm 1's backup */
      if (got != EXAMPLE_OK[c]) {
#ifdef EXAMPLE_VERBOSE /* which cases: make ... CFLAGS+=-DEXAMPLE_VERBOSE */
        printf("case %ld: status %d (%s), Python's %s\n", c, (int)out.status, got ? "solved" : "not solved",
               EXAMPLE_OK[c] ? "solved" : "not solved");
#endif
        ++mismatches;
        continue;
      }
      if (got) {
        for (j = 0; j < @N@_NU; ++j) {
          double du = fabs((double)out.u[j] - EXAMPLE_U[c][j]);
          maxdiff = fmax(maxdiff, du);
          maxrel = fmax(maxrel, du / fmax(1.0, fabs(EXAMPLE_U[c][j])));  /* relative above |u| = 1 */
        }
        if (out.horizon != EXAMPLE_H[c]) ++horizon_mismatches;
      }
    }
  }
  for (j = 0; j < @N@_NX; ++j) in.x[j] = NAN;  /* a bad measurement: an error status, never a NaN input */
  @name@_step(&in, &out);
  if (out.status != @N@_BAD_INPUT || !isfinite((double)out.u[0])) ++mismatches;
  qsort(times, nt, sizeof(example_time), cmp);
  qsort(times_ok, nok, sizeof(example_time), cmp);
  if (nok == 0) times_ok[0] = 0;
  printf("{\"cases\": %d, \"status_mismatches\": %ld, \"horizon_mismatches\": %ld, \"max_abs_diff\": %.3e, "
         "\"max_rel_diff\": %.3e, \"allocations_after_init\": %ld, \"arena_used\": %lu, \"arena_bytes\": %lu, "
         "\"" EXAMPLE_TIME_KEY "\": {\"median\": %.3f, \"p99\": %.3f, \"max\": %.3f}, "
         "\"solved_" EXAMPLE_TIME_KEY "\": {\"steps\": %ld, \"median\": %.3f, \"p99\": %.3f}}\n", EXAMPLE_CASES,
         mismatches / EXAMPLE_RUNS, horizon_mismatches / EXAMPLE_RUNS, maxdiff, maxrel, allocations,
         (unsigned long)@name@_arena_used(), (unsigned long)@name@_arena_bytes(), (double)times[nt / 2],
         (double)times[(long)(0.99 * (nt - 1))], (double)times[nt - 1], nok, (double)times_ok[nok / 2],
         (double)times_ok[nok > 0 ? (long)(0.99 * (nok - 1)) : 0]);
#ifdef EXAMPLE_CORTEX_M4
  printf("{\"stack_used_bytes\": %lu}\n", m4_stack_used());
#endif
  return (mismatches == 0 && maxdiff <= EXAMPLE_TOL) ? 0 : 1;
}
