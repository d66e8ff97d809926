/* Stand-alone harness for one generated casadi_rmpc solver (no Python).
 *
 * Build:  make SOLVER=<name> SRC=<dir>/<name>.c   (see Makefile)
 * Run:    ./harness_<name> vectors.txt
 *
 * vectors.txt (written by `casadi-rmpc codegen`):
 *   n_p n_z count
 *   then per case: ok(0|1|2) p[0..n_p-1] z[0..n_z-1]  (2: the fallback answered in Python; not compared)
 * For every case the solver's pass/fail must match `ok`, and when ok the decision vector must
 * match z within 1e-8. Prints one JSON line: cases, mismatches, max_abs_diff, median_us, p99_us.
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "harness_common.h"

#define CAT2(a, b) a##b
#define CAT(a, b) CAT2(a, b)
#define F(suffix) CAT(SOLVER, suffix)

/* SOLVER, SOLVER_work, _checkout, _release, _incref and _decref are declared by the generated
 * header, which the Makefile passes with -include. */

int main(int argc, char** argv) {
  int repeats;
  long np, nz, count;
  FILE* fh = open_vectors(argc, argv, &repeats, &np, &nz, &count);
  if (!fh) return 2;
  casadi_int sz_arg, sz_res, sz_iw, sz_w;
  F(_work)(&sz_arg, &sz_res, &sz_iw, &sz_w);
  const casadi_real** arg = malloc(sizeof(casadi_real*) * (sz_arg > 1 ? sz_arg : 1));
  casadi_real** res = malloc(sizeof(casadi_real*) * (sz_res > 3 ? sz_res : 3));
  casadi_int* iw = malloc(sizeof(casadi_int) * (sz_iw > 0 ? sz_iw : 1));
  casadi_real* w = malloc(sizeof(casadi_real) * (sz_w > 0 ? sz_w : 1));
  double *p = malloc(sizeof(double) * np), *zref = malloc(sizeof(double) * nz);
  double *z = malloc(sizeof(double) * nz), f = 0, *g = NULL;
  double* times = malloc(sizeof(double) * count * repeats);
  long mismatches = 0, ntimes = 0;
  double maxdiff = 0;
  F(_incref)();
  int mem = F(_checkout)();
  for (long c = 0; c < count; ++c) {
    int ok;
    if (fscanf(fh, "%d", &ok) != 1) return 2;
    for (long i = 0; i < np; ++i) if (fscanf(fh, "%lf", &p[i]) != 1) return 2;
    for (long i = 0; i < nz; ++i) if (fscanf(fh, "%lf", &zref[i]) != 1) return 2;
    arg[0] = p;
    res[0] = z;
    res[1] = &f;
    res[2] = g; /* g is not needed here */
    int flag = 0;
    for (int r = 0; r < repeats; ++r) {
      double t0 = now_us();
      flag = SOLVER(arg, res, iw, w, mem);
      times[ntimes++] = now_us() - t0;
    }
    if (ok == 2) continue; /* Python's fallback answered: nothing of this solver's to compare */
    if ((flag == 0) != ok) {
      ++mismatches;
    } else if (ok) {
      for (long i = 0; i < nz; ++i) {
        double d = fabs(z[i] - zref[i]);
        if (d > maxdiff) maxdiff = d;
      }
    }
  }
  F(_release)(mem);
  F(_decref)();
  return report(count, mismatches, maxdiff, 1e-8, times, ntimes);
}
