/* @name@: Chapter 6's set-membership learner on the target: the template form of (6.6)-(6.7) on
 * a box template, every row axis-aligned, so each update is an intersection of intervals per axis
 * (no LP). Θ_t = {θ : T θ <= offsets}; predicted sets (6.12) by the rate set's support. */
#include "@name@_config.h"
#include <math.h>
#include <string.h>

#include "@name@.h"

@data@
static @name@_real offsets[NT];
static long inconsistent = 0;

void @name@_learner_reset(void) {
  memcpy(offsets, OFFSETS0, sizeof offsets);
  inconsistent = 0;
}

/* template offsets of {θ : row_r θ <= b_r, r < rows}; 0, or 1 when the set is empty */
static int hull(const @name@_real* b, int rows, @name@_real* out) {
  @name@_real hi[NP_THETA], lo[NP_THETA];
  int i, r;
  for (i = 0; i < NP_THETA; ++i) { hi[i] = INFINITY; lo[i] = -INFINITY; }
  for (r = 0; r < rows; ++r) {
    @name@_real bound = b[r] / ROW_COEF[r];
    i = ROW_AXIS[r];
    if (ROW_COEF[r] > 0) { if (bound < hi[i]) hi[i] = bound; }
    else if (bound > lo[i]) lo[i] = bound;
  }
  for (i = 0; i < NP_THETA; ++i) if (lo[i] > hi[i] + 1e-9) return 1;
  for (r = 0; r < NT; ++r) out[r] = T_SIGN[r] > 0 ? hi[T_AXIS[r]] : -lo[T_AXIS[r]];
  return 0;
}

int @name@_learn(const @name@_real* x, const @name@_real* u, const @name@_real* x_next) {
  @name@_real b[NR], fresh[NT];
  int i, j;
  for (i = 0; i < @nx@; ++i) if (!isfinite(x[i]) || !isfinite(x_next[i])) return 2;  /* Θ_t unchanged */
  for (j = 0; j < @N@_NU; ++j) if (!isfinite(u[j])) return 2;
  for (i = 0; i < NT; ++i) b[i] = offsets[i] + RATE_SUPPORT[i];
  for (i = 0; i < NR - NT - 2 * @nx@; ++i) b[NT + i] = OMEGA_B[i];
  for (i = 0; i < @nx@; ++i) {  /* E θ_(t+1) in r + [-w̄ + ν̲, w̄ + ν̄], r = x+ - A x - B u */
    @name@_real r = x_next[i];
    for (j = 0; j < @nx@; ++j) r -= AM[i][j] * x[j];
    for (j = 0; j < @N@_NU; ++j) r -= BM[i][j] * u[j];
    b[NPRIOR + i] = -r + W_BAR[i] - NU_LO[i];
    b[NPRIOR + @nx@ + i] = r + W_BAR[i] + NU_HI[i];
  }
  if (hull(b, NR, fresh) == 0) {
    memcpy(offsets, fresh, sizeof offsets);
    return 0;
  }
  hull(b, NPRIOR, offsets);  /* inconsistent: keep the prediction without the data rows */
  ++inconsistent;
  return 1;
}

void @name@_learned_inputs(@name@_inputs* in) {
  @name@_real b[NPRIOR];
  int i, k;
  for (i = 0; i < NT; ++i) in->@parameter@[i] = offsets[i];
  for (k = 1; k < HORIZON; ++k) {
    for (i = 0; i < NT; ++i) b[i] = offsets[i] + k * RATE_SUPPORT[i];
    for (i = NT; i < NPRIOR; ++i) b[i] = OMEGA_B[i - NT];
    hull(b, NPRIOR, in->@parameter@ + k * NT);
  }
}

const @name@_real* @name@_learned_offsets(void) { return offsets; }

long @name@_inconsistent_updates(void) { return inconsistent; }
