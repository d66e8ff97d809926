/* What every exported example shares: its tolerance, the heap-allocation counter (with
   -DCOUNT_ALLOCATIONS and ld's --wrap), a monotonic clock and the sort of the timings. With
   -DEXAMPLE_CORTEX_M4 (bare-metal on a Cortex-M4F): one run over the cases, and the clock counts
   instructions (m4/m4_clock.h), stored in float to spare the part's RAM. */
#ifdef EXAMPLE_CORTEX_M4
#include "m4_clock.h"
#define EXAMPLE_RUNS 1
#define EXAMPLE_TIME_KEY "instructions_per_step"
#define EXAMPLE_PHASE_UNIT "instructions"
typedef float example_time;
#else
#include <time.h>
#define EXAMPLE_RUNS EXAMPLE_REPEATS
#define EXAMPLE_TIME_KEY "step_us"
#define EXAMPLE_PHASE_UNIT "us"
typedef double example_time;
#endif
#ifndef EXAMPLE_TOL
#ifdef @N@_SINGLE_PRECISION
#define EXAMPLE_TOL 1e30 /* float: reported, not checked */
#else
#define EXAMPLE_TOL 1e-7
#endif
#endif

#ifdef COUNT_ALLOCATIONS
static long allocations = 0;
void* __real_malloc(size_t n);
void* __real_calloc(size_t n, size_t m);
void* __real_realloc(void* p, size_t n);
void* __wrap_malloc(size_t n) { ++allocations; return __real_malloc(n); }
void* __wrap_calloc(size_t n, size_t m) { ++allocations; return __real_calloc(n, m); }
void* __wrap_realloc(void* p, size_t n) { ++allocations; return __real_realloc(p, n); }
#else
static long allocations = -1;
#endif

#ifndef EXAMPLE_CORTEX_M4 /* on the target: m4_clock.h's instruction count */
static double now_us(void) {
  struct timespec ts;
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return ts.tv_sec * 1e6 + ts.tv_nsec * 1e-3;
}
#endif

static int cmp(const void* a, const void* b) {
  example_time x = *(const example_time*)a, y = *(const example_time*)b;
  return (x > y) - (x < y);
}

