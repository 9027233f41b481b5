/* A small FMI 2.0 Co-Simulation master for the closed loop of the TailSitter and its controller FMU:
 * not part of any FMU.  tailsitter_fmu/flight/closed_loop.py loads it with ctypes (build.py builds
 * it as dist/loop/<platform>/tsloop.so) to fly scenarios at C speed.
 *
 * One run: load both binaries, instantiate them (the controller with the resource location of its
 * data file), set the start values, initialise, then per communication point t_k = t0 + k h:
 *
 *   1. y_k   = plant outputs (observed)               [plant inputs still u_{k-1}, wind_{k-1}]
 *   2. ctl  <- y_k; ctl doStep(t_k, h); u_k = ctl outputs   (the law samples y_k at t_k)
 *   3. plant <- u_k, wind_k; record the plant's outputs and inputs, and the controller's outputs
 *   4. plant doStep(t_k, h)                          (not after the last point)
 *
 * which is exactly the loop of flight/runner.py with the Python controller (Gauss-Seidel: the
 * controller first).  Without a controller (ctl_library NULL) the plant flies the fixed commands
 * `fixed` (the same master for the benchmark's plant-alone run).  Errors: non-zero, a message in
 * r->error naming the call, the time and the FMU's own log line. */
#include "loop_fmu.h"

#define TSL_EXPORT LOOP_EXPORT

typedef struct {
    /* the FMUs: binary, GUID, resource location (file URI) and instance name */
    const char *plant_library, *plant_guid, *plant_resources;
    const char *ctl_library, *ctl_guid, *ctl_resources;
    /* start values (parameters) */
    size_t n_plant_real; const unsigned *plant_real_vr; const double *plant_real_value;
    size_t n_plant_int; const unsigned *plant_int_vr; const int *plant_int_value;
    size_t n_ctl_int; const unsigned *ctl_int_vr; const int *ctl_int_value;
    /* time grid */
    double t0, h;
    size_t n_steps;                     /* rows: n_steps + 1 */
    /* connections */
    size_t n_obs; const unsigned *plant_obs_vr; const unsigned *ctl_obs_vr;   /* plant outputs -> controller */
    const unsigned *ctl_act_vr;         /* the controller's 4 commands ... */
    const unsigned *plant_act_vr;       /* ... into these 4 plant inputs */
    const unsigned *plant_wind_vr;      /* 3 */
    const double *wind;                 /* (n_steps + 1) x 3 */
    const double *fixed;                /* 4 commands when there is no controller */
    /* recording: row k at rec + k * rec_stride (doubles) */
    size_t n_rec; const unsigned *plant_rec_vr; double *rec; size_t rec_stride;
    size_t n_ctl_rec; const unsigned *ctl_rec_vr; double *ctl_rec; size_t ctl_rec_stride;
    /* result */
    char *error; size_t error_len;
    size_t rows_done;
} TslRun;

static int say(TslRun *r, const char *fmt, ...)
#if defined(__GNUC__) && !defined(_WIN32)
    __attribute__((format(printf, 2, 3)))
#endif
    ;
static int say(TslRun *r, const char *fmt, ...) {
    if (r->error && r->error_len) {
        va_list ap;
        va_start(ap, fmt);
        vsnprintf(r->error, r->error_len, fmt, ap);
        va_end(ap);
    }
    return 1;
}

static int load(TslRun *r, Fmu *f, const char *path, const char *what) {
    char err[512];
    if (fmu_load(f, path, what, err, sizeof err)) return say(r, "%s", err);
    return 0;
}

#define CALL(f, expr, name)                                                                                      \
    if ((expr) > fmi2Warning) {                                                                                  \
        say(r, "%s of the %s failed at t = %.6g s: %s", name, (f)->what, t,                                     \
            sink.last[0] ? sink.last : "no log message");                                                       \
        goto done;                                                                                               \
    }

TSL_EXPORT int tsl_run(TslRun *r) {
    Fmu plant, ctl;
    memset(&plant, 0, sizeof plant);
    memset(&ctl, 0, sizeof ctl);
    LogSink sink;
    memset(&sink, 0, sizeof sink);
    fmi2CallbackFunctions cb = {loop_logger, calloc, free, NULL, &sink};
    int rc = 1;
    double t = r->t0;
    const int with_ctl = r->ctl_library != NULL;
    r->rows_done = 0;
    if (r->error && r->error_len) r->error[0] = '\0';
    if (r->n_obs > 64) { say(r, "%zu observed outputs: at most 64", r->n_obs); goto done; }
    if (load(r, &plant, r->plant_library, "plant")) goto done;
    if (with_ctl && load(r, &ctl, r->ctl_library, "controller")) goto done;
    plant.c = plant.instantiate("plant", fmi2CoSimulation, r->plant_guid, r->plant_resources, &cb, fmi2False, fmi2False);
    if (!plant.c) { say(r, "fmi2Instantiate of the plant failed: %s", sink.last); goto done; }
    if (with_ctl) {
        ctl.c = ctl.instantiate("controller", fmi2CoSimulation, r->ctl_guid, r->ctl_resources, &cb, fmi2False,
                                fmi2False);
        if (!ctl.c) { say(r, "fmi2Instantiate of the controller failed: %s", sink.last); goto done; }
    }
    CALL(&plant, plant.setup(plant.c, fmi2False, 0.0, r->t0, fmi2False, 0.0), "fmi2SetupExperiment")
    CALL(&plant, plant.enter(plant.c), "fmi2EnterInitializationMode")
    CALL(&plant, plant.set_real(plant.c, r->plant_real_vr, r->n_plant_real, r->plant_real_value), "fmi2SetReal")
    CALL(&plant, plant.set_integer(plant.c, r->plant_int_vr, r->n_plant_int, r->plant_int_value), "fmi2SetInteger")
    CALL(&plant, plant.exit_init(plant.c), "fmi2ExitInitializationMode")
    if (with_ctl) {
        CALL(&ctl, ctl.setup(ctl.c, fmi2False, 0.0, r->t0, fmi2False, 0.0), "fmi2SetupExperiment")
        CALL(&ctl, ctl.enter(ctl.c), "fmi2EnterInitializationMode")
        CALL(&ctl, ctl.set_integer(ctl.c, r->ctl_int_vr, r->n_ctl_int, r->ctl_int_value), "fmi2SetInteger")
        CALL(&ctl, ctl.exit_init(ctl.c), "fmi2ExitInitializationMode")
    }
    double y[64], u[7];            /* the plant's 4 commands and 3 wind components, set in one call */
    unsigned in_vr[7];
    for (int i = 0; i < 4; i++) in_vr[i] = r->plant_act_vr[i];
    for (int i = 0; i < 3; i++) in_vr[4 + i] = r->plant_wind_vr[i];
    for (size_t k = 0; k <= r->n_steps; k++) {
        t = r->t0 + (double)k * r->h;
        if (with_ctl) {
            CALL(&plant, plant.get_real(plant.c, r->plant_obs_vr, r->n_obs, y), "fmi2GetReal")
            CALL(&ctl, ctl.set_real(ctl.c, r->ctl_obs_vr, r->n_obs, y), "fmi2SetReal")
            CALL(&ctl, ctl.do_step(ctl.c, t, r->h, fmi2True), "fmi2DoStep")
            CALL(&ctl, ctl.get_real(ctl.c, r->ctl_act_vr, 4, u), "fmi2GetReal")
            if (r->n_ctl_rec)
                CALL(&ctl, ctl.get_real(ctl.c, r->ctl_rec_vr, r->n_ctl_rec, r->ctl_rec + k * r->ctl_rec_stride),
                     "fmi2GetReal")
        } else {
            memcpy(u, r->fixed, 4 * sizeof(double));
        }
        memcpy(u + 4, r->wind + 3 * k, 3 * sizeof(double));
        CALL(&plant, plant.set_real(plant.c, in_vr, 7, u), "fmi2SetReal")
        if (r->n_rec)
            CALL(&plant, plant.get_real(plant.c, r->plant_rec_vr, r->n_rec, r->rec + k * r->rec_stride), "fmi2GetReal")
        r->rows_done = k + 1;
        if (k < r->n_steps) CALL(&plant, plant.do_step(plant.c, t, r->h, fmi2True), "fmi2DoStep")
    }
    rc = 0;
done:
    fmu_unload(&ctl);
    fmu_unload(&plant);
    return rc;
}
