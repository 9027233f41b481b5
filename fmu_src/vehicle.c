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
    /* J symmetric positive definite: Sylvester's criterion on J normalised to a unit diagonal (so that
     * no product of inertias overflows or cancels); tailsitter_fmu.parameters.inertia_pivots evaluates the
     * same expressions in the same order, so the two checks agree to the bit. */
    const double Jd[3] = {VP(vp, Jxx), VP(vp, Jyy), VP(vp, Jzz)};
    static const char *const jname[3] = {"Jxx", "Jyy", "Jzz"};
    for (int i = 0; i < 3; i++)
        if (!(Jd[i] > 0.0)) {
            snprintf(msg, len, "inertia J is not positive definite: %s = %.17g must be > 0", jname[i], Jd[i]);
            return 1;
        }
    const double sx = sqrt(Jd[0]), sy = sqrt(Jd[1]), sz = sqrt(Jd[2]);
    const double rxy = VP(vp, Jxy) / (sx * sy), rxz = VP(vp, Jxz) / (sx * sz), ryz = VP(vp, Jyz) / (sy * sz);
    const double minor2 = 1.0 - rxy * rxy;
    const double minor3 = ((1.0 - rxy * rxy) - rxz * rxz) - ryz * ryz + 2.0 * rxy * rxz * ryz;
    if (!(minor2 > 0.0) || !(minor3 > 0.0)) {
        snprintf(msg, len,
                 "inertia J (Jxx=%g Jyy=%g Jzz=%g Jxy=%g Jxz=%g Jyz=%g) is not positive definite: the %s leading "
                 "minor of J normalised to a unit diagonal is %.6g",
                 VP(vp, Jxx), VP(vp, Jyy), VP(vp, Jzz), VP(vp, Jxy), VP(vp, Jxz), VP(vp, Jyz),
                 minor2 > 0.0 ? "3x3" : "2x2", minor2 > 0.0 ? minor3 : minor2);
        return 1;
    }
    /* Phi symmetric positive definite (Theorem III.1).  With Phi_fv diagonal (Eqs. 62-65), Phi_mv = B^-1
     * [r x] Phi_fv (Eq. 67, r along b1), Phi_fw = Phi_mv^T and Phi_mw diagonal (Eq. 60), Phi > 0 if and
     * only if Phi_fv > 0 and the Schur complement Phi_mw - Phi_mv Phi_fv^-1 Phi_mv^T > 0, and that
     * complement is diag(phi_mw_p, phi_mw_q - ac^2 (Cla + Cd0) / c^2, phi_mw_r - ac^2 Cy0 / b^2): six
     * scalar conditions, exact for any scaling (tailsitter_fmu.parameters.phi_pivots is the same). */
    const double ac2 = VP(vp, ac_offset) * VP(vp, ac_offset);
    const double phi33 = VP(vp, Cla) + VP(vp, Cd0);
    const double need_q = ac2 * phi33 / (VP(vp, chord) * VP(vp, chord));
    const double need_r = ac2 * VP(vp, Cy0) / (VP(vp, span) * VP(vp, span));
    const char *why = NULL;
    char detail[160];
    if (!(VP(vp, Cd0) > 0.0)) {
        why = "phi11 = Cd0";
        snprintf(detail, sizeof detail, "Cd0 = %.17g must be > 0", VP(vp, Cd0));
    } else if (!(VP(vp, Cy0) > 0.0)) {
        why = "phi22 = Cy0";
        snprintf(detail, sizeof detail, "Cy0 = %.17g must be > 0", VP(vp, Cy0));
    } else if (!(phi33 > 0.0)) {
        why = "phi33 = Cla + Cd0";
        snprintf(detail, sizeof detail, "Cla + Cd0 = %.17g must be > 0 (Cla = %g, Cd0 = %g)", phi33, VP(vp, Cla),
                 VP(vp, Cd0));
    } else if (!(VP(vp, phi_mw_p) > 0.0)) {
        why = "the roll damping";
        snprintf(detail, sizeof detail, "phi_mw_p = %.17g must be > 0", VP(vp, phi_mw_p));
    } else if (!(VP(vp, phi_mw_q) > need_q)) {
        why = "the pitch pivot of its Schur complement";
        snprintf(detail, sizeof detail,
                 "phi_mw_q = %.6g must exceed ac_offset^2 (Cla + Cd0) / chord^2 = %.6g (ac_offset = %g, chord = %g)",
                 VP(vp, phi_mw_q), need_q, VP(vp, ac_offset), VP(vp, chord));
    } else if (!(VP(vp, phi_mw_r) > need_r)) {
        why = "the yaw pivot of its Schur complement";
        snprintf(detail, sizeof detail,
                 "phi_mw_r = %.6g must exceed ac_offset^2 Cy0 / span^2 = %.6g (ac_offset = %g, span = %g)",
                 VP(vp, phi_mw_r), need_r, VP(vp, ac_offset), VP(vp, span));
    }
    if (why != NULL) {
        snprintf(msg, len, "Phi is not positive definite as Theorem III.1 requires (%s): %s", why, detail);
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
