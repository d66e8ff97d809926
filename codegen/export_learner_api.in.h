
/* Chapter 6's learner (template form of (6.6)-(6.7)) on the target: Θ_0 at reset; learn from
 * the transition (x, u, x_next) (0: updated, 1: inconsistent with every parameter, the
 * prediction kept; 2: a non-finite value, Θ_t unchanged); write the predicted offsets (6.12)
 * into the inputs' parameter. */
void @name@_learner_reset(void);
int @name@_learn(const @name@_real* x, const @name@_real* u, const @name@_real* x_next);
void @name@_learned_inputs(@name@_inputs* in);
const @name@_real* @name@_learned_offsets(void);
long @name@_inconsistent_updates(void);
