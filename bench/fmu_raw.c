/* Raw C drivers for the benchmarks (bench/fmu_bench.py compiles and runs them).
 *
 * Built two ways from this one file:
 *
 *   gcc -O2 -I<gen> -I<fmi headers> fmu_raw.c -ldl -lm            -> the FMU driver
 *       fmu_raw fmu <TailSitter.so> <solver> <fixed_step> <tol> <T> <h> <scenario> <io>
 *     dlopens the FMU binary, instantiates it through the FMI 2.0 API and calls fmi2DoStep for T
 *     simulated seconds at communication step h; io = 1 also sets the four inputs and reads the 13
 *     state outputs at every step (a controller loop), io = 0 sets inputs only when they change.
 *
 *   gcc -O2 -DBENCH_MODEL -I<fmu sources> fmu_raw.c model.c solver.c -lm  -> the model driver
 *       model_raw rhs <N>          times N model_rhs calls alone (pure RHS evaluations per second)
 *       model_raw count <N>        N model_rhs calls, no timing (for valgrind instruction counts)
 *       model_raw replay <solver> <fixed_step> <tol> <T> <h> <scenario>
 *     replays exactly what fmi2DoStep does (saturated inputs, the same integrator on the same
 *     workspace) and reports the solver's own counters: RHS evaluations, steps, rejections.
 *
 * Scenarios: "hover" (the hover equilibrium, constant inputs) and "manoeuvre" (inputs varying at
 * every communication step: collective and differential thrust, pitch and roll elevon doublets).
 * CPU time is CLOCK_PROCESS_CPUTIME_ID.  Output: one JSON object on stdout.
 */
#define _POSIX_C_SOURCE 199309L
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "variables.h"

#ifdef BENCH_MODEL
#include "model.h"
#include "solver.h"
#else
#include <dlfcn.h>
#include "fmi2Functions.h"
#endif

#define PI_ 3.14159265358979323846

static double cpu_now(void) {
    struct timespec ts;
    clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

/* tailsitter_fmu.parameters.hover_omega on the FMU's default parameters. */
static double hover_omega(void) {
    const double *p = REAL_START;
    double Sp = PI_ * p[VR_prop_radius] * p[VR_prop_radius];
    double s_wet = p[VR_wing_area] - p[VR_dry_area];
    double T = p[VR_mass] * p[VR_g] / (2.0 - s_wet * p[VR_Cd0] / (2.0 * Sp));
    return sqrt(T / p[VR_kf]);
}

/* Inputs at time t: omega1, omega2, delta1, delta2. */
static void scenario_inputs(int manoeuvre, double t, double wh, double u[4]) {
    if (!manoeuvre) {
        u[0] = -wh; u[1] = wh; u[2] = 0.0; u[3] = 0.0;
        return;
    }
    double coll = wh * (1.0 + 0.08 * sin(0.5 * t));        /* climb / descend */
    double diff = 0.03 * wh * sin(0.9 * t);                /* yaw through differential thrust */
    double pitch = 0.15 * sin(0.7 * t);                    /* symmetric elevon: pitch */
    double roll = 0.05 * sin(1.3 * t);                     /* antisymmetric elevon: roll */
    u[0] = -(coll - diff); u[1] = coll + diff; u[2] = pitch - roll; u[3] = pitch + roll;
}

static void print_state(const double *x) {
    printf("\"x_final\": [");
    for (int i = 0; i < 13; i++) printf("%s%.17g", i ? ", " : "", x[i]);
    printf("]");
}

static int parse_scenario(const char *s) {
    if (!strcmp(s, "hover")) return 0;
    if (!strcmp(s, "manoeuvre")) return 1;
    fprintf(stderr, "unknown scenario %s (hover | manoeuvre)\n", s);
    exit(2);
}

#ifndef BENCH_MODEL
/* ---- the FMU driver -------------------------------------------------------------------------- */

static const int PAPER_STATE_VR[13] = {   /* (variables.h has its own STATE_VR) */VR_pos_n, VR_pos_e, VR_pos_d, VR_u, VR_v, VR_w, VR_p, VR_q, VR_r,
                                 VR_quat_w, VR_quat_x, VR_quat_y, VR_quat_z};

static double wall_now(void) {
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}


static void logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status, fmi2String cat,
                   fmi2String msg, ...) {
    (void)env; (void)name;
    if (status >= fmi2Error) fprintf(stderr, "[%s] %s\n", cat, msg);
}

#define LOAD(T, name)                                                                  \
    T *name = (T *)dlsym(lib, #name);                                                  \
    if (!name) { fprintf(stderr, "symbol %s missing: %s\n", #name, dlerror()); return 1; }

#define CHECK(call)                                                                    \
    do { if ((call) > fmi2Warning) { fprintf(stderr, "%s failed\n", #call); return 1; } } while (0)

int main(int argc, char **argv) {
    if (argc != 10 || strcmp(argv[1], "fmu") != 0) {
        fprintf(stderr, "usage: %s fmu <so> <solver> <fixed_step> <tol> <T> <h> <hover|manoeuvre> <io>\n",
                argv[0]);
        return 2;
    }
    const char *so = argv[2];
    int solver = atoi(argv[3]);
    double fixed_step = atof(argv[4]), tol = atof(argv[5]), T = atof(argv[6]), h = atof(argv[7]);
    int manoeuvre = parse_scenario(argv[8]);
    int io = atoi(argv[9]);
    void *lib = dlopen(so, RTLD_NOW | RTLD_LOCAL);
    if (!lib) { fprintf(stderr, "dlopen: %s\n", dlerror()); return 1; }
    LOAD(fmi2InstantiateTYPE, fmi2Instantiate)
    LOAD(fmi2FreeInstanceTYPE, fmi2FreeInstance)
    LOAD(fmi2SetupExperimentTYPE, fmi2SetupExperiment)
    LOAD(fmi2EnterInitializationModeTYPE, fmi2EnterInitializationMode)
    LOAD(fmi2ExitInitializationModeTYPE, fmi2ExitInitializationMode)
    LOAD(fmi2TerminateTYPE, fmi2Terminate)
    LOAD(fmi2SetRealTYPE, fmi2SetReal)
    LOAD(fmi2GetRealTYPE, fmi2GetReal)
    LOAD(fmi2SetIntegerTYPE, fmi2SetInteger)
    LOAD(fmi2DoStepTYPE, fmi2DoStep)
    fmi2CallbackFunctions cb = {logger, calloc, free, NULL, NULL};
    const double wh = hover_omega();
    const long n = lround(T / h);
    const fmi2ValueReference in_vr[4] = {VR_omega1, VR_omega2, VR_delta1, VR_delta2};
    fmi2ValueReference out_vr[13];
    for (int i = 0; i < 13; i++) out_vr[i] = (fmi2ValueReference)PAPER_STATE_VR[i];
    double x[13] = {0}, cpu = 0.0, wall = 0.0, sink = 0.0;
    /* run 0: a short warm-up (page faults, caches); run 1: the measurement */
    for (int run = 0; run < 2; run++) {
        long steps = run == 0 ? (n < 100 ? n : 100) : n;
        fmi2Component c = fmi2Instantiate("bench", fmi2CoSimulation, MODEL_GUID, "", &cb, fmi2False, fmi2False);
        if (!c) { fprintf(stderr, "fmi2Instantiate failed\n"); return 1; }
        const fmi2ValueReference pr[1] = {VR_fixed_step};
        const fmi2ValueReference ir[1] = {VR_solver};
        const fmi2Integer iv[1] = {solver};
        CHECK(fmi2SetupExperiment(c, fmi2True, tol, 0.0, fmi2False, 0.0));
        CHECK(fmi2EnterInitializationMode(c));
        CHECK(fmi2SetReal(c, pr, 1, &fixed_step));
        CHECK(fmi2SetInteger(c, ir, 1, iv));
        double u[4];
        scenario_inputs(manoeuvre, 0.0, wh, u);
        CHECK(fmi2SetReal(c, in_vr, 4, u));
        CHECK(fmi2ExitInitializationMode(c));
        double c0 = cpu_now(), w0 = wall_now();
        for (long k = 0; k < steps; k++) {
            double t = (double)k * h;
            if (io || manoeuvre) {
                scenario_inputs(manoeuvre, t, wh, u);
                CHECK(fmi2SetReal(c, in_vr, 4, u));
            }
            CHECK(fmi2DoStep(c, t, h, fmi2True));
            if (io) {
                CHECK(fmi2GetReal(c, out_vr, 13, x));
                sink += x[0];
            }
        }
        double c1 = cpu_now(), w1 = wall_now();
        CHECK(fmi2GetReal(c, out_vr, 13, x));
        fmi2Terminate(c);
        fmi2FreeInstance(c);
        cpu = c1 - c0;
        wall = w1 - w0;
    }
    printf("{\"driver\": \"fmu\", \"solver\": %d, \"fixed_step\": %g, \"tol\": %g, \"T\": %g, \"h\": %g, "
           "\"scenario\": \"%s\", \"io\": %d, \"steps\": %ld, \"cpu_s\": %.9g, \"wall_s\": %.9g, \"sink\": %.6g, ",
           solver, fixed_step, tol, T, h, argv[8], io, n, cpu, wall, sink);
    print_state(x);
    printf("}\n");
    dlclose(lib);
    return 0;
}

#else
/* ---- the model driver ------------------------------------------------------------------------ */

typedef struct {
    const ModelConst *mc;
    const ModelInputs *in;
} Ctx;

/* model.h changed signature once (the wrench argument went away, with N_MODEL_INPUTS arriving). */
#ifdef N_MODEL_INPUTS
#define RHS(mc, in, x, dx) model_rhs((mc), (in), (x), (dx))
#else
#define RHS(mc, in, x, dx) model_rhs((mc), (in), (x), (dx), NULL)
#endif

/* model.h grew the actuator states and ground contact (issue 15b): model_setup takes the integer
 * parameters, the integrators the number of states they advance (the paper's 13 with the features off,
 * as in fmi2DoStep). */
#ifdef N_CONTACT
#define SETUP(mc, real) model_setup((mc), (real), INTEGER_START)
#define N_ACTIVE(mc) model_active_states(mc),
#else
#define SETUP(mc, real) model_setup((mc), (real))
#define N_ACTIVE(mc)
#endif

static void rhs_cb(void *ctx, const double *x, double *dx) {
    const Ctx *r = (const Ctx *)ctx;
    RHS(r->mc, r->in, x, dx);
}

static double clampd(double v, double lim) { return v > lim ? lim : (v < -lim ? -lim : v); }

/* fmi2.c gather_inputs: saturation, no wind. */
static void make_inputs(const double *real, const double u[4], ModelInputs *in) {
    in->omega[0] = clampd(u[0], real[VR_omega_max]);
    in->omega[1] = clampd(u[1], real[VR_omega_max]);
    in->delta[0] = clampd(u[2], real[VR_delta_max]);
    in->delta[1] = clampd(u[3], real[VR_delta_max]);
    in->wind[0] = real[VR_wind_n];
    in->wind[1] = real[VR_wind_e];
    in->wind[2] = real[VR_wind_d];
}

/* A representative flight state (not an equilibrium: every term of the RHS is active). */
static void sample_state(double real[N_REAL], double x[NX], ModelInputs *in) {
    memcpy(real, REAL_START, sizeof(double) * N_REAL);
    real[VR_u0] = 6.0; real[VR_v0] = 0.4; real[VR_w0] = 1.2;
    real[VR_p0] = 0.2; real[VR_q0] = -0.3; real[VR_r0] = 0.1;
    real[VR_pitch0] = 0.6; real[VR_roll0] = 0.1; real[VR_yaw0] = 0.3;
    real[VR_wind_n] = 1.0; real[VR_wind_e] = -0.5;
    model_initial_state(real, x);
    const double wh = hover_omega();
    const double u[4] = {-0.9 * wh, 0.95 * wh, 0.1, -0.05};
    make_inputs(real, u, in);
}

int main(int argc, char **argv) {
    if (argc >= 3 && (!strcmp(argv[1], "rhs") || !strcmp(argv[1], "count"))) {
        long n = atol(argv[2]);
        double real[N_REAL], x[NX], dx[NX];
        ModelInputs in;
        ModelConst mc;
        sample_state(real, x, &in);
        SETUP(&mc, real);
        const int timed = !strcmp(argv[1], "rhs");
        /* warm-up, then n calls; the state moves a little each call (a dependency chain like the
         * stages of a Runge-Kutta step) so that no call can be skipped */
        for (long k = 0; k < (timed ? 10000 : 0); k++) RHS(&mc, &in, x, dx);
        double x0[NX];
        memcpy(x0, x, sizeof x0);
        double c0 = cpu_now(), acc = 0.0;
        for (long k = 0; k < n; k++) {
            RHS(&mc, &in, x, dx);
            for (int i = 0; i < NX; i++) x[i] += 1e-9 * dx[i];
            if ((k & 1023) == 1023) { acc += x[0]; memcpy(x, x0, sizeof x0); }
        }
        double c1 = cpu_now();
        printf("{\"driver\": \"model\", \"mode\": \"%s\", \"calls\": %ld, \"cpu_s\": %.9g, \"sink\": %.6g}\n",
               argv[1], n, timed ? c1 - c0 : 0.0, acc);
        return 0;
    }
    if (argc == 8 && !strcmp(argv[1], "replay")) {
        int solver = atoi(argv[2]);
        double fixed_step = atof(argv[3]), tol = atof(argv[4]), T = atof(argv[5]), h = atof(argv[6]);
        int manoeuvre = parse_scenario(argv[7]);
        double real[N_REAL];
        memcpy(real, REAL_START, sizeof real);
        real[VR_fixed_step] = fixed_step;
        double x[NX], u[4];
        const double wh = hover_omega();
        model_initial_state(real, x);
        ModelConst mc;
        SETUP(&mc, real);
        ModelInputs in;
        SolverWork w;
        memset(&w, 0, sizeof w);
        Ctx ctx = {&mc, &in};
        const long n = lround(T / h);
        double c0 = cpu_now();
        for (long k = 0; k < n; k++) {
            double t = (double)k * h;
            scenario_inputs(manoeuvre, t, wh, u);
            make_inputs(real, u, &in);
            int rc = solver == 1 ? rk4_integrate(&w, rhs_cb, &ctx, x, N_ACTIVE(&mc) t, t + h, fixed_step)
                                 : dopri5_integrate(&w, rhs_cb, &ctx, x, N_ACTIVE(&mc) t, t + h, tol, tol,
                                                    real[VR_max_step]);
            if (rc != SOLVER_OK) { fprintf(stderr, "solver failed (%d) at t = %g\n", rc, t); return 1; }
        }
        double c1 = cpu_now();
        printf("{\"driver\": \"replay\", \"solver\": %d, \"fixed_step\": %g, \"tol\": %g, \"T\": %g, \"h\": %g, "
               "\"scenario\": \"%s\", \"steps\": %ld, \"n_rhs\": %lu, \"n_steps\": %lu, \"n_rejected\": %lu, "
               "\"cpu_s\": %.9g, ",
               solver, fixed_step, tol, T, h, argv[7], n, w.n_rhs, w.n_steps, w.n_rejected, c1 - c0);
        print_state(x);
        printf("}\n");
        return 0;
    }
    fprintf(stderr, "usage: %s rhs <N> | count <N> | replay <solver> <fixed_step> <tol> <T> <h> <scenario>\n",
            argv[0]);
    return 2;
}
#endif
