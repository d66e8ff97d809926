/* @name@: the controller's C side (see @name@.h and README.md). Selection: @rule@. */
#include "@name@_config.h"
@includes@#include <math.h>
#include <string.h>

#include "@name@.h"
@maps_headers@
@decls@

#ifdef @N@_SINGLE_PRECISION
static const @name@_real RESIDUAL_TOL = @residual_tol_float@;  /* float: ~1e-7 relative rounding */
#else
static const @name@_real RESIDUAL_TOL = @residual_tol@;
#endif

/* CasADi's work memory for the maps (and qrqp), static and shared by the members */
static casadi_int iwork[@iw@];
static casadi_real rwork[@w@];
static const casadi_real* arg[@arg@];
static casadi_real* res[@res@];
static @name@_real u_last[@N@_NU];
static int ready = 0;
@extra_decls@
static @name@_real violation(const @name@_real* v, const @name@_real* lo, const @name@_real* hi, int n) {
  @name@_real worst = 0;
  int i;
  for (i = 0; i < n; ++i) {
    if (lo[i] - v[i] > worst) worst = lo[i] - v[i];
    if (v[i] - hi[i] > worst) worst = v[i] - hi[i];
  }
  return worst;
}
@defaults_check@@blocks@
int @name@_init(void) {
  if (ready) return 0;
@init@
  ready = 1;
  return 0;
}

void @name@_reset(void) {
  int i;
@reset@
  for (i = 0; i < @N@_NU; ++i) u_last[i] = 0;
}

void @name@_default_inputs(@name@_inputs* in) {
  int i;
  for (i = 0; i < @N@_NX; ++i) in->x[i] = 0;
@sets@
  (void)i;
}

static int keep_last(@name@_outputs* out, int status) {
  memcpy(out->u, u_last, sizeof u_last);
  out->horizon = 0;
  out->nz = 0;
  return out->status = status;
}

int @name@_step(const @name@_inputs* in, @name@_outputs* out) {
  static @name@_real z[@nz_max@];
  @name@_real u0[@N@_NU], f, resid;
  int i, ok = 1, st, best = -1, infeasible = 1;
  for (i = 0; i < @N@_NX; ++i) ok = ok && isfinite(in->x[i]);
@finite@
  out->primal_residual = INFINITY;
  for (i = 0; i < @N@_MEMBERS; ++i) out->member_status[i] = @N@_BAD_INPUT;
  if (!ok) return keep_last(out, @N@_BAD_INPUT);
  if (!ready && @name@_init() < 0) return keep_last(out, @N@_FAILED);
@at_defaults_call@@calls@
  if (best < 0) {
    for (i = 0; i < @N@_MEMBERS; ++i) infeasible = infeasible && out->member_status[i] == @N@_INFEASIBLE;
    return keep_last(out, infeasible ? @N@_INFEASIBLE : out->member_status[@N@_MEMBERS - 1]);
  }
  memcpy(u_last, out->u, sizeof u_last);
  return out->status = @N@_OK;
}
