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

/* u = (omega1, omega2, delta1, delta2, wind_n, wind_e, wind_d), already saturated.
 * Writes dx; if out is not NULL, also every output and derivative variable at its value reference. */
void MT_FN(model_eval)(const ModelConst *mc, const MT u[N_MODEL_INPUTS], const MT x[NX], MT dx[NX], MT *out) {
    MT R[3][3];
    MT_FN(dcm)(x, R);
    const MT vb[3] = {x[X_U], x[X_V], x[X_W]};
    const MT om[3] = {x[X_P], x[X_Q], x[X_R]};

    /* Air-relative velocity: the aerodynamics see v_inf = v_b - D wind (uniform wind, D = R^T). */
    MT wind_b[3];
    for (int k = 0; k < 3; k++) wind_b[k] = R[0][k] * u[4] + R[1][k] * u[5] + R[2][k] * u[6];
    const MT va[3] = {vb[0] - wind_b[0], vb[1] - wind_b[1], vb[2] - wind_b[2]};
    /* Eqs. 14-21, 79, 88-98: the aerodynamic + propulsive wrench in body axes (vehicle_eqs.h). */
    MT F[3], M[3], thrust[2];
    MT_FN(vehicle_wrench)(mc, u, va, om, F, M, thrust);

    /* Eq. 99: translational and rotational dynamics in body axes. */
    MT wxv[3], Jw[3], wxJw[3], rhs[3], wdot[3];
    MT_FN(cross)(om, vb, wxv);
    for (int k = 0; k < 3; k++) dx[X_U + k] = F[k] / mc->m + R[2][k] * mc->g - wxv[k];   /* D g_l */
    MT_FN(mv)(&mc->J, om, Jw);
    MT_FN(cross)(om, Jw, wxJw);
    for (int k = 0; k < 3; k++) rhs[k] = M[k] - wxJw[k];
    MT_FN(mv)(&mc->Jinv, rhs, wdot);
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
                                VR_quat_w, VR_quat_x, VR_quat_y, VR_quat_z};
    static const int dvr[NX] = {VR_der_pos_n, VR_der_pos_e, VR_der_pos_d, VR_der_u, VR_der_v, VR_der_w,
                                VR_der_p, VR_der_q, VR_der_r, VR_der_quat_w, VR_der_quat_x, VR_der_quat_y,
                                VR_der_quat_z};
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
}
