/* Stand-alone harness for one warm-started DAQP solver of casadi_rmpc (no Python).
 *
 * Build:  make warm SRC=<dir>/<name>.c OUT=harness_<name>   (see Makefile)
 * Run:    ./harness_<name> vectors.txt [repeats]
 *
 * vectors.txt (written by `casadi-rmpc codegen`, same format as main.c):
 *   n_p n_z count, then per case: ok(0|1) p[0..n_p-1] z[0..n_z-1]
 * The cases are solved in order, each warm-started from the previous one, as the Python solver
 * did when it wrote them (from a cold start): in the first pass the flag must match `ok` and z
 * must match within 1e-7. The whole sequence is then replayed `repeats` times for timing (one
 * solve per case, so every timed solve starts from another state's working set).
 * Prints one JSON line: cases, mismatches, max_abs_diff, median_us, p99_us.
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <time.h>

#include "harness_common.h"

int casadi_rmpc_warm_init(void);
void casadi_rmpc_warm_reset(void);
int casadi_rmpc_warm_solve(const double* p, double* z, double* g, double* obj, int* iters, int warm);
int casadi_rmpc_warm_sizes(int* nz, int* ng, int* np);

int main(int argc, char** argv) {
  int repeats;
  long np, nz, count;
  FILE* fh = open_vectors(argc, argv, &repeats, &np, &nz, &count);
  if (!fh) return 2;
  int nz_, ng_, np_;
  casadi_rmpc_warm_sizes(&nz_, &ng_, &np_);
  if (nz_ != nz || np_ != np) {
    fprintf(stderr, "vectors are for n_z=%ld n_p=%ld, the solver has %d, %d\n", nz, np, nz_, np_);
    return 2;
  }
  double *P = malloc(sizeof(double) * np * count), *Z = malloc(sizeof(double) * nz * count);
  int* OK = malloc(sizeof(int) * count);
  for (long c = 0; c < count; ++c) {
    if (fscanf(fh, "%d", &OK[c]) != 1) return 2;
    for (long i = 0; i < np; ++i) if (fscanf(fh, "%lf", &P[c * np + i]) != 1) return 2;
    for (long i = 0; i < nz; ++i) if (fscanf(fh, "%lf", &Z[c * nz + i]) != 1) return 2;
  }
  fclose(fh);
  double *z = malloc(sizeof(double) * nz), *g = malloc(sizeof(double) * (ng_ > 0 ? ng_ : 1)), obj;
  double* times = malloc(sizeof(double) * count * (repeats > 0 ? repeats : 1));
  long mismatches = 0, ntimes = 0;
  double maxdiff = 0;
  int iters;
  if (casadi_rmpc_warm_init() < 0) return 3;
  casadi_rmpc_warm_reset();
  for (long c = 0; c < count; ++c) { /* the checked pass */
    int flag = casadi_rmpc_warm_solve(&P[c * np], z, g, &obj, &iters, 1);
    int ok = flag == 1 || flag == 2;
    if (OK[c] == 2) continue; /* Python's fallback answered: solved (the working set moves on), not compared */
    if (ok != OK[c]) {
      ++mismatches;
    } else if (ok) {
      for (long i = 0; i < nz; ++i) {
        double d = fabs(z[i] - Z[c * nz + i]);
        if (d > maxdiff) maxdiff = d;
      }
    }
  }
  for (int r = 0; r < repeats; ++r) { /* the timed passes */
    for (long c = 0; c < count; ++c) {
      double t0 = now_us();
      casadi_rmpc_warm_solve(&P[c * np], z, g, &obj, &iters, 1);
      times[ntimes++] = now_us() - t0;
    }
  }
  return report(count, mismatches, maxdiff, 1e-7, times, ntimes);
}
