/* A stagewise QP by Riccati recursion and a dual active set (Goldfarb-Idnani), for the real-time
 * iteration's QPs whose stages couple only through the dynamics (trajopt.stage_qp).
 *
 *   min  sum_{k<N} 1/2 [x;u]' [Q_k S_k'; S_k R_k] [x;u] + q_k'x + r_k'u  +  1/2 x_N'Q_N x_N + q_N'x_N
 *   s.t. x_{k+1} = A_k x_k + B_k u_k + c_k            (k < N; x_0 free: its weight is Q_0)
 *        lbx_k <= x_k <= ubx_k,  lbu_k <= u_k <= ubu_k,  lg_k <= D_k x_k + E_k u_k <= ug_k
 *
 * The equality-constrained QP is solved by one Riccati factorization (O(N (n_x + n_u)^3)); every
 * solve after it with other linear terms costs O(N (n_x + n_u)^2). The inequalities enter by
 * Goldfarb and Idnani's dual method: from the unconstrained minimizer, the most violated
 * constraint is added with a multiplier that grows until it holds (dropping an active one whose
 * multiplier reaches zero first). Each change needs one such solve (the constraint's response
 * w_j = H^-1 n_j on the dynamics' null space) and the Schur complement S = [n_i' w_j] of the active
 * set, refactored whole (the sets stay small). It ends at the QP's minimizer in finitely many
 * changes; z is then recomputed from the multipliers by one solve, so that stationarity holds to
 * rounding.
 *
 * Matrices are column-major (CasADi's dense layout); one-sided constraints n'z >= b stand for
 * each finite side (a lower bound n = +a, an upper bound n = -a). Multipliers come out with
 * CasADi's signs: grad f + J' lam_g + lam_z = 0, positive at an upper bound; lam_dyn are the
 * rows x_{k+1} - A_k x_k - B_k u_k - c_k = 0. No allocation: the caller passes stage_qp_work_size
 * doubles. Statuses: 0 solved, 1 iteration limit, 2 infeasible, 3 not positive definite, 4 the
 * active set outgrew its room, 5 a shape other than the build's. */
#include <math.h>
#include <string.h>

#define SQP_INF 1e300
/* The active set's room: at most n_z constraints can be independent, and the Schur complement and
 * the responses take room^2 + room n_z doubles, so it is capped for long horizons (a QP that needs
 * more returns status 4; raise it with -DSTAGE_QP_MAX_ACTIVE=...). */
#ifndef STAGE_QP_MAX_ACTIVE
#define STAGE_QP_MAX_ACTIVE 512
#endif
static long sqp_max_active(long nz) { return nz < STAGE_QP_MAX_ACTIVE ? nz : STAGE_QP_MAX_ACTIVE; }

/* A build for one shape fixes n_x and n_u at compile time (-DSTAGE_QP_NX=4 -DSTAGE_QP_NU=4, as
 * trajopt.stage_qp builds it): the small loops unroll, which halves a solve at n_x = n_u = 4.
 * Without them one build serves every shape. */
#ifdef STAGE_QP_NX
#define SQP_NX(s) STAGE_QP_NX
#define SQP_NU(s) STAGE_QP_NU
#else
#define SQP_NX(s) ((s)->nx)
#define SQP_NU(s) ((s)->nu)
#endif

typedef struct {
    int N, nx, nu, ng, nz, maxact;
    const double *A, *B, *c, *Q, *S, *R, *q, *r, *lbx, *ubx, *lbu, *ubu, *D, *E, *lg, *ug;
    double *P, *K, *Lu, *L0, *kk, *p, *t, *h, *lq, *lr; /* Riccati */
    double *Smat, *Lmat, *W, *wp, *dz, *sv, *rv, *lam;  /* active set */
    int *act;                                             /* packed constraint ids */
} sqp_t;

/* constraint ids: ((kind * (N+1) + k) * m + i) * 2 + side, kind 0 x box, 1 u box, 2 row; side 1 = upper */
static int sqp_m(const sqp_t* s) { int m = s->nx > s->nu ? s->nx : s->nu; return m > s->ng ? m : s->ng; }
static int sqp_id(const sqp_t* s, int kind, int k, int i, int side) {
    return ((kind * (s->N + 1) + k) * sqp_m(s) + i) * 2 + side;
}
static void sqp_unpack(const sqp_t* s, int id, int* kind, int* k, int* i, int* side) {
    int m = sqp_m(s);
    *side = id & 1; id >>= 1;
    *i = id % m; id /= m;
    *k = id % (s->N + 1); *kind = id / (s->N + 1);
}

long stage_qp_work_size(int N, int nx, int nu, int ng) {
    /* stage_qp_solve's carving, in its order; the active set has room for sqp_max_active */
    long nz = (long)(N + 1) * nx + (long)N * nu, ld = sqp_max_active(nz);
    (void)ng;
    return (long)(N + 1) * nx * nx + (long)N * nu * nx + (long)N * nu * nu + (long)nx * nx + (long)N * nu
           + (long)(N + 1) * nx + nx + nu + (long)(N + 1) * nx + (long)N * nu
           + 2 * ld * ld + ld * nz + 2 * nz + 3 * ld + (ld + 1) / 2 + 1;
}

/* ---- small dense helpers (column-major) ----
 * chol leaves the lower factor L of a positive definite matrix with its diagonal's reciprocals in
 * place of the diagonal (the solves then multiply: a division costs a dozen multiplications) */
static int chol(int n, double* L, int ld) {
    for (int j = 0; j < n; ++j) {
        double d = L[j + j * ld];
        for (int k = 0; k < j; ++k) d -= L[j + k * ld] * L[j + k * ld];
        if (!(d > 0)) return 0;
        d = 1.0 / sqrt(d);
        L[j + j * ld] = d;
        for (int i = j + 1; i < n; ++i) {
            double v = L[i + j * ld];
            for (int k = 0; k < j; ++k) v -= L[i + k * ld] * L[j + k * ld];
            L[i + j * ld] = v * d;
        }
    }
    return 1;
}
static inline void chol_solve(int n, const double* L, int ld, double* b) {
    for (int i = 0; i < n; ++i) {
        double v = b[i];
        for (int k = 0; k < i; ++k) v -= L[i + k * ld] * b[k];
        b[i] = v * L[i + i * ld];
    }
    for (int i = n - 1; i >= 0; --i) {
        double v = b[i];
        for (int k = i + 1; k < n; ++k) v -= L[k + i * ld] * b[k];
        b[i] = v * L[i + i * ld];
    }
}

/* ---- the Riccati factorization: P_k, K_k and the Cholesky factors of R_k + B'P B and of P_0 ---- */
static int sqp_factor(sqp_t* s, double* MA, double* MB) {
    int N = s->N; const int nx = SQP_NX(s), nu = SQP_NU(s);
    memcpy(s->P + (size_t)N * nx * nx, s->Q + (size_t)N * nx * nx, sizeof(double) * nx * nx);
    for (int k = N - 1; k >= 0; --k) {
        const double *A = s->A + (size_t)k * nx * nx, *B = s->B + (size_t)k * nx * nu;
        const double* M = s->P + (size_t)(k + 1) * nx * nx;
        double *Pk = s->P + (size_t)k * nx * nx, *Kk = s->K + (size_t)k * nu * nx, *Lu = s->Lu + (size_t)k * nu * nu;
        for (int j = 0; j < nx; ++j)
            for (int i = 0; i < nx; ++i) {
                double v = 0;
                for (int l = 0; l < nx; ++l) v += M[i + l * nx] * A[l + j * nx];
                MA[i + j * nx] = v;
            }
        for (int j = 0; j < nu; ++j)
            for (int i = 0; i < nx; ++i) {
                double v = 0;
                for (int l = 0; l < nx; ++l) v += M[i + l * nx] * B[l + j * nx];
                MB[i + j * nx] = v;
            }
        for (int j = 0; j < nu; ++j)
            for (int i = 0; i < nu; ++i) {
                double v = s->R[(size_t)k * nu * nu + i + j * nu];
                for (int l = 0; l < nx; ++l) v += B[l + i * nx] * MB[l + j * nx];
                Lu[i + j * nu] = v;
            }
        if (!chol(nu, Lu, nu)) return 0;
        /* G = S + B'MA (into K), K = -(R + B'MB)^-1 G column by column, P = Q + A'MA + G'K */
        double* G = MB + (size_t)nx * nu;
        for (int j = 0; j < nx; ++j)
            for (int i = 0; i < nu; ++i) {
                double v = s->S[(size_t)k * nu * nx + i + j * nu];
                for (int l = 0; l < nx; ++l) v += B[l + i * nx] * MA[l + j * nx];
                G[i + j * nu] = v;
                Kk[i + j * nu] = -v;
            }
        for (int j = 0; j < nx; ++j) chol_solve(nu, Lu, nu, Kk + (size_t)j * nu);
        for (int j = 0; j < nx; ++j)
            for (int i = 0; i <= j; ++i) {
                double v = s->Q[(size_t)k * nx * nx + i + j * nx];
                for (int l = 0; l < nx; ++l) v += A[l + i * nx] * MA[l + j * nx];
                for (int l = 0; l < nu; ++l) v += G[l + i * nu] * Kk[l + j * nu];
                Pk[i + j * nx] = v;
                Pk[j + i * nx] = v;
            }
    }
    memcpy(s->L0, s->P, sizeof(double) * nx * nx);
    return chol(nx, s->L0, nx);
}

/* The equality-constrained QP with linear terms (lq, lr) and dynamics offsets c (NULL: zero):
 * x into z[0 .. (N+1)nx), u into z[(N+1)nx ..]. */
static void sqp_solve(sqp_t* s, const double* lq, const double* lr, const double* c, double* z) {
    int N = s->N; const int nx = SQP_NX(s), nu = SQP_NU(s);
    double *x = z, *u = z + (size_t)(N + 1) * nx, *p = s->p, *t = s->t, *h = s->h;
    memcpy(p, lq + (size_t)N * nx, sizeof(double) * nx);
    for (int k = N - 1; k >= 0; --k) {
        const double *A = s->A + (size_t)k * nx * nx, *B = s->B + (size_t)k * nx * nu;
        const double* M = s->P + (size_t)(k + 1) * nx * nx;
        const double* Kk = s->K + (size_t)k * nu * nx;
        double* kk = s->kk + (size_t)k * nu;
        for (int i = 0; i < nx; ++i) {
            double v = p[i];
            if (c)
                for (int l = 0; l < nx; ++l) v += M[i + l * nx] * c[(size_t)k * nx + l];
            t[i] = v;
        }
        for (int i = 0; i < nu; ++i) {
            double v = lr[(size_t)k * nu + i];
            for (int l = 0; l < nx; ++l) v += B[l + i * nx] * t[l];
            h[i] = v;
            kk[i] = -v;
        }
        chol_solve(nu, s->Lu + (size_t)k * nu * nu, nu, kk);
        for (int i = 0; i < nx; ++i) {
            double v = lq[(size_t)k * nx + i];
            for (int l = 0; l < nx; ++l) v += A[l + i * nx] * t[l];
            for (int l = 0; l < nu; ++l) v += Kk[l + i * nu] * h[l];
            p[i] = v;
        }
    }
    for (int i = 0; i < nx; ++i) x[i] = -p[i];
    chol_solve(nx, s->L0, nx, x);
    for (int k = 0; k < N; ++k) {
        const double *A = s->A + (size_t)k * nx * nx, *B = s->B + (size_t)k * nx * nu;
        const double* Kk = s->K + (size_t)k * nu * nx;
        const double* xk = x + (size_t)k * nx;
        double *uk = u + (size_t)k * nu, *xn = x + (size_t)(k + 1) * nx;
        for (int i = 0; i < nu; ++i) {
            double v = s->kk[(size_t)k * nu + i];
            for (int l = 0; l < nx; ++l) v += Kk[i + l * nu] * xk[l];
            uk[i] = v;
        }
        for (int i = 0; i < nx; ++i) {
            double v = c ? c[(size_t)k * nx + i] : 0.0;
            for (int l = 0; l < nx; ++l) v += A[i + l * nx] * xk[l];
            for (int l = 0; l < nu; ++l) v += B[i + l * nx] * uk[l];
            xn[i] = v;
        }
    }
}

/* ---- one-sided constraints n'z >= b ---- */
static double sqp_value(const sqp_t* s, int id, const double* z) {
    int kind, k, i, side, ng = s->ng, N = s->N;
    const int nx = SQP_NX(s), nu = SQP_NU(s);
    sqp_unpack(s, id, &kind, &k, &i, &side);
    const double *x = z + (size_t)k * nx, *u = z + (size_t)(N + 1) * nx + (size_t)k * nu;
    double v;
    if (kind == 0) v = x[i];
    else if (kind == 1) v = u[i];
    else {
        v = 0;
        for (int l = 0; l < nx; ++l) v += s->D[(size_t)k * ng * nx + i + l * ng] * x[l];
        if (k < N)
            for (int l = 0; l < nu; ++l) v += s->E[(size_t)k * ng * nu + i + l * ng] * u[l];
    }
    return side ? -v : v;
}
static double sqp_bound(const sqp_t* s, int id) {
    int kind, k, i, side;
    sqp_unpack(s, id, &kind, &k, &i, &side);
    const double *lo, *hi;
    int at;
    if (kind == 0) { lo = s->lbx; hi = s->ubx; at = k * s->nx + i; }
    else if (kind == 1) { lo = s->lbu; hi = s->ubu; at = k * s->nu + i; }
    else { lo = s->lg; hi = s->ug; at = k * s->ng + i; }
    return side ? -hi[at] : lo[at];
}
/* adds scale * n_id to the linear terms (lq, lr) */
static void sqp_add_normal(const sqp_t* s, int id, double scale, double* lq, double* lr) {
    int kind, k, i, side, ng = s->ng;
    const int nx = SQP_NX(s), nu = SQP_NU(s);
    sqp_unpack(s, id, &kind, &k, &i, &side);
    if (side) scale = -scale;
    if (kind == 0) lq[(size_t)k * nx + i] += scale;
    else if (kind == 1) lr[(size_t)k * nu + i] += scale;
    else {
        for (int l = 0; l < nx; ++l) lq[(size_t)k * nx + l] += scale * s->D[(size_t)k * ng * nx + i + l * ng];
        if (k < s->N)
            for (int l = 0; l < nu; ++l) lr[(size_t)k * nu + l] += scale * s->E[(size_t)k * ng * nu + i + l * ng];
    }
}
/* w = H^-1 n_id on the dynamics' null space: the solve with linear term -n_id and c = 0 */
static void sqp_response(sqp_t* s, int id, double* w) {
    int N = s->N; const int nx = SQP_NX(s), nu = SQP_NU(s);
    memset(s->lq, 0, sizeof(double) * (N + 1) * nx);
    memset(s->lr, 0, sizeof(double) * N * nu);
    sqp_add_normal(s, id, -1.0, s->lq, s->lr);
    sqp_solve(s, s->lq, s->lr, NULL, w);
}

/* the inactive constraint of largest violation above tol (-1: none), one pass over the stages */
static void sqp_consider(const sqp_t* s, int nact, int id, double viol, double* worst, int* p) {
    if (!(viol > *worst)) return; /* also an infinite side: viol = -inf */
    for (int a = 0; a < nact; ++a)
        if (s->act[a] == id) return;
    *worst = viol;
    *p = id;
}
static int sqp_most_violated(const sqp_t* s, const double* z, int nact, double tol) {
    int N = s->N, ng = s->ng, p = -1;
    const int nx = SQP_NX(s), nu = SQP_NU(s);
    const double *x = z, *u = z + (size_t)(N + 1) * nx;
    double worst = tol;
    for (int k = 0; k <= N; ++k) {
        for (int i = 0; i < nx; ++i) {
            double v = x[k * nx + i];
            sqp_consider(s, nact, sqp_id(s, 0, k, i, 0), s->lbx[k * nx + i] - v, &worst, &p);
            sqp_consider(s, nact, sqp_id(s, 0, k, i, 1), v - s->ubx[k * nx + i], &worst, &p);
        }
        if (k < N)
            for (int i = 0; i < nu; ++i) {
                double v = u[k * nu + i];
                sqp_consider(s, nact, sqp_id(s, 1, k, i, 0), s->lbu[k * nu + i] - v, &worst, &p);
                sqp_consider(s, nact, sqp_id(s, 1, k, i, 1), v - s->ubu[k * nu + i], &worst, &p);
            }
        for (int i = 0; i < ng; ++i) {
            double v = 0;
            for (int l = 0; l < nx; ++l) v += s->D[(size_t)k * ng * nx + i + l * ng] * x[k * nx + l];
            if (k < N)
                for (int l = 0; l < nu; ++l) v += s->E[(size_t)k * ng * nu + i + l * ng] * u[k * nu + l];
            sqp_consider(s, nact, sqp_id(s, 2, k, i, 0), s->lg[k * ng + i] - v, &worst, &p);
            sqp_consider(s, nact, sqp_id(s, 2, k, i, 1), v - s->ug[k * ng + i], &worst, &p);
        }
    }
    return p;
}

static int sqp_refactor(sqp_t* s, int nact) {
    int ld = s->maxact;
    for (int j = 0; j < nact; ++j)
        for (int i = 0; i < nact; ++i) s->Lmat[i + j * ld] = s->Smat[i + j * ld];
    return chol(nact, s->Lmat, ld);
}

static void sqp_drop(sqp_t* s, int* nact, int j) {
    int n = *nact, ld = s->maxact, nz = s->nz;
    for (int a = j; a < n - 1; ++a) {
        s->act[a] = s->act[a + 1];
        s->lam[a] = s->lam[a + 1];
        memcpy(s->W + (size_t)a * nz, s->W + (size_t)(a + 1) * nz, sizeof(double) * nz);
    }
    for (int col = 0, c2 = 0; col < n; ++col) {
        if (col == j) continue;
        for (int row = 0, r2 = 0; row < n; ++row) {
            if (row == j) continue;
            s->Smat[r2 + c2 * ld] = s->Smat[row + col * ld];
            ++r2;
        }
        ++c2;
    }
    *nact = n - 1;
}

int stage_qp_solve(int N, int nx_in, int nu_in, int ng, const double* A, const double* B, const double* c,
                   const double* Q, const double* S, const double* R, const double* q, const double* r,
                   const double* lbx, const double* ubx, const double* lbu, const double* ubu, const double* D,
                   const double* E, const double* lg, const double* ug, double tol, int max_iter, double* z,
                   double* lam_x, double* lam_u, double* lam_g, double* lam_dyn, int* iterations, double* work) {
#ifdef STAGE_QP_NX
    if (nx_in != STAGE_QP_NX || nu_in != STAGE_QP_NU) return 5;
    const int nx = STAGE_QP_NX, nu = STAGE_QP_NU;
#else
    const int nx = nx_in, nu = nu_in;
#endif
    sqp_t s = {N, nx, nu, ng, (N + 1) * nx + N * nu, 0, A, B, c, Q, S, R, q, r, lbx, ubx, lbu, ubu, D, E, lg, ug};
    s.maxact = (int)sqp_max_active(s.nz);
    int nz = s.nz, ld = s.maxact;
    double* w = work;
    s.P = w; w += (size_t)(N + 1) * nx * nx;
    s.K = w; w += (size_t)N * nu * nx;
    s.Lu = w; w += (size_t)N * nu * nu;
    s.L0 = w; w += nx * nx;
    s.kk = w; w += (size_t)N * nu;
    s.p = w; w += (size_t)(N + 1) * nx;
    s.t = w; w += nx;
    s.h = w; w += nu;
    s.lq = w; w += (size_t)(N + 1) * nx;
    s.lr = w; w += (size_t)N * nu;
    s.Smat = w; w += (size_t)ld * ld;
    s.Lmat = w; w += (size_t)ld * ld;
    s.W = w; w += (size_t)ld * nz;
    s.wp = w; w += nz;
    s.dz = w; w += nz;
    s.sv = w; w += ld;
    s.rv = w; w += ld;
    s.lam = w; w += ld;
    s.act = (int*)w;
    *iterations = 0;
    /* the factorization's scratch (M A, M B, G): Smat, unused until the active set starts */
    if (!sqp_factor(&s, s.Smat, s.Smat + nx * nx)) return 3;
    sqp_solve(&s, q, r, c, z);
    int nact = 0, status = 1, it = 0;
    double lam_p = 0;
    for (; it < max_iter; ++it) {
        int p = sqp_most_violated(&s, z, nact, tol);
        if (p < 0) { status = 0; break; }
        if (nact >= s.maxact) { status = 4; break; }
        sqp_response(&s, p, s.wp);
        double npwp = sqp_value(&s, p, s.wp);
        lam_p = 0;
        for (;;) {
            ++*iterations;
            for (int a = 0; a < nact; ++a) s.sv[a] = s.rv[a] = sqp_value(&s, s.act[a], s.wp);
            if (nact) chol_solve(nact, s.Lmat, ld, s.rv);
            memcpy(s.dz, s.wp, sizeof(double) * nz);
            for (int a = 0; a < nact; ++a)
                for (int i = 0; i < nz; ++i) s.dz[i] -= s.rv[a] * s.W[(size_t)a * nz + i];
            double theta = npwp;
            for (int a = 0; a < nact; ++a) theta -= s.sv[a] * s.rv[a];
            int primal = theta > 1e-12 * (npwp > 1 ? npwp : 1);
            double viol = sqp_bound(&s, p) - sqp_value(&s, p, z);
            double t1 = primal ? viol / theta : SQP_INF, t2 = SQP_INF;
            int drop = -1;
            for (int a = 0; a < nact; ++a)
                if (s.rv[a] > 0 && s.lam[a] / s.rv[a] < t2) { t2 = s.lam[a] / s.rv[a]; drop = a; }
            if (t1 >= SQP_INF && t2 >= SQP_INF) { status = 2; goto done; }
            double step = t1 < t2 ? t1 : t2;
            if (primal)
                for (int i = 0; i < nz; ++i) z[i] += step * s.dz[i];
            for (int a = 0; a < nact; ++a) s.lam[a] -= step * s.rv[a];
            lam_p += step;
            if (t2 <= t1) {
                sqp_drop(&s, &nact, drop);
                if (nact && !sqp_refactor(&s, nact)) { status = 3; goto done; }
                continue;
            }
            /* p joins: S gains its row n_p' W and its pivot */
            for (int a = 0; a < nact; ++a) {
                s.Smat[a + nact * ld] = s.sv[a];
                s.Smat[nact + a * ld] = s.sv[a];
            }
            s.Smat[nact + nact * ld] = npwp;
            memcpy(s.W + (size_t)nact * nz, s.wp, sizeof(double) * nz);
            s.act[nact] = p;
            s.lam[nact] = lam_p;
            ++nact;
            if (!sqp_refactor(&s, nact)) { status = 3; goto done; }
            break;
        }
    }
done:
    /* z from the multipliers: the solve with q - sum lam_j n_j, stationarity to rounding */
    memcpy(s.lq, q, sizeof(double) * (N + 1) * nx);
    memcpy(s.lr, r, sizeof(double) * N * nu);
    for (int a = 0; a < nact; ++a) sqp_add_normal(&s, s.act[a], -s.lam[a], s.lq, s.lr);
    if (status == 0) sqp_solve(&s, s.lq, s.lr, c, z);
    memset(lam_x, 0, sizeof(double) * (N + 1) * nx);
    memset(lam_u, 0, sizeof(double) * N * nu);
    memset(lam_g, 0, sizeof(double) * (N + 1) * (ng ? ng : 0));
    for (int a = 0; a < nact; ++a) {
        int kind, k, i, side;
        sqp_unpack(&s, s.act[a], &kind, &k, &i, &side);
        double v = side ? s.lam[a] : -s.lam[a]; /* CasADi: positive at an upper bound */
        if (kind == 0) lam_x[k * nx + i] += v;
        else if (kind == 1) lam_u[k * nu + i] += v;
        else lam_g[k * ng + i] += v;
    }
    /* the dynamics' multipliers from stationarity in x_{k+1}, backward */
    const double* x = z;
    const double* u = z + (size_t)(N + 1) * nx;
    double* g = s.t; /* nx scratch */
    for (int k = N; k >= 1; --k) {
        for (int i = 0; i < nx; ++i) {
            double v = q[(size_t)k * nx + i] + lam_x[k * nx + i];
            for (int l = 0; l < nx; ++l) v += Q[(size_t)k * nx * nx + i + l * nx] * x[(size_t)k * nx + l];
            if (k < N)
                for (int l = 0; l < nu; ++l) v += S[(size_t)k * nu * nx + l + i * nu] * u[(size_t)k * nu + l];
            for (int l = 0; l < ng; ++l) v += D[(size_t)k * ng * nx + l + i * ng] * lam_g[k * ng + l];
            g[i] = v;
        }
        for (int i = 0; i < nx; ++i) {
            double v = -g[i];
            if (k < N)
                for (int l = 0; l < nx; ++l) v += A[(size_t)k * nx * nx + l + i * nx] * lam_dyn[(size_t)k * nx + l];
            lam_dyn[(size_t)(k - 1) * nx + i] = v;
        }
    }
    (void)it;
    return status;
}

/* The NLP's residuals at the point whose data these are, with a step's multipliers as estimates
 * (those of the QP solved at the previous point): primal, the largest violation of the dynamics
 * (|c_k|), the bounds and the rows; dual, the largest entry of grad f + J' lam_g + lam_z, where
 * J's blocks are the data's (+I on x_{k+1}, -A_k, -B_k on a dynamics row; D_k, E_k on the others). */
void stage_qp_residuals(int N, int nx, int nu, int ng, const double* A, const double* B, const double* c,
                        const double* q, const double* r, const double* lbx, const double* ubx, const double* lbu,
                        const double* ubu, const double* D, const double* E, const double* lg, const double* ug,
                        const double* lam_x, const double* lam_u, const double* lam_g, const double* lam_dyn,
                        double* primal, double* dual) {
    double pr = 0, du = 0;
#define SQP_MAX(acc, v) do { double v_ = (v); if (!(v_ <= (acc))) (acc) = v_; } while (0) /* NaN wins */
    for (long i = 0; i < (long)N * nx; ++i) SQP_MAX(pr, fabs(c[i]));
    for (long i = 0; i < (long)(N + 1) * nx; ++i) { SQP_MAX(pr, lbx[i]); SQP_MAX(pr, -ubx[i]); }
    for (long i = 0; i < (long)N * nu; ++i) { SQP_MAX(pr, lbu[i]); SQP_MAX(pr, -ubu[i]); }
    for (long i = 0; i < (long)(N + 1) * ng; ++i) { SQP_MAX(pr, lg[i]); SQP_MAX(pr, -ug[i]); }
    for (int k = 0; k <= N; ++k) {
        for (int i = 0; i < nx; ++i) {
            double v = q[k * nx + i] + lam_x[k * nx + i];
            if (k >= 1) v += lam_dyn[(k - 1) * nx + i];
            if (k < N)
                for (int l = 0; l < nx; ++l) v -= A[(size_t)k * nx * nx + l + i * nx] * lam_dyn[k * nx + l];
            for (int l = 0; l < ng; ++l) v += D[(size_t)k * ng * nx + l + i * ng] * lam_g[k * ng + l];
            SQP_MAX(du, fabs(v));
        }
        if (k == N) break;
        for (int i = 0; i < nu; ++i) {
            double v = r[k * nu + i] + lam_u[k * nu + i];
            for (int l = 0; l < nx; ++l) v -= B[(size_t)k * nx * nu + l + i * nx] * lam_dyn[k * nx + l];
            for (int l = 0; l < ng; ++l) v += E[(size_t)k * ng * nu + l + i * ng] * lam_g[k * ng + l];
            SQP_MAX(du, fabs(v));
        }
    }
#undef SQP_MAX
    *primal = pr;
    *dual = du;
}
