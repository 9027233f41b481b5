/* The phi-theory tilt-body vehicle: see model.h and docs/model.md for the decisions taken where
 * the paper is ambiguous.  Equation numbers refer to Lustosa, Defay, Moschetta, JGCD 2019. */
#include "model.h"

#include <math.h>
#include <stdio.h>
#include <string.h>

#define PI 3.14159265358979323846

/* ---- small linear algebra ------------------------------------------------------------------ */

static void cross(const double a[3], const double b[3], double out[3]) {
    double o0 = a[1] * b[2] - a[2] * b[1];
    double o1 = a[2] * b[0] - a[0] * b[2];
    double o2 = a[0] * b[1] - a[1] * b[0];
    out[0] = o0; out[1] = o1; out[2] = o2;
}

static void matvec(const M3 *A, const double x[3], double out[3]) {
    for (int i = 0; i < 3; i++) out[i] = A->a[i][0] * x[0] + A->a[i][1] * x[1] + A->a[i][2] * x[2];
}

static void matmul(const M3 *A, const M3 *B, M3 *out) {
    for (int i = 0; i < 3; i++)
        for (int j = 0; j < 3; j++)
            out->a[i][j] = A->a[i][0] * B->a[0][j] + A->a[i][1] * B->a[1][j] + A->a[i][2] * B->a[2][j];
}

static void skew(const double v[3], M3 *S) { /* Eq. 3 */
    S->a[0][0] = 0.0;   S->a[0][1] = -v[2]; S->a[0][2] = v[1];
    S->a[1][0] = v[2];  S->a[1][1] = 0.0;   S->a[1][2] = -v[0];
    S->a[2][0] = -v[1]; S->a[2][1] = v[0];  S->a[2][2] = 0.0;
}

static double dot3(const double a[3], const double b[3]) { return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]; }

/* R x (body -> NED) and R^T x (NED -> body); R is row-major. */
static void rot_t(const M3 *R, const double x[3], double out[3]) {
    for (int i = 0; i < 3; i++) out[i] = R->a[0][i] * x[0] + R->a[1][i] * x[1] + R->a[2][i] * x[2];
}

/* Smallest eigenvalue of a symmetric n x n matrix (n <= 6) by cyclic Jacobi rotations. */
static double min_eigenvalue(const double *Ain, int n) {
    double A[36];
    memcpy(A, Ain, sizeof(double) * (size_t)(n * n));
    for (int sweep = 0; sweep < 60; sweep++) {
        double off = 0.0;
        for (int p = 0; p < n; p++)
            for (int q = p + 1; q < n; q++) off += A[p * n + q] * A[p * n + q];
        if (off < 1e-30) break;
        for (int p = 0; p < n; p++) {
            for (int q = p + 1; q < n; q++) {
                double apq = A[p * n + q];
                if (fabs(apq) < 1e-300) continue;
                double theta = (A[q * n + q] - A[p * n + p]) / (2.0 * apq);
                double t = (theta >= 0.0 ? 1.0 : -1.0) / (fabs(theta) + sqrt(theta * theta + 1.0));
                double c = 1.0 / sqrt(t * t + 1.0), s = t * c;
                for (int k = 0; k < n; k++) { /* columns p, q */
                    double akp = A[k * n + p], akq = A[k * n + q];
                    A[k * n + p] = c * akp - s * akq;
                    A[k * n + q] = s * akp + c * akq;
                }
                for (int k = 0; k < n; k++) { /* rows p, q */
                    double apk = A[p * n + k], aqk = A[q * n + k];
                    A[p * n + k] = c * apk - s * aqk;
                    A[q * n + k] = s * apk + c * aqk;
                }
            }
        }
    }
    double lo = A[0];
    for (int i = 1; i < n; i++) lo = fmin(lo, A[i * n + i]);
    return lo;
}

/* ---- parameters -------------------------------------------------------------------------- */

/* Eqs. 60, 62, 65, 67-68 and Sec. IV.C: the constant Phi of Eq. 20 for the thin-airfoil class. */
static void build_phi(const double *real, M3 *Phi_fv, M3 *Phi_fw, M3 *Phi_mv, M3 *Phi_mw) {
    const double Bd[3] = {real[VR_span], real[VR_chord], real[VR_span]};
    memset(Phi_fv, 0, sizeof *Phi_fv);
    Phi_fv->a[0][0] = real[VR_Cd0];                     /* Eq. 64 */
    Phi_fv->a[1][1] = real[VR_Cy0];
    Phi_fv->a[2][2] = real[VR_Cla] + real[VR_Cd0];      /* Eq. 62 */
    const double r[3] = {real[VR_ac_offset], 0.0, 0.0};
    M3 rx, tmp;
    skew(r, &rx);
    matmul(&rx, Phi_fv, &tmp);
    for (int i = 0; i < 3; i++)
        for (int j = 0; j < 3; j++) Phi_mv->a[i][j] = tmp.a[i][j] / Bd[i];   /* Eq. 67: B^-1 [r x] Phi_fv */
    for (int i = 0; i < 3; i++)
        for (int j = 0; j < 3; j++) Phi_fw->a[i][j] = Phi_mv->a[j][i];        /* Sec. IV.C: phi_ij(fw) = phi_ji(mv) */
    memset(Phi_mw, 0, sizeof *Phi_mw);
    Phi_mw->a[0][0] = real[VR_phi_mw_p];                                   /* Eq. 60 */
    Phi_mw->a[1][1] = real[VR_phi_mw_q];
    Phi_mw->a[2][2] = real[VR_phi_mw_r];
}

int model_check(const double *real, const int *integer, char *msg, size_t msg_len) {
    static const struct { int vr; const char *name; } positive[] = {
        {VR_mass, "mass"}, {VR_rho, "rho"}, {VR_chord, "chord"}, {VR_span, "span"},
        {VR_wing_area, "wing_area"}, {VR_prop_radius, "prop_radius"}, {VR_kf, "kf"},
        {VR_omega_max, "omega_max"}, {VR_delta_max, "delta_max"}, {VR_phi, "phi"},
        {VR_default_tolerance, "default_tolerance"}, {VR_max_step, "max_step"}, {VR_fixed_step, "fixed_step"},
    };
    static const struct { int vr; const char *name; } non_negative[] = {
        {VR_km, "km"}, {VR_Jpx, "Jpx"}, {VR_Jpn, "Jpn"}, {VR_dry_area, "dry_area"}, {VR_g, "g"},
    };
    for (int i = 0; i < N_REAL; i++) {
        if (REAL_CAUSALITY[i] == CAUSALITY_PARAMETER && !isfinite(real[i])) {
            snprintf(msg, msg_len, "parameter %s = %g is not finite", REAL_NAMES[i], real[i]);
            return 1;
        }
    }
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
    if (!(real[VR_dry_area] <= real[VR_wing_area])) {
        snprintf(msg, msg_len, "parameter dry_area = %.17g exceeds wing_area = %.17g", real[VR_dry_area],
                 real[VR_wing_area]);
        return 1;
    }
    if (integer[VR_solver - INTEGER_VR_BASE] != 0 && integer[VR_solver - INTEGER_VR_BASE] != 1) {
        snprintf(msg, msg_len, "parameter solver = %d must be 0 (adaptive) or 1 (RK4)",
                 integer[VR_solver - INTEGER_VR_BASE]);
        return 1;
    }
    const double J[9] = {real[VR_Jxx], real[VR_Jxy], real[VR_Jxz], real[VR_Jxy], real[VR_Jyy], real[VR_Jyz],
                         real[VR_Jxz], real[VR_Jyz], real[VR_Jzz]};
    double lo = min_eigenvalue(J, 3);
    if (!(lo > 0.0)) {
        snprintf(msg, msg_len,
                 "inertia J (Jxx=%g Jyy=%g Jzz=%g Jxy=%g Jxz=%g Jyz=%g) is not positive definite: smallest "
                 "eigenvalue %.6g",
                 real[VR_Jxx], real[VR_Jyy], real[VR_Jzz], real[VR_Jxy], real[VR_Jxz], real[VR_Jyz], lo);
        return 1;
    }
    M3 fv, fw, mv, mw;
    double Phi[36];
    build_phi(real, &fv, &fw, &mv, &mw);
    for (int i = 0; i < 3; i++)
        for (int j = 0; j < 3; j++) {
            Phi[i * 6 + j] = fv.a[i][j];
            Phi[i * 6 + j + 3] = fw.a[i][j];
            Phi[(i + 3) * 6 + j] = mv.a[i][j];
            Phi[(i + 3) * 6 + j + 3] = mw.a[i][j];
        }
    lo = min_eigenvalue(Phi, 6);
    if (!(lo > 0.0)) {
        snprintf(msg, msg_len,
                 "Phi is not positive definite as Theorem III.1 requires (smallest eigenvalue %.6g) with Cd0=%g "
                 "Cy0=%g Cla=%g ac_offset=%g phi_mw_p=%g phi_mw_q=%g phi_mw_r=%g",
                 lo, real[VR_Cd0], real[VR_Cy0], real[VR_Cla], real[VR_ac_offset], real[VR_phi_mw_p],
                 real[VR_phi_mw_q], real[VR_phi_mw_r]);
        return 1;
    }
    return 0;
}

static void invert3(const M3 *Am, M3 *Aim) {
    const double (*A)[3] = Am->a;
    double (*Ainv)[3] = Aim->a;
    double det = A[0][0] * (A[1][1] * A[2][2] - A[1][2] * A[2][1]) -
                 A[0][1] * (A[1][0] * A[2][2] - A[1][2] * A[2][0]) +
                 A[0][2] * (A[1][0] * A[2][1] - A[1][1] * A[2][0]);
    Ainv[0][0] = (A[1][1] * A[2][2] - A[1][2] * A[2][1]) / det;
    Ainv[0][1] = (A[0][2] * A[2][1] - A[0][1] * A[2][2]) / det;
    Ainv[0][2] = (A[0][1] * A[1][2] - A[0][2] * A[1][1]) / det;
    Ainv[1][0] = (A[1][2] * A[2][0] - A[1][0] * A[2][2]) / det;
    Ainv[1][1] = (A[0][0] * A[2][2] - A[0][2] * A[2][0]) / det;
    Ainv[1][2] = (A[0][2] * A[1][0] - A[0][0] * A[1][2]) / det;
    Ainv[2][0] = (A[1][0] * A[2][1] - A[1][1] * A[2][0]) / det;
    Ainv[2][1] = (A[0][1] * A[2][0] - A[0][0] * A[2][1]) / det;
    Ainv[2][2] = (A[0][0] * A[1][1] - A[0][1] * A[1][0]) / det;
}

void model_setup(ModelConst *mc, const double *real) {
    memset(mc, 0, sizeof *mc);
    mc->m = real[VR_mass];
    mc->rho = real[VR_rho];
    mc->g = real[VR_g];
    const M3 J = {{{real[VR_Jxx], real[VR_Jxy], real[VR_Jxz]},
                   {real[VR_Jxy], real[VR_Jyy], real[VR_Jyz]},
                   {real[VR_Jxz], real[VR_Jyz], real[VR_Jzz]}}};
    mc->J = J;
    invert3(&mc->J, &mc->Jinv);
    mc->Jp_diff = real[VR_Jpx] - real[VR_Jpn];
    mc->kf = real[VR_kf];
    mc->km = real[VR_km];
    mc->Bd[0] = real[VR_span];
    mc->Bd[1] = real[VR_chord];
    mc->Bd[2] = real[VR_span];
    mc->half_area = 0.5 * real[VR_wing_area];
    const double Sp = PI * real[VR_prop_radius] * real[VR_prop_radius];
    const double wet_half = 0.5 * (real[VR_wing_area] - real[VR_dry_area]);
    mc->wash[0] = mc->wash[1] = wet_half / (2.0 * Sp);   /* Eq. 79 applied to the wet half wing */
    build_phi(real, &mc->Phi_fv, &mc->Phi_fw, &mc->Phi_mv, &mc->Phi_mw);
    const double xf[3] = {0.0, real[VR_xi_f], 0.0}, xm[3] = {0.0, real[VR_xi_m], 0.0};
    skew(xf, &mc->Xf);
    skew(xm, &mc->Xm);
    const int pvr[2] = {VR_p1_x, VR_p2_x}, avr[2] = {VR_a1_x, VR_a2_x};
    for (int i = 0; i < 2; i++) {
        for (int k = 0; k < 3; k++) {
            mc->prop_pos[i][k] = real[pvr[i] + k];
            mc->arm[i][k] = real[avr[i] + k];
        }
    }
    mc->phi = real[VR_phi];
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

static void quat_to_dcm(const double x[NX], M3 *Rm) {
    double (*R)[3] = Rm->a;
    double w = x[X_QW], a = x[X_QX], b = x[X_QY], c = x[X_QZ];
    double n2 = w * w + a * a + b * b + c * c;
    double s = n2 > 0.0 ? 2.0 / n2 : 0.0;   /* normalised rotation even if |q| drifts within a step */
    R[0][0] = 1.0 - s * (b * b + c * c); R[0][1] = s * (a * b - w * c);       R[0][2] = s * (a * c + w * b);
    R[1][0] = s * (a * b + w * c);       R[1][1] = 1.0 - s * (a * a + c * c); R[1][2] = s * (b * c - w * a);
    R[2][0] = s * (a * c - w * b);       R[2][1] = s * (b * c + w * a);       R[2][2] = 1.0 - s * (a * a + b * b);
}

/* ---- the right-hand side ------------------------------------------------------------------ */

void model_rhs(const ModelConst *mc, const ModelInputs *in, const double x[NX], double dx[NX],
               ModelWrench *wrench) {
    M3 R;
    quat_to_dcm(x, &R);
    const double vb[3] = {x[X_U], x[X_V], x[X_W]};
    const double om[3] = {x[X_P], x[X_Q], x[X_R]};

    /* Air-relative velocity: the aerodynamics see v_inf = v_b - D wind (uniform wind). */
    double wind_b[3];
    rot_t(&R, in->wind, wind_b);
    const double va[3] = {vb[0] - wind_b[0], vb[1] - wind_b[1], vb[2] - wind_b[2]};
    /* Eq. 18: a uniform wind has no vorticity, so the freestream angular velocity is the body rate. */
    const double Bw[3] = {mc->Bd[0] * om[0], mc->Bd[1] * om[1], mc->Bd[2] * om[2]};
    /* Eq. 17: phi norm with the rotational part taken as |B w| (a speed) so that phi is dimensionless. */
    const double eta = sqrt(dot3(va, va) + mc->phi * dot3(Bw, Bw));

    double F[3] = {0.0, 0.0, 0.0}, M[3] = {0.0, 0.0, 0.0};
    double thrust[2];
    for (int i = 0; i < 2; i++) {
        const double w = in->omega[i];
        const double T = mc->kf * w * w;                  /* Eq. 93 */
        thrust[i] = T;
        const double Tv[3] = {T, 0.0, 0.0};

        /* Elevon as variable camber, Eq. 95 (force rows) and its moment twin (moment rows). */
        M3 Rf, Rm;
        for (int r = 0; r < 3; r++)
            for (int c = 0; c < 3; c++) {
                Rf.a[r][c] = (r == c ? 1.0 : 0.0) - in->delta[i] * mc->Xf.a[r][c];
                Rm.a[r][c] = (r == c ? 1.0 : 0.0) - in->delta[i] * mc->Xm.a[r][c];
            }
        double vf[3], wf[3], vm[3], wm[3], Tf[3], Tm[3];
        matvec(&Rf, va, vf);
        matvec(&Rf, Bw, wf);
        matvec(&Rm, va, vm);
        matvec(&Rm, Bw, wm);
        matvec(&Rf, Tv, Tf);
        matvec(&Rm, Tv, Tm);

        /* Half-wing wrench: freestream part, Eq. 14 with Phi of Eq. 20 on half the area, plus the
         * propwash part of the wet area, Eq. 79: F = -(S_wet/2)/(2 Sp) Phi_fv T (Eqs. 97-98). */
        double a1[3], a2[3], b1[3], b2[3], pw[3], pwm[3];
        matvec(&mc->Phi_fv, vf, a1);
        matvec(&mc->Phi_fw, wf, a2);
        matvec(&mc->Phi_mv, vm, b1);
        matvec(&mc->Phi_mw, wm, b2);
        matvec(&mc->Phi_fv, Tf, pw);
        matvec(&mc->Phi_mv, Tm, pwm);
        const double qf = -0.5 * mc->rho * mc->half_area * eta;
        double Fi[3], Mi[3];
        for (int k = 0; k < 3; k++) {
            Fi[k] = qf * (a1[k] + a2[k]) - mc->wash[i] * pw[k];
            Mi[k] = mc->Bd[k] * (qf * (b1[k] + b2[k]) - mc->wash[i] * pwm[k]);
        }
        double aF[3];
        cross(mc->arm[i], Fi, aF);                        /* [a_i x] A_i, Eqs. 89, 98 */

        /* Propeller: [p_i x] T_i (Eq. 89), reaction torque (Eq. 94), gyroscopic torque (Eq. 88). */
        double pT[3];
        cross(mc->prop_pos[i], Tv, pT);
        const double N = -mc->km * w * fabs(w);           /* -sign(w) km w^2 */
        const double gy = -(om[0] + w) * mc->Jp_diff;
        F[0] += T + Fi[0];
        F[1] += Fi[1];
        F[2] += Fi[2];
        M[0] += Mi[0] + aF[0] + pT[0] + N;
        M[1] += Mi[1] + aF[1] + pT[1] + gy * om[2];
        M[2] += Mi[2] + aF[2] + pT[2] - gy * om[1];
    }

    /* Eq. 99: translational and rotational dynamics in body axes. */
    double gb[3];
    const double gl[3] = {0.0, 0.0, mc->g};
    rot_t(&R, gl, gb);
    double wxv[3], Jw[3], wxJw[3], rhs[3], wdot[3];
    cross(om, vb, wxv);
    for (int k = 0; k < 3; k++) dx[X_U + k] = F[k] / mc->m + gb[k] - wxv[k];
    matvec(&mc->J, om, Jw);
    cross(om, Jw, wxJw);
    for (int k = 0; k < 3; k++) rhs[k] = M[k] - wxJw[k];
    matvec(&mc->Jinv, rhs, wdot);
    for (int k = 0; k < 3; k++) dx[X_P + k] = wdot[k];

    /* Eq. 92: NED position. */
    double vn[3];
    matvec(&R, vb, vn);
    for (int k = 0; k < 3; k++) dx[X_PN + k] = vn[k];

    /* Eq. 90: quaternion kinematics, q' = 1/2 q (x) (0, w). */
    const double qw = x[X_QW], qx = x[X_QX], qy = x[X_QY], qz = x[X_QZ];
    dx[X_QW] = 0.5 * (-qx * om[0] - qy * om[1] - qz * om[2]);
    dx[X_QX] = 0.5 * (qw * om[0] + qy * om[2] - qz * om[1]);
    dx[X_QY] = 0.5 * (qw * om[1] + qz * om[0] - qx * om[2]);
    dx[X_QZ] = 0.5 * (qw * om[2] + qx * om[1] - qy * om[0]);

    if (wrench) {
        memcpy(wrench->F, F, sizeof F);
        memcpy(wrench->M, M, sizeof M);
        wrench->thrust[0] = thrust[0];
        wrench->thrust[1] = thrust[1];
        memcpy(wrench->v_air, va, sizeof va);
        wrench->R = R;
    }
}

void model_outputs(const ModelConst *mc, const ModelInputs *in, const double x[NX], double *real) {
    double dx[NX];
    ModelWrench wr;
    model_rhs(mc, in, x, dx, &wr);
    real[VR_pos_n] = x[X_PN];
    real[VR_pos_e] = x[X_PE];
    real[VR_pos_d] = x[X_PD];
    real[VR_vel_n] = dx[X_PN];
    real[VR_vel_e] = dx[X_PE];
    real[VR_vel_d] = dx[X_PD];
    real[VR_u] = x[X_U];
    real[VR_v] = x[X_V];
    real[VR_w] = x[X_W];
    real[VR_p] = x[X_P];
    real[VR_q] = x[X_Q];
    real[VR_r] = x[X_R];
    /* The state itself (renormalised after every accepted step), so that its norm can be checked. */
    real[VR_quat_w] = x[X_QW];
    real[VR_quat_x] = x[X_QX];
    real[VR_quat_y] = x[X_QY];
    real[VR_quat_z] = x[X_QZ];
    double n = sqrt(x[X_QW] * x[X_QW] + x[X_QX] * x[X_QX] + x[X_QY] * x[X_QY] + x[X_QZ] * x[X_QZ]);
    if (!(n > 0.0)) n = 1.0;
    const double qw = x[X_QW] / n, qx = x[X_QX] / n, qy = x[X_QY] / n, qz = x[X_QZ] / n;
    /* ZYX Euler angles for display; asin argument clamped so that pitch = +-90 deg stays finite. */
    double sp = 2.0 * (qw * qy - qz * qx);
    sp = sp > 1.0 ? 1.0 : (sp < -1.0 ? -1.0 : sp);
    real[VR_roll] = atan2(2.0 * (qw * qx + qy * qz), 1.0 - 2.0 * (qx * qx + qy * qy));
    real[VR_pitch] = asin(sp);
    real[VR_yaw] = atan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz));
    const double *va = wr.v_air;
    real[VR_airspeed] = sqrt(dot3(va, va));
    /* Display only: atan2(0, 0) = 0 keeps them finite at zero airspeed. */
    real[VR_alpha] = atan2(va[2], va[0]);
    real[VR_beta] = atan2(va[1], sqrt(va[0] * va[0] + va[2] * va[2]));
    real[VR_thrust1] = wr.thrust[0];
    real[VR_thrust2] = wr.thrust[1];
    real[VR_F_x] = wr.F[0];
    real[VR_F_y] = wr.F[1];
    real[VR_F_z] = wr.F[2];
    real[VR_M_x] = wr.M[0];
    real[VR_M_y] = wr.M[1];
    real[VR_M_z] = wr.M[2];
}
