  flag = @m_prefix@_qp_solve(p, z, gq, &obj, &iters, 1);
  status = certify_@m_prefix@(flag, z, p, u0, f, resid);
  if (status != @plan_N@_OK && flag != -1) {  /* a warm start that stalled: the same data from cold */
    @m_prefix@_qp_reset();
    flag = @m_prefix@_qp_solve(p, z, gq, &obj, &iters, 0);
    status = certify_@m_prefix@(flag, z, p, u0, f, resid);
  }
#ifdef @plan_N@_SINGLE_PRECISION
  if (status == @plan_N@_INACCURATE && @m_prefix@_qp_tighten(z, cert_g_@m_prefix@)) {
    /* float: the certificate's own g (CasADi's, summed in another order) is outside; tighten by it */
    flag = @m_prefix@_qp_resolve(p, z, gq, &obj, &iters);
    status = certify_@m_prefix@(flag, z, p, u0, f, resid);
  }
#endif
