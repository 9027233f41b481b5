/* The phi-theory tilt-body vehicle (Lustosa, Defay, Moschetta, JGCD 2019, Sec. VI).
 *
 * A small model file with no FMI in it: parameter checks, derived constants, the right-hand side
 * of the 13-state equations of motion (Eqs. 90, 92, 97-99) and the outputs.  All state lives in
 * the caller's instance; nothing here allocates or keeps globals.
 */
#ifndef TAILSITTER_MODEL_H
#define TAILSITTER_MODEL_H

#include <stddef.h>

#include "variables.h"
#include "vehicle.h"

/* State vector: NED position, body velocity (inertial, in body axes), body rates, quaternion. */
enum {
    X_PN = 0, X_PE, X_PD,
    X_U, X_V, X_W,
    X_P, X_Q, X_R,
    X_QW, X_QX, X_QY, X_QZ,
    NX
};

/* M3, ModelConst and the vehicle's parameter rules: vehicle.h (shared with the controller). */

typedef struct {
    double omega[2];   /* saturated propeller speeds, rad/s */
    double delta[2];   /* saturated elevon deflections, rad */
    double wind[3];    /* NED wind, m/s */
} ModelInputs;

#define N_MODEL_INPUTS 7        /* omega1, omega2, delta1, delta2, wind_n, wind_e, wind_d */
#define QUAT_RESTORE_RATE 1.0
#define WIND_LIMIT 1000.0        /* m/s: |wind_*| beyond this is refused (incompressible flow, Sec. III.A) */
#define SPEED_LIMIT 1000.0       /* m/s: |u0|, |v0|, |w0| beyond this are refused */
#define RATE_LIMIT 1000.0        /* rad/s: |p0|, |q0|, |r0| beyond this are refused */
#define POSITION_LIMIT 1e9       /* m: |pos_*0| beyond this are refused */   /* 1/s, the restoring term of the quaternion kinematics (model_eqs.h) */

/* Returns 0 if the parameters are acceptable; otherwise writes a message naming the parameter and
 * its value into msg and returns non-zero. */
int model_check(const double *real, const int *integer, char *msg, size_t msg_len);

/* The vehicle parameters out of the variable table's values (by value reference). */
void model_vehicle_params(const double *real, VehicleParams *vp);

void model_setup(ModelConst *mc, const double *real);

void model_initial_state(const double *real, double x[NX]);

/* The equations (model_eqs.h) for real numbers: dx = f(x, u); out, if not NULL, receives every output
 * and derivative variable at its value reference. */
void model_eval(const ModelConst *mc, const double u[N_MODEL_INPUTS], const double x[NX], double dx[NX],
                double *out);

/* The same equations for complex numbers (complex-step differentiation, model_cs.c). */
#include <complex.h>
void model_eval_cs(const ModelConst *mc, const double complex u[N_MODEL_INPUTS], const double complex x[NX],
                   double complex dx[NX], double complex *out);

void model_pack_inputs(const ModelInputs *in, double u[N_MODEL_INPUTS]);

/* dx = f(x, u, wind). */
void model_rhs(const ModelConst *mc, const ModelInputs *in, const double x[NX], double dx[NX]);

/* Writes every output and derivative variable of the variable table into real[]. */
void model_outputs(const ModelConst *mc, const ModelInputs *in, const double x[NX], double *real);

/* Rescales the quaternion part of x to unit norm (Eq. 4); a zero quaternion becomes identity. */
void model_normalize(double x[NX]);

#endif
