/* The invariant C of the warm-started DAQP backend (casadi_rmpc.codegen.warm): appended to the
   constants and #defines that warm_source writes per declaration; PREFIX, LIBHASH and HASH are
   replaced by the symbol prefix, the hash function's name and the library's digest. */
/* DAQP reads H and A and never writes them: both are used in place (constant, in flash on a
   microcontroller). DAQP's constraints are the NZ simple bounds, then the NGR general rows kept;
   row i of the declaration feeds constraint TGT[i] with scale SCL[i]. */
/* Arow: the NCR rows of A whose entries move (CROWS[q] in row q), at the last parameters; the other
   rows stay in A, constant (flash on a microcontroller): no copy of A in RAM. */
static c_float Arow[NCR * NZ + 1];
static int row_q[NGR + 1];  /* q of a kept row in Arow, -1 for a row that does not move */
static c_float f[NZ], bl[NZ + NGR], bu[NZ + NGR], b[NG + 1], lam[NZ + NGR], Az[NGR + 1];
static int sense[NZ + NGR];
static c_float mp_last[NMP + 1];
/* wacc: the accumulators of f(p), b(p), g and the certificate. Double in a double build; in a
   float build float too, since a Cortex-M4F has no double FPU (each double operation would be a
   library call of tens of instructions); the margins and the refinement below make up for it. */
#ifdef DAQP_SINGLE_PRECISION
typedef float wacc;
#define WABS fabsf
#define WSQRT sqrtf
#else
typedef double wacc;
#define WABS fabs
#define WSQRT sqrt
#endif
static const c_float WBIG = 1e30, WHALF = 0.5;
/* DAQP's default tolerances are set for double (zero_tol 1e-11, dual_tol 1e-12, prog_tol 1e-14:
   below float's epsilon, 1.2e-7, so a float solve cycles to its iteration limit); a float build
   sets tolerances float reaches, relative to DAQP's unit-normalized rows. */
#ifdef DAQP_SINGLE_PRECISION
#define WARM_PRIMAL_TOL ((c_float)FLOAT_PRIMAL_TOL)
#define WARM_DUAL_TOL 1e-6f
#define WARM_ZERO_TOL 1e-7f
#define WARM_PROG_TOL 1e-7f
#define WARM_PIVOT_TOL 1e-4f
static DAQPSettings float_settings;
static c_float bump[NZ + NGR];  /* the refinement's extra margins, per DAQP constraint (solve) */
#else
#define WARM_PRIMAL_TOL PRIMAL_TOL
#define WARM_ZERO_TOL DEFAULT_ZERO_TOL
#endif
static DAQPProblem qp;
static DAQPWorkspace work;
static int ready = 0, cold = 1, have_mp = 0;
static long matrix_updates = 0;

const char* LIBHASH(void) { return "HASH"; }

int PREFIX_sizes(int* nz, int* ng, int* np) { *nz = NZ; *ng = NG; *np = NP; return 0; }

void PREFIX_reset(void) { cold = 1; }  /* the next solve starts from the equalities only */

long PREFIX_matrix_updates(void) { return matrix_updates; }

/* A(p) = A0 + sum_j p_j A_j for the matrix parameters; 1 if it changed since the last solve */
static int set_matrix(const c_float* p) {
  if (NMP == 0) return 0;
  int changed = !have_mp;
  for (int k = 0; k < NMP && !changed; ++k) changed = p[MP[k]] != mp_last[k];
  if (!changed) return 0;
  for (int k = 0; k < NMP; ++k) mp_last[k] = p[MP[k]];
  have_mp = 1;
  for (int q = 0; q < NCR; ++q) memcpy(Arow + q * NZ, A + CROWS[q] * NZ, sizeof(c_float) * NZ);
  for (int k = 0; k < NAP; ++k) Arow[row_q[AP_IDX[k] / NZ] * NZ + AP_IDX[k] % NZ] += p[AP_P[k]] * AP_VAL[k];
  return 1;
}

/* b(p) of every row, and DAQP's bounds as the tightest its rows give. Sides that cross by more
   than rounding are an infeasible QP (two rows contradict): returns -1. Sides that meet (a
   pinned stage of a shrinking horizon: -ē <= 0 and ē <= 0) are held twice DAQP's zero tolerance
   apart, about their midpoint: DAQP would mark such a constraint an equality, join it to the
   working set only in a cold start and never unmark it (the stage is free again at the next
   task); held apart, it is an inequality DAQP activates at either side, as the two rows were. */
static int set_bounds(const c_float* p) {
  for (int i = 0; i < NZ; ++i) { bl[i] = LB[i]; bu[i] = UB[i]; }
  for (int i = NZ; i < NZ + NGR; ++i) { bl[i] = -WBIG; bu[i] = WBIG; }
  for (int i = 0; i < NG; ++i) {
    wacc s = B0[i];
    for (int k = BP_PTR[i]; k < BP_PTR[i + 1]; ++k) s += BP_VAL[k] * p[BP_IDX[k]];
    b[i] = s;
    const c_float lo = LB[NZ + i] <= -WBIG ? -WBIG : LB[NZ + i] - b[i];
    const c_float hi = UB[NZ + i] >= WBIG ? WBIG : UB[NZ + i] - b[i];
    const int t = TGT[i];
    const c_float c = SCL[i];
    const c_float l = c > 0 ? (lo <= -WBIG ? -WBIG : lo / c) : (hi >= WBIG ? -WBIG : hi / c);
    const c_float h = c > 0 ? (hi >= WBIG ? WBIG : hi / c) : (lo <= -WBIG ? WBIG : lo / c);
    if (l > bl[t]) bl[t] = l;
    if (h < bu[t]) bu[t] = h;
  }
#ifdef DAQP_SINGLE_PRECISION
  /* the certificate's margin (warm.float_margins): each inequality moved inward by DAQP's primal
     tolerance in its own units, where both sides stay apart; finite sides only */
  for (int i = 0; i < NZ + NGR; ++i) {
    const c_float m = FLOAT_MARGIN[i] + bump[i];
    if (EQ[i] || bu[i] - bl[i] <= 4 * m) continue;
    if (bl[i] > -WBIG) bl[i] += m;
    if (bu[i] < WBIG) bu[i] -= m;
  }
#endif
  const c_float apart = 2 * WARM_ZERO_TOL, cross = (c_float)(64 * REAL_EPS > 1e-9 ? 64 * REAL_EPS : 1e-9);
  for (int i = 0; i < NZ + NGR; ++i) {
    if (EQ[i] || bu[i] - bl[i] >= apart) continue;
    const c_float mid = WHALF * (bl[i] + bu[i]);
    if (bl[i] - bu[i] > cross * (1 + WABS(mid))) return -1;
    const c_float w = apart + (c_float)(4 * REAL_EPS) * WABS(mid);
    bl[i] = mid - WHALF * w;
    bu[i] = mid + WHALF * w;
  }
  return 0;
}

/* DAQP's update_M + normalize_M (DAQP 0.5, utils.c) restricted to the general rows CROWS that
   moved: M_r = A_r R^-1 (undoing the simple-bound scaling folded into Rinv), then the row's unit
   scaling. A row that became zero is ignored, as DAQP's normalize_M ignores one (IMMUTABLE), until
   it moves again. */
static void update_rows(void) {
  const int n = work.n, stop_id = work.n - work.ms;
  for (int q = 0; q < NCR; ++q) {
    const int r = CROWS[q];
    c_float* M = work.M;
    const c_float* Ar = Arow + q * NZ - r * NZ;  /* indexed as the full matrix: row r at its offset */
    if (work.Rinv != NULL) {
      int disp2 = n * (r + 1) - 1, disp = n * (n + 1) / 2, j = 0;
      for (; j < stop_id; ++j) {
        for (int i = 0; i < j; ++i) M[disp2 - i] += work.Rinv[--disp] * Ar[disp2 - j];
        M[disp2 - j] = work.Rinv[--disp] * Ar[disp2 - j];
      }
      for (; j < n; ++j) {
        for (int i = 0; i < j; ++i) M[disp2 - i] += (work.Rinv[--disp] / work.scaling[n - j - 1]) * Ar[disp2 - j];
        M[disp2 - j] = (work.Rinv[--disp] / work.scaling[n - j - 1]) * Ar[disp2 - j];
      }
    } else {
      for (int i = 0; i < n; ++i) M[r * n + i] = Ar[r * n + i] * (work.RinvD != NULL ? work.RinvD[i] : (c_float)1);
    }
    wacc s = 0;
    for (int i = 0; i < n; ++i) s += M[r * n + i] * M[r * n + i];
    if (s < work.settings->zero_tol) {
      work.sense[work.ms + r] |= IMMUTABLE;
      continue;
    }
    if (!EQ[work.ms + r]) work.sense[work.ms + r] &= ~IMMUTABLE;
    s = 1 / WSQRT(s);
    work.scaling[work.ms + r] = s;
    for (int i = 0; i < n; ++i) M[r * n + i] *= s;
  }
}

int PREFIX_init(void) {
  if (ready) return 1;
  for (int r = 0; r < NGR; ++r) row_q[r] = -1;
  for (int q = 0; q < NCR; ++q) row_q[CROWS[q]] = q;
  for (int i = 0; i < NZ; ++i) f[i] = F0[i];
  if (set_bounds(PDEF) < 0)  /* infeasible at the defaults: any consistent bounds do for the setup */
    for (int i = 0; i < NZ + NGR; ++i) if (bl[i] > bu[i]) bu[i] = bl[i] + 1;
  for (int i = 0; i < NZ + NGR; ++i) sense[i] = EQ[i] ? 5 : 0;
  qp.n = NZ; qp.m = NZ + NGR; qp.ms = NZ;
  qp.H = (c_float*)H; qp.f = f; qp.A = (c_float*)A; qp.bupper = bu; qp.blower = bl; qp.sense = sense;
  c_float t;
#ifdef DAQP_SINGLE_PRECISION
  daqp_default_settings(&float_settings);  /* the primal tolerance is set below, in both precisions */
  float_settings.dual_tol = WARM_DUAL_TOL;
  float_settings.zero_tol = WARM_ZERO_TOL;
  float_settings.progress_tol = WARM_PROG_TOL;
  float_settings.pivot_tol = WARM_PIVOT_TOL;
  /* DAQP calls 10 steps without a visible rise of its objective a cycle; in float a degenerate QP's
     rises fall below the objective's rounding for longer (P-2.25's DF: 652 of 1000 states "cycled") */
  float_settings.cycle_tol = 100;
  work.settings = &float_settings;
#endif
  int flag = setup_daqp(&qp, &work, &t);
  /* the interpreted DAQP's setting (solvers.qp.DAQP_PRIMAL_TOL): a row violated by more is worked */
  if (flag >= 0) work.settings->primal_tol = WARM_PRIMAL_TOL;
  if (flag >= 0 && set_matrix(PDEF)) {  /* the moved rows at the default learned quantities */
    update_rows();
    reset_daqp_workspace(&work);
  }
  ready = flag >= 0;
  cold = 0;  /* setup left only the equalities active */
  return flag;
}

static double last_residual = INFINITY;

/* the largest violation of lbz <= z <= ubz and lbg <= g <= ubg at the last solve (inf if a value
   is not finite): the primal certificate, computed where z and g are */
double PREFIX_residual(void) { return last_residual; }

static void outputs(const c_float* p, c_float* z, c_float* g, c_float* obj) {
  wacc o = C0;
  for (int i = 0; i < NZ; ++i) {
    wacc hz = 0;
    for (int j = 0; j < NZ; ++j) hz += H[i * NZ + j] * z[j];
    o += WHALF * z[i] * hz + f[i] * z[i];
  }
  for (int j = 0; j < NP; ++j) {
    wacc pp = 0;
    for (int k = PP_PTR[j]; k < PP_PTR[j + 1]; ++k) pp += PP_VAL[k] * p[PP_IDX[k]];
    o += QV[j] * p[j] + WHALF * p[j] * pp;
  }
  *obj = o;
  for (int r = 0; r < NGR; ++r) {
    const c_float* a = row_q[r] < 0 ? A + r * NZ : Arow + row_q[r] * NZ;
    wacc s = 0;
    for (int j = 0; j < NZ; ++j) s += a[j] * z[j];
    Az[r] = s;
  }
  for (int i = 0; i < NG; ++i) g[i] = b[i] + SCL[i] * (TGT[i] < NZ ? z[TGT[i]] : Az[TGT[i] - NZ]);
  wacc r = 0;
  for (int i = 0; i < NZ + NG; ++i) {
    const wacc v = i < NZ ? z[i] : g[i - NZ];
    if (!isfinite(v)) { r = WBIG; break; }
    if (LB[i] - v > r) r = LB[i] - v;
    if (v - UB[i] > r) r = v - UB[i];
  }
  last_residual = r >= WBIG ? INFINITY : (double)r;
}

#ifdef DAQP_SINGLE_PRECISION
/* Refinement of a float answer the certificate would refuse (its residual above half the float
   tolerance FLOAT_RESIDUAL_TOL): each violated row moves its DAQP constraint inward by twice its
   violation, in the constraint's units. Seen on P-2.25's DF: terminal rows with terms in the
   hundreds evaluated 1e-4 to 1e-3 outside, which one re-solve from the same working set mends.
   Returns 0 when no constraint could move. PREFIX_tighten is the same against a g computed
   elsewhere (an export's certificate), PREFIX_resolve the re-solve that follows it. */
int PREFIX_tighten(const c_float* z, const c_float* g) {
  int moved = 0;
  for (int i = 0; i < NZ + NG; ++i) {
    const c_float v = i < NZ ? z[i] : g[i - NZ];
    const c_float over = v - UB[i] > LB[i] - v ? v - UB[i] : LB[i] - v;
    if (!(over > 0)) continue;
    const int t = i < NZ ? i : TGT[i - NZ];
    const c_float c = i < NZ ? 1 : WABS(SCL[i - NZ]);
    bump[t] += 2 * over / c;
    moved = 1;
  }
  return moved;
}

int PREFIX_resolve(const c_float* p, c_float* z, c_float* g, c_float* obj, int* iters) {
  DAQPResult res;
  res.x = z;
  res.lam = lam;
  set_bounds(p);
  update_ldp(UPDATE_d, &work);
  daqp_solve(&res, &work);  /* warm, from the working set just found */
  cold = !(res.exitflag == 1 || res.exitflag == 2);
  *iters += res.iter;
  outputs(p, z, g, obj);
  return res.exitflag;
}
#endif

/* z, g: outputs; obj: objective with its p-dependent constant; returns DAQP's exit flag */
int PREFIX_solve(const c_float* p, c_float* z, c_float* g, c_float* obj, int* iters, int warm) {
  if (!ready && PREFIX_init() < 0) return -100;
#ifdef DAQP_SINGLE_PRECISION
  memset(bump, 0, sizeof bump);
#endif
  for (int i = 0; i < NZ; ++i) {
    wacc s = F0[i];
    for (int k = FP_PTR[i]; k < FP_PTR[i + 1]; ++k) s += FP_VAL[k] * p[FP_IDX[k]];
    f[i] = s;
  }
  if (set_bounds(p) < 0) {  /* certified infeasible by two of its rows, before DAQP */
    for (int i = 0; i < NZ; ++i) z[i] = 0;
    outputs(p, z, g, obj);  /* with the matrix of the last solve: set_matrix's update stays pending */
    *iters = 0;
    cold = 1;
    return -1;
  }
  int moved = set_matrix(p);
  if (moved) {  /* a learned set changed the constraint matrix: M = A R^-1 on the rows that moved */
    update_rows();
    reset_daqp_workspace(&work);  /* the working set's factorization used the old rows */
    update_ldp(UPDATE_v + UPDATE_d, &work);
    ++matrix_updates;
    /* warm: re-factor the previous working set with the new rows; cold: the equalities only */
    if (!(warm && !cold && activate_constraints(&work) >= 0)) {
      for (int i = 0; i < NZ + NGR; ++i) if (!(work.sense[i] & IMMUTABLE)) work.sense[i] &= ~ACTIVE;
      reset_daqp_workspace(&work);
      activate_constraints(&work);
    }
  } else {
    update_ldp(UPDATE_v + UPDATE_d, &work);
  }
  if (!warm || cold) {
    deactivate_constraints(&work);
    reset_daqp_workspace(&work);
    activate_constraints(&work);
  }
  DAQPResult res;
  res.x = z;
  res.lam = lam;
  daqp_solve(&res, &work);
  cold = !(res.exitflag == 1 || res.exitflag == 2);
  *iters = res.iter;
  outputs(p, z, g, obj);
  int flag = res.exitflag;
#ifdef DAQP_SINGLE_PRECISION
  for (int pass = 0; pass < 2 && !cold && last_residual > 0.5 * FLOAT_RESIDUAL_TOL && PREFIX_tighten(z, g); ++pass)
    flag = PREFIX_resolve(p, z, g, obj, iters);
#endif
  return flag;
}
