/* A gain with direct feedthrough (test FMU, no roles): y = k * u + bias.
 * Reals: 0 u (input, declaredType Angle: deg), 1 y [deg] (output), 2 k [1] (parameter), 3 bias [deg] (parameter).
 */
#define N_REALS 4
static const double START[N_REALS] = {0.0, 0.0, 1.0, 0.0};

static void model_init(double *r) { (void)r; }
static void model_outputs(double *r) { r[1] = r[2] * r[0] + r[3]; }
static void model_step(double *r, double t, double h) { (void)r; (void)t; (void)h; }
