
/* every input but the state at its declared default (the feasibility cuts assume them); set once
   per step, read by every member */
static int step_at_defaults = 0;
static int at_defaults(const @name@_inputs* in) {
  @name@_inputs d;
  int i, same = 1;
  @name@_default_inputs(&d);
@same@
  (void)i;
  (void)in;
  return same;
}
