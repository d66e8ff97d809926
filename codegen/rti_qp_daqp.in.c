/* @name@'s feedback QP by DAQP's own C (daqp/, its workspace in @name@_arena.c), from a cold
 * start at every sample as the host RTI's CasADi DAQP. The condensed QP's H and A depend on the
 * preparation's data alone, so their factorization is preparation (as acados splits its RTI):
 * prepare_qp() takes H and A from the generated @name@_qp_data_fn, sets DAQP up at the first sample
 * and refreshes R^-1 and M = A R^-1 after it (update_ldp, no allocation); the feedback takes only
 * g and the bounds of the measured x, updates DAQP's v and d, solves, and returns u_0
 * (@name@_u0_fn); the whole step (@name@_recover_fn, the new guess) waits for complete_step(), which
 * the next preparation calls. Measured on the cart-pole's float build on the M4: the factorization
 * was 88 000 of the feedback's 118 000 instructions and the whole step 19 000. */
#include "daqp/rmpc_names.h"
#include "daqp/api.h"
#include "daqp/utils.h"
#include "daqp/auxiliary.h"

#define QM (@N@_NQ + @N@_NA)  /* DAQP's constraints: the NQ simple bounds, then the NA rows of A */
static c_float qH[@N@_NQ * @N@_NQ], qf[@N@_NQ], qA[@N@_NA * @N@_NQ + 1], qbl[QM], qbu[QM], dq[@N@_NQ], qlam[QM];
static int qsense[QM];
static DAQPProblem qp;
static DAQPWorkspace work;
static int qp_ready = 0;
#ifdef DAQP_SINGLE_PRECISION
/* tolerances float reaches, as the QP export's float build (codegen/warm_solver.in.c) sets them */
static DAQPSettings float_settings;
#endif

/* the generated QP data at x: res slots 0 (H) and 2 (A') only when asked for */
static int qp_data(const @name@_real* x, int matrices) {
  int i;
  arg[0] = data;
  arg[1] = zbar;
  arg[2] = x;
  res[0] = matrices ? qH : 0;
  res[1] = qf;
  res[2] = matrices ? qA : 0;
  res[3] = qbl + @N@_NQ;
  res[4] = qbu + @N@_NQ;
  res[5] = qbl;
  res[6] = qbu;
  if (@name@_qp_data_fn(arg, res, iwork, rwork, 0) != 0) return 0;
  for (i = 0; i < QM; ++i) {  /* DAQP's infinity */
    if (qbl[i] < -DAQP_INF) qbl[i] = -DAQP_INF;
    if (qbu[i] > DAQP_INF) qbu[i] = DAQP_INF;
  }
  return 1;
}

/* after the preparation: H and A (at the last measurement: they do not depend on it) and their
 * factorization; the vectors computed here are replaced by the feedback's */
static int prepare_qp(void) {
  int i;
  if (!qp_data(p + @N@_STATE_START, 1)) return 0;
  if (!qp_ready) {
    qp.n = @N@_NQ; qp.m = QM; qp.ms = @N@_NQ;
    qp.H = qH; qp.f = qf; qp.A = qA; qp.bupper = qbu; qp.blower = qbl; qp.sense = qsense;
    for (i = 0; i < QM; ++i) qsense[i] = 0;
#ifdef DAQP_SINGLE_PRECISION
    daqp_default_settings(&float_settings);
    float_settings.primal_tol = 1e-4f;
    float_settings.dual_tol = 1e-6f;
    float_settings.zero_tol = 1e-7f;
    float_settings.progress_tol = 1e-7f;
    float_settings.pivot_tol = 1e-4f;
    float_settings.cycle_tol = 100;
    work.settings = &float_settings;
#endif
    if (setup_daqp(&qp, &work, NULL) < 0) return 0;
    qp_ready = 1;
    return 1;
  }
  return update_ldp(UPDATE_Rinv + UPDATE_M, &work) >= 0;
}

static int feedback_qp(const @name@_real* x, @name@_real* u0) {
  int i;
  DAQPResult r;
  if (!qp_data(x, 0)) return 0;
  for (i = 0; i < QM; ++i) qsense[i] = 0;
  if (update_ldp(UPDATE_v + UPDATE_d + UPDATE_sense, &work) < 0) return 0;
  deactivate_constraints(&work);
  reset_daqp_workspace(&work);
  activate_constraints(&work);
  r.x = dq;
  r.lam = qlam;
  daqp_solve(&r, &work);
  if (!(r.exitflag == 1 || r.exitflag == 2)) return 0;
  arg[3] = dq;
  res[0] = u0;
  return @name@_u0_fn(arg, res, iwork, rwork, 0) == 0;
}

/* the last feedback's whole step into znew (its dq, and its x in p's state slot) */
static int complete_step(void) {
  arg[0] = data;
  arg[1] = zbar;
  arg[2] = p + @N@_STATE_START;
  arg[3] = dq;
  res[0] = 0;
  res[1] = znew;
  return @name@_recover_fn(arg, res, iwork, rwork, 0) == 0;
}
