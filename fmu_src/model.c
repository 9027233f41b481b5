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
        {VR_tau_omega, "tau_omega"}, {VR_tau_delta, "tau_delta"}, {VR_delta_rate_max, "delta_rate_max"},
        {VR_ground_stiffness, "ground_stiffness"}, {VR_ground_slip_speed, "ground_slip_speed"},
    };
    static const struct { int vr; const char *name; } non_negative[] = {
        {VR_ground_damping, "ground_damping"}, {VR_ground_friction, "ground_friction"}, {VR_fin_height, "fin_height"},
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
    for (size_t i = 0; i < sizeof non_negative / sizeof non_negative[0]; i++) {
        double v = real[non_negative[i].vr];
        if (!(v >= 0.0)) {
            snprintf(msg, msg_len, "parameter %s = %.17g must be >= 0", non_negative[i].name, v);
            return 1;
        }
    }
    static const struct { int vr; const char *name; double lim; const char *unit; } bounded[] = {
        {VR_u0, "u0", SPEED_LIMIT, "m/s"}, {VR_v0, "v0", SPEED_LIMIT, "m/s"}, {VR_w0, "w0", SPEED_LIMIT, "m/s"},
        {VR_p0, "p0", RATE_LIMIT, "rad/s"}, {VR_q0, "q0", RATE_LIMIT, "rad/s"}, {VR_r0, "r0", RATE_LIMIT, "rad/s"},
        {VR_pos_n0, "pos_n0", POSITION_LIMIT, "m"}, {VR_pos_e0, "pos_e0", POSITION_LIMIT, "m"},
        {VR_pos_d0, "pos_d0", POSITION_LIMIT, "m"}, {VR_ground_d, "ground_d", POSITION_LIMIT, "m"},
        {VR_imu_x, "imu_x", IMU_LIMIT, "m"}, {VR_imu_y, "imu_y", IMU_LIMIT, "m"}, {VR_imu_z, "imu_z", IMU_LIMIT, "m"},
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
    static const struct { int vr; const char *name; } switches[] = {
        {VR_actuator_dynamics, "actuator_dynamics"}, {VR_ground_contact, "ground_contact"},
    };
    for (size_t i = 0; i < sizeof switches / sizeof switches[0]; i++) {
        const int v = integer[switches[i].vr - INTEGER_VR_BASE];
        if (v != 0 && v != 1) {
            snprintf(msg, msg_len, "parameter %s = %d must be 0 (off) or 1 (on)", switches[i].name, v);
            return 1;
        }
    }
    if (integer[VR_ground_contact - INTEGER_VR_BASE] == 1) {
        /* The initial state must not start buried: the spring would throw the vehicle out. */
        double x[NX], pts[N_CONTACT][3];
        model_initial_state(real, x);
        model_contact_points(real, pts);
        const double w = x[X_QW], a = x[X_QX], b = x[X_QY], c = x[X_QZ];
        const double r20 = 2.0 * (a * c - w * b), r21 = 2.0 * (b * c + w * a), r22 = 1.0 - 2.0 * (a * a + b * b);
        for (int j = 0; j < N_CONTACT; j++) {
            const double depth = x[X_PD] + r20 * pts[j][0] + r21 * pts[j][1] + r22 * pts[j][2] - real[VR_ground_d];
            if (depth > MAX_INITIAL_PENETRATION) {
                snprintf(msg, msg_len,
                         "ground_contact = 1: contact point %d (%s) starts %.4g m below the ground (ground_d = %g, "
                         "pos_d0 = %g; at most %g m): start the vehicle on or above the ground",
                         j + 1, j < 2 ? "wing tip" : "tail fin", depth, real[VR_ground_d], real[VR_pos_d0],
                         MAX_INITIAL_PENETRATION);
                return 1;
            }
        }
    }
    return 0;
}

/* Decision (docs/model.md): the vehicle stands on its trailing edge.  With the aerodynamic centre at
 * the quarter chord, ac_offset from the CG, the trailing edge is at ac_offset - 3/4 chord along b1
 * (the MAVion: CG 0.15 c behind the leading edge, trailing edge 0.85 c = 0.1785 m behind the CG).
 * Points 1, 2: the wing tips (+-span/2 along b2); 3, 4: the tail fins (+-fin_height along b3). */
void model_contact_points(const double *real, double pts[N_CONTACT][3]) {
    const double x_te = real[VR_ac_offset] - 0.75 * real[VR_chord];
    const double half = 0.5 * real[VR_span], fin = real[VR_fin_height];
    const double p[N_CONTACT][3] = {{x_te, -half, 0.0}, {x_te, half, 0.0}, {x_te, 0.0, -fin}, {x_te, 0.0, fin}};
    memcpy(pts, p, sizeof p);
}

int model_active_states(const ModelConst *mc) { return mc->act_on ? NX : NX_PAPER; }

void model_setup(ModelConst *mc, const double *real, const int *integer) {
    memset(mc, 0, sizeof *mc);
    VehicleParams vp;
    model_vehicle_params(real, &vp);
    vehicle_setup(&mc->vc, &vp);
    mc->act_on = integer[VR_actuator_dynamics - INTEGER_VR_BASE] == 1;
    mc->tau_omega = real[VR_tau_omega];
    mc->tau_delta = real[VR_tau_delta];
    mc->rate_max = real[VR_delta_rate_max];
    mc->imu[0] = real[VR_imu_x];
    mc->imu[1] = real[VR_imu_y];
    mc->imu[2] = real[VR_imu_z];
    mc->ground_on = integer[VR_ground_contact - INTEGER_VR_BASE] == 1;
    mc->ground_d = real[VR_ground_d];
    mc->k_ground = real[VR_ground_stiffness];
    mc->c_ground = real[VR_ground_damping];
    mc->mu = real[VR_ground_friction];
    mc->v_slip = real[VR_ground_slip_speed];
    model_contact_points(real, mc->contact);
}

static double clamp_abs(double v, double lim) { return v > lim ? lim : (v < -lim ? -lim : v); }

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
    /* The actuators start at rest at their (saturated) commands. */
    x[X_W1] = clamp_abs(real[VR_omega1], real[VR_omega_max]);
    x[X_W2] = clamp_abs(real[VR_omega2], real[VR_omega_max]);
    x[X_D1] = clamp_abs(real[VR_delta1], real[VR_delta_max]);
    x[X_D2] = clamp_abs(real[VR_delta2], real[VR_delta_max]);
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
