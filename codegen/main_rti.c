/* Stand-alone harness of a compiled real-time iteration (casadi_rmpc.trajopt.rti), no Python.
 *
 * Build:  make rti SRC=<dir>/<name>.c OUT=<binary>        (see Makefile)
 * Run:    ./<binary> rti_vectors.txt [repeats]
 *
 * rti_vectors.txt (written by casadi_rmpc.trajopt.rti.export_rti_vectors):
 *   n_z n_p nx nu count
 *   then per case: z_bar[0..n_z-1] p[0..n_p-1] x_meas[0..nx-1] u0[0..nu-1]
 * Per case it times rti_prepare, rti_feedback (on the prepared data) and the fused rti_step, and
 * checks the feedback's and the step's u0 against the recorded u0 (1e-8). Prints one JSON line. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "harness_common.h"

typedef int (*eval_t)(const casadi_real**, casadi_real**, casadi_int*, casadi_real*, int);
typedef int (*work_t)(casadi_int*, casadi_int*, casadi_int*, casadi_int*);

static double pct(double* t, long n, double q) {
  qsort(t, n, sizeof(double), cmp_double);
  return n ? t[(long)(q * (n - 1))] : 0;
}

int main(int argc, char** argv) {
  if (argc < 2) {
    fprintf(stderr, "usage: %s rti_vectors.txt [repeats]\n", argv[0]);
    return 2;
  }
  int repeats = argc > 2 ? atoi(argv[2]) : 50;
  FILE* fh = fopen(argv[1], "r");
  long nz, np, nx, nu, count;
  if (!fh || fscanf(fh, "%ld %ld %ld %ld %ld", &nz, &np, &nx, &nu, &count) != 5) return 2;
  casadi_int sz_arg, sz_res, sz_iw, sz_w, a, r, i, w;
  sz_arg = sz_res = sz_iw = sz_w = 0;
  work_t works[3] = {rti_prepare_work, rti_feedback_work, rti_step_work};
  for (int k = 0; k < 3; ++k) {
    works[k](&a, &r, &i, &w);
    if (a > sz_arg) sz_arg = a;
    if (r > sz_res) sz_res = r;
    if (i > sz_iw) sz_iw = i;
    if (w > sz_w) sz_w = w;
  }
  const casadi_real** arg = malloc(sizeof(casadi_real*) * (sz_arg + 1));
  casadi_real** res = malloc(sizeof(casadi_real*) * (sz_res + 1));
  casadi_int* iw = malloc(sizeof(casadi_int) * (sz_iw + 1));
  casadi_real* wk = malloc(sizeof(casadi_real) * (sz_w + 1));
  const casadi_int* sp = rti_prepare_sparsity_out(0);
  long ndata = sp[0];
  double *z = malloc(sizeof(double) * nz), *p = malloc(sizeof(double) * np), *x = malloc(sizeof(double) * nx);
  double *uref = malloc(sizeof(double) * nu), *u = malloc(sizeof(double) * nu), *data = malloc(sizeof(double) * ndata);
  double *znew = malloc(sizeof(double) * nz), viol = 0;
  long n = count * repeats;
  double *tp = malloc(sizeof(double) * n), *tf = malloc(sizeof(double) * n), *ts = malloc(sizeof(double) * n);
  long nt = 0, failures = 0;
  double maxdiff = 0;
  for (long c = 0; c < count; ++c) {
    for (long j = 0; j < nz; ++j) if (fscanf(fh, "%lf", &z[j]) != 1) return 2;
    for (long j = 0; j < np; ++j) if (fscanf(fh, "%lf", &p[j]) != 1) return 2;
    for (long j = 0; j < nx; ++j) if (fscanf(fh, "%lf", &x[j]) != 1) return 2;
    for (long j = 0; j < nu; ++j) if (fscanf(fh, "%lf", &uref[j]) != 1) return 2;
    for (int rep = 0; rep < repeats; ++rep, ++nt) {
      double t0 = now_us();
      arg[0] = z; arg[1] = p; res[0] = data;
      int f1 = rti_prepare(arg, res, iw, wk, 0);
      double t1 = now_us();
      arg[0] = data; arg[1] = z; arg[2] = x;
      res[0] = u; res[1] = znew; res[2] = NULL; res[3] = NULL; res[4] = NULL; res[5] = &viol;
      int f2 = rti_feedback(arg, res, iw, wk, 0);
      double t2 = now_us();
      tp[nt] = t1 - t0;
      tf[nt] = t2 - t1;
      failures += (f1 != 0) || (f2 != 0);
      for (long j = 0; j < nu; ++j) maxdiff = fmax(maxdiff, fabs(u[j] - uref[j]));
      arg[0] = z; arg[1] = p; arg[2] = x;
      res[0] = u; res[1] = NULL; res[2] = &viol;
      double t3 = now_us();
      int f3 = rti_step(arg, res, iw, wk, 0);
      ts[nt] = now_us() - t3;
      failures += f3 != 0;
      for (long j = 0; j < nu; ++j) maxdiff = fmax(maxdiff, fabs(u[j] - uref[j]));
    }
  }
  printf("{\"cases\": %ld, \"failures\": %ld, \"max_abs_diff\": %.3e, "
         "\"prepare_us\": {\"median\": %.3f, \"p99\": %.3f}, \"feedback_us\": {\"median\": %.3f, \"p99\": %.3f}, "
         "\"step_us\": {\"median\": %.3f, \"p99\": %.3f}}\n",
         count, failures, maxdiff, pct(tp, nt, 0.5), pct(tp, nt, 0.99), pct(tf, nt, 0.5), pct(tf, nt, 0.99),
         pct(ts, nt, 0.5), pct(ts, nt, 0.99));
  return (failures == 0 && maxdiff <= 1e-8) ? 0 : 1;
}
