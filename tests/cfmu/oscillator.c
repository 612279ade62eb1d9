/* A harmonic oscillator (test FMU, no roles): theta'' = -w^2 theta + torque, torque held over a step.
 * Integrated exactly over each step (closed form), so a test can compare against the formula.
 * Reals: 0 theta [rad] (output), 1 theta_dot [rad/s] (output), 2 w [rad/s] (parameter),
 *        3 theta0 [rad] (parameter), 4 torque [rad/s2] (input).  (FMI 3.0: value reference = index + 1.)
 */
#include <math.h>
#define N_REALS 5
static const double START[N_REALS] = {0.0, 0.0, 2.0, 0.5, 0.0};

static void model_init(double *r) { r[0] = r[3]; r[1] = 0.0; }
static void model_outputs(double *r) { (void)r; }
static void model_step(double *r, double t, double h) {
    (void)t;
    double w = r[2], eq = r[4] / (w * w), x = r[0] - eq, v = r[1];
    double c = cos(w * h), s = sin(w * h);
    r[0] = eq + x * c + v / w * s;
    r[1] = -x * w * s + v * c;
}
