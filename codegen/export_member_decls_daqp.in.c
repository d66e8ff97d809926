int @m_prefix@_qp_init(void);
void @m_prefix@_qp_reset(void);
int @m_prefix@_qp_solve(const @name@_real* p, @name@_real* z, @name@_real* g, @name@_real* obj, int* iters, int warm);