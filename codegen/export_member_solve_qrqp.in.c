  arg[0] = p;
  res[0] = z;
  flag = @m_prefix@_qp(arg, res, iwork, rwork, 0);
  status = certify_@m_prefix@(flag, z, p, u0, f, resid);