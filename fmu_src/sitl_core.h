/* What the two SITL bridges share (sitl_bridge.c: ArduPilot's JSON over UDP; sitl_px4.c: PX4's
 * simulator_mavlink over TCP): the FMU instance with its start values, the mixer from an autopilot's
 * outputs to the model's inputs omega1 omega2 delta1 delta2, the wind table, one step, and the
 * recording of every output and input.  Header-only (static functions), included by each bridge.
 * Nothing is allocated per step. */
#ifndef SITL_CORE_H
#define SITL_CORE_H

#include "loop_fmu.h"

#include <math.h>
#include <stdint.h>

#ifdef _WIN32
#include <windows.h>
#else
#include <time.h>
#endif

#define CORE_N_INPUTS 7    /* omega1 omega2 delta1 delta2 wind_n wind_e wind_d */
#define CORE_MAX_OUT 32

typedef struct {
    /* the FMU: its FMI 2.0 binary, GUID and resource location; start values */
    const char *library, *guid, *resources;
    size_t n_real; const unsigned *real_vr; const double *real_value;
    size_t n_int; const unsigned *int_vr; const int *int_value;
    const unsigned *input_vr;     /* CORE_N_INPUTS */
    size_t n_out; const unsigned *out_vr;   /* read after every step into Core.y (at most CORE_MAX_OUT) */
    /* the mixer, per model input omega1 omega2 delta1 delta2: input = gain (value - zero), clamped to
     * [lo, hi]; a value outside [accept_lo, accept_hi] (or not a number) is refused */
    int channel[4];               /* 0-based output of the autopilot */
    double zero[4], gain[4], lo[4], hi[4];
    double accept_lo[4], accept_hi[4];
    /* the wind: rows (wind_n, wind_e, wind_d) at t = k wind_dt, linear in between, held after the last */
    size_t n_wind; double wind_dt; const double *wind;
    /* recording: every rec_every-th step, the n_rec values rec_vr (after time) into rec, rec_capacity rows */
    size_t n_rec; const unsigned *rec_vr; double *rec; size_t rec_capacity; int rec_every;
} CoreConfig;

typedef struct {
    CoreConfig cfg;
    Fmu fmu;
    LogSink sink;
    fmi2CallbackFunctions cb;
    double t;                     /* simulated time of the FMU */
    uint64_t steps, fmu_ns;
    uint64_t since_rec;
    size_t rows;                  /* rows recorded since core_rows_reset */
    double u[CORE_N_INPUTS];      /* the inputs of the last step */
    double y[CORE_MAX_OUT];       /* cfg.out_vr after the last step (or the instantiation) */
    char *error;                  /* the bridge's error buffer */
    size_t error_len;
} Core;

static int core_fail(Core *c, const char *fmt, ...)
#if defined(__GNUC__) && !defined(_WIN32)
    __attribute__((format(printf, 2, 3)))
#endif
    ;
static int core_fail(Core *c, const char *fmt, ...) {
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(c->error, c->error_len, fmt, ap);
    va_end(ap);
    return -1;
}

static uint64_t core_now_ns(void) {
#ifdef _WIN32
    LARGE_INTEGER f, q;
    QueryPerformanceFrequency(&f);
    QueryPerformanceCounter(&q);
    return (uint64_t)((double)q.QuadPart * 1e9 / (double)f.QuadPart);
#else
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (uint64_t)ts.tv_sec * 1000000000u + (uint64_t)ts.tv_nsec;
#endif
}

/* The CPU time this thread has used (ns): what a bridge costs, whatever the other side does meanwhile (a send
 * on the loopback can run the peer's wake-up, or the peer itself on a shared core, inside the call). */
static uint64_t core_thread_cpu_ns(void) {
#ifdef _WIN32
    FILETIME created, ended, kernel, user;
    if (!GetThreadTimes(GetCurrentThread(), &created, &ended, &kernel, &user)) return 0;
    uint64_t k = ((uint64_t)kernel.dwHighDateTime << 32) | kernel.dwLowDateTime;
    uint64_t u = ((uint64_t)user.dwHighDateTime << 32) | user.dwLowDateTime;
    return (k + u) * 100u;
#else
    struct timespec ts;
    if (clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts) != 0) return 0;
    return (uint64_t)ts.tv_sec * 1000000000u + (uint64_t)ts.tv_nsec;
#endif
}

static const char *core_last(const Core *c) { return c->sink.last[0] ? c->sink.last : "no log message"; }

/* The outputs cfg.out_vr into c->y, each finite (0, or -1 with the reason). */
static int core_read(Core *c) {
    const CoreConfig *k = &c->cfg;
    if (!k->n_out) return 0;
    if (c->fmu.get_real(c->fmu.c, k->out_vr, k->n_out, c->y) > fmi2Warning)
        return core_fail(c, "fmi2GetReal of the sensor outputs failed at t = %.6f s: %s", c->t, core_last(c));
    for (size_t i = 0; i < k->n_out; i++)
        if (!isfinite(c->y[i])) return core_fail(c, "sensor output %u is not finite at t = %.6f s", (unsigned)i, c->t);
    return 0;
}

/* A fresh instance with the start values, initialised at t = 0, its outputs read (0, or -1). */
static int core_instantiate(Core *c) {
    const CoreConfig *k = &c->cfg;
    fmu_free_instance(&c->fmu);
    c->sink.last[0] = '\0';
    c->fmu.c = c->fmu.instantiate("TailSitter", fmi2CoSimulation, k->guid, k->resources, &c->cb, fmi2False, fmi2False);
    if (!c->fmu.c) return core_fail(c, "fmi2Instantiate failed: %s", core_last(c));
#define CORE_INIT(expr, name) \
    if ((expr) > fmi2Warning) return core_fail(c, "%s failed: %s", name, core_last(c));
    CORE_INIT(c->fmu.setup(c->fmu.c, fmi2False, 0.0, 0.0, fmi2False, 0.0), "fmi2SetupExperiment")
    CORE_INIT(c->fmu.enter(c->fmu.c), "fmi2EnterInitializationMode")
    if (k->n_real) CORE_INIT(c->fmu.set_real(c->fmu.c, k->real_vr, k->n_real, k->real_value), "fmi2SetReal")
    if (k->n_int) CORE_INIT(c->fmu.set_integer(c->fmu.c, k->int_vr, k->n_int, k->int_value), "fmi2SetInteger")
    CORE_INIT(c->fmu.exit_init(c->fmu.c), "fmi2ExitInitializationMode")
#undef CORE_INIT
    c->t = 0.0;
    c->since_rec = 0;
    memset(c->u, 0, sizeof c->u);
    return core_read(c);
}

/* Loads the FMU and instantiates it (0, or -1 with the reason in err). */
static int core_open(Core *c, const CoreConfig *cfg, char *err, size_t err_len) {
    memset(c, 0, sizeof *c);
    c->cfg = *cfg;
    c->error = err;
    c->error_len = err_len;
    c->cb.logger = loop_logger;
    c->cb.allocateMemory = calloc;
    c->cb.freeMemory = free;
    c->cb.componentEnvironment = &c->sink;
    if (cfg->n_out > CORE_MAX_OUT) return core_fail(c, "%u sensor outputs, at most %d", (unsigned)cfg->n_out, CORE_MAX_OUT);
    for (int i = 0; i < 4; i++)
        if (cfg->channel[i] < 0 || cfg->channel[i] >= 32)
            return core_fail(c, "mixer channel %d is not an output 1..32", cfg->channel[i] + 1);
    if (fmu_load(&c->fmu, cfg->library, "TailSitter", err, err_len)) return -1;
    return core_instantiate(c);
}

static void core_close(Core *c) { fmu_unload(&c->fmu); }

/* The model inputs of the autopilot's outputs values[0..n) (0), or the index of the first model input
 * whose output is missing (-2 - i: the caller names it) or out of the accepted range (-100 - i). */
static int core_mix(Core *c, const double *values, int n) {
    const CoreConfig *k = &c->cfg;
    double u[4];
    for (int i = 0; i < 4; i++) {
        int ch = k->channel[i];
        if (ch >= n) return -2 - i;
        double v = values[ch];
        if (!(v >= k->accept_lo[i] && v <= k->accept_hi[i])) return -100 - i;
        double x = k->gain[i] * (v - k->zero[i]);
        u[i] = x < k->lo[i] ? k->lo[i] : (x > k->hi[i] ? k->hi[i] : x);
    }
    memcpy(c->u, u, sizeof u);
    return 0;
}

static void core_wind_at(const CoreConfig *k, double t, double w[3]) {
    w[0] = w[1] = w[2] = 0.0;
    if (!k->n_wind) return;
    double x = k->wind_dt > 0.0 ? t / k->wind_dt : 0.0;
    if (!(x > 0.0)) x = 0.0;
    size_t i = (size_t)x;
    if (i + 1 >= k->n_wind) {
        memcpy(w, k->wind + 3 * (k->n_wind - 1), 3 * sizeof(double));
        return;
    }
    double f = x - (double)i;
    for (int j = 0; j < 3; j++) w[j] = (1.0 - f) * k->wind[3 * i + j] + f * k->wind[3 * (i + 1) + j];
}

static int core_record(Core *c) {
    const CoreConfig *k = &c->cfg;
    if (!k->n_rec || !k->rec || c->rows >= k->rec_capacity) return 0;
    double *row = k->rec + c->rows * (k->n_rec + 1);
    row[0] = c->t;
    if (c->fmu.get_real(c->fmu.c, k->rec_vr, k->n_rec, row + 1) > fmi2Warning)
        return core_fail(c, "fmi2GetReal of the recorded variables failed at t = %.6f s: %s", c->t, core_last(c));
    c->rows++;
    return 0;
}

/* Is the recording buffer full (the chunk must end before the next step)? */
static int core_rows_full(const Core *c) { return c->cfg.n_rec && c->rows >= c->cfg.rec_capacity; }

/* One step of dt from c->t with the mixed inputs and the wind at c->t, the outputs read, every
 * rec_every-th step recorded (0, or -1 with the reason). */
static int core_step(Core *c, double dt) {
    const CoreConfig *k = &c->cfg;
    uint64_t t0 = core_now_ns();
    core_wind_at(k, c->t, c->u + 4);
    if (c->fmu.set_real(c->fmu.c, k->input_vr, CORE_N_INPUTS, c->u) > fmi2Warning)
        return core_fail(c, "fmi2SetReal of the inputs failed at t = %.6f s: %s", c->t, core_last(c));
    if (c->fmu.do_step(c->fmu.c, c->t, dt, fmi2True) > fmi2Warning)
        return core_fail(c, "fmi2DoStep(t = %.6f s, h = %g s) failed: %s", c->t, dt, core_last(c));
    c->steps++;
    c->t += dt;
    if (core_read(c)) return -1;
    c->fmu_ns += core_now_ns() - t0;
    if (++c->since_rec >= (uint64_t)(k->rec_every > 0 ? k->rec_every : 1)) {
        c->since_rec = 0;
        if (core_record(c)) return -1;
    }
    return 0;
}

#endif
