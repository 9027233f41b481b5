/* Integrators for the FMU's step function: an embedded Dormand-Prince 5(4) pair with error
 * control and a fixed-step classical RK4.  Both land exactly on the end of the interval, work on
 * the caller's workspace and never allocate. */
#ifndef TAILSITTER_SOLVER_H
#define TAILSITTER_SOLVER_H

#include <stddef.h>

#include "model.h"

typedef void (*RhsFn)(void *ctx, const double *x, double *dx);

typedef struct {
    double k[7][NX];
    double y_new[NX], y_err[NX], y_stage[NX];
    double h_next;          /* step-size proposal carried over between communication steps */
    unsigned long n_rhs, n_steps, n_rejected;
} SolverWork;

enum { SOLVER_OK = 0, SOLVER_STEP_UNDERFLOW = 1, SOLVER_NOT_FINITE = 2, SOLVER_TOO_MANY_STEPS = 3 };

/* The internal-step budget of one call of an integrator (one communication step). */
#define SOLVER_MAX_STEPS 1000000UL

/* The fewest steps of at most hmax that cover [t0, t1] as the integrators step (the last step may be
 * longer by the end-clipping tolerance).  A call with more than SOLVER_MAX_STEPS of them is refused at
 * once (SOLVER_TOO_MANY_STEPS) instead of after the budget is spent. */
double solver_min_steps(double t0, double t1, double hmax);

/* Integrates the first n of the NX states of x from t0 to t1 (t1 > t0) in place; the others are left
 * untouched and out of the error norm (f still writes all NX derivatives).  On failure x is
 * unspecified: callers keep a copy.  rtol and atol scale the error as
 * |err_i| <= atol + rtol * max(|y_i|, |y_new_i|), the norm is the RMS over the n states; hmax bounds
 * the step; after each accepted step the quaternion is renormalised. */
int dopri5_integrate(SolverWork *w, RhsFn f, void *ctx, double x[NX], int n, double t0, double t1, double rtol,
                     double atol, double hmax);

/* ceil((t1 - t0) / hmax) equal RK4 steps of the first n states (more than SOLVER_MAX_STEPS: refused). */
int rk4_integrate(SolverWork *w, RhsFn f, void *ctx, double x[NX], int n, double t0, double t1, double hmax);

#endif
