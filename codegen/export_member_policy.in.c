  if (status == @N@_OK) {
    arg[0] = z;
    arg[1] = p;
    res[0] = cand_v;
    res[1] = cand_M;
    @prefix@_policy(arg, res, iwork, rwork, 0);
  }
