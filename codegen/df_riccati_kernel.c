/* df_riccati_kernel.c: the two inner loops of casadi_rmpc.solvers.df_riccati (disturbance
 * feedback (2.29) on a box W by Riccati descent), in C: the tightening of the rows by the current
 * responses, and the reweighted Riccati recursion of every response column. Invariant C: one
 * library serves every problem (the sizes are arguments); the caller owns every array (row-major,
 * double), so nothing is allocated here.
 *
 * Layouts: Phi (N+1, N, nx, nx) with Phi[k][j] = Φ_{k,j}; Mu (N, N, nu, nx) with Mu[k][j] = M_{k,j};
 * row matrices H (rows, n) and offsets h (rows); W = {c - r <= w <= c + r}. */
#include <math.h>
#include <string.h>

#define PHI(P, k, j, a, b) P[((((long)(k) * N + (j)) * nx + (a)) * nx + (b))]
#define MU(M, k, j, a, b) M[((((long)(k) * N + (j)) * nu + (a)) * nx + (b))]

/* Σ_b (g_b c_b + |g_b| r_b) with g = H_i G, G an (n x nx) block: h_W(G' H_i), the support of W. */
static double row_support(const double *Hi, const double *G, int n, int nx, const double *c, const double *r) {
  double g[nx];  /* g = H_i G, accumulated row by row (contiguous in G) */
  memset(g, 0, sizeof(double) * nx);
  for (int a = 0; a < n; ++a) {
    const double h = Hi[a], *Ga = G + a * nx;
    if (h != 0.0)
      for (int b = 0; b < nx; ++b) g[b] += h * Ga[b];
  }
  double t = 0.0;
  for (int b = 0; b < nx; ++b) t += g[b] * c[b] + fabs(g[b]) * r[b];
  return t;
}

/* h - τ for the state rows (N x sx, k = 0 untightened), the input rows (N x su) and the terminal
 * rows (sN): τ_k = Σ_{j<k} h_W(Φ_{k,j}' H_i) (inputs: M_{k,j}). */
void df_offsets(int N, int nx, int nu, int sx, int su, int sN, const double *Hx, const double *hx, const double *Hu,
                const double *hu, const double *HN, const double *hN, const double *c, const double *r,
                const double *Phi, const double *Mu, double *ox, double *ou, double *oN) {
  for (int k = 0; k < N; ++k) {
    for (int i = 0; i < sx; ++i) ox[k * sx + i] = hx[i];
    for (int i = 0; i < su; ++i) ou[k * su + i] = hu[i];
  }
  for (int k = 1; k < N; ++k)
    for (int j = 0; j < k; ++j) {
      for (int i = 0; i < sx; ++i) ox[k * sx + i] -= row_support(Hx + i * nx, &PHI(Phi, k, j, 0, 0), nx, nx, c, r);
      for (int i = 0; i < su; ++i) ou[k * su + i] -= row_support(Hu + i * nu, &MU(Mu, k, j, 0, 0), nu, nx, c, r);
    }
  for (int i = 0; i < sN; ++i) {
    double t = 0.0;
    for (int j = 0; j < N; ++j) t += row_support(HN + i * nx, &PHI(Phi, N, j, 0, 0), nx, nx, c, r);
    oN[i] = hN[i] - t;
  }
}

/* Q += Σ_i w_i H_i H_i' and q += Σ_i μ_i c_m H_i over the rows with μ_i > 0, w_i = μ_i r_m / |a_i|
 * (a_i = H_i v, the majorizer of |a_i| at the current column v; floor for a zero entry). */
static void add_weights(double *Qm, double *q, const double *H, const double *mu, int rows, int n, const double *v,
                        int vstride, double rm, double cm, double floor_) {
  for (int i = 0; i < rows; ++i) {
    if (!(mu[i] > 0.0)) continue;
    const double *Hi = H + i * n;
    double a = 0.0;
    for (int e = 0; e < n; ++e) a += Hi[e] * v[e * vstride];
    double w = mu[i] * rm / (fabs(a) > floor_ ? fabs(a) : floor_);
    for (int e = 0; e < n; ++e) {
      q[e] += mu[i] * cm * Hi[e];
      for (int f = 0; f < n; ++f) Qm[e * n + f] += w * Hi[e] * Hi[f];
    }
  }
}

/* x = -M^{-1} y for an SPD (n x n) M by Cholesky in place (M destroyed), for `cols` right-hand sides
 * stored as the columns of y (n x cols, row-major). Returns 0, or -1 if M is not positive definite. */
static int spd_solve_neg(double *Mm, int n, double *y, int cols) {
  for (int i = 0; i < n; ++i) {
    for (int k = 0; k < i; ++k) Mm[i * n + i] -= Mm[i * n + k] * Mm[i * n + k];
    if (!(Mm[i * n + i] > 0.0)) return -1;
    Mm[i * n + i] = sqrt(Mm[i * n + i]);
    for (int j = i + 1; j < n; ++j) {
      for (int k = 0; k < i; ++k) Mm[j * n + i] -= Mm[j * n + k] * Mm[i * n + k];
      Mm[j * n + i] /= Mm[i * n + i];
    }
  }
  for (int col = 0; col < cols; ++col) {
    for (int i = 0; i < n; ++i) {  /* L z = y */
      double s = y[i * cols + col];
      for (int k = 0; k < i; ++k) s -= Mm[i * n + k] * y[k * cols + col];
      y[i * cols + col] = s / Mm[i * n + i];
    }
    for (int i = n - 1; i >= 0; --i) {  /* L' x = z */
      double s = y[i * cols + col];
      for (int k = i + 1; k < n; ++k) s -= Mm[k * n + i] * y[k * cols + col];
      y[i * cols + col] = s / Mm[i * n + i];
    }
    for (int i = 0; i < n; ++i) y[i * cols + col] = -y[i * cols + col];
  }
  return 0;
}

/* One reweighted Riccati recursion per column (j, m): min Σ_k [½ φ'Q_k φ + q_k'φ + ½ ψ'R_k ψ +
 * r_k'ψ] over φ_{k+1} = A φ_k + B ψ_k, φ_{j+1} = e_m, with Q_k, R_k the majorized weights of the
 * rows' multipliers plus the proximal ρ (R_k also 2ε) and q_k, r_k the proximal pull to the current
 * column and W's centre. Writes the new Phi2, Mu2 (zeroed by the caller). work: at least
 * N (nu nx + nu) + 6 nx nx + 4 nx nu + nu nu + 6 nx + 4 nu doubles. Returns 0, or -1 on a failed Cholesky. */
int df_columns(int N, int nx, int nu, int sx, int su, int sN, const double *A, const double *B, const double *Hx,
               const double *Hu, const double *HN, const double *c, const double *r, const double *Phi,
               const double *Mu, const double *mux, const double *muu, const double *muN, double rho, double eps,
               double floor_, double *Phi2, double *Mu2, double *work) {
  double *Kg = work;                     /* N x nu x nx gains */
  double *kf = Kg + (long)N * nu * nx;   /* N x nu feed-forwards */
  double *S = kf + (long)N * nu, *Sn = S + nx * nx, *SA = Sn + nx * nx, *T = SA + nx * nx;
  double *Qk = T + nx * nx, *Rk = Qk + nx * nx, *SB = Rk + nu * nu, *rhs = SB + nx * nu;
  double *s = rhs + nu * (nx + 1), *qk = s + nx, *rk = qk + nx, *tmp = rk + nu, *phi = tmp + nx;
  double *lin = phi + nx;
  for (int j = 0; j < N; ++j)
    for (int m = 0; m < nx; ++m) {
      double rm = r[m], cm = c[m];
      if (j == N - 1) {  /* the column of the last disturbance: Φ_{N,N-1} = I, no input to choose */
        PHI(Phi2, N, j, m, m) = 1.0;
        continue;
      }
      /* terminal stage N */
      memset(S, 0, sizeof(double) * nx * nx);
      memset(s, 0, sizeof(double) * nx);
      add_weights(S, s, HN, muN, sN, nx, &PHI(Phi, N, j, 0, m), nx, rm, cm, floor_);
      for (int a = 0; a < nx; ++a) {
        S[a * nx + a] += rho;
        s[a] -= rho * PHI(Phi, N, j, a, m);
      }
      for (int k = N - 1; k > j; --k) {
        memset(Qk, 0, sizeof(double) * nx * nx);
        memset(qk, 0, sizeof(double) * nx);
        memset(Rk, 0, sizeof(double) * nu * nu);
        memset(rk, 0, sizeof(double) * nu);
        add_weights(Qk, qk, Hx, mux + (long)k * sx, sx, nx, &PHI(Phi, k, j, 0, m), nx, rm, cm, floor_);
        add_weights(Rk, rk, Hu, muu + (long)k * su, su, nu, &MU(Mu, k, j, 0, m), nx, rm, cm, floor_);
        for (int a = 0; a < nx; ++a) {
          Qk[a * nx + a] += rho;
          qk[a] -= rho * PHI(Phi, k, j, a, m);
        }
        for (int a = 0; a < nu; ++a) {
          Rk[a * nu + a] += 2.0 * eps + rho;
          rk[a] -= rho * MU(Mu, k, j, a, m);
        }
        /* SB = S B, SA = S A (row by row of A and B: contiguous inner loops) */
        memset(SB, 0, sizeof(double) * nx * nu);
        memset(SA, 0, sizeof(double) * nx * nx);
        for (int a = 0; a < nx; ++a)
          for (int e = 0; e < nx; ++e) {
            const double Sae = S[a * nx + e], *Ae = A + e * nx, *Be = B + e * nu;
            double *SAa = SA + a * nx, *SBa = SB + a * nu;
            for (int b = 0; b < nx; ++b) SAa[b] += Sae * Ae[b];
            for (int b = 0; b < nu; ++b) SBa[b] += Sae * Be[b];
          }
        /* Ruu = R + B' S B; rhs = [B' S A | B' s + r] (nu x (nx + 1)) */
        for (int a = 0; a < nu; ++a) {
          for (int b = 0; b < nu; ++b) {
            double t = 0.0;
            for (int e = 0; e < nx; ++e) t += B[e * nu + a] * SB[e * nu + b];
            Rk[a * nu + b] += t;
          }
          double *ra = rhs + a * (nx + 1);
          for (int b = 0; b < nx; ++b) ra[b] = 0.0;
          for (int e = 0; e < nx; ++e) {
            const double coef = SB[e * nu + a], *Ae = A + e * nx;
            for (int b = 0; b < nx; ++b) ra[b] += coef * Ae[b];
          }
          double t = rk[a];
          for (int e = 0; e < nx; ++e) t += B[e * nu + a] * s[e];
          rhs[a * (nx + 1) + nx] = t;
        }
        if (spd_solve_neg(Rk, nu, rhs, nx + 1) != 0) return -1;
        double *K = Kg + (long)k * nu * nx, *kk = kf + (long)k * nu;
        for (int a = 0; a < nu; ++a) {
          for (int b = 0; b < nx; ++b) K[a * nx + b] = rhs[a * (nx + 1) + b];
          kk[a] = rhs[a * (nx + 1) + nx];
        }
        /* s ← q + A'(SB kk + s);  S ← Q + A'(S A + SB K), symmetrized */
        for (int a = 0; a < nx; ++a) {
          double t = s[a];
          for (int b = 0; b < nu; ++b) t += SB[a * nu + b] * kk[b];
          tmp[a] = t;
          for (int b = 0; b < nx; ++b) {
            double u = SA[a * nx + b];
            for (int e = 0; e < nu; ++e) u += SB[a * nu + e] * K[e * nx + b];
            T[a * nx + b] = u;
          }
        }
        for (int a = 0; a < nx; ++a) {
          double t = qk[a];
          for (int e = 0; e < nx; ++e) t += A[e * nx + a] * tmp[e];
          s[a] = t;
        }
        memcpy(Sn, Qk, sizeof(double) * nx * nx);  /* Sn = Q + A' T, by rows of T */
        for (int e = 0; e < nx; ++e)
          for (int a = 0; a < nx; ++a) {
            const double Aea = A[e * nx + a], *Te = T + e * nx;
            double *Sna = Sn + a * nx;
            for (int b = 0; b < nx; ++b) Sna[b] += Aea * Te[b];
          }
        for (int a = 0; a < nx; ++a)
          for (int b = 0; b < nx; ++b) S[a * nx + b] = 0.5 * (Sn[a * nx + b] + Sn[b * nx + a]);
      }
      /* forward from φ_{j+1} = e_m */
      memset(phi, 0, sizeof(double) * nx);
      phi[m] = 1.0;
      for (int k = j + 1; k <= N; ++k) {
        for (int a = 0; a < nx; ++a) PHI(Phi2, k, j, a, m) = phi[a];
        if (k == N) break;
        const double *K = Kg + (long)k * nu * nx, *kk = kf + (long)k * nu;
        for (int a = 0; a < nu; ++a) {
          double t = kk[a];
          for (int b = 0; b < nx; ++b) t += K[a * nx + b] * phi[b];
          lin[a] = t;
          MU(Mu2, k, j, a, m) = t;
        }
        for (int a = 0; a < nx; ++a) {
          double t = 0.0;
          for (int b = 0; b < nx; ++b) t += A[a * nx + b] * phi[b];
          for (int b = 0; b < nu; ++b) t += B[a * nu + b] * lin[b];
          tmp[a] = t;
        }
        memcpy(phi, tmp, sizeof(double) * nx);
      }
    }
  return 0;
}
