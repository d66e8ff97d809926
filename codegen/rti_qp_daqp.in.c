/* @name@'s feedback QP by DAQP's own C (daqp/, its workspace in @name@_arena.c), from a cold
 * start at every sample as the host RTI's CasADi DAQP: the condensed QP's H, g, A and bounds from
 * the generated @name@_qp_data_fn, DAQP's setup at the first sample and update_ldp after it (a
 * new H and A: R^-1 and M = A R^-1 again, no allocation), then the step from @name@_recover_fn. */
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

static int feedback_qp(const @name@_real* x, @name@_real* u0) {
  int i;
  DAQPResult r;
  arg[0] = data;
  arg[1] = zbar;
  arg[2] = x;
  res[0] = qH;
  res[1] = qf;
  res[2] = qA;
  res[3] = qbl + @N@_NQ;
  res[4] = qbu + @N@_NQ;
  res[5] = qbl;
  res[6] = qbu;
  if (@name@_qp_data_fn(arg, res, iwork, rwork, 0) != 0) return 0;
  for (i = 0; i < QM; ++i) {  /* DAQP's infinity */
    if (qbl[i] < -DAQP_INF) qbl[i] = -DAQP_INF;
    if (qbu[i] > DAQP_INF) qbu[i] = DAQP_INF;
  }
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
  } else {
    for (i = 0; i < QM; ++i) qsense[i] = 0;
    if (update_ldp(UPDATE_Rinv + UPDATE_M + UPDATE_v + UPDATE_d + UPDATE_sense, &work) < 0) return 0;
    deactivate_constraints(&work);
    reset_daqp_workspace(&work);
    activate_constraints(&work);
  }
  r.x = dq;
  r.lam = qlam;
  daqp_solve(&r, &work);
  if (!(r.exitflag == 1 || r.exitflag == 2)) return 0;
  arg[3] = dq;
  res[0] = u0;
  res[1] = znew;
  return @name@_recover_fn(arg, res, iwork, rwork, 0) == 0;
}
