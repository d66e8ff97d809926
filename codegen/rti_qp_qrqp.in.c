/* @name@'s feedback QP by CasADi's generated qrqp, inline (trajopt.export_rti): u_0 and the new
 * iterate znew for the measured x, 1 on success. No arena: qrqp works in the static arrays. */
unsigned long @name@_arena_used(void) { return 0; }
unsigned long @name@_arena_bytes(void) { return 0; }

/* nothing to prepare (qrqp factorizes inside the feedback function), and the feedback gives the
 * whole step at once */
static int prepare_qp(void) { return 1; }
static int complete_step(void) { return 1; }

static int feedback_qp(const @name@_real* x, @name@_real* u0) {
  @name@_real viol = 0;
  arg[0] = data;
  arg[1] = zbar;
  arg[2] = x;
  res[0] = u0;
  res[1] = znew;
  res[2] = res[3] = res[4] = 0;
  res[5] = &viol;
#ifdef @N@_SINGLE_PRECISION /* qrqp with tolerances float reaches (trajopt.export_rti.FLOAT_QRQP_OPTIONS) */
  return @name@_feedback_fn_single(arg, res, iwork, rwork, 0) == 0;
#else
  return @name@_feedback_fn(arg, res, iwork, rwork, 0) == 0;
#endif
}
