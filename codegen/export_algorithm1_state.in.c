
/* ---- Algorithm 1's state: the time, the latest feasible plan, the transitions since */
#define ALG_N @alg_n@
static @name@_real cand_v[ALG_N * @N@_NU], cand_M[ALG_N * ALG_N * @N@_NU * @N@_NX + 1];
static @name@_real plan_v[ALG_N * @N@_NU], plan_M[ALG_N][ALG_N][@N@_NU * @N@_NX];
static @name@_real hist_x[ALG_N + 1][@N@_NX], hist_u[ALG_N + 1][@N@_NU], hist_xn[ALG_N + 1][@N@_NX];
static @name@_real w_hat[ALG_N][@N@_NX];
static int have_plan = 0, plan_t = 0, plan_n = 0, n_hist = 0, n_w = 0, pending = 0;
static long t_now = 0, model_mismatch = 0;
static const int BLOCK_COUNT[ALG_N] = {@block_count@};
@blocks@static const int (*const BLOCKS[ALG_N])[2] = {@block_names@};

int @rp@_qp_init(void);
void @rp@_qp_reset(void);
int @rp@_qp_solve(const @name@_real* p, @name@_real* z, @name@_real* g, @name@_real* obj, int* iters, int warm);
#define @P@_NP @np@
#define @P@_NZ @nz@
#define @P@_NG @ng@
static const @name@_real @P@_LBZ[@P@_NZ] = @lbz@;
static const @name@_real @P@_UBZ[@P@_NZ] = @ubz@;
static const @name@_real @P@_LBG[@P@_NG] = @lbg@;
static const @name@_real @P@_UBG[@P@_NG] = @ubg@;

static @name@_real violation(const @name@_real* v, const @name@_real* lo, const @name@_real* hi, int n);

/* the least-norm disturbance of the transition (x, u) -> xn; 0 with a mismatch when none is found */
static void reconstruct(const @name@_real* x, const @name@_real* u, const @name@_real* xn, @name@_real* w) {
  static @name@_real p[@P@_NP], z[@P@_NZ], g[@P@_NG], gq[@P@_NG];
  @name@_real obj, slack = 0;
  int i, iters, flag;
@packs@
  flag = @rp@_qp_solve(p, z, gq, &obj, &iters, 1);
  if (!(flag == 1 || flag == 2) && flag != -1) {
    @rp@_qp_reset();
    flag = @rp@_qp_solve(p, z, gq, &obj, &iters, 0);
  }
  if (flag == 1 || flag == 2) {
    arg[0] = z;
    arg[1] = p;
    res[0] = g;
    @rp@_maps(arg, res, iwork, rwork, 0);
  }
  if (!(flag == 1 || flag == 2) || violation(z, @P@_LBZ, @P@_UBZ, @P@_NZ) > RESIDUAL_TOL
      || violation(g, @P@_LBG, @P@_UBG, @P@_NG) > RESIDUAL_TOL) {
    for (i = 0; i < @N@_NX; ++i) w[i] = 0;
    ++model_mismatch;
    return;
  }
  for (i = 0; i < @N@_NX; ++i) {
    w[i] = z[@w_start@ + i];
    slack += fabs(z[@s_start@ + i]);
  }
  if (slack > 1e-7) ++model_mismatch;  /* the transition left the model: reported, w still used */
}

long @name@_model_mismatches(void) { return model_mismatch; }

static void clear_algorithm1_state(void) {
  have_plan = plan_t = plan_n = n_hist = n_w = pending = 0;
  t_now = 0;
}
