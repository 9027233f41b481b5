/* The control law (ctl_law.h): a line-by-line port of Controller.__call__, Controller.feedforward
 * and ForceTrim of tailsitter_fmu/flight/control.py and of Weathervane of flight/heading.py.  The
 * Python names are kept (e_p, e_v, e_a, e_w, u_ff, x_ff, ...) so that the two read side by side. */
#include "ctl_law.h"

#include <math.h>
#include <stdio.h>
#include <string.h>

/* The vehicle's wrench for real numbers: the same equations the TailSitter integrates. */
#define MT double
#define MT_FN(name) name##_ctl
#define MT_RE(x) (x)
#define MT_SQRT sqrt
#define MT_ABS fabs
#include "vehicle_eqs.h"

#define PY_PI 3.141592653589793            /* math.pi */
#define DEG_TO_RAD (PY_PI / 180.0)         /* math.radians: x * (pi / 180) */

/* ---- small helpers (Python semantics where they matter) ------------------------------------- */

static double clip(double v, double lo, double hi) { return v < lo ? lo : (v > hi ? hi : v); }   /* NaN stays */

/* Python's float a % b: the result has the sign of b. */
static double py_mod(double a, double b) {
    double m = fmod(a, b);
    if (m != 0.0) {
        if ((b < 0.0) != (m < 0.0)) m += b;
    } else {
        m = copysign(0.0, b);
    }
    return m;
}

static double wrap(double a) { return py_mod(a + PY_PI, 2.0 * PY_PI) - PY_PI; }   /* heading.wrap: [-pi, pi) */

/* The bucket of Python's round(x, 7), for the equality test of the feedforward's cache key. */
static double round7(double x) { return nearbyint(x * 1e7); }

static void quat_mul(const double a[4], const double b[4], double out[4]) {
    const double o0 = a[0] * b[0] - a[1] * b[1] - a[2] * b[2] - a[3] * b[3];
    const double o1 = a[0] * b[1] + a[1] * b[0] + a[2] * b[3] - a[3] * b[2];
    const double o2 = a[0] * b[2] - a[1] * b[3] + a[2] * b[0] + a[3] * b[1];
    const double o3 = a[0] * b[3] + a[1] * b[2] - a[2] * b[1] + a[3] * b[0];
    out[0] = o0; out[1] = o1; out[2] = o2; out[3] = o3;
}

static void quat_axis(int axis, double angle, double q[4]) {
    q[0] = cos(0.5 * angle);
    q[1] = q[2] = q[3] = 0.0;
    q[1 + axis] = sin(0.5 * angle);
}

/* linearize.quat_to_dcm: body -> NED of a unit quaternion. */
static void quat_to_dcm(const double q[4], double R[3][3]) {
    const double w = q[0], x = q[1], y = q[2], z = q[3];
    R[0][0] = w * w + x * x - y * y - z * z; R[0][1] = 2 * (x * y - w * z); R[0][2] = 2 * (x * z + w * y);
    R[1][0] = 2 * (x * y + w * z); R[1][1] = w * w - x * x + y * y - z * z; R[1][2] = 2 * (y * z - w * x);
    R[2][0] = 2 * (x * z - w * y); R[2][1] = 2 * (y * z + w * x); R[2][2] = w * w - x * x - y * y + z * z;
}

/* linearize.quat_log: the rotation vector of a unit quaternion (shortest rotation). */
static void quat_log(const double qin[4], double a[3]) {
    const double sg = qin[0] < 0.0 ? -1.0 : 1.0;
    const double q0 = sg * qin[0], q1 = sg * qin[1], q2 = sg * qin[2], q3 = sg * qin[3];
    const double s = sqrt(q1 * q1 + q2 * q2 + q3 * q3);
    if (s < 1e-300) {
        a[0] = a[1] = a[2] = 0.0;
        return;
    }
    const double k = 2.0 * atan2(s, q0);
    a[0] = k * q1 / s;
    a[1] = k * q2 / s;
    a[2] = k * q3 / s;
}

/* np.interp(x, xp, fp) for one x, over a column of a row-major table (numpy's formula and its
 * special cases: clamped ends, exact knots, the NaN retry from the right). */
static double interp(double x, const double *table, int n, int cols, int ycol) {
#define XP(i) table[(size_t)(i) * (size_t)cols]
#define FP(i) table[(size_t)(i) * (size_t)cols + (size_t)ycol]
    if (!(x >= XP(0))) return isnan(x) ? x : FP(0);
    if (x >= XP(n - 1)) return FP(n - 1);
    int lo = 0, hi = n - 1;             /* XP(lo) <= x < XP(hi) */
    while (hi - lo > 1) {
        const int mid = lo + (hi - lo) / 2;
        if (XP(mid) <= x) lo = mid;
        else hi = mid;
    }
    if (XP(lo) == x) return FP(lo);
    const double slope = (FP(lo + 1) - FP(lo)) / (XP(lo + 1) - XP(lo));
    double r = slope * (x - XP(lo)) + FP(lo);
    if (isnan(r)) {
        r = slope * (x - XP(lo + 1)) + FP(lo + 1);
        if (isnan(r) && FP(lo) == FP(lo + 1)) r = FP(lo);
    }
    return r;
#undef XP
#undef FP
}

/* ---- state ----------------------------------------------------------------------------------- */

void ctl_state_reset(CtlState *s) {
    memset(s, 0, sizeof *s);
}

void ctl_state_pack(const CtlState *s, double *r, int *i) {
    const double v[CTL_STATE_REALS] = {s->integral[0], s->integral[1], s->integral[2], s->wind[0], s->wind[1],
                                       s->wind[2], s->x_ff[0], s->x_ff[1], s->x_ff[2], s->key[0], s->key[1],
                                       s->key[2], s->key[3], s->ff_res, s->offset_seen, s->hw_n, s->hw_e,
                                       s->target, s->offset, s->rate};
    memcpy(r, v, sizeof v);
    i[0] = s->has_wind; i[1] = s->has_ff; i[2] = s->has_key; i[3] = s->started; i[4] = s->engaged;
}

void ctl_state_unpack(CtlState *s, const double *r, const int *i) {
    for (int k = 0; k < 3; k++) {
        s->integral[k] = r[k];
        s->wind[k] = r[3 + k];
        s->x_ff[k] = r[6 + k];
    }
    for (int k = 0; k < 4; k++) s->key[k] = r[9 + k];
    s->ff_res = r[13]; s->offset_seen = r[14]; s->hw_n = r[15]; s->hw_e = r[16];
    s->target = r[17]; s->offset = r[18]; s->rate = r[19];
    s->has_wind = i[0] ? 1 : 0; s->has_ff = i[1] ? 1 : 0; s->has_key = i[2] ? 1 : 0;
    s->started = i[3] ? 1 : 0; s->engaged = i[4] ? 1 : 0;
}

/* ---- trim table and gains -------------------------------------------------------------------- */

void ctl_trim_at(const CtlDesign *d, double V, double x[3]) {   /* TrimTable.at */
    const double top = d->trim[(size_t)(d->n_trim - 1) * CTL_TRIM_COLS];
    V = fmin(fmax(V, 0.0), top);
    for (int k = 0; k < 3; k++) x[k] = interp(V, d->trim, d->n_trim, CTL_TRIM_COLS, 1 + k);
}

/* GainSchedule.gains: K at V, linear between the scheduling airspeeds, clamped at the ends. */
static void gains_at(const CtlDesign *d, double V, double K[CTL_NU][CTL_NZ]) {
    const double *g = d->gain;
    const int n = d->n_gain;
    if (n == 1) {
        for (int i = 0; i < CTL_NU; i++)
            for (int j = 0; j < CTL_NZ; j++) K[i][j] = g[1 + i * CTL_NZ + j];
        return;
    }
    V = fmin(fmax(V, g[0]), g[(size_t)(n - 1) * CTL_GAIN_COLS]);
    int j = -1;   /* searchsorted(V, side="right") - 1: the last knot <= V */
    for (int k = 0; k < n && g[(size_t)k * CTL_GAIN_COLS] <= V; k++) j = k;
    if (j < 0) j = 0;
    if (j > n - 2) j = n - 2;
    const double *a = g + (size_t)j * CTL_GAIN_COLS, *b = a + CTL_GAIN_COLS;
    const double s = (V - a[0]) / (b[0] - a[0]);
    for (int i = 0; i < CTL_NU; i++)
        for (int k = 0; k < CTL_NZ; k++) K[i][k] = (1.0 - s) * a[1 + i * CTL_NZ + k] + s * b[1 + i * CTL_NZ + k];
}

/* ---- the heading law (flight/heading.py, Weathervane.__call__) -------------------------------- */

static double blend(double ground_speed, const CtlHeadingLaw *law) {
    const double x = (ground_speed - law->blend_start) / (law->blend_end - law->blend_start);
    if (x <= 0.0) return 1.0;
    if (x >= 1.0) return 0.0;
    return 0.5 * (1.0 + cos(PY_PI * x));
}

static void heading_law(const CtlHeadingLaw *law, CtlState *s, const double vel_ref[3], double yaw_ref,
                        double yaw_rate_ref, double vane_offset, const double wind[3], double dt, double *yaw,
                        double *yaw_rate) {
    if (!law->weathervane) {
        *yaw = yaw_ref;
        *yaw_rate = yaw_rate_ref;
        return;
    }
    const double wn = wind[0], we = wind[1];
    if (!s->started) {
        s->hw_n = wn; s->hw_e = we; s->target = yaw_ref; s->started = 1;
    } else {
        const double k = dt / (law->wind_filter + dt);
        s->hw_n += k * (wn - s->hw_n);
        s->hw_e += k * (we - s->hw_e);
    }
    const double an = vel_ref[0] - s->hw_n, ae = vel_ref[1] - s->hw_e;
    const double air = hypot(an, ae);
    s->engaged = air >= (s->engaged ? law->release_speed : law->engage_speed);
    if (s->engaged) {
        double psi_air = atan2(ae, an);
        if (vane_offset != 0.0) {   /* the nearer of the two (ties: a1): left or right wing tip into the wind */
            const double a1 = psi_air + vane_offset, a2 = psi_air - vane_offset;
            psi_air = fabs(wrap(a1 - s->target)) <= fabs(wrap(a2 - s->target)) ? a1 : a2;
        }
        if (fabs(wrap(psi_air - s->target)) > law->dead_band) s->target = psi_air;
    }
    const double bl = blend(hypot(vel_ref[0], vel_ref[1]), law);
    const double goal = bl * wrap(s->target - yaw_ref);
    const double r_max = law->max_rate, a_max = law->max_accel;
    const double r_cmd = fmin(fmax(wrap(goal - s->offset) / law->time_constant, -r_max), r_max);
    s->rate += fmin(fmax(r_cmd - s->rate, -a_max * dt), a_max * dt);
    s->offset += s->rate * dt;
    if (goal == 0.0 && fabs(s->offset) < 1e-9 && fabs(s->rate) < 1e-9) s->offset = s->rate = 0.0;
    *yaw = yaw_ref + s->offset;
    *yaw_rate = yaw_rate_ref + s->rate;
}

/* ---- force trim (ForceTrim.residual, ForceTrim.solve) ------------------------------------------ */

/* The flight condition of one force-trim solve: the air velocity (vx, vz) and the required
 * aerodynamic force (fx, fz) in the banked heading frame (z down), with V and the flight-path angle. */
typedef struct {
    double vx, vz, fx, fz, V, gam;
} FtCase;

/* b1 and b3 force balance (in units of m g) and 20 x the b2 moment at x = (theta, omega, delta)
 * (ForceTrim.residual), with cos and sin of theta and of alpha = theta - gamma given. */
static void ft_residual(const CtlDesign *d, const FtCase *k, const double x[3], double c, double s, double ca,
                        double sa, double r[3]) {
    const double w = x[1], dl = x[2];
    const double va[3] = {k->V * ca, 0.0, k->V * sa};   /* level flight at pitch alpha, no wind */
    const double om[3] = {0.0, 0.0, 0.0};
    const double u[4] = {-w, w, dl, dl};
    double F[3], M[3], T[2];
    vehicle_wrench_ctl(&d->mc, u, va, om, NULL, F, M, T);   /* Eqs. 14, 79, 93-98: no gravity in F (the paper's model) */
    const double rb1 = c * k->fx - s * k->fz, rb3 = s * k->fx + c * k->fz;   /* R_y(theta)^T f */
    const double mg = d->m * d->g;
    r[0] = (F[0] - rb1) / mg;
    r[1] = (F[2] - rb3) / mg;
    r[2] = M[1] * 20.0;
}

static double max_abs(const double r[3]) {   /* np.abs(r).max(): NaN propagates */
    double m = 0.0;
    for (int i = 0; i < 3; i++) {
        if (isnan(r[i])) return r[i];
        if (fabs(r[i]) > m) m = fabs(r[i]);
    }
    return m;
}

/* Solves J dx = b by Gaussian elimination with partial pivoting; 0, or 1 if J is exactly singular
 * (numpy.linalg.solve's LinAlgError). */
static int solve3(double J[3][3], double b[3], double dx[3]) {
    for (int c = 0; c < 3; c++) {
        int p = c;
        for (int r = c + 1; r < 3; r++)
            if (fabs(J[r][c]) > fabs(J[p][c])) p = r;
        if (J[p][c] == 0.0) return 1;
        if (p != c) {
            for (int k = 0; k < 3; k++) {
                const double t = J[c][k]; J[c][k] = J[p][k]; J[p][k] = t;
            }
            const double t = b[c]; b[c] = b[p]; b[p] = t;
        }
        for (int r = c + 1; r < 3; r++) {
            const double f = J[r][c] / J[c][c];
            for (int k = c; k < 3; k++) J[r][k] -= f * J[c][k];
            b[r] -= f * b[c];
        }
    }
    for (int r = 2; r >= 0; r--) {
        double acc = b[r];
        for (int k = r + 1; k < 3; k++) acc -= J[r][k] * dx[k];
        dx[r] = acc / J[r][r];
    }
    return 0;
}

/* Newton from the warm start x (3 iterations at most, tolerance 1e-9, forward-difference Jacobian,
 * clipped steps); returns the residual at the last evaluated point, as ForceTrim.solve. */
static double ft_solve(const CtlDesign *d, double x[3], double vx, double vz, double fx, double fz) {
    static const double steps[3] = {1e-6, 1e-3, 1e-6};
    static const double lim[3] = {0.2, 150.0, 0.2};
    const FtCase k = {vx, vz, fx, fz, hypot(vx, vz), atan2(-vz, vx)};
    double r0 = INFINITY;
    for (int it = 0; it < 3; it++) {
        double R0[3], Rj[3][3];
        /* x and x + steps[j] e_j: only the theta perturbation changes the angles */
        const double c = cos(x[0]), s = sin(x[0]), ca = cos(x[0] - k.gam), sa = sin(x[0] - k.gam);
        ft_residual(d, &k, x, c, s, ca, sa, R0);
        r0 = max_abs(R0);
        if (r0 < 1e-9) break;   /* (the Python evaluates the Jacobian columns first and drops them here) */
        const double th1 = x[0] + steps[0];
        const double c1 = cos(th1), s1 = sin(th1), ca1 = cos(th1 - k.gam), sa1 = sin(th1 - k.gam);
        for (int j = 0; j < 3; j++) {
            double xj[3] = {x[0], x[1], x[2]};
            xj[j] += steps[j];
            if (j == 0) ft_residual(d, &k, xj, c1, s1, ca1, sa1, Rj[j]);
            else ft_residual(d, &k, xj, c, s, ca, sa, Rj[j]);
        }
        double J[3][3], b[3], dx[3];
        for (int i = 0; i < 3; i++) {
            for (int j = 0; j < 3; j++) J[i][j] = (Rj[j][i] - R0[i]) / steps[j];
            b[i] = -R0[i];
        }
        if (solve3(J, b, dx) != 0) break;
        for (int j = 0; j < 3; j++) x[j] = x[j] + clip(dx[j], -lim[j], lim[j]);
        x[1] = fabs(x[1]);
    }
    return r0;
}

/* ---- the law ------------------------------------------------------------------------------------ */

void ctl_reference_quat(double yaw, double bank, double theta, double q[4]) {
    double qz[4], qx[4], qy[4], t[4];
    quat_axis(2, yaw, qz);
    quat_axis(0, bank, qx);
    quat_axis(1, theta, qy);
    quat_mul(qz, qx, t);
    quat_mul(t, qy, q);
}

void ctl_reference_euler(const double qin[4], double heading, double rpy[3]) {
    const double n = sqrt(qin[0] * qin[0] + qin[1] * qin[1] + qin[2] * qin[2] + qin[3] * qin[3]);
    const double w = qin[0] / n, x = qin[1] / n, y = qin[2] / n, z = qin[3] / n;
    const double sp = fmin(fmax(2.0 * (w * y - z * x), -1.0), 1.0);
    const double r00 = 1.0 - 2.0 * (y * y + z * z), r10 = 2.0 * (w * z + x * y);
    if (hypot(r00, r10) < 1e-9) {
        rpy[0] = 0.0;
        rpy[1] = asin(sp);
        rpy[2] = atan2(sin(heading), cos(heading));
        return;
    }
    rpy[0] = atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y));
    rpy[1] = asin(sp);
    rpy[2] = atan2(r10, r00);
}

/* Controller.feedforward: the reference attitude, the scheduling airspeed and the trim inputs for
 * the reference's acceleration, climb and turn at its air velocity (ForceTrim), warm-started. */
static void feedforward(const CtlDesign *d, CtlState *s, const CtlRef *ref, double yaw, double u_ff[CTL_NU],
                        double q_ref[4], CtlOut *out) {
    const double c = cos(yaw), sn = sin(yaw);                       /* Rpsi = rot_z(yaw) */
    const double a0 = ref->vel[0] - s->wind[0], a1 = ref->vel[1] - s->wind[1], a2 = ref->vel[2] - s->wind[2];
    const double v_air[3] = {c * a0 + sn * a1, -sn * a0 + c * a1, a2};          /* Rpsi^T (v_ref - wind) */
    const double b0 = ref->acc[0], b1 = ref->acc[1], b2 = ref->acc[2] - d->g;
    const double f[3] = {d->m * (c * b0 + sn * b1), d->m * (-sn * b0 + c * b1), d->m * b2};   /* m Rpsi^T (a - g) */
    const double bank = atan2(f[1], -f[2]);
    const double cb = cos(bank), sb = sin(bank);
    const double fx = f[0], fz = -sb * f[1] + cb * f[2];
    const double vx = v_air[0], vz = -sb * v_air[1] + cb * v_air[2];
    const double V_s = hypot(vx, vz);
    if (!s->has_ff) {
        ctl_trim_at(d, fmax(vx, 0.0), s->x_ff);
        s->has_ff = 1;
    }
    const double key[4] = {round7(vx), round7(vz), round7(fx), round7(fz)};
    double x[3] = {s->x_ff[0], s->x_ff[1], s->x_ff[2]}, res;
    if (s->has_key && key[0] == s->key[0] && key[1] == s->key[1] && key[2] == s->key[2] && key[3] == s->key[3]) {
        res = s->ff_res;   /* constant segments (hover, cruise): the same solution */
    } else {
        res = ft_solve(d, x, vx, vz, fx, fz);
    }
    if (!(res < 1e-3 && isfinite(x[0]) && isfinite(x[1]) && isfinite(x[2])))
        ctl_trim_at(d, fmax(vx, 0.0), x);                            /* fall back to level trim */
    x[1] = fmin(fmax(x[1], d->omega_min), d->omega_max);
    x[2] = fmin(fmax(x[2], -d->delta_max), d->delta_max);
    if (!isfinite(res)) res = 1.0;   /* a NaN residual (Python keeps it) decides as any residual >= 1e-3 */
    memcpy(s->x_ff, x, sizeof x);
    memcpy(s->key, key, sizeof key);
    s->has_key = 1;
    s->ff_res = res;
    ctl_reference_quat(yaw, bank, x[0], q_ref);
    u_ff[0] = -x[1]; u_ff[1] = x[1]; u_ff[2] = x[2]; u_ff[3] = x[2];
    out->V_sched = V_s;
    out->theta_ref = x[0];
    out->bank_ref = bank;
    out->trim_residual = res;
}

int ctl_law(const CtlDesign *d, CtlState *state, const CtlObs *y, const CtlRef *ref, double dt, CtlOut *out, char *why,
            size_t len) {
    CtlState s = *state;   /* committed only if the sample succeeds */
    const double qn = sqrt(y->q[0] * y->q[0] + y->q[1] * y->q[1] + y->q[2] * y->q[2] + y->q[3] * y->q[3]);
    if (!(qn > 0.0)) {
        snprintf(why, len, "the attitude quaternion input (quat_w, quat_x, quat_y, quat_z) is zero");
        return 1;
    }
    const double q[4] = {y->q[0] / qn, y->q[1] / qn, y->q[2] / qn, y->q[3] / qn};
    double R[3][3];
    quat_to_dcm(q, R);
    /* Measured wind: ground velocity minus air data (airspeed, alpha, beta), NED. */
    const double cbeta = cos(y->beta);
    const double va_b[3] = {y->airspeed * (cos(y->alpha) * cbeta), y->airspeed * sin(y->beta),
                            y->airspeed * (sin(y->alpha) * cbeta)};
    const double dv[3] = {y->vb[0] - va_b[0], y->vb[1] - va_b[1], y->vb[2] - va_b[2]};
    double wind_now[3];
    for (int i = 0; i < 3; i++) wind_now[i] = R[i][0] * dv[0] + R[i][1] * dv[1] + R[i][2] * dv[2];
    if (!s.has_wind) {
        memcpy(s.wind, wind_now, sizeof wind_now);
        s.has_wind = 1;
    } else {
        const double k = dt / (d->wind_tau + dt);
        for (int i = 0; i < 3; i++) s.wind[i] += k * (wind_now[i] - s.wind[i]);
    }

    /* Heading: the plan's or, in hover and slow flight, the weathervane law's. */
    double yaw, yaw_rate;
    heading_law(&d->heading, &s, ref->vel, ref->yaw, ref->yaw_rate, ref->vane_offset, s.wind, dt, &yaw, &yaw_rate);
    const double turned = s.offset - s.offset_seen;
    if (turned != 0.0) {   /* the position integral keeps its NED meaning while the heading law turns */
        const double c = cos(turned), sn = sin(turned), i0 = s.integral[0], i1 = s.integral[1];
        s.integral[0] = c * i0 + sn * i1;
        s.integral[1] = -sn * i0 + c * i1;
        s.offset_seen = s.offset;
    }

    /* Feedforward: force trim at the reference air velocity. */
    double u_ff[CTL_NU], q_ref[4];
    feedforward(d, &s, ref, yaw, u_ff, q_ref, out);

    /* Error state z = (e_p, e_v, e_a, e_w, integral). */
    double R_ref[3][3];
    quat_to_dcm(q_ref, R_ref);
    const double c = cos(yaw), sn = sin(yaw);
    const double dp[3] = {y->pos[0] - ref->pos[0], y->pos[1] - ref->pos[1], y->pos[2] - ref->pos[2]};
    const double pc = d->position_clip;
    const double e_p[3] = {clip(c * dp[0] + sn * dp[1], -pc, pc), clip(-sn * dp[0] + c * dp[1], -pc, pc),
                           clip(dp[2], -pc, pc)};
    const double vr[3] = {ref->vel[0] - s.wind[0], ref->vel[1] - s.wind[1], ref->vel[2] - s.wind[2]};
    double z[CTL_NZ];
    for (int i = 0; i < 3; i++) {
        z[i] = e_p[i];
        z[3 + i] = va_b[i] - (R_ref[0][i] * vr[0] + R_ref[1][i] * vr[1] + R_ref[2][i] * vr[2]);   /* e_v */
        z[9 + i] = y->om[i] - R_ref[2][i] * yaw_rate;                                            /* e_w */
        z[12 + i] = s.integral[i];
    }
    const double q_ref_conj[4] = {q_ref[0], -q_ref[1], -q_ref[2], -q_ref[3]};
    double q_err[4];
    quat_mul(q_ref_conj, q, q_err);
    quat_log(q_err, z + 6);                                                                     /* e_a */

    /* u = u_ff - K(V) z, saturated; conditional integration. */
    double K[CTL_NU][CTL_NZ];
    gains_at(d, out->V_sched, K);
    const double lo[CTL_NU] = {-d->omega_max, d->omega_min, -d->delta_max, -d->delta_max};
    const double hi[CTL_NU] = {-d->omega_min, d->omega_max, d->delta_max, d->delta_max};
    int saturated = 0;
    for (int i = 0; i < CTL_NU; i++) {
        double acc = 0.0;
        for (int k = 0; k < CTL_NZ; k++) acc += K[i][k] * z[k];
        const double u = u_ff[i] - acc;
        out->u[i] = clip(u, lo[i], hi[i]);
        if (out->u[i] != u) saturated = 1;
    }
    if (!saturated)
        for (int i = 0; i < 3; i++) s.integral[i] = clip(s.integral[i] + e_p[i] * dt, -d->integral_clip, d->integral_clip);

    memcpy(out->q_ref, q_ref, sizeof q_ref);
    out->yaw_ref = yaw;
    out->yaw_rate_ref = yaw_rate;
    double all[CTL_STATE_REALS];
    int flags[CTL_STATE_INTS];
    ctl_state_pack(&s, all, flags);
    for (int i = 0; i < CTL_STATE_REALS; i++)
        if (!isfinite(all[i])) {
            static const char *const names[CTL_STATE_REALS] = {
                "integral_n", "integral_e", "integral_d", "wind_n", "wind_e", "wind_d", "x_ff[0]", "x_ff[1]",
                "x_ff[2]", "key[0]", "key[1]", "key[2]", "key[3]", "ff_res", "offset_seen", "hw_n", "hw_e", "target",
                "offset", "rate"};   /* ctl_state_pack's order */
            snprintf(why, len, "the law's state became non-finite (%s = %g)", names[i], all[i]);
            return 1;
        }
    for (int i = 0; i < CTL_NU; i++)
        if (!isfinite(out->u[i])) {
            snprintf(why, len, "the law's command %d became non-finite", i + 1);
            return 1;
        }
    *state = s;
    return 0;
}
