int @m_prefix@_qp_init(void);
void @m_prefix@_qp_reset(void);
int @m_prefix@_qp_solve(const @name@_real* p, @name@_real* z, @name@_real* g, @name@_real* obj, int* iters, int warm);
#ifdef @N@_SINGLE_PRECISION
int @m_prefix@_qp_tighten(const @name@_real* z, const @name@_real* g);
int @m_prefix@_qp_resolve(const @name@_real* p, @name@_real* z, @name@_real* g, @name@_real* obj, int* iters);
#endif
