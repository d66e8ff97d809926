/* Shared by the stand-alone harnesses (main.c, main_warm.c, main_rti.c): clock and the report line. */
#ifndef CASADI_RMPC_HARNESS_COMMON_H
#define CASADI_RMPC_HARNESS_COMMON_H
#include <stdio.h>
#include <stdlib.h>
#include <time.h>

static inline double now_us(void) {
  struct timespec ts;
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return ts.tv_sec * 1e6 + ts.tv_nsec * 1e-3;
}

static inline int cmp_double(const void* a, const void* b) {
  double x = *(const double*)a, y = *(const double*)b;
  return (x > y) - (x < y);
}

/* argv: vectors.txt [repeats]; reads the header "n_p n_z count"; NULL (after a message) on error */
static inline FILE* open_vectors(int argc, char** argv, int* repeats, long* np, long* nz, long* count) {
  if (argc < 2) {
    fprintf(stderr, "usage: %s vectors.txt [repeats]\n", argv[0]);
    return NULL;
  }
  *repeats = argc > 2 ? atoi(argv[2]) : 20;
  FILE* fh = fopen(argv[1], "r");
  if (!fh) {
    perror("vectors");
    return NULL;
  }
  if (fscanf(fh, "%ld %ld %ld", np, nz, count) != 3) {
    fclose(fh);
    return NULL;
  }
  return fh;
}

/* Sorts the timings, prints the JSON line and returns the exit code of the self-check. */
static inline int report(long count, long mismatches, double maxdiff, double tol, double* times, long ntimes) {
  qsort(times, ntimes, sizeof(double), cmp_double);
  double median = ntimes ? times[ntimes / 2] : 0, p99 = ntimes ? times[(long)(0.99 * (ntimes - 1))] : 0;
  printf("{\"cases\": %ld, \"mismatches\": %ld, \"max_abs_diff\": %.3e, \"median_us\": %.3f, \"p99_us\": %.3f}\n",
         count, mismatches, maxdiff, median, p99);
  return (mismatches == 0 && maxdiff <= tol) ? 0 : 1;
}
#endif
