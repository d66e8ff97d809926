/* What every exported example shares: its tolerance, the heap-allocation counter (with
   -DCOUNT_ALLOCATIONS and ld's --wrap), a monotonic clock and the sort of the timings. */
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

static double now_us(void) {
  struct timespec ts;
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return ts.tv_sec * 1e6 + ts.tv_nsec * 1e-3;
}

static int cmp(const void* a, const void* b) {
  double x = *(const double*)a, y = *(const double*)b;
  return (x > y) - (x < y);
}

