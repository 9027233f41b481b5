/* The wrench of the vehicle, written once for a generic scalar type MT (like model_eqs.h, which
 * includes this file): the aerodynamic + propulsive force (no gravity) and the total moment about
 * the centre of mass in body axes, from the inputs, the air-relative velocity and the body rates.
 *
 * Included by model_eqs.h (the TailSitter's equations of motion, for double and double complex) and
 * by ctl_law.c (the controller's force trim, for double): one copy of the physics.  Before
 * including, define MT, MT_FN(name), MT_RE(x), MT_SQRT, MT_ABS (|x| by the sign of the real part).
 * Needs vehicle.h (VehicleConst, M3).  Equation numbers: Lustosa, Defay, Moschetta, JGCD 2019. */

static void MT_FN(cross_rv)(const double a[3], const MT b[3], MT out[3]) {
    MT o0 = a[1] * b[2] - a[2] * b[1];
    MT o1 = a[2] * b[0] - a[0] * b[2];
    MT o2 = a[0] * b[1] - a[1] * b[0];
    out[0] = o0; out[1] = o1; out[2] = o2;
}

static void MT_FN(mv)(const M3 *A, const MT x[3], MT out[3]) {
    for (int i = 0; i < 3; i++) out[i] = A->a[i][0] * x[0] + A->a[i][1] * x[1] + A->a[i][2] * x[2];
}

static MT MT_FN(dot)(const MT a[3], const MT b[3]) { return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]; }

/* u = (omega1, omega2, delta1, delta2), already saturated (the paper: the inputs; with the plant's
 * actuator dynamics: its lag states); va = air-relative velocity v_b - D wind (body axes); om = body
 * rates; dw = d(omega_i)/dt of the propeller speeds when they are states (the plant's actuator
 * dynamics), NULL when they are inputs (the paper, Eq. 88; the controller's force trim).
 * F = aerodynamic + propulsive force (Eq. 97, no gravity), M = total moment about the centre of mass
 * (Eq. 98 with Eq. 88), thrust = kf omega_i^2 (Eq. 93). */
static void MT_FN(vehicle_wrench)(const VehicleConst *mc, const MT u[4], const MT va[3], const MT om[3], const MT *dw,
                                  MT F[3], MT M[3], MT thrust[2]) {
    /* Eq. 18: a uniform wind has no vorticity, so the freestream angular velocity is the body rate. */
    const MT Bw[3] = {mc->Bd[0] * om[0], mc->Bd[1] * om[1], mc->Bd[2] * om[2]};
    /* Eq. 17: phi norm with the rotational part taken as |B w| (a speed) so that phi is dimensionless. */
    const MT eta = MT_SQRT(MT_FN(dot)(va, va) + mc->phi * MT_FN(dot)(Bw, Bw));

    for (int k = 0; k < 3; k++) {
        F[k] = 0.0;
        M[k] = 0.0;
    }
    for (int i = 0; i < 2; i++) {
        const MT w = u[i];
        const MT d = u[2 + i];
        const MT T = mc->kf * w * w;                      /* Eq. 93 */
        thrust[i] = T;

        /* Elevon as variable camber: R_f = I - delta [xi_f x] (Eq. 95) on the force rows and its
         * moment twin R_m = I - delta [xi_m x] on the moment rows (docs/model.md, decision 4). */
        MT Rf[3][3], Rm[3][3];
        for (int r = 0; r < 3; r++)
            for (int c = 0; c < 3; c++) {
                Rf[r][c] = (r == c ? 1.0 : 0.0) - d * mc->Xf.a[r][c];
                Rm[r][c] = (r == c ? 1.0 : 0.0) - d * mc->Xm.a[r][c];
            }
        MT vf[3], wf[3], vm[3], wm[3], Tf[3], Tm[3];
        for (int r = 0; r < 3; r++) {
            vf[r] = Rf[r][0] * va[0] + Rf[r][1] * va[1] + Rf[r][2] * va[2];
            wf[r] = Rf[r][0] * Bw[0] + Rf[r][1] * Bw[1] + Rf[r][2] * Bw[2];
            vm[r] = Rm[r][0] * va[0] + Rm[r][1] * va[1] + Rm[r][2] * va[2];
            wm[r] = Rm[r][0] * Bw[0] + Rm[r][1] * Bw[1] + Rm[r][2] * Bw[2];
            Tf[r] = Rf[r][0] * T;                          /* R_f T_i, T_i = T b1 */
            Tm[r] = Rm[r][0] * T;
        }

        /* Half-wing wrench: the freestream part, Eq. 14 with Phi of Eq. 20 on half the area, plus the
         * propwash part of the wet area, Eq. 79: F = -(S_wet/2)/(2 Sp) Phi_fv T (Eqs. 97-98). */
        MT a1[3], a2[3], b1[3], b2[3], pw[3], pwm[3];
        MT_FN(mv)(&mc->Phi_fv, vf, a1);
        MT_FN(mv)(&mc->Phi_fw, wf, a2);
        MT_FN(mv)(&mc->Phi_mv, vm, b1);
        MT_FN(mv)(&mc->Phi_mw, wm, b2);
        MT_FN(mv)(&mc->Phi_fv, Tf, pw);
        MT_FN(mv)(&mc->Phi_mv, Tm, pwm);
        const MT qf = -0.5 * mc->rho * mc->half_area * eta;
        MT Fi[3], Mi[3];
        for (int k = 0; k < 3; k++) {
            Fi[k] = qf * (a1[k] + a2[k]) - mc->wash[i] * pw[k];
            Mi[k] = mc->Bd[k] * (qf * (b1[k] + b2[k]) - mc->wash[i] * pwm[k]);
        }
        MT aF[3];
        MT_FN(cross_rv)(mc->arm[i], Fi, aF);              /* [a_i x] A_i, Eqs. 89, 98 */

        /* Propeller: [p_i x] T_i (Eq. 89), reaction torque (Eq. 94), gyroscopic torque (Eq. 88). */
        const MT Tv[3] = {T, 0.0 * T, 0.0 * T};
        MT pT[3];
        MT_FN(cross_rv)(mc->prop_pos[i], Tv, pT);
        const MT N = -mc->km * w * MT_ABS(w);             /* -sign(w) km w^2 */
        const MT gy = -(om[0] + w) * mc->Jp_diff;         /* -(P + w_i)(Jpx - Jpn) */
        F[0] += T + Fi[0];
        F[1] += Fi[1];
        F[2] += Fi[2];
        M[0] += Mi[0] + aF[0] + pT[0] + N;
        M[1] += Mi[1] + aF[1] + pT[1] + gy * om[2];
        M[2] += Mi[2] + aF[2] + pT[2] - gy * om[1];
        /* A propeller speeding up takes its angular momentum Jpx (P + w_i) b1 (Eq. 85) from the body:
         * -Jpx dw_i/dt b1 (zero in the paper, whose w_i is an input, Eq. 88; docs/model.md). */
        if (dw) M[0] -= mc->Jpx * dw[i];
    }
}
