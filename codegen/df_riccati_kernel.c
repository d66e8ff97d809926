/* df_riccati_kernel.c: the two inner loops of casadi_rmpc.solvers.df_riccati (disturbance
 * feedback (2.29) on a box W by Riccati descent), in C: the tightening of the rows by the current
 * responses, and the reweighted Riccati recursion of every response column. Invariant C: one
 * library serves every problem (the sizes are arguments); the caller owns every array (row-major,
 * double), so nothing is allocated here.
 *
 * Layouts: Phi (N+1, N, nx, nx) with Phi[k][j] = Φ_{k,j}; Mu (N, N, nu, nx) with Mu[k][j] = M_{k,j};
 * row matrices H (rows, n) and offsets h (rows); W = {c - r <= w <= c + r}. A family of rows for
 * the tightening is given up to sign: U (unique rows, n), and per row H_i = sign_i U_{idx_i}. */
#include <math.h>
#include <string.h>

/* The column loops below work on batches: every quantity of the columns alive at a stage is stored
 * column-last (SoA), v[e * C + c] for the entry e of column c = j nx + m, so that every inner loop
 * runs over the columns with unit stride and the compiler vectorizes it whatever nx and nu are.
 * C is the batch's capacity, the (N - 1) nx columns of the disturbances w_0 ... w_{N-2} (the
 * column of w_{N-1} has no input to choose: Φ_{N,N-1} = I). */

/* Mat[e][f] += Σ_i w_i H_ie H_if and vec[e] += Σ_i μ_i c_m H_ie over the rows with μ_i > 0, for
 * the n columns of v (dim x C): w_i = μ_i r_m / |a_i|, a_i = H_i v (the majorizer of |a_i| at the
 * current column; floor for a zero entry). Zero entries of H_i are skipped (a box row costs O(n)). */
static void add_weights(double *Mat, double *vec, const double *H, const double *mu, int rows, int dim,
                        const double *v, int n, int C, const double *rc, const double *cc, double floor_,
                        double *a, double *w) {
  for (int i = 0; i < rows; ++i) {
    if (!(mu[i] > 0.0)) continue;
    const double *Hi = H + (long)i * dim, mi = mu[i];
    for (int c = 0; c < n; ++c) a[c] = 0.0;
    for (int e = 0; e < dim; ++e) {
      const double h = Hi[e], *ve = v + (long)e * C;
      if (h != 0.0)
        for (int c = 0; c < n; ++c) a[c] += h * ve[c];
    }
    for (int c = 0; c < n; ++c) {
      const double m = fabs(a[c]);
      w[c] = mi * rc[c] / (m > floor_ ? m : floor_);
    }
    for (int e = 0; e < dim; ++e) {
      const double he = Hi[e];
      if (he == 0.0) continue;
      double *vece = vec + (long)e * C;
      for (int c = 0; c < n; ++c) vece[c] += mi * he * cc[c];
      for (int f = 0; f < dim; ++f) {
        const double hef = he * Hi[f];
        if (hef == 0.0) continue;
        double *Mef = Mat + ((long)e * dim + f) * C;
        for (int c = 0; c < n; ++c) Mef[c] += w[c] * hef;
      }
    }
  }
}

/* out[a][b] (+)= Σ_e X[a][e] Y[e][b] for X batched (ra x re x C) and Y a constant (re x rb) matrix,
 * or (trans) Σ_e Y[e][a] X[e][b] for X batched (re x rb x C) and Y constant (re x ra); `accumulate`
 * keeps out's contents. */
static void batch_times_const(double *out, const double *X, const double *Y, int ra, int re, int rb, int n, int C,
                              int trans, int accumulate) {
  for (int a = 0; a < ra; ++a)
    for (int b = 0; b < rb; ++b) {
      double *o = out + ((long)a * rb + b) * C;
      if (!accumulate)
        for (int c = 0; c < n; ++c) o[c] = 0.0;
      for (int e = 0; e < re; ++e) {
        const double y = trans ? Y[e * ra + a] : Y[e * rb + b];
        if (y == 0.0) continue;
        const double *x = trans ? X + ((long)e * rb + b) * C : X + ((long)a * re + e) * C;
        for (int c = 0; c < n; ++c) o[c] += y * x[c];
      }
    }
}

/* X <- -M^{-1} X for every column's SPD (d x d) M (batched, destroyed: its Cholesky factor) and
 * X (d x cols, batched). Returns 0, or -1 if some M is not positive definite. */
static int batch_spd_solve_neg(double *M, int d, double *X, int cols, int n, int C) {
#define EL(P, i, j, w) (P + ((long)(i) * (w) + (j)) * C)
  for (int i = 0; i < d; ++i) {
    double *Lii = EL(M, i, i, d);
    for (int k = 0; k < i; ++k) {
      const double *Lik = EL(M, i, k, d);
      for (int c = 0; c < n; ++c) Lii[c] -= Lik[c] * Lik[c];
    }
    for (int c = 0; c < n; ++c) {
      if (!(Lii[c] > 0.0)) return -1;
      Lii[c] = sqrt(Lii[c]);
    }
    for (int j = i + 1; j < d; ++j) {
      double *Lji = EL(M, j, i, d);
      for (int k = 0; k < i; ++k) {
        const double *Ljk = EL(M, j, k, d), *Lik = EL(M, i, k, d);
        for (int c = 0; c < n; ++c) Lji[c] -= Ljk[c] * Lik[c];
      }
      for (int c = 0; c < n; ++c) Lji[c] /= Lii[c];
    }
  }
  for (int col = 0; col < cols; ++col) {
    for (int i = 0; i < d; ++i) {  /* L z = x */
      double *xi = EL(X, i, col, cols);
      for (int k = 0; k < i; ++k) {
        const double *Lik = EL(M, i, k, d), *xk = EL(X, k, col, cols);
        for (int c = 0; c < n; ++c) xi[c] -= Lik[c] * xk[c];
      }
      const double *Lii = EL(M, i, i, d);
      for (int c = 0; c < n; ++c) xi[c] /= Lii[c];
    }
    for (int i = d - 1; i >= 0; --i) {  /* L' x = z, negated at the end */
      double *xi = EL(X, i, col, cols);
      for (int k = i + 1; k < d; ++k) {
        const double *Lki = EL(M, k, i, d), *xk = EL(X, k, col, cols);
        for (int c = 0; c < n; ++c) xi[c] -= Lki[c] * xk[c];
      }
      const double *Lii = EL(M, i, i, d);
      for (int c = 0; c < n; ++c) xi[c] /= Lii[c];
    }
    for (int i = 0; i < d; ++i) {
      double *xi = EL(X, i, col, cols);
      for (int c = 0; c < n; ++c) xi[c] = -xi[c];
    }
  }
#undef EL
  return 0;
}

/* out[e][c] = the blocks [j][e][m] of a (N, rows, nx) array (Φ_k or M_k) for the n columns c = j nx + m. */
static void gather_columns(double *out, const double *blocks, int rows, int nx, int n, int C) {
  for (int c0 = 0; c0 < n; c0 += nx) {
    const int j = c0 / nx;
    for (int e = 0; e < rows; ++e) memcpy(out + (long)e * C + c0, blocks + ((long)j * rows + e) * nx, sizeof(double) * nx);
  }
}

/* The inverse of gather_columns. */
static void scatter_columns(double *blocks, const double *in, int rows, int nx, int n, int C) {
  for (int c0 = 0; c0 < n; c0 += nx) {
    const int j = c0 / nx;
    for (int e = 0; e < rows; ++e) memcpy(blocks + ((long)j * rows + e) * nx, in + (long)e * C + c0, sizeof(double) * nx);
  }
}

/* Cholesky in place of one SPD (d x d) M (row-major, lower factor). Returns 0, or -1 if M is not
 * positive definite. */
static int spd_factor(double *M, int d) {
  for (int i = 0; i < d; ++i) {
    for (int k = 0; k < i; ++k) M[i * d + i] -= M[i * d + k] * M[i * d + k];
    if (!(M[i * d + i] > 0.0)) return -1;
    M[i * d + i] = sqrt(M[i * d + i]);
    for (int j = i + 1; j < d; ++j) {
      for (int k = 0; k < i; ++k) M[j * d + i] -= M[j * d + k] * M[i * d + k];
      M[j * d + i] /= M[i * d + i];
    }
  }
  return 0;
}

/* X <- -M^{-1} X for the factor L of spd_factor, shared by the n batched vectors X (d x C). */
static void shared_spd_solve_neg(const double *L, int d, double *X, int n, int C) {
  for (int i = 0; i < d; ++i) {
    double *xi = X + (long)i * C;
    for (int k = 0; k < i; ++k) {
      const double l = L[i * d + k], *xk = X + (long)k * C;
      for (int c = 0; c < n; ++c) xi[c] -= l * xk[c];
    }
    for (int c = 0; c < n; ++c) xi[c] /= L[i * d + i];
  }
  for (int i = d - 1; i >= 0; --i) {
    double *xi = X + (long)i * C;
    for (int k = i + 1; k < d; ++k) {
      const double l = L[k * d + i], *xk = X + (long)k * C;
      for (int c = 0; c < n; ++c) xi[c] -= l * xk[c];
    }
    for (int c = 0; c < n; ++c) xi[c] = -xi[c] / L[i * d + i];
  }
}

/* out = X Y (+ out if accumulate) for dense row-major X (ra x re), Y (re x rb), or X' Y (trans_x: X is re x ra). */
static void dense_mm(double *out, const double *X, const double *Y, int ra, int re, int rb, int trans_x, int accumulate) {
  for (int a = 0; a < ra; ++a)
    for (int b = 0; b < rb; ++b) {
      double t = accumulate ? out[a * rb + b] : 0.0;
      for (int e = 0; e < re; ++e) t += (trans_x ? X[e * ra + a] : X[a * re + e]) * Y[e * rb + b];
      out[a * rb + b] = t;
    }
}

/* The doubles df_columns needs as `work`. */
long df_columns_work_size(int N, int nx, int nu) {
  const long C = (long)(N > 1 ? N - 1 : 0) * nx, Cf = (long)N * nx;
  const long z = (long)(nx + nu) * (nx + nu);
  return C * (4L * nx * nx + 2L * nx * nu + nu + (long)nu * nu + 4L * nx + nu + 4 + (long)N * nu * (nx + 1)) +
         Cf * (2L * nx + nu) + 8 * z + 16;
}

/* One reweighted Riccati recursion per column (j, m): min Σ_k [½ φ'Q_k φ + q_k'φ + ½ ψ'R_k ψ +
 * r_k'ψ] over φ_{k+1} = A φ_k + B ψ_k, φ_{j+1} = e_m, with Q_k, R_k the majorized weights of the
 * rows' multipliers plus the proximal ρ (R_k also 2ε) and q_k, r_k the proximal pull to the current
 * column and W's centre; every column alive at a stage in one batch. Writes the new Phi2, Mu2
 * (zeroed by the caller). work: df_columns_work_size(N, nx, nu) doubles. Returns 0, or -1 on a
 * failed Cholesky. */
int df_columns(int N, int nx, int nu, int sx, int su, int sN, const double *A, const double *B, const double *Hx,
               const double *Hu, const double *HN, const double *c, const double *r, const double *Phi,
               const double *Mu, const double *mux, const double *muu, const double *muN, double rho, double eps,
               double floor_, double *Phi2, double *Mu2, double *work) {
  const int C = (N > 1 ? N - 1 : 0) * nx, Cf = N * nx, xx = nx * nx, d1 = nx + 1;
  double *S = work, *SA = S + (long)xx * C, *T = SA + (long)xx * C, *Sn = T + (long)xx * C;
  double *SB = Sn + (long)xx * C, *rhs = SB + (long)nx * nu * C, *Ruu = rhs + (long)nu * d1 * C;
  double *s = Ruu + (long)nu * nu * C, *tmp = s + (long)nx * C, *sn = tmp + (long)nx * C, *v = sn + (long)nx * C;
  double *a = v + (long)nx * C, *w = a + C, *rc = w + C, *cc = rc + C, *gains = cc + C;
  double *phi = gains + (long)N * nu * d1 * C, *phin = phi + (long)nx * Cf, *psi = phin + (long)nx * Cf;
  /* the shared stages' matrices (see kstar below) */
  double *S0 = psi + (long)nu * Cf, *SA0 = S0 + xx, *SB0 = SA0 + xx, *SB0t = SB0 + nx * nu, *R0 = SB0t + nx * nu;
  double *BSA0 = R0 + nu * nu, *K0 = BSA0 + nu * nx, *T0 = K0 + nu * nx;
  /* kstar: the last stage with an active row (the terminal rows count as stage N). Above it every
   * column has the same weights (ρ I, (2ε + ρ) I): one Riccati recursion serves them all and only
   * the linear terms are per column; from kstar down the recursion is per column. The same answer
   * either way, at a fraction of the work when the active rows are early (or there are none). */
  int kstar = 0;
  for (int i = 0; i < sN; ++i)
    if (muN[i] > 0.0) kstar = N;
  for (int k = N - 1; k >= 1 && kstar == 0; --k) {
    for (int i = 0; i < sx; ++i)
      if (mux[(long)k * sx + i] > 0.0) kstar = k;
    for (int i = 0; i < su; ++i)
      if (muu[(long)k * su + i] > 0.0) kstar = k;
  }
  for (int q = 0; q < C; ++q) {
    rc[q] = r[q % nx];
    cc[q] = c[q % nx];
  }
  if (C > 0) {
    /* the terminal stage N, the C columns of j <= N - 2 */
    gather_columns(v, Phi + (long)N * N * xx, nx, nx, C, C);
    for (int e = 0; e < nx; ++e)
      for (int q = 0; q < C; ++q) s[(long)e * C + q] = -rho * v[(long)e * C + q];
    if (kstar == N) {
      memset(S, 0, sizeof(double) * xx * C);
      for (int e = 0; e < nx; ++e)
        for (int q = 0; q < C; ++q) S[((long)e * nx + e) * C + q] = rho;
      add_weights(S, s, HN, muN, sN, nx, v, C, C, rc, cc, floor_, a, w);
    } else {
      memset(S0, 0, sizeof(double) * xx);
      for (int e = 0; e < nx; ++e) S0[e * nx + e] = rho;
    }
  }
  for (int k = N - 1; k >= 1; --k) {
    const int n = k * nx;
    double *G = gains + (long)k * nu * d1 * C;
    if (k > kstar) {  /* a shared stage: S0 for every column, the linear terms batched */
      dense_mm(SA0, S0, A, nx, nx, nx, 0, 0);
      dense_mm(SB0, S0, B, nx, nx, nu, 0, 0);
      dense_mm(R0, B, SB0, nu, nx, nu, 1, 0);
      for (int e = 0; e < nu; ++e) R0[e * nu + e] += 2.0 * eps + rho;
      dense_mm(BSA0, SB0, A, nu, nx, nx, 1, 0);
      if (spd_factor(R0, nu) != 0) return -1;
      memcpy(K0, BSA0, sizeof(double) * nu * nx);
      shared_spd_solve_neg(R0, nu, K0, nx, nx);  /* K0 = -R0^{-1} B' S A (its columns as a batch of nx) */
      gather_columns(v, Mu + (long)k * N * nu * nx, nu, nx, n, C);
      double *kk = rhs;  /* nu x C: lin = -ρ ψ_t + B' s, then kk = -R0^{-1} lin */
      for (int e = 0; e < nu; ++e) {
        double *ke = kk + (long)e * C;
        const double *ve = v + (long)e * C;
        for (int q = 0; q < n; ++q) ke[q] = -rho * ve[q];
      }
      batch_times_const(kk, s, B, nu, nx, 1, n, C, 1, 1);
      shared_spd_solve_neg(R0, nu, kk, n, C);
      for (int e = 0; e < nu; ++e) {
        for (int b = 0; b < nx; ++b) {
          double *o = G + ((long)e * d1 + b) * C;
          const double kv = K0[e * nx + b];
          for (int q = 0; q < n; ++q) o[q] = kv;
        }
        memcpy(G + ((long)e * d1 + nx) * C, kk + (long)e * C, sizeof(double) * n);
      }
      for (int e = 0; e < nx; ++e)
        for (int b = 0; b < nu; ++b) SB0t[b * nx + e] = SB0[e * nu + b];
      memcpy(tmp, s, sizeof(double) * nx * C);  /* tmp = s + SB0 kk */
      batch_times_const(tmp, kk, SB0t, nx, nu, 1, n, C, 1, 1);
      gather_columns(v, Phi + (long)k * N * xx, nx, nx, n, C);
      for (int e = 0; e < nx; ++e) {  /* sn = -ρ φ_t + A' tmp */
        double *se = sn + (long)e * C;
        const double *ve = v + (long)e * C;
        for (int q = 0; q < n; ++q) se[q] = -rho * ve[q];
      }
      batch_times_const(sn, tmp, A, nx, nx, 1, n, C, 1, 1);
      memcpy(s, sn, sizeof(double) * nx * C);
      memcpy(T0, SA0, sizeof(double) * xx);  /* S0 <- sym(ρ I + A'(S A + S B K0)) */
      dense_mm(T0, SB0, K0, nx, nu, nx, 0, 1);
      dense_mm(SA0, A, T0, nx, nx, nx, 1, 0);
      for (int e = 0; e < nx; ++e)
        for (int f = 0; f < nx; ++f) S0[e * nx + f] = 0.5 * (SA0[e * nx + f] + SA0[f * nx + e]) + (e == f ? rho : 0.0);
      continue;
    }
    if (k == kstar && kstar < N)  /* the first per-column stage: every column starts from S0 */
      for (int ef = 0; ef < xx; ++ef)
        for (int q = 0; q < n; ++q) S[(long)ef * C + q] = S0[ef];
    /* SA = S A, SB = S B; Ruu = (2ε + ρ) I + B' SB + input weights; rhs = [B' S A | B' s + r_k] */
    batch_times_const(SA, S, A, nx, nx, nx, n, C, 0, 0);
    batch_times_const(SB, S, B, nx, nx, nu, n, C, 0, 0);
    batch_times_const(Ruu, SB, B, nu, nx, nu, n, C, 1, 0);
    gather_columns(v, Mu + (long)k * N * nu * nx, nu, nx, n, C);
    for (int e = 0; e < nu; ++e) {
      double *Ree = Ruu + ((long)e * nu + e) * C, *lin = rhs + ((long)e * d1 + nx) * C;
      const double *ve = v + (long)e * C;
      for (int q = 0; q < n; ++q) {
        Ree[q] += 2.0 * eps + rho;
        lin[q] = -rho * ve[q];
      }
      for (int f = 0; f < nx; ++f) {  /* lin += B' s */
        const double bfe = B[f * nu + e], *sf = s + (long)f * C;
        if (bfe != 0.0)
          for (int q = 0; q < n; ++q) lin[q] += bfe * sf[q];
      }
    }
    /* the input rows' weights: their linear part into sn (scratch, nu x C), then into rhs's last column */
    for (int e = 0; e < nu; ++e) memset(sn + (long)e * C, 0, sizeof(double) * n);
    add_weights(Ruu, sn, Hu, muu + (long)k * su, su, nu, v, n, C, rc, cc, floor_, a, w);
    for (int e = 0; e < nu; ++e) {
      double *lin = rhs + ((long)e * d1 + nx) * C;
      const double *se = sn + (long)e * C;
      for (int q = 0; q < n; ++q) lin[q] += se[q];
    }
    for (int e = 0; e < nu; ++e)  /* rhs[e][b] = (B' S A)[e][b] = Σ_f SB[f][e] A[f][b] */
      for (int b = 0; b < nx; ++b) {
        double *o = rhs + ((long)e * d1 + b) * C;
        for (int q = 0; q < n; ++q) o[q] = 0.0;
        for (int f = 0; f < nx; ++f) {
          const double afb = A[f * nx + b], *sb = SB + ((long)f * nu + e) * C;
          if (afb != 0.0)
            for (int q = 0; q < n; ++q) o[q] += afb * sb[q];
        }
      }
    if (batch_spd_solve_neg(Ruu, nu, rhs, d1, n, C) != 0) return -1;
    memcpy(G, rhs, sizeof(double) * nu * d1 * C);  /* the gains K_k (nu x nx) and feed-forward k_k */
    /* tmp = s + SB kk;  T = SA + SB K */
    for (int e = 0; e < nx; ++e) {
      double *te = tmp + (long)e * C;
      memcpy(te, s + (long)e * C, sizeof(double) * n);
      for (int b = 0; b < nu; ++b) {
        const double *sb = SB + ((long)e * nu + b) * C, *kb = rhs + ((long)b * d1 + nx) * C;
        for (int q = 0; q < n; ++q) te[q] += sb[q] * kb[q];
      }
      for (int b = 0; b < nx; ++b) {
        double *o = T + ((long)e * nx + b) * C;
        memcpy(o, SA + ((long)e * nx + b) * C, sizeof(double) * n);
        for (int f = 0; f < nu; ++f) {
          const double *sb = SB + ((long)e * nu + f) * C, *kf = rhs + ((long)f * d1 + b) * C;
          for (int q = 0; q < n; ++q) o[q] += sb[q] * kf[q];
        }
      }
    }
    /* sn = -ρ φ_k + A' tmp + state weights;  Sn = ρ I + A' T + state weights, then S = sym(Sn) */
    gather_columns(v, Phi + (long)k * N * xx, nx, nx, n, C);
    batch_times_const(sn, tmp, A, nx, nx, 1, n, C, 1, 0);
    batch_times_const(Sn, T, A, nx, nx, nx, n, C, 1, 0);
    for (int e = 0; e < nx; ++e) {
      double *see = Sn + ((long)e * nx + e) * C, *se = sn + (long)e * C;
      const double *ve = v + (long)e * C;
      for (int q = 0; q < n; ++q) {
        see[q] += rho;
        se[q] -= rho * ve[q];
      }
    }
    add_weights(Sn, sn, Hx, mux + (long)k * sx, sx, nx, v, n, C, rc, cc, floor_, a, w);
    for (int e = 0; e < nx; ++e)
      for (int f = e; f < nx; ++f) {
        double *o1 = S + ((long)e * nx + f) * C, *o2 = S + ((long)f * nx + e) * C;
        const double *i1 = Sn + ((long)e * nx + f) * C, *i2 = Sn + ((long)f * nx + e) * C;
        for (int q = 0; q < n; ++q) o1[q] = o2[q] = 0.5 * (i1[q] + i2[q]);
      }
    memcpy(s, sn, sizeof(double) * nx * C);
  }
  /* forward: the columns of w_{k-1} start at stage k from φ = e_m */
  for (int k = 1; k <= N; ++k) {
    const int n = k * nx;
    for (int e = 0; e < nx; ++e)
      for (int m = 0; m < nx; ++m) phi[(long)e * Cf + (k - 1) * nx + m] = (e == m);
    scatter_columns(Phi2 + (long)k * N * xx, phi, nx, nx, n, Cf);
    if (k == N) break;
    const double *G = gains + (long)k * nu * d1 * C;
    for (int e = 0; e < nu; ++e) {  /* ψ = K φ + kk */
      double *pe = psi + (long)e * Cf;
      memcpy(pe, G + ((long)e * d1 + nx) * C, sizeof(double) * n);
      for (int b = 0; b < nx; ++b) {
        const double *Keb = G + ((long)e * d1 + b) * C, *pb = phi + (long)b * Cf;
        for (int q = 0; q < n; ++q) pe[q] += Keb[q] * pb[q];
      }
    }
    scatter_columns(Mu2 + (long)k * N * nu * nx, psi, nu, nx, n, Cf);
    for (int e = 0; e < nx; ++e) {  /* φ ← A φ + B ψ */
      double *o = phin + (long)e * Cf;
      for (int q = 0; q < n; ++q) o[q] = 0.0;
      for (int b = 0; b < nx; ++b) {
        const double aeb = A[e * nx + b], *pb = phi + (long)b * Cf;
        if (aeb != 0.0)
          for (int q = 0; q < n; ++q) o[q] += aeb * pb[q];
      }
      for (int b = 0; b < nu; ++b) {
        const double beb = B[e * nu + b], *pb = psi + (long)b * Cf;
        if (beb != 0.0)
          for (int q = 0; q < n; ++q) o[q] += beb * pb[q];
      }
    }
    memcpy(phi, phin, sizeof(double) * nx * Cf);
  }
  return 0;
}

/* Σ_q |g_q| w_q (abs) or Σ_q g_q w_q, in eight independent partial sums (a single running sum is
 * bound by the latency of its additions, not by their number). */
static double weighted_sum(const double *g, const double *w, int n, int abs_) {
  double p[8] = {0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0};
  int q = 0;
  for (; q + 8 <= n; q += 8)
    for (int l = 0; l < 8; ++l) p[l] += (abs_ ? fabs(g[q + l]) : g[q + l]) * w[q + l];
  double t = ((p[0] + p[1]) + (p[2] + p[3])) + ((p[4] + p[5]) + (p[6] + p[7]));
  for (; q < n; ++q) t += (abs_ ? fabs(g[q]) : g[q]) * w[q];
  return t;
}

/* The support of W on every unique row of a family for the n columns of X (d x C, column-last):
 * tabs[u] = Σ_c |g_c| r_c and tlin[u] = Σ_c g_c c_c (skipped when W is centred), g = U_u X. */
static void family_support(const double *U, int urows, int d, const double *X, int n, int C, const double *rc,
                           const double *cc, int centred, double *g, double *tabs, double *tlin) {
  for (int u = 0; u < urows; ++u) {
    const double *Uu = U + (long)u * d;
    for (int q = 0; q < n; ++q) g[q] = 0.0;
    for (int e = 0; e < d; ++e) {
      const double h = Uu[e], *xe = X + (long)e * C;
      if (h != 0.0)
        for (int q = 0; q < n; ++q) g[q] += h * xe[q];
    }
    tabs[u] = weighted_sum(g, rc, n, 1);
    tlin[u] = centred ? 0.0 : weighted_sum(g, cc, n, 0);
  }
}

/* The doubles df_offsets needs as `work`, umax the most unique rows of a family. */
long df_offsets_work_size(int N, int nx, int umax) { return (long)N * nx * (nx + 3) + 2L * umax + 16; }

/* h - τ for the state rows (N x sx, k = 0 untightened), the input rows (N x su) and the terminal
 * rows (sN): τ_k,i = Σ_{j<k} h_W(Φ_{k,j}' H_i) (inputs: M_{k,j}; terminal: Σ_{j<N} over Φ_{N,j}), each
 * family given up to sign (h_W(-g) = h_W(g) - 2 g'c). work: df_offsets_work_size doubles. */
void df_offsets(int N, int nx, int nu, int sx, int su, int sN, int ux, int uu, int uN, const double *Ux,
                const int *ix, const double *gx, const double *hx, const double *Uu, const int *iu, const double *gu,
                const double *hu, const double *UN, const int *iN, const double *gN, const double *hN,
                const double *c, const double *r, int centred, const double *Phi, const double *Mu, double *ox,
                double *ou, double *oN, double *work) {
  const int Cf = N * nx, xx = nx * nx;
  int umax = ux > uu ? ux : uu;
  if (uN > umax) umax = uN;
  double *X = work, *g = X + (long)nx * Cf, *rc = g + Cf, *cc = rc + Cf, *tabs = cc + Cf, *tlin = tabs + umax;
  for (int q = 0; q < Cf; ++q) {
    rc[q] = r[q % nx];
    cc[q] = c[q % nx];
  }
  for (int i = 0; i < sx; ++i) ox[i] = hx[i];
  for (int i = 0; i < su; ++i) ou[i] = hu[i];
  for (int k = 1; k < N; ++k) {
    const int n = k * nx;
    gather_columns(X, Phi + (long)k * N * xx, nx, nx, n, Cf);
    family_support(Ux, ux, nx, X, n, Cf, rc, cc, centred, g, tabs, tlin);
    for (int i = 0; i < sx; ++i) ox[(long)k * sx + i] = hx[i] - (tabs[ix[i]] + gx[i] * tlin[ix[i]]);
    gather_columns(X, Mu + (long)k * N * nu * nx, nu, nx, n, Cf);
    family_support(Uu, uu, nu, X, n, Cf, rc, cc, centred, g, tabs, tlin);
    for (int i = 0; i < su; ++i) ou[(long)k * su + i] = hu[i] - (tabs[iu[i]] + gu[i] * tlin[iu[i]]);
  }
  gather_columns(X, Phi + (long)N * N * xx, nx, nx, Cf, Cf);
  family_support(UN, uN, nx, X, Cf, Cf, rc, cc, centred, g, tabs, tlin);
  for (int i = 0; i < sN; ++i) oN[i] = hN[i] - (tabs[iN[i]] + gN[i] * tlin[iN[i]]);
}
