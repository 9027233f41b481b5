/* The equations of motion for complex numbers: fmi2GetDirectionalDerivative evaluates
 * f(x + i h dx, u + i h du) once and reads J (dx, du) = Im f / h (complex-step differentiation,
 * exact to round-off; no subtraction, so no step-size dilemma). */
#include <complex.h>
#include <math.h>

#include "model.h"

static double complex c_abs(double complex x) { return creal(x) < 0.0 ? -x : x; }

/* atan2 and asin to first order in the imaginary part (all that complex step needs). */
static double complex c_atan2(double complex y, double complex x) {
    const double yr = creal(y), xr = creal(x), d = xr * xr + yr * yr;
    const double dim = d > 0.0 ? (xr * cimag(y) - yr * cimag(x)) / d : 0.0;
    return atan2(yr, xr) + I * dim;
}

static double complex c_asin(double complex z) {
    const double zr = creal(z), d = 1.0 - zr * zr;
    return asin(zr) + I * (d > 0.0 ? cimag(z) / sqrt(d) : 0.0);
}

#define MT double complex
#define MT_FN(name) name##_c
#define MT_RE(x) creal(x)
#define MT_SQRT csqrt
#define MT_ABS c_abs
#define MT_ATAN2 c_atan2
#define MT_ASIN c_asin
#include "model_eqs.h"

void model_eval_cs(const ModelConst *mc, const double complex u[N_MODEL_INPUTS], const double complex x[NX],
                   double complex dx[NX], double complex *out) {
    model_eval_c(mc, u, x, dx, out);
}
