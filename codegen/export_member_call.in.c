  st = solve_@m_prefix@(in, z, u0, &f, &resid);
  out->member_status[@i@] = st;
  if (st == @N@_OK && (best < 0 || f < out->objective)) {
    best = @i@;
    memcpy(out->z, z, sizeof(z[0]) * @m_declaration_n_z@);
    memcpy(out->u, u0, sizeof u0);
    out->nz = @m_declaration_n_z@;
    out->objective = f;
    out->primal_residual = resid;
    out->horizon = @m_label@;
  }