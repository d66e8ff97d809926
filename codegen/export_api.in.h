/* @name@: a robust MPC controller exported by casadi_rmpc (self-contained C99, static memory).
 * See README.md. */
@top@#define @N@_MEMBERS @members@  /* declarations solved per step; labels (horizons N_t): @labels@ */
#define @N@_NZ_MAX @nz_max@

#define @N@_OK 0
#define @N@_FAILED 1
#define @N@_INACCURATE 2
#define @N@_BAD_INPUT 3
#define @N@_INFEASIBLE 4
#define @N@_BACKUP 5  /* Algorithm 1: out.u is the stored plan's backup (4.15), certified by Theorem 4.1 */

typedef struct {
  @name@_real x[@N@_NX];  /* the measured state */
@fields@
} @name@_inputs;

typedef struct {
  @name@_real u[@N@_NU];  /* the input to apply: the solver's, or the last certified one after a fault */
  @name@_real z[@N@_NZ_MAX];  /* the decision vector of the chosen member (@N@_NZ_MAX entries, nz used) */
  int nz;
  @name@_real objective;  /* the declared cost at z */
  @name@_real primal_residual;  /* largest violation of the chosen member's bounds at z */
  int horizon;  /* the chosen member's label (its horizon N_t), 0 when none is certified */
  int member_status[@N@_MEMBERS];  /* every member's status (-1: not solved this step, Algorithm 1) */
  int status;  /* @N@_OK, or why out.u is the last certified input */
} @name@_outputs;

/* Set the solvers up (DAQP's factorizations, from the static arena); called by the first step if
 * not before. Returns 0, or -1 when a setup failed (a Hessian that is not positive definite). */
int @name@_init(void);
/* Every parameter at its declared default (the measured state at 0). */
void @name@_default_inputs(@name@_inputs* in);
/* Solve for the inputs; returns out->status. No allocation; the state kept between calls is the
 * working sets (warm starts) and the last certified input. */
int @name@_step(const @name@_inputs* in, @name@_outputs* out);
/* Forget the working sets and the last input (a new run). */
void @name@_reset(void);
/* Bytes of the static arena DAQP's setup used, and its size. */
unsigned long @name@_arena_used(void);
unsigned long @name@_arena_bytes(void);
@extra@
#endif
