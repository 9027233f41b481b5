/* The phi-theory tilt-body vehicle: see model.h and docs/model.md for the decisions taken where
 * the paper is ambiguous.  Equation numbers refer to Lustosa, Defay, Moschetta, JGCD 2019. */
#include "model.h"

#include <math.h>
#include <stdio.h>
#include <string.h>

/* ---- parameters -------------------------------------------------------------------------- */

void model_vehicle_params(const double *real, VehicleParams *vp) {
    static const int vr[N_VEHICLE_PARAMS] = {VEHICLE_PARAM_VRS};
    for (int i = 0; i < N_VEHICLE_PARAMS; i++) vp->v[i] = real[vr[i]];
}

int model_check(const double *real, const int *integer, char *msg, size_t msg_len) {
    static const struct { int vr; const char *name; } positive[] = {
        {VR_default_tolerance, "default_tolerance"}, {VR_max_step, "max_step"}, {VR_fixed_step, "fixed_step"},
    };
    for (int i = 0; i < N_REAL; i++) {
        if (REAL_CAUSALITY[i] == CAUSALITY_PARAMETER && !isfinite(real[i])) {
            snprintf(msg, msg_len, "parameter %s = %g is not finite", REAL_NAMES[i], real[i]);
            return 1;
        }
    }
    VehicleParams vp;
    model_vehicle_params(real, &vp);
    if (vehicle_check(&vp, msg, msg_len) != 0) return 1;   /* masses, areas, limits, J and Phi (vehicle.c) */
    for (size_t i = 0; i < sizeof positive / sizeof positive[0]; i++) {
        double v = real[positive[i].vr];
        if (!(v > 0.0)) {
            snprintf(msg, msg_len, "parameter %s = %.17g must be > 0", positive[i].name, v);
            return 1;
        }
    }
    static const struct { int vr; const char *name; double lim; const char *unit; } bounded[] = {
        {VR_u0, "u0", SPEED_LIMIT, "m/s"}, {VR_v0, "v0", SPEED_LIMIT, "m/s"}, {VR_w0, "w0", SPEED_LIMIT, "m/s"},
        {VR_p0, "p0", RATE_LIMIT, "rad/s"}, {VR_q0, "q0", RATE_LIMIT, "rad/s"}, {VR_r0, "r0", RATE_LIMIT, "rad/s"},
        {VR_pos_n0, "pos_n0", POSITION_LIMIT, "m"}, {VR_pos_e0, "pos_e0", POSITION_LIMIT, "m"},
        {VR_pos_d0, "pos_d0", POSITION_LIMIT, "m"},
    };
    for (size_t i = 0; i < sizeof bounded / sizeof bounded[0]; i++) {
        double v = real[bounded[i].vr];
        if (!(fabs(v) <= bounded[i].lim)) {
            snprintf(msg, msg_len, "parameter %s = %.17g is beyond +-%g %s, outside the model's range", bounded[i].name,
                     v, bounded[i].lim, bounded[i].unit);
            return 1;
        }
    }
    if (integer[VR_solver - INTEGER_VR_BASE] != 0 && integer[VR_solver - INTEGER_VR_BASE] != 1) {
        snprintf(msg, msg_len, "parameter solver = %d must be 0 (adaptive) or 1 (RK4)",
                 integer[VR_solver - INTEGER_VR_BASE]);
        return 1;
    }
    return 0;
}

void model_setup(ModelConst *mc, const double *real) {
    VehicleParams vp;
    model_vehicle_params(real, &vp);
    vehicle_setup(mc, &vp);
}

void model_initial_state(const double *real, double x[NX]) {
    x[X_PN] = real[VR_pos_n0];
    x[X_PE] = real[VR_pos_e0];
    x[X_PD] = real[VR_pos_d0];
    x[X_U] = real[VR_u0];
    x[X_V] = real[VR_v0];
    x[X_W] = real[VR_w0];
    x[X_P] = real[VR_p0];
    x[X_Q] = real[VR_q0];
    x[X_R] = real[VR_r0];
    /* ZYX Euler angles -> quaternion q = q_z(yaw) q_y(pitch) q_x(roll), body -> NED. */
    const double cr = cos(0.5 * real[VR_roll0]), sr = sin(0.5 * real[VR_roll0]);
    const double cp = cos(0.5 * real[VR_pitch0]), sp = sin(0.5 * real[VR_pitch0]);
    const double cy = cos(0.5 * real[VR_yaw0]), sy = sin(0.5 * real[VR_yaw0]);
    x[X_QW] = cr * cp * cy + sr * sp * sy;
    x[X_QX] = sr * cp * cy - cr * sp * sy;
    x[X_QY] = cr * sp * cy + sr * cp * sy;
    x[X_QZ] = cr * cp * sy - sr * sp * cy;
    model_normalize(x);
}

void model_normalize(double x[NX]) {
    double n = sqrt(x[X_QW] * x[X_QW] + x[X_QX] * x[X_QX] + x[X_QY] * x[X_QY] + x[X_QZ] * x[X_QZ]);
    if (!(n > 1e-300) || !isfinite(n)) {
        x[X_QW] = 1.0;
        x[X_QX] = x[X_QY] = x[X_QZ] = 0.0;
        return;
    }
    x[X_QW] /= n; x[X_QX] /= n; x[X_QY] /= n; x[X_QZ] /= n;
}

/* ---- the equations of motion, for real numbers ------------------------------------------- */

#define MT double
#define MT_FN(name) name##_r
#define MT_RE(x) (x)
#define MT_SQRT sqrt
#define MT_ABS fabs
#define MT_ATAN2 atan2
#define MT_ASIN asin
#include "model_eqs.h"

void model_eval(const ModelConst *mc, const double u[N_MODEL_INPUTS], const double x[NX], double dx[NX],
                double *out) {
    model_eval_r(mc, u, x, dx, out);
}

void model_pack_inputs(const ModelInputs *in, double u[N_MODEL_INPUTS]) {
    u[0] = in->omega[0];
    u[1] = in->omega[1];
    u[2] = in->delta[0];
    u[3] = in->delta[1];
    u[4] = in->wind[0];
    u[5] = in->wind[1];
    u[6] = in->wind[2];
}

void model_rhs(const ModelConst *mc, const ModelInputs *in, const double x[NX], double dx[NX]) {
    double u[N_MODEL_INPUTS];
    model_pack_inputs(in, u);
    model_eval_r(mc, u, x, dx, NULL);
}

void model_outputs(const ModelConst *mc, const ModelInputs *in, const double x[NX], double *real) {
    double u[N_MODEL_INPUTS], dx[NX];
    model_pack_inputs(in, u);
    model_eval_r(mc, u, x, dx, real);
}
