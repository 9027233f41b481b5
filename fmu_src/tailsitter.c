/* The TailSitter model behind the FMI core (fmu_model.h): the phi-theory equations of model.c,
 * integrated by solver.c in Co-Simulation, differentiated by complex step (model_cs.c).
 *
 * The orders of the continuous states and inputs of the variable table (STATE_VR, INPUT_VR of the
 * generated variables.h) are those of the state vector (model.h, X_*) and of model_pack_inputs. */
#include <complex.h>
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "fmu_core.h"

typedef char check_state_count[(N_STATES == NX) ? 1 : -1];
typedef char check_input_count[(N_INPUTS == N_MODEL_INPUTS) ? 1 : -1];

static void ts_reset(FmuInstance *c) {
    memset(c->model.warned_saturation, 0, sizeof c->model.warned_saturation);
    memset(&c->model.work, 0, sizeof c->model.work);
}

static int ts_check(const FmuInstance *c, char *msg, size_t len) { return model_check(c->real, c->integer, msg, len); }

static void ts_setup(FmuInstance *c) { model_setup(&c->model.mc, c->real, c->integer); }

static void ts_start(FmuInstance *c) { memset(&c->model.work, 0, sizeof c->model.work); }

static double clampd(double v, double lim) { return v > lim ? lim : (v < -lim ? -lim : v); }

/* Saturated inputs for the model; a saturation is logged once per input as a warning. */
static void ts_inputs(FmuInstance *c) {
    static const int in_vr[N_SATURATED_INPUTS] = {VR_omega1, VR_omega2, VR_delta1, VR_delta2};
    const double lim[N_SATURATED_INPUTS] = {c->real[VR_omega_max], c->real[VR_omega_max], c->real[VR_delta_max],
                                            c->real[VR_delta_max]};
    double sat[N_SATURATED_INPUTS];
    for (int i = 0; i < N_SATURATED_INPUTS; i++) {
        double raw = c->real[in_vr[i]];
        sat[i] = clampd(raw, lim[i]);
        if (sat[i] != raw && !c->model.warned_saturation[i]) {
            c->model.warned_saturation[i] = 1;
            fmu_log(c, FMU_WARNING, LOG_WARNING,
                    "input %s = %g is beyond its limit +-%g and is saturated (logged once per input)",
                    REAL_NAMES[in_vr[i]], raw, lim[i]);
        }
    }
    ModelInputs *in = &c->model.in;
    in->omega[0] = sat[0];
    in->omega[1] = sat[1];
    in->delta[0] = sat[2];
    in->delta[1] = sat[3];
    in->wind[0] = c->real[VR_wind_n];
    in->wind[1] = c->real[VR_wind_e];
    in->wind[2] = c->real[VR_wind_d];
}

static void ts_outputs(FmuInstance *c) { model_outputs(&c->model.mc, &c->model.in, c->x, c->real); }

static void ts_derivatives(FmuInstance *c, const double *x, double *dx) {
    model_rhs(&c->model.mc, &c->model.in, x, dx);
}

typedef struct {
    const ModelConst *mc;
    const ModelInputs *in;
} RhsCtx;

static void rhs_cb(void *ctx, const double *x, double *dx) {
    const RhsCtx *r = (const RhsCtx *)ctx;
    model_rhs(r->mc, r->in, x, dx);
}

static int ts_step(FmuInstance *c, double t0, double t1, char *why, size_t len) {
    SolverWork *w = &c->model.work;
    RhsCtx ctx = {&c->model.mc, &c->model.in};
    const double h_next_backup = w->h_next;
    int rc;
    const int n = model_active_states(&c->model.mc);   /* the paper's 13, or with the actuator lags 17 */
    const int rk4 = c->integer[VR_solver - INTEGER_VR_BASE] == 1;
    const double hmax = rk4 ? c->real[VR_fixed_step] : c->real[VR_max_step];
    if (rk4) {
        rc = rk4_integrate(w, rhs_cb, &ctx, c->x, n, t0, t1, hmax);
    } else {
        const double tol = c->tolerance_defined ? c->tolerance : c->real[VR_default_tolerance];
        rc = dopri5_integrate(w, rhs_cb, &ctx, c->x, n, t0, t1, tol, tol, hmax);
    }
    if (rc != SOLVER_OK) {
        static const char *const reason[] = {"ok", "step size underflow", "non-finite state", "too many internal steps"};
        w->h_next = h_next_backup;
        const double need = solver_min_steps(t0, t1, hmax);
        if (rc == SOLVER_TOO_MANY_STEPS && isfinite(need) && need > (double)SOLVER_MAX_STEPS)   /* refused at once */
            snprintf(why, len, "%s: at least %.3g steps of %s = %g s, beyond the budget of %lu per communication "
                     "step", reason[rc], need, rk4 ? "fixed_step" : "max_step", hmax, SOLVER_MAX_STEPS);
        else if (rc == SOLVER_TOO_MANY_STEPS && need > (double)SOLVER_MAX_STEPS)
            snprintf(why, len, "%s: steps of %s = %g s, far beyond the budget of %lu per communication step",
                     reason[rc], rk4 ? "fixed_step" : "max_step", hmax, SOLVER_MAX_STEPS);
        else if (rc == SOLVER_TOO_MANY_STEPS)
            snprintf(why, len, "%s: the budget of %lu per communication step was spent", reason[rc], SOLVER_MAX_STEPS);
        else
            snprintf(why, len, "%s", reason[rc]);
        return 1;
    }
    return 0;
}

static void ts_save(const FmuInstance *c, double *reals, int *ints) {
    reals[0] = c->model.work.h_next;
    for (int i = 0; i < N_SATURATED_INPUTS; i++) ints[i] = c->model.warned_saturation[i];
}

static void ts_load(FmuInstance *c, const double *reals, const int *ints) {
    memset(&c->model.work, 0, sizeof c->model.work);
    c->model.work.h_next = reals[0];
    for (int i = 0; i < N_SATURATED_INPUTS; i++) c->model.warned_saturation[i] = ints[i] ? 1 : 0;
}

static void ts_initial_state(const FmuInstance *c, double *x) { model_initial_state(c->real, x); }

static int ts_check_value(const FmuInstance *c, unsigned vr, double v, char *msg, size_t len) {
    if ((vr == VR_wind_n || vr == VR_wind_e || vr == VR_wind_d) && !(fabs(v) <= WIND_LIMIT)) {
        snprintf(msg, len, "%s = %g rejected: beyond +-%g m/s, far outside the incompressible flow the model "
                           "assumes (value kept at %g)", REAL_NAMES[vr], v, WIND_LIMIT, c->real[vr]);
        return 1;
    }
    return 0;
}

/* J (seed_x, seed_u) by complex-step differentiation of the same equations (model_eqs.h): exact to
 * round-off.  A saturated input has zero derivative. */
static void ts_jvp(FmuInstance *c, const double *seed_x, const double *seed_u, double *dv) {
    double scale = 0.0;
    for (int i = 0; i < NX; i++) scale = fmax(scale, fabs(seed_x[i]));
    for (int i = 0; i < N_MODEL_INPUTS; i++) scale = fmax(scale, fabs(seed_u[i]));
    double u[N_MODEL_INPUTS];
    model_pack_inputs(&c->model.in, u);
    double complex xc[NX], uc[N_MODEL_INPUTS], dxc[NX], outc[N_REAL];
    const double h = 1e-30;   /* complex step: no subtraction, so any tiny step is exact */
    for (int i = 0; i < NX; i++) {
        xc[i] = c->x[i];
        if (seed_x[i] != 0.0) xc[i] += I * (scale > 0.0 ? h * seed_x[i] / scale : 0.0);
    }
    for (int i = 0; i < N_MODEL_INPUTS; i++) {
        uc[i] = u[i];
        if (seed_u[i] != 0.0 && u[i] == c->real[INPUT_VR[i]])   /* not saturated */
            uc[i] += I * (scale > 0.0 ? h * seed_u[i] / scale : 0.0);
    }
    for (int i = 0; i < N_REAL; i++) outc[i] = 0.0;
    model_eval_cs(&c->model.mc, uc, xc, dxc, outc);
    for (int i = 0; i < N_REAL; i++) dv[i] = scale > 0.0 ? cimag(outc[i]) / h * scale : 0.0;
}

const FmuModel FMU_MODEL = {
    ts_reset, ts_check, ts_setup, ts_start, ts_inputs, ts_outputs, ts_step, ts_save, ts_load,
    ts_initial_state, ts_derivatives,
    ts_check_value, ts_jvp, NULL, NULL,
};
