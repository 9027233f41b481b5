/* The equations of motion, written once for a generic scalar type MT.
 *
 * Included by model.c with MT = double (the simulation) and by model_cs.c with MT = double complex
 * (complex-step directional derivatives: f(x + i h dx) = f(x) + i h J dx + O(h^2), exact to round-off
 * for h = 1e-30).  Parameters (ModelConst) are always real.  Before including, define:
 *   MT, MT_FN(name), MT_RE(x) (real part), MT_SQRT, MT_ABS (|x| by the sign of the real part),
 *   MT_ATAN2, MT_ASIN.
 * Equation numbers: Lustosa, Defay, Moschetta, JGCD 2019. */

#include "vehicle_eqs.h"   /* the wrench, mv, dot (generic in MT, like this file) */

static void MT_FN(cross)(const MT a[3], const MT b[3], MT out[3]) {
    MT o0 = a[1] * b[2] - a[2] * b[1];
    MT o1 = a[2] * b[0] - a[0] * b[2];
    MT o2 = a[0] * b[1] - a[1] * b[0];
    out[0] = o0; out[1] = o1; out[2] = o2;
}

/* Body -> NED rotation of q / |q| (so that a quaternion drifting within a step still rotates). */
static void MT_FN(dcm)(const MT x[NX], MT R[3][3]) {
    const MT w = x[X_QW], a = x[X_QX], b = x[X_QY], c = x[X_QZ];
    const MT n2 = w * w + a * a + b * b + c * c;
    const MT s = MT_RE(n2) > 0.0 ? 2.0 / n2 : 0.0 * n2;
    R[0][0] = 1.0 - s * (b * b + c * c); R[0][1] = s * (a * b - w * c);       R[0][2] = s * (a * c + w * b);
    R[1][0] = s * (a * b + w * c);       R[1][1] = 1.0 - s * (a * a + c * c); R[1][2] = s * (b * c - w * a);
    R[2][0] = s * (a * c - w * b);       R[2][1] = s * (b * c + w * a);       R[2][2] = 1.0 - s * (a * a + b * b);
}

/* Ground contact (docs/model.md, "Beyond the paper"): at each contact point c_j below the ground
 * plane (penetration d = its NED down coordinate - ground_d > 0, rate d' = its NED down velocity) a
 * Hunt-Crossley normal force N = d (k + c d'), never pulling (N >= 0), and a regularised Coulomb
 * friction -mu N v_t / sqrt(|v_t|^2 + v_s^2) against the horizontal velocity v_t of the point; both
 * are continuous in the state (zero at touchdown: no force jump).  Adds the wrench to Fg, Mg (body
 * axes, about the CG) and the normal forces to *fn. */
static void MT_FN(ground)(const ModelConst *mc, const MT x[NX], MT R[3][3], const MT vb[3], const MT om[3],
                          MT Fg[3], MT Mg[3], MT *fn_sum) {
    for (int j = 0; j < N_CONTACT; j++) {
        const double *c = mc->contact[j];
        const MT pen = x[X_PD] + R[2][0] * c[0] + R[2][1] * c[1] + R[2][2] * c[2] - mc->ground_d;
        if (!(MT_RE(pen) > 0.0)) continue;
        MT cw[3];
        MT_FN(cross_rv)(c, om, cw);                        /* c x w = -(w x c) */
        const MT vp_b[3] = {vb[0] - cw[0], vb[1] - cw[1], vb[2] - cw[2]};
        MT vp[3];                                          /* NED velocity of the point, Eq. 92 at c_j */
        for (int k = 0; k < 3; k++) vp[k] = R[k][0] * vp_b[0] + R[k][1] * vp_b[1] + R[k][2] * vp_b[2];
        const MT fn = pen * (mc->k_ground + mc->c_ground * vp[2]);
        if (!(MT_RE(fn) > 0.0)) continue;                 /* separating fast: no pull */
        const MT slip = MT_SQRT(vp[0] * vp[0] + vp[1] * vp[1] + mc->v_slip * mc->v_slip);
        const MT f[3] = {-mc->mu * fn * vp[0] / slip, -mc->mu * fn * vp[1] / slip, -fn};
        MT fb[3], cf[3];
        for (int k = 0; k < 3; k++) fb[k] = R[0][k] * f[0] + R[1][k] * f[1] + R[2][k] * f[2];
        MT_FN(cross_rv)(c, fb, cf);
        for (int k = 0; k < 3; k++) {
            Fg[k] += fb[k];
            Mg[k] += cf[k];
        }
        *fn_sum += fn;
    }
}

/* u = (omega1, omega2, delta1, delta2, wind_n, wind_e, wind_d), already saturated.
 * Writes dx; if out is not NULL, also every output and derivative variable at its value reference. */
void MT_FN(model_eval)(const ModelConst *mc, const MT u[N_MODEL_INPUTS], const MT x[NX], MT dx[NX], MT *out) {
    const VehicleConst *const vc = &mc->vc;
    MT R[3][3];
    MT_FN(dcm)(x, R);
    const MT vb[3] = {x[X_U], x[X_V], x[X_W]};
    const MT om[3] = {x[X_P], x[X_Q], x[X_R]};

    /* Air-relative velocity: the aerodynamics see v_inf = v_b - D wind (uniform wind, D = R^T). */
    MT wind_b[3];
    for (int k = 0; k < 3; k++) wind_b[k] = R[0][k] * u[4] + R[1][k] * u[5] + R[2][k] * u[6];
    const MT va[3] = {vb[0] - wind_b[0], vb[1] - wind_b[1], vb[2] - wind_b[2]};
    /* The actuators: the saturated inputs act at once (the paper: Eq. 99's u), or, with
     * actuator_dynamics, first-order lags of them (propeller speed; elevon deflection rate-limited). */
    const MT *const act = mc->act_on ? x + X_W1 : u;   /* (omega1, omega2, delta1, delta2) either way */
    if (mc->act_on) {
        for (int i = 0; i < 2; i++) {
            dx[X_W1 + i] = (u[i] - x[X_W1 + i]) / mc->tau_omega;
            MT rate = (u[2 + i] - x[X_D1 + i]) / mc->tau_delta;
            if (MT_RE(rate) > mc->rate_max) rate = mc->rate_max;        /* the rate limit (non-smooth) */
            else if (MT_RE(rate) < -mc->rate_max) rate = -mc->rate_max;
            dx[X_D1 + i] = rate;
        }
    } else {
        for (int i = X_W1; i < NX; i++) dx[i] = 0.0;      /* held, out of the integrators' norm */
    }

    /* Eqs. 14-21, 79, 85-98: the aerodynamic + propulsive wrench in body axes (vehicle_eqs.h, shared with
     * the controller's force trim), with the propellers' spin-up torque when their speeds are states. */
    MT F[3], M[3], thrust[2];
    MT_FN(vehicle_wrench)(vc, act, va, om, mc->act_on ? dx + X_W1 : NULL, F, M, thrust);

    MT Fg[3] = {0.0, 0.0, 0.0}, Mg[3] = {0.0, 0.0, 0.0}, fn_sum = 0.0;
    if (mc->ground_on) MT_FN(ground)(mc, x, R, vb, om, Fg, Mg, &fn_sum);

    /* Eq. 99: translational and rotational dynamics in body axes. */
    MT wxv[3], Jw[3], wxJw[3], rhs[3], wdot[3];
    MT_FN(cross)(om, vb, wxv);
    if (mc->ground_on)
        for (int k = 0; k < 3; k++) dx[X_U + k] = (F[k] + Fg[k]) / vc->m + R[2][k] * vc->g - wxv[k];
    else
        for (int k = 0; k < 3; k++) dx[X_U + k] = F[k] / vc->m + R[2][k] * vc->g - wxv[k];   /* D g_l */
    MT_FN(mv)(&vc->J, om, Jw);
    MT_FN(cross)(om, Jw, wxJw);
    if (mc->ground_on)
        for (int k = 0; k < 3; k++) rhs[k] = (M[k] + Mg[k]) - wxJw[k];
    else
        for (int k = 0; k < 3; k++) rhs[k] = M[k] - wxJw[k];
    MT_FN(mv)(&vc->Jinv, rhs, wdot);
    for (int k = 0; k < 3; k++) dx[X_P + k] = wdot[k];

    /* Eq. 92: NED position. */
    for (int k = 0; k < 3; k++) dx[X_PN + k] = R[k][0] * vb[0] + R[k][1] * vb[1] + R[k][2] * vb[2];

    /* Eq. 90: q' = 1/2 q (x) (0, w), plus a restoring term lambda (1 - |q|^2) q that is zero on the unit
     * sphere and keeps an external (Model Exchange) integrator on it. */
    const MT qw = x[X_QW], qx = x[X_QX], qy = x[X_QY], qz = x[X_QZ];
    const MT restore = QUAT_RESTORE_RATE * (1.0 - (qw * qw + qx * qx + qy * qy + qz * qz));
    dx[X_QW] = 0.5 * (-qx * om[0] - qy * om[1] - qz * om[2]) + restore * qw;
    dx[X_QX] = 0.5 * (qw * om[0] + qy * om[2] - qz * om[1]) + restore * qx;
    dx[X_QY] = 0.5 * (qw * om[1] + qz * om[0] - qx * om[2]) + restore * qy;
    dx[X_QZ] = 0.5 * (qw * om[2] + qx * om[1] - qy * om[0]) + restore * qz;

    if (!out) return;
    static const int xvr[NX] = {VR_pos_n, VR_pos_e, VR_pos_d, VR_u, VR_v, VR_w, VR_p, VR_q, VR_r,
                                VR_quat_w, VR_quat_x, VR_quat_y, VR_quat_z,
                                VR_lag_omega1, VR_lag_omega2, VR_lag_delta1, VR_lag_delta2};
    static const int dvr[NX] = {VR_der_pos_n, VR_der_pos_e, VR_der_pos_d, VR_der_u, VR_der_v, VR_der_w,
                                VR_der_p, VR_der_q, VR_der_r, VR_der_quat_w, VR_der_quat_x, VR_der_quat_y,
                                VR_der_quat_z, VR_der_lag_omega1, VR_der_lag_omega2, VR_der_lag_delta1,
                                VR_der_lag_delta2};
    /* The quaternion outputs are the state itself (renormalised after every accepted CS step). */
    for (int k = 0; k < NX; k++) {
        out[xvr[k]] = x[k];
        out[dvr[k]] = dx[k];
    }
    out[VR_vel_n] = dx[X_PN];
    out[VR_vel_e] = dx[X_PE];
    out[VR_vel_d] = dx[X_PD];
    /* ZYX Euler angles for display, from the normalised quaternion; the asin argument is clamped so
     * that pitch = +-90 deg stays finite. */
    const MT n = MT_SQRT(qw * qw + qx * qx + qy * qy + qz * qz);
    const MT nn = MT_RE(n) > 0.0 ? n : 1.0 + 0.0 * n;
    const MT w0 = qw / nn, x0 = qx / nn, y0 = qy / nn, z0 = qz / nn;
    MT sp = 2.0 * (w0 * y0 - z0 * x0);
    if (MT_RE(sp) > 1.0) sp = 1.0;
    if (MT_RE(sp) < -1.0) sp = -1.0;
    out[VR_roll] = MT_ATAN2(2.0 * (w0 * x0 + y0 * z0), 1.0 - 2.0 * (x0 * x0 + y0 * y0));
    out[VR_pitch] = MT_ASIN(sp);
    out[VR_yaw] = MT_ATAN2(2.0 * (w0 * z0 + x0 * y0), 1.0 - 2.0 * (y0 * y0 + z0 * z0));
    /* Display only, never used by the model: atan2(0, 0) = 0 keeps them finite at zero airspeed. */
    out[VR_airspeed] = MT_SQRT(MT_FN(dot)(va, va));
    out[VR_alpha] = MT_ATAN2(va[2], va[0]);
    out[VR_beta] = MT_ATAN2(va[1], MT_SQRT(va[0] * va[0] + va[2] * va[2]));
    out[VR_thrust1] = thrust[0];
    out[VR_thrust2] = thrust[1];
    out[VR_F_x] = F[0];
    out[VR_F_y] = F[1];
    out[VR_F_z] = F[2];
    out[VR_M_x] = M[0];
    out[VR_M_y] = M[1];
    out[VR_M_z] = M[2];

    /* Beyond the paper: actuator commands and actual values, sensors, ground. */
    static const int cmd_vr[4] = {VR_omega1_cmd, VR_omega2_cmd, VR_delta1_cmd, VR_delta2_cmd};
    static const int act_vr[4] = {VR_omega1_act, VR_omega2_act, VR_delta1_act, VR_delta2_act};
    for (int i = 0; i < 4; i++) {
        out[cmd_vr[i]] = u[i];
        out[act_vr[i]] = act[i];
    }
    /* Accelerometer: the specific force at the CG is the non-gravitational force over m (Eq. 99:
     * dv/dt + w x v - D g = F/m); at the IMU, r = imu, add dw/dt x r + w x (w x r). */
    const MT wd[3] = {dx[X_P], dx[X_Q], dx[X_R]};
    MT rw[3], rwd[3], wr[3], wwr[3];
    MT_FN(cross_rv)(mc->imu, wd, rwd);                    /* r x dw/dt = -(dw/dt x r) */
    MT_FN(cross_rv)(mc->imu, om, rw);                     /* r x w = -(w x r) */
    for (int k = 0; k < 3; k++) wr[k] = -rw[k];
    MT_FN(cross)(om, wr, wwr);
    static const int acc_vr[3] = {VR_accel_x, VR_accel_y, VR_accel_z};
    static const int gyro_vr[3] = {VR_gyro_x, VR_gyro_y, VR_gyro_z};
    static const int angacc_vr[3] = {VR_angacc_x, VR_angacc_y, VR_angacc_z};
    for (int k = 0; k < 3; k++) {
        out[acc_vr[k]] = (F[k] + Fg[k]) / vc->m - rwd[k] + wwr[k];
        out[gyro_vr[k]] = om[k];
        out[angacc_vr[k]] = wd[k];
    }
    out[VR_ground_force] = fn_sum;
    MT clear = 0.0;
    for (int j = 0; j < N_CONTACT; j++) {
        const double *c = mc->contact[j];
        const MT h = mc->ground_d - (x[X_PD] + R[2][0] * c[0] + R[2][1] * c[1] + R[2][2] * c[2]);
        if (j == 0 || MT_RE(h) < MT_RE(clear)) clear = h;
    }
    out[VR_ground_clearance] = clear;
}
