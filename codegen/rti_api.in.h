/* @name@: the real-time iteration of a nonlinear MPC, exported by casadi_rmpc (C99, static memory). */
@top@#define @N@_NZ @nz@  /* the NLP's variables: the guess */
#define @N@_NQ @nq@  /* the condensed QP's variables */
#define @N@_OK 0
#define @N@_FAILED 1
#define @N@_BAD_INPUT 3
#define @N@_INFEASIBLE 4

typedef struct {
  @name@_real x[@N@_NX];  /* the measured state (used by step; prepare ignores it) */
@fields@
} @name@_inputs;

typedef struct {
  @name@_real u[@N@_NU];  /* u_0 of the new iterate, or the last good input after a fault */
  @name@_real x0_violation;  /* how far x is outside x_0's bounds (0 inside) */
  int status;
} @name@_outputs;

int @name@_init(void);
void @name@_default_inputs(@name@_inputs* in);
void @name@_set_guess(const @name@_real* z);
const @name@_real* @name@_guess(void);
int @name@_prepare(const @name@_inputs* in);
int @name@_feedback(const @name@_real* x, @name@_outputs* out);
int @name@_step(const @name@_inputs* in, @name@_outputs* out);
unsigned long @name@_arena_used(void);
unsigned long @name@_arena_bytes(void);

#endif
