  if (step_at_defaults) {  /* outside a supporting half-space of the feasible states: infeasible */
    for (i = 0; i < @P@_NCUT; ++i) {
      @plan_name@_real s = 0;
      for (j = 0; j < @d_nx@; ++j) s += @P@_CUT_C[i][j] * in->x[j];
      if (s > @P@_CUT_H[i]) {
@qp_reset@        return @N@_INFEASIBLE;
      }
    }
  }
