#include "solver.h"

#include <math.h>
#include <string.h>

/* Dormand & Prince (1980) RK5(4)7M coefficients. */
/* The model is autonomous over a step (inputs held), so the nodes c_i are not needed. */
static const double A21 = 1.0 / 5;
static const double A31 = 3.0 / 40, A32 = 9.0 / 40;
static const double A41 = 44.0 / 45, A42 = -56.0 / 15, A43 = 32.0 / 9;
static const double A51 = 19372.0 / 6561, A52 = -25360.0 / 2187, A53 = 64448.0 / 6561, A54 = -212.0 / 729;
static const double A61 = 9017.0 / 3168, A62 = -355.0 / 33, A63 = 46732.0 / 5247, A64 = 49.0 / 176,
                    A65 = -5103.0 / 18656;
static const double B1 = 35.0 / 384, B3 = 500.0 / 1113, B4 = 125.0 / 192, B5 = -2187.0 / 6784, B6 = 11.0 / 84;
/* Error coefficients: 5th-order minus embedded 4th-order weights. */
static const double E1 = 71.0 / 57600, E3 = -71.0 / 16695, E4 = 71.0 / 1920, E5 = -17253.0 / 339200,
                    E6 = 22.0 / 525, E7 = -1.0 / 40;

/* The absolute tolerance of the end clipping: a step within it of the end lands on the end. */
static double end_slack(double t1) { return 1e-12 * fmax(1.0, fabs(t1)); }

double solver_min_steps(double t0, double t1, double hmax) {
    const double n = ceil((t1 - t0 - end_slack(t1)) / hmax);
    return n < 1.0 ? 1.0 : n;
}

static int all_finite(const double *y, int n) {
    for (int i = 0; i < n; i++)
        if (!isfinite(y[i])) return 0;
    return 1;
}

int dopri5_integrate(SolverWork *w, RhsFn f, void *ctx, double x[NX], int n, double t0, double t1, double rtol,
                     double atol, double hmax) {
    double (*k)[NX] = w->k;
    double *y = x, *yn = w->y_new, *ys = w->y_stage;
    double t = t0;
    double h = w->h_next;
    /* every step is at most hmax: a span that needs more than the budget is refused before any work */
    if (!(solver_min_steps(t0, t1, hmax) <= (double)SOLVER_MAX_STEPS)) return SOLVER_TOO_MANY_STEPS;
    for (int i = n; i < NX; i++) ys[i] = yn[i] = y[i];   /* the states not integrated, as they are */
    if (!(h > 0.0) || h > hmax) h = hmax;
    f(ctx, y, k[0]);
    w->n_rhs++;
    unsigned long steps = 0;
    int last_rejected = 0;
    while (t < t1) {
        if (++steps > SOLVER_MAX_STEPS) return SOLVER_TOO_MANY_STEPS;
        int last = 0;
        double rem = t1 - t;
        double h_prop = h;   /* the controller's proposal before clipping to the interval end */
        /* Clip to the end, also when the step would leave a round-off sliver (absolute tolerance). */
        if (h >= rem - end_slack(t1)) { h = rem; last = 1; }
        if (!last && h < 1e-14 * fmax(1.0, fabs(t))) return SOLVER_STEP_UNDERFLOW;
        for (int i = 0; i < n; i++) ys[i] = y[i] + h * A21 * k[0][i];
        f(ctx, ys, k[1]);
        for (int i = 0; i < n; i++) ys[i] = y[i] + h * (A31 * k[0][i] + A32 * k[1][i]);
        f(ctx, ys, k[2]);
        for (int i = 0; i < n; i++) ys[i] = y[i] + h * (A41 * k[0][i] + A42 * k[1][i] + A43 * k[2][i]);
        f(ctx, ys, k[3]);
        for (int i = 0; i < n; i++)
            ys[i] = y[i] + h * (A51 * k[0][i] + A52 * k[1][i] + A53 * k[2][i] + A54 * k[3][i]);
        f(ctx, ys, k[4]);
        for (int i = 0; i < n; i++)
            ys[i] = y[i] + h * (A61 * k[0][i] + A62 * k[1][i] + A63 * k[2][i] + A64 * k[3][i] + A65 * k[4][i]);
        f(ctx, ys, k[5]);
        for (int i = 0; i < n; i++)
            yn[i] = y[i] + h * (B1 * k[0][i] + B3 * k[2][i] + B4 * k[3][i] + B5 * k[4][i] + B6 * k[5][i]);
        f(ctx, yn, k[6]);   /* FSAL: k7 is k1 of the next step */
        w->n_rhs += 6;
        double err = 0.0;
        for (int i = 0; i < n; i++) {
            double e = h * (E1 * k[0][i] + E3 * k[2][i] + E4 * k[3][i] + E5 * k[4][i] + E6 * k[5][i] +
                            E7 * k[6][i]);
            double sc = atol + rtol * fmax(fabs(y[i]), fabs(yn[i]));
            double r = e / sc;
            err += r * r;
        }
        err = sqrt(err / n);
        if (!isfinite(err) || !all_finite(yn, n)) {
            /* A non-finite trial is treated as a rejected step with a strong reduction. */
            if (h < 1e-12) return SOLVER_NOT_FINITE;
            h *= 0.1;
            last_rejected = 1;
            w->n_rejected++;
            continue;
        }
        if (err <= 1.0) {
            t = last ? t1 : t + h;
            memcpy(y, yn, sizeof(double) * (size_t)n);
            model_normalize(y);
            if (y[X_QW] != yn[X_QW] || y[X_QX] != yn[X_QX] || y[X_QY] != yn[X_QY] || y[X_QZ] != yn[X_QZ]) {
                f(ctx, y, k[0]);   /* the renormalised state needs its own derivative */
                w->n_rhs++;
            } else {
                memcpy(k[0], k[6], sizeof(double) * (size_t)n);
            }
            w->n_steps++;
            double fac = err > 0.0 ? 0.9 * pow(err, -0.2) : 5.0;
            fac = fmin(5.0, fmax(0.2, fac));
            if (last_rejected) fac = fmin(1.0, fac);
            double hn = fmin(hmax, h * fac);
            /* A step clipped to the interval end that was easy says nothing against the proposal. */
            w->h_next = (last && hn >= h) ? fmin(hmax, fmax(h_prop, hn)) : hn;
            h = hn;
            last_rejected = 0;
        } else {
            double fac = fmax(0.2, 0.9 * pow(err, -0.2));
            h *= fac;
            last_rejected = 1;
            w->n_rejected++;
        }
    }
    return SOLVER_OK;
}

int rk4_integrate(SolverWork *w, RhsFn f, void *ctx, double x[NX], int n, double t0, double t1, double hmax) {
    double span = t1 - t0;
    double nd = ceil(span / hmax * (1.0 - 1e-12));
    if (nd < 1.0) nd = 1.0;
    if (!(nd <= (double)SOLVER_MAX_STEPS)) return SOLVER_TOO_MANY_STEPS;
    unsigned long ns = (unsigned long)nd;
    double h = span / (double)ns;
    double (*k)[NX] = w->k;
    double *ys = w->y_stage;
    for (int i = n; i < NX; i++) ys[i] = x[i];   /* the states not integrated, as they are */
    for (unsigned long s = 0; s < ns; s++) {
        f(ctx, x, k[0]);
        for (int i = 0; i < n; i++) ys[i] = x[i] + 0.5 * h * k[0][i];
        f(ctx, ys, k[1]);
        for (int i = 0; i < n; i++) ys[i] = x[i] + 0.5 * h * k[1][i];
        f(ctx, ys, k[2]);
        for (int i = 0; i < n; i++) ys[i] = x[i] + h * k[2][i];
        f(ctx, ys, k[3]);
        for (int i = 0; i < n; i++) x[i] += h / 6.0 * (k[0][i] + 2.0 * k[1][i] + 2.0 * k[2][i] + k[3][i]);
        w->n_rhs += 4;
        w->n_steps++;
        model_normalize(x);
        if (!all_finite(x, n)) return SOLVER_NOT_FINITE;
    }
    return SOLVER_OK;
}
