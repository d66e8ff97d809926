#define @P@_NCUT @ncut@
static const @plan_name@_real @P@_CUT_C[@P@_NCUT][@d_nx@] = {@cut_c@};
static const @plan_name@_real @P@_CUT_H[@P@_NCUT] = @cut_h@;
