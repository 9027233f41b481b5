/* The vehicle's derived constants and parameter rules (vehicle.h).  Equation numbers: Lustosa,
 * Defay, Moschetta, JGCD 2019; decisions where the paper is ambiguous: docs/model.md. */
#include "vehicle.h"

#include <math.h>
#include <stdio.h>
#include <string.h>

#define PI 3.14159265358979323846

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

double vehicle_min_eigenvalue(const double *Ain, int n) {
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

void vehicle_phi(const VehicleParams *vp, M3 *Phi_fv, M3 *Phi_fw, M3 *Phi_mv, M3 *Phi_mw) {
    const double Bd[3] = {VP(vp, span), VP(vp, chord), VP(vp, span)};
    memset(Phi_fv, 0, sizeof *Phi_fv);
    Phi_fv->a[0][0] = VP(vp, Cd0);                      /* Eq. 64 */
    Phi_fv->a[1][1] = VP(vp, Cy0);
    Phi_fv->a[2][2] = VP(vp, Cla) + VP(vp, Cd0);        /* Eq. 62 */
    const double r[3] = {VP(vp, ac_offset), 0.0, 0.0};
    M3 rx, tmp;
    skew(r, &rx);
    matmul(&rx, Phi_fv, &tmp);
    for (int i = 0; i < 3; i++)
        for (int j = 0; j < 3; j++) Phi_mv->a[i][j] = tmp.a[i][j] / Bd[i];   /* Eq. 67: B^-1 [r x] Phi_fv */
    for (int i = 0; i < 3; i++)
        for (int j = 0; j < 3; j++) Phi_fw->a[i][j] = Phi_mv->a[j][i];        /* Sec. IV.C: phi_ij(fw) = phi_ji(mv) */
    memset(Phi_mw, 0, sizeof *Phi_mw);
    Phi_mw->a[0][0] = VP(vp, phi_mw_p);                                    /* Eq. 60 */
    Phi_mw->a[1][1] = VP(vp, phi_mw_q);
    Phi_mw->a[2][2] = VP(vp, phi_mw_r);
}

int vehicle_check(const VehicleParams *vp, char *msg, size_t len) {
    static const struct { int i; const char *name; } positive[] = {
        {VP_mass, "mass"}, {VP_rho, "rho"}, {VP_chord, "chord"}, {VP_span, "span"}, {VP_wing_area, "wing_area"},
        {VP_prop_radius, "prop_radius"}, {VP_kf, "kf"}, {VP_omega_max, "omega_max"}, {VP_delta_max, "delta_max"},
        {VP_phi, "phi"},
    };
    static const struct { int i; const char *name; } non_negative[] = {
        {VP_km, "km"}, {VP_Jpx, "Jpx"}, {VP_Jpn, "Jpn"}, {VP_dry_area, "dry_area"}, {VP_g, "g"},
    };
    for (int i = 0; i < N_VEHICLE_PARAMS; i++)
        if (!isfinite(vp->v[i])) {
            snprintf(msg, len, "parameter %s = %g is not finite", VEHICLE_PARAM_NAMES[i], vp->v[i]);
            return 1;
        }
    for (size_t i = 0; i < sizeof positive / sizeof positive[0]; i++)
        if (!(vp->v[positive[i].i] > 0.0)) {
            snprintf(msg, len, "parameter %s = %.17g must be > 0", positive[i].name, vp->v[positive[i].i]);
            return 1;
        }
    for (size_t i = 0; i < sizeof non_negative / sizeof non_negative[0]; i++)
        if (!(vp->v[non_negative[i].i] >= 0.0)) {
            snprintf(msg, len, "parameter %s = %.17g must be >= 0", non_negative[i].name, vp->v[non_negative[i].i]);
            return 1;
        }
    if (!(VP(vp, dry_area) <= VP(vp, wing_area))) {
        snprintf(msg, len, "parameter dry_area = %.17g exceeds wing_area = %.17g", VP(vp, dry_area), VP(vp, wing_area));
        return 1;
    }
    const double J[9] = {VP(vp, Jxx), VP(vp, Jxy), VP(vp, Jxz), VP(vp, Jxy), VP(vp, Jyy), VP(vp, Jyz),
                         VP(vp, Jxz), VP(vp, Jyz), VP(vp, Jzz)};
    double lo = vehicle_min_eigenvalue(J, 3);
    if (!(lo > 0.0)) {
        snprintf(msg, len,
                 "inertia J (Jxx=%g Jyy=%g Jzz=%g Jxy=%g Jxz=%g Jyz=%g) is not positive definite: smallest "
                 "eigenvalue %.6g",
                 VP(vp, Jxx), VP(vp, Jyy), VP(vp, Jzz), VP(vp, Jxy), VP(vp, Jxz), VP(vp, Jyz), lo);
        return 1;
    }
    M3 fv, fw, mv, mw;
    double Phi[36];
    vehicle_phi(vp, &fv, &fw, &mv, &mw);
    for (int i = 0; i < 3; i++)
        for (int j = 0; j < 3; j++) {
            Phi[i * 6 + j] = fv.a[i][j];
            Phi[i * 6 + j + 3] = fw.a[i][j];
            Phi[(i + 3) * 6 + j] = mv.a[i][j];
            Phi[(i + 3) * 6 + j + 3] = mw.a[i][j];
        }
    lo = vehicle_min_eigenvalue(Phi, 6);
    if (!(lo > 0.0)) {
        snprintf(msg, len,
                 "Phi is not positive definite as Theorem III.1 requires (smallest eigenvalue %.6g) with Cd0=%g "
                 "Cy0=%g Cla=%g ac_offset=%g phi_mw_p=%g phi_mw_q=%g phi_mw_r=%g",
                 lo, VP(vp, Cd0), VP(vp, Cy0), VP(vp, Cla), VP(vp, ac_offset), VP(vp, phi_mw_p), VP(vp, phi_mw_q),
                 VP(vp, phi_mw_r));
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

void vehicle_setup(VehicleConst *mc, const VehicleParams *vp) {
    memset(mc, 0, sizeof *mc);
    mc->m = VP(vp, mass);
    mc->rho = VP(vp, rho);
    mc->g = VP(vp, g);
    const M3 J = {{{VP(vp, Jxx), VP(vp, Jxy), VP(vp, Jxz)},
                   {VP(vp, Jxy), VP(vp, Jyy), VP(vp, Jyz)},
                   {VP(vp, Jxz), VP(vp, Jyz), VP(vp, Jzz)}}};
    mc->J = J;
    invert3(&mc->J, &mc->Jinv);
    mc->Jp_diff = VP(vp, Jpx) - VP(vp, Jpn);
    mc->Jpx = VP(vp, Jpx);
    mc->kf = VP(vp, kf);
    mc->km = VP(vp, km);
    mc->Bd[0] = VP(vp, span);
    mc->Bd[1] = VP(vp, chord);
    mc->Bd[2] = VP(vp, span);
    mc->half_area = 0.5 * VP(vp, wing_area);
    const double Sp = PI * VP(vp, prop_radius) * VP(vp, prop_radius);
    const double wet_half = 0.5 * (VP(vp, wing_area) - VP(vp, dry_area));
    mc->wash[0] = mc->wash[1] = wet_half / (2.0 * Sp);   /* Eq. 79 applied to the wet half wing */
    vehicle_phi(vp, &mc->Phi_fv, &mc->Phi_fw, &mc->Phi_mv, &mc->Phi_mw);
    const double xf[3] = {0.0, VP(vp, xi_f), 0.0}, xm[3] = {0.0, VP(vp, xi_m), 0.0};
    skew(xf, &mc->Xf);
    skew(xm, &mc->Xm);
    const double pos[2][3] = {{VP(vp, p1_x), VP(vp, p1_y), VP(vp, p1_z)}, {VP(vp, p2_x), VP(vp, p2_y), VP(vp, p2_z)}};
    const double arm[2][3] = {{VP(vp, a1_x), VP(vp, a1_y), VP(vp, a1_z)}, {VP(vp, a2_x), VP(vp, a2_y), VP(vp, a2_z)}};
    for (int i = 0; i < 2; i++) {
        for (int k = 0; k < 3; k++) {
            mc->prop_pos[i][k] = pos[i][k];
            mc->arm[i][k] = arm[i][k];
        }
    }
    mc->phi = VP(vp, phi);
}
