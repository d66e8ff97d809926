
/* ---- member @m_label@: declaration @d_name@ (@d_n_z@ variables, @d_n_g@ constraints) */
#define @P@_NP @d_n_p@
#define @P@_NZ @d_n_z@
#define @P@_NG @d_n_g@
static const @plan_name@_real @P@_P_DEFAULT[@P@_NP] = @defaults@;
static const @plan_name@_real @P@_LBZ[@P@_NZ] = @lbz@;
static const @plan_name@_real @P@_UBZ[@P@_NZ] = @ubz@;
static const @plan_name@_real @P@_LBG[@P@_NG > 0 ? @P@_NG : 1] = @lbg@;
static const @plan_name@_real @P@_UBG[@P@_NG > 0 ? @P@_NG : 1] = @ubg@;
@cut_data@
/* the certificate: the declaration's g, u0 and cost at z (CasADi), its bounds within tolerance */
static @plan_name@_real cert_g_@m_prefix@[@P@_NG > 0 ? @P@_NG : 1];
static int certify_@m_prefix@(int flag, const @plan_name@_real* z, const @plan_name@_real* p, @plan_name@_real* u0,
                         @plan_name@_real* f, @plan_name@_real* resid) {
  @plan_name@_real* g = cert_g_@m_prefix@;
  @plan_name@_real vz, vg;
@infeasible@  if (!(@ok_flag@)) return @plan_N@_FAILED;
  arg[0] = z;
  arg[1] = p;
  res[0] = g;
  res[1] = u0;
  res[2] = f;
  @m_prefix@_maps(arg, res, iwork, rwork, 0);
  vz = violation(z, @P@_LBZ, @P@_UBZ, @P@_NZ);
  vg = violation(g, @P@_LBG, @P@_UBG, @P@_NG);
  *resid = vz > vg ? vz : vg;
  return *resid <= RESIDUAL_TOL ? @plan_N@_OK : @plan_N@_INACCURATE;
}

static int solve_@m_prefix@(const @plan_name@_inputs* in, @plan_name@_real* z, @plan_name@_real* u0,
                        @plan_name@_real* f, @plan_name@_real* resid) {
  static @plan_name@_real p[@P@_NP];
@extra_decl@  int i, j, flag, status;
@reject@  (void)j;
  memcpy(p, @P@_P_DEFAULT, sizeof p);
  for (i = 0; i < @plan_N@_NX; ++i) p[@sx_start@ + i] = in->x[i];
@packs@
@solve@
@policy@  return status;
}
