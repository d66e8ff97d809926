
/* ---- The real-time iteration of one sample on the stage kernel (trajopt.mhe_rti, qp_solver
 * "riccati", compiled): the stages' data at z by the generated @data_fn@, the QP by
 * stage_qp_solve, z moved by its step, the data again at the new z, whose residuals (with the
 * step's multipliers) decide whether another QP follows: at most max_it QPs, no Python between
 * them. The data at the last point is kept, so a sample costs one evaluation more than QPs. ---- */

#define STAGE_RTI_N @N@
#define STAGE_RTI_NX @nx@
#define STAGE_RTI_NU @nu@
#define STAGE_RTI_NG @ng@
#define STAGE_RTI_NZ_STEP ((STAGE_RTI_N + 1) * STAGE_RTI_NX + STAGE_RTI_N * STAGE_RTI_NU)
#define STAGE_RTI_NG_PAD ((STAGE_RTI_N + 1) * (STAGE_RTI_NG > 0 ? STAGE_RTI_NG : 1))

/* the data vector's pieces, in stage_qp_solve's order */
static const long stage_rti_offset[16] = {@offsets@};

long stage_rti_work_size(void) {
    return stage_qp_work_size(STAGE_RTI_N, STAGE_RTI_NX, STAGE_RTI_NU, STAGE_RTI_NG) + @sz_w@ + @sz_iw@ + 1
           + STAGE_RTI_NZ_STEP + (STAGE_RTI_N + 1) * STAGE_RTI_NX + STAGE_RTI_N * STAGE_RTI_NU + STAGE_RTI_NG_PAD
           + STAGE_RTI_N * STAGE_RTI_NX;
}

static int stage_rti_data(const double* z, const double* p, double* data, casadi_real* w, casadi_int* iw) {
    const casadi_real* arg[@sz_arg@ + 1];
    casadi_real* res[@sz_res@ + 1];
    arg[0] = z;
    arg[1] = p;
    res[0] = data;
    return @data_fn@(arg, res, iw, w, 0);
}

/* Returns 0 when a QP's step left the primal residual at most primal_tol, 1 when max_it QPs did
 * not, 2 when the data could not be evaluated, 10 + s when a QP failed with kernel status s. z (the
 * declaration's order) holds the last iterate; lam_g and lam_z its QP's multipliers, scattered by
 * the index maps (z_of_step: the kernel's step -> z; dyn_rows, g_rows with rows_real: lam_dyn and
 * the real rows of lam_rows -> g); residuals = (primal, dual) at z. */
int stage_rti_sample(int max_it, double primal_tol, double qp_tol, double* z, const double* p, const int* z_of_step,
                     const int* dyn_rows, const int* g_rows, const int* rows_real, int n_rows_real, double* lam_g,
                     double* lam_z, double* residuals, int* iterations, double* data, double* work) {
    const long* o = stage_rti_offset;
    double* kwork = work;
    casadi_real* w = kwork + stage_qp_work_size(STAGE_RTI_N, STAGE_RTI_NX, STAGE_RTI_NU, STAGE_RTI_NG);
    casadi_int* iw = (casadi_int*)(w + @sz_w@);
    double* step = (double*)(iw) + @sz_iw@ + 1;
    double* lam_x = step + STAGE_RTI_NZ_STEP;
    double* lam_u = lam_x + (STAGE_RTI_N + 1) * STAGE_RTI_NX;
    double* lam_rows = lam_u + STAGE_RTI_N * STAGE_RTI_NU;
    double* lam_dyn = lam_rows + STAGE_RTI_NG_PAD;
    const double* d = data;
    int status = 1, it = 0, qp_iterations = 0;
    residuals[0] = residuals[1] = HUGE_VAL;
    if (stage_rti_data(z, p, data, w, iw)) { *iterations = 0; return 2; }
    for (it = 1; it <= max_it; ++it) {
        int s = stage_qp_solve(STAGE_RTI_N, STAGE_RTI_NX, STAGE_RTI_NU, STAGE_RTI_NG, d + o[0], d + o[1], d + o[2],
                               d + o[3], d + o[4], d + o[5], d + o[6], d + o[7], d + o[8], d + o[9], d + o[10],
                               d + o[11], d + o[12], d + o[13], d + o[14], d + o[15], qp_tol,
                               4 * (STAGE_RTI_NZ_STEP + (STAGE_RTI_N + 1) * STAGE_RTI_NG), step, lam_x, lam_u,
                               lam_rows, lam_dyn, &qp_iterations, kwork);
        if (s != 0) { status = 10 + s; break; }
        for (int i = 0; i < STAGE_RTI_NZ_STEP; ++i) z[z_of_step[i]] += step[i];
        if (stage_rti_data(z, p, data, w, iw)) { status = 2; break; }
        stage_qp_residuals(STAGE_RTI_N, STAGE_RTI_NX, STAGE_RTI_NU, STAGE_RTI_NG, d + o[0], d + o[1], d + o[2],
                           d + o[6], d + o[7], d + o[8], d + o[9], d + o[10], d + o[11], d + o[12], d + o[13],
                           d + o[14], d + o[15], lam_x, lam_u, lam_rows, lam_dyn, residuals, residuals + 1);
        if (residuals[0] <= primal_tol) { status = 0; break; }
    }
    *iterations = it > max_it ? max_it : it;
    for (int i = 0; i < (STAGE_RTI_N + 1) * STAGE_RTI_NX; ++i) lam_z[z_of_step[i]] = lam_x[i];
    for (int i = 0; i < STAGE_RTI_N * STAGE_RTI_NU; ++i)
        lam_z[z_of_step[(STAGE_RTI_N + 1) * STAGE_RTI_NX + i]] = lam_u[i];
    for (int i = 0; i < STAGE_RTI_N * STAGE_RTI_NX; ++i) lam_g[dyn_rows[i]] = lam_dyn[i];
    for (int i = 0; i < n_rows_real; ++i) lam_g[g_rows[i]] = lam_rows[rows_real[i]];
    return status;
}
