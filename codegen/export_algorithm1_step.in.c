  {  /* Algorithm 1 */
    int Nt = t_now <= ALG_N - 2 ? ALG_N - (int)t_now : 1, s, j, k, c, nz = 0, mi;
    if (pending && n_hist > 0) memcpy(hist_xn[n_hist - 1], in->x, sizeof hist_xn[0]);  /* close the transition */
    pending = 0;
    st = @N@_FAILED;
    switch (Nt) {
@cases@
    }
    mi = Nt - 1;
    for (i = 0; i < @N@_MEMBERS; ++i) out->member_status[i] = i == mi ? st : -1;
    out->horizon = Nt;
    out->nz = 0;
    if (st == @N@_OK) {  /* the new plan: ū, M_kj; the transitions start again */
      memcpy(plan_v, cand_v, sizeof(cand_v[0]) * Nt * @N@_NU);
      for (k = 0; k < BLOCK_COUNT[mi]; ++k)
        memcpy(plan_M[BLOCKS[mi][k][0]][BLOCKS[mi][k][1]], cand_M + k * @N@_NU * @N@_NX, sizeof plan_M[0][0]);
      have_plan = 1;
      plan_t = (int)t_now;
      plan_n = Nt;
      n_hist = n_w = 0;
      memcpy(out->u, u0, sizeof u0);
      memcpy(out->z, z, sizeof(z[0]) * nz);
      out->nz = nz;
      out->objective = f;
      out->primal_residual = resid;
    } else if (have_plan && (s = (int)t_now - plan_t) < plan_n) {  /* the backup (4.15) */
      while (n_w < s) {
        reconstruct(hist_x[n_w], hist_u[n_w], hist_xn[n_w], w_hat[n_w]);
        ++n_w;
      }
      for (i = 0; i < @N@_NU; ++i) out->u[i] = plan_v[s * @N@_NU + i];
      for (j = 0; j < s; ++j)
        for (i = 0; i < @N@_NU; ++i)
          for (c = 0; c < @N@_NX; ++c) out->u[i] += plan_M[s][j][i + c * @N@_NU] * w_hat[j][c];
      st = @N@_BACKUP;
    } else {
      memcpy(out->u, u_last, sizeof u_last);
      if (st == @N@_OK) st = @N@_FAILED;
    }
    if (n_hist < ALG_N + 1) {
      memcpy(hist_x[n_hist], in->x, sizeof hist_x[0]);
      memcpy(hist_u[n_hist], out->u, sizeof hist_u[0]);
      ++n_hist;
      pending = 1;
    }
    ++t_now;
    if (st == @N@_OK || st == @N@_BACKUP) memcpy(u_last, out->u, sizeof u_last);
    (void)best;
    (void)infeasible;
    return out->status = st;
  }