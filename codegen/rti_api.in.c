/* @name@: prepare / feedback of the real-time iteration (see @name@.h and README.md). */
#include "@name@_config.h"
#include <math.h>
#include <string.h>

#include "@name@.h"
#include "@name@_rti.h"

#include "@name@_rti_data.h"  /* the constants of this export: sizes, defaults, guess, shift, bounds */

static casadi_int iwork[@N@_IW];
static casadi_real rwork[@N@_W];
static const casadi_real* arg[@N@_ARG];
static casadi_real* res[@N@_RES];
static @name@_real zbar[@N@_NZ], znew[@N@_NZ], p[@N@_NP], data[@N@_NDATA > 0 ? @N@_NDATA : 1], u_last[@N@_NU];
static int prepared = 0;
static int pending = 0;  /* the last feedback's whole step is not yet the guess (its u_0 went out at once) */

@qp_solve@

/* the pending step into the guess: znew one stage on */
static int take_step(void) {
  int i;
  if (!pending) return 1;
  pending = 0;
  if (!complete_step()) return 0;
  for (i = 0; i < @N@_NZ; ++i) zbar[i] = znew[SHIFT[i]];
  return 1;
}

int @name@_init(void) {
  memcpy(zbar, Z_INIT, sizeof zbar);
  memcpy(p, P_DEFAULT, sizeof p);
  memset(u_last, 0, sizeof u_last);
  prepared = pending = 0;
  return 0;
}

void @name@_default_inputs(@name@_inputs* in) {
  int i;
  for (i = 0; i < @N@_NX; ++i) in->x[i] = 0;
  @N@_SET_DEFAULTS(in);
  (void)i;
}

void @name@_set_guess(const @name@_real* z) {
  memcpy(zbar, z, sizeof zbar);
  prepared = pending = 0;
}

const @name@_real* @name@_guess(void) {
  take_step();
  return zbar;
}


int @name@_prepare(const @name@_inputs* in) {
  int i, ok = 1;
  (void)in;
  @N@_CHECK_FINITE(in, ok);
  if (!ok) return @N@_BAD_INPUT;
  if (!take_step()) return @N@_FAILED;  /* the last feedback's step is this preparation's guess */
  /* the state slot keeps the last measurement, as RTISolver does */
  { @name@_real keep[@N@_NX];
    for (i = 0; i < @N@_NX; ++i) keep[i] = p[@N@_STATE_START + i];
    memcpy(p, P_DEFAULT, sizeof p);
    @N@_PACK(in, p);
    for (i = 0; i < @N@_NX; ++i) p[@N@_STATE_START + i] = keep[i]; }
  arg[0] = zbar;
  arg[1] = p;
  res[0] = data;
  if (@name@_prepare_fn(arg, res, iwork, rwork, 0) != 0) return @N@_FAILED;
  if (!prepare_qp()) return @N@_FAILED;  /* the QP's factorization, where its solver has one */
  prepared = 1;
  return @N@_OK;
}

static int keep_last(@name@_outputs* out, int status) {
  memcpy(out->u, u_last, sizeof u_last);
  return out->status = status;
}

int @name@_feedback(const @name@_real* x, @name@_outputs* out) {
  @name@_real u0[@N@_NU], viol = 0;  /* x's distance outside x_0's bounds */
  int i, ok = 1;
  for (i = 0; i < @N@_NX; ++i) ok = ok && isfinite(x[i]);
  out->x0_violation = 0;
  if (!ok) return keep_last(out, @N@_BAD_INPUT);
  for (i = 0; i < @N@_NX; ++i) {
    if (X0_LO[i] - x[i] > viol) viol = X0_LO[i] - x[i];
    if (x[i] - X0_HI[i] > viol) viol = x[i] - X0_HI[i];
  }
  out->x0_violation = viol;
  if (viol > 1e-9) { prepared = 0; return keep_last(out, @N@_INFEASIBLE); }
  if (!prepared) return keep_last(out, @N@_FAILED);  /* call prepare first */
  prepared = 0;
  for (i = 0; i < @N@_NX; ++i) p[@N@_STATE_START + i] = x[i];
  if (!feedback_qp(x, u0)) return keep_last(out, @N@_FAILED);
  pending = 1;  /* the next sample's guess: the whole step one stage on, taken by the next prepare */
  memcpy(out->u, u0, sizeof u0);
  memcpy(u_last, u0, sizeof u0);
  return out->status = @N@_OK;
}

int @name@_step(const @name@_inputs* in, @name@_outputs* out) {
  int st = @name@_prepare(in);
  if (st != @N@_OK) return keep_last(out, st);
  return @name@_feedback(in->x, out);
}
