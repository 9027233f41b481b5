/* A stand-alone FMI 2.0 Co-Simulation importer for the TailSitter FMU binary, used by
 * tests/test_sanitizers.py (ASan + UBSan build of FMU and driver) and tests/test_valgrind.py
 * (release build under valgrind).
 *
 *     driver <path/to/TailSitter.so> [all|orphan-state]
 *
 * Compile with -I <FMU>/sources (the FMU's own generated variables.h: value references, GUID,
 * causalities) and -I fmpy/c-code (fmi2FunctionTypes.h); link with -ldl -lm.
 *
 * `all` flies a 4 s hover/pitch manoeuvre with changing inputs on both solvers (with FMU state
 * get/set/serialize/deserialize and reset replays that must be bitwise identical), then exercises
 * bad calls: NaN/inf inputs, unknown value references, NULL pointers, illegal call orders, bad
 * parameters, bad step sizes and communication points, truncated/corrupted/random serialized
 * states, unknown log categories, calls after terminate, reset, free.  Every fmi2Error must come
 * with a log line, every allocation made through the callbacks must be freed.  Exit status 0 when
 * all checks pass, 1 otherwise (each failure is printed as "FAIL file:line: ...").
 *
 * `orphan-state` frees an instance while an FMU state obtained from it is still alive and exits 1
 * if the FMU did not release that state (fmi2FreeInstance "frees all the allocated memory").
 */
#define _POSIX_C_SOURCE 200809L
#include <dlfcn.h>
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2FunctionTypes.h"
#include "variables.h"

/* ---- the API, resolved with dlsym ----------------------------------------------------------- */

#define API_FUNCTIONS(X)                                                                             \
    X(GetTypesPlatform) X(GetVersion) X(SetDebugLogging) X(Instantiate) X(FreeInstance)               \
    X(SetupExperiment) X(EnterInitializationMode) X(ExitInitializationMode) X(Terminate) X(Reset)     \
    X(GetReal) X(GetInteger) X(GetBoolean) X(GetString) X(SetReal) X(SetInteger) X(SetBoolean)        \
    X(SetString) X(GetFMUstate) X(SetFMUstate) X(FreeFMUstate) X(SerializedFMUstateSize)              \
    X(SerializeFMUstate) X(DeSerializeFMUstate) X(GetDirectionalDerivative)                           \
    X(SetRealInputDerivatives) X(GetRealOutputDerivatives) X(DoStep) X(CancelStep) X(GetStatus)       \
    X(GetRealStatus) X(GetIntegerStatus) X(GetBooleanStatus) X(GetStringStatus)

typedef struct {
#define FIELD(n) fmi2##n##TYPE *n;
    API_FUNCTIONS(FIELD)
#undef FIELD
} Api;

static Api F;

static int load_api(void *h) {
    int missing = 0;
#define LOAD(n)                                                              \
    {                                                                        \
        void *p = dlsym(h, "fmi2" #n);                                       \
        if (!p) { fprintf(stderr, "missing symbol fmi2" #n "\n"); missing++; } \
        memcpy(&F.n, &p, sizeof p);                                          \
    }
    API_FUNCTIONS(LOAD)
#undef LOAD
    return missing;
}

/* ---- callbacks: a logger that counts, allocation counters -------------------------------------- */

static int n_log, n_log_error, verbose;
static char last_log[2048];
static long n_alloc, n_free;

static void logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status, fmi2String category,
                   fmi2String message, ...) {
    (void)env;
    va_list ap;
    va_start(ap, message);
    vsnprintf(last_log, sizeof last_log, message, ap);
    va_end(ap);
    n_log++;
    if (status == fmi2Error) n_log_error++;
    if (verbose) fprintf(stderr, "[%s|%d|%s] %s\n", name ? name : "?", (int)status, category ? category : "?", last_log);
}

static void *cb_alloc(size_t n, size_t size) {
    void *p = calloc(n, size);
    if (p) n_alloc++;
    return p;
}

static void cb_free(void *p) {
    if (p) n_free++;
    free(p);
}

static const fmi2CallbackFunctions CALLBACKS = {logger, cb_alloc, cb_free, NULL, NULL};

/* ---- checks ------------------------------------------------------------------------------------ */

static int failures, checks;

#define CHECK(cond, ...)                                                               \
    do {                                                                               \
        checks++;                                                                      \
        if (!(cond)) {                                                                 \
            failures++;                                                                \
            fprintf(stderr, "FAIL %s:%d: (%s) ", __FILE__, __LINE__, #cond);           \
            fprintf(stderr, __VA_ARGS__);                                              \
            fputc('\n', stderr);                                                       \
        }                                                                              \
    } while (0)

/* The call must return `expected`; an fmi2Error must come with at least one new log line. */
#define EXPECT(expected, call)                                                                     \
    do {                                                                                           \
        int before_ = n_log;                                                                       \
        fmi2Status s_ = (call);                                                                    \
        CHECK(s_ == (expected), "%s returned %d, expected %d (last log: %s)", #call, (int)s_,       \
              (int)(expected), last_log);                                                          \
        if (s_ == fmi2Error) CHECK(n_log > before_, "%s: fmi2Error without a log line", #call);    \
    } while (0)

/* A call on a NULL or foreign component: fmi2Error, and no logger can be reached. */
#define EXPECT_ERR_NOLOG(call)                                                            \
    do {                                                                                  \
        fmi2Status s_ = (call);                                                           \
        CHECK(s_ == fmi2Error, "%s returned %d, expected fmi2Error", #call, (int)s_);    \
    } while (0)

#define OK(call) EXPECT(fmi2OK, call)
#define ERR(call) EXPECT(fmi2Error, call)

/* ---- scenario ---------------------------------------------------------------------------------- */

static fmi2ValueReference OUT_VR[N_REAL];
static size_t N_OUT;
static const double W_HOVER = 715.65; /* rad/s, hover propeller speed of the default vehicle */
static const double H_COMM = 0.01;

static void collect_outputs(void) {
    N_OUT = 0;
    for (int i = 0; i < N_REAL; i++)
        if (REAL_CAUSALITY[i] == CAUSALITY_OUTPUT) OUT_VR[N_OUT++] = (fmi2ValueReference)i;
}

static fmi2Component instantiate(const char *name) {
    fmi2Component c = F.Instantiate(name, fmi2CoSimulation, MODEL_GUID, "file:///nonexistent", &CALLBACKS,
                                    fmi2False, fmi2False);
    CHECK(c != NULL, "fmi2Instantiate(%s) returned NULL (last log: %s)", name, last_log);
    return c;
}

static void initialize(fmi2Component c, int solver) {
    OK(F.SetupExperiment(c, fmi2True, 1e-7, 0.0, fmi2False, 0.0));
    OK(F.EnterInitializationMode(c));
    const fmi2ValueReference ivr[1] = {VR_solver};
    const fmi2Integer iv[1] = {solver};
    OK(F.SetInteger(c, ivr, 1, iv));
    const fmi2ValueReference rvr[2] = {VR_fixed_step, VR_pitch0};
    const fmi2Real rv[2] = {0.002, 1.5707963267948966};
    OK(F.SetReal(c, rvr, 2, rv));
    OK(F.ExitInitializationMode(c));
}

/* Inputs at time t from the outputs y: hover thrust with a small modulation, a PD pitch loop on the
 * elevons tracking a pitch-forward manoeuvre (90 -> 83 -> 72 -> 80 deg), a wind gust. */
static double pitch_ref(double t) { return t < 1.0 ? 1.45 : t < 2.5 ? 1.25 : 1.40; }

static void inputs_at(double t, double pitch, double q, fmi2Real u[7]) {
    const double m = 1.0 + 0.02 * sin(2.0 * t);
    const double d = 0.8 * (pitch - pitch_ref(t)) + 0.15 * q;
    u[0] = -W_HOVER * m;
    u[1] = W_HOVER * m;
    u[2] = d;
    u[3] = d;
    u[4] = t > 2.5 ? 1.5 : 0.0;
    u[5] = t > 3.0 ? -0.5 : 0.0;
    u[6] = 0.0;
}

static int all_finite(const double *v, size_t n) {
    for (size_t i = 0; i < n; i++)
        if (!isfinite(v[i])) return 0;
    return 1;
}

/* Steps from step index k0 to k1 (t = k * H_COMM), writing the final outputs to out. */
static void fly(fmi2Component c, int k0, int k1, double *out) {
    static const fmi2ValueReference in_vr[7] = {VR_omega1, VR_omega2, VR_delta1, VR_delta2,
                                                VR_wind_n, VR_wind_e, VR_wind_d};
    for (int k = k0; k < k1; k++) {
        const double t = k * H_COMM;
        const fmi2ValueReference fb_vr[2] = {VR_pitch, VR_q};
        fmi2Real fb[2], u[7];
        OK(F.GetReal(c, fb_vr, 2, fb));
        inputs_at(t, fb[0], fb[1], u);
        OK(F.SetReal(c, in_vr, 7, u));
        OK(F.DoStep(c, t, H_COMM, fmi2True));
        OK(F.GetReal(c, OUT_VR, N_OUT, out));
        CHECK(all_finite(out, N_OUT), "non-finite output at t = %g", t + H_COMM);
        const fmi2ValueReference qvr[4] = {VR_quat_w, VR_quat_x, VR_quat_y, VR_quat_z};
        fmi2Real q[4];
        OK(F.GetReal(c, qvr, 4, q));
        const double nq = sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]);
        CHECK(fabs(nq - 1.0) < 1e-12, "|q| - 1 = %g at t = %g", nq - 1.0, t + H_COMM);
        fmi2Real last;
        OK(F.GetRealStatus(c, fmi2LastSuccessfulTime, &last));
        CHECK(fabs(last - (t + H_COMM)) < 1e-12, "last successful time %g", last);
    }
}

static double output(const double *out, int vr) {
    for (size_t i = 0; i < N_OUT; i++)
        if (OUT_VR[i] == (fmi2ValueReference)vr) return out[i];
    return NAN;
}

static int same(const double *a, const double *b, size_t n) { return memcmp(a, b, n * sizeof *a) == 0; }

static void scenario(int solver) {
    const int K_MID = 200, K_END = 400; /* 2 s and 4 s */
    double out_a[N_REAL], out_b[N_REAL], out_c[N_REAL], out_d[N_REAL], out_e[N_REAL];
    fmi2Component c = instantiate("flight");
    if (!c) return;
    initialize(c, solver);
    fly(c, 0, K_MID, out_a);
    /* state at 2 s, in memory and serialized */
    fmi2FMUstate st = NULL;
    OK(F.GetFMUstate(c, &st));
    size_t sz = 0;
    OK(F.SerializedFMUstateSize(c, st, &sz));
    CHECK(sz > 0 && sz < 100000, "serialized size %zu", sz);
    fmi2Byte *buf = malloc(sz);
    OK(F.SerializeFMUstate(c, st, buf, sz));
    fly(c, K_MID, K_END, out_a);
    CHECK(output(out_a, VR_pitch) > 0.8 && output(out_a, VR_pitch) < 1.5, "pitch at 4 s: %g", output(out_a, VR_pitch));
    CHECK(fabs(output(out_a, VR_pos_d)) < 5.0, "altitude at 4 s: %g", output(out_a, VR_pos_d));
    /* replay from the in-memory state: bitwise identical */
    OK(F.SetFMUstate(c, st));
    fly(c, K_MID, K_END, out_b);
    CHECK(same(out_a, out_b, N_OUT), "replay after fmi2SetFMUstate differs (solver %d)", solver);
    /* reuse the state record: fmi2GetFMUstate into an existing state */
    OK(F.GetFMUstate(c, &st));
    /* deserialize into a fresh instance and continue there */
    fmi2Component c2 = instantiate("restored");
    if (c2) {
        fmi2FMUstate st2 = NULL;
        OK(F.DeSerializeFMUstate(c2, buf, sz, &st2));
        OK(F.DeSerializeFMUstate(c2, buf, sz, &st2)); /* into an existing record */
        OK(F.SetFMUstate(c2, st2));
        fly(c2, K_MID, K_END, out_c);
        CHECK(same(out_a, out_c, N_OUT), "continuation from deserialized state differs (solver %d)", solver);
        OK(F.FreeFMUstate(c2, &st2));
        CHECK(st2 == NULL, "fmi2FreeFMUstate did not clear the pointer");
        OK(F.FreeFMUstate(c2, &st2)); /* freeing NULL is fine */
        OK(F.Terminate(c2));
        F.FreeInstance(c2);
    }
    /* reset and fly again from the start: bitwise identical */
    OK(F.Reset(c));
    initialize(c, solver);
    fly(c, 0, K_END, out_d);
    CHECK(same(out_a, out_d, N_OUT), "flight after fmi2Reset differs (solver %d)", solver);
    /* a second instance alive at the same time, interleaved with the first */
    fmi2Component c3 = instantiate("interleaved");
    if (c3) {
        OK(F.Reset(c));
        initialize(c, solver);
        initialize(c3, solver);
        for (int k = 0; k < K_END; k += 50) {
            fly(c, k, k + 50, out_d);
            fly(c3, k, k + 50, out_e);
        }
        CHECK(same(out_a, out_d, N_OUT) && same(out_a, out_e, N_OUT), "interleaved instances differ (solver %d)",
              solver);
        OK(F.Terminate(c3));
        F.FreeInstance(c3);
    }
    OK(F.FreeFMUstate(c, &st));
    free(buf);
    OK(F.Terminate(c));
    F.FreeInstance(c);
}

/* ---- bad calls ------------------------------------------------------------------------------- */

static void bad_null_component(void) {
    const fmi2ValueReference vr[1] = {VR_omega1};
    fmi2Real r[1] = {0.0};
    fmi2Integer i[1] = {0};
    fmi2Boolean b[1] = {fmi2False};
    fmi2String s[1] = {NULL};
    fmi2FMUstate st = NULL;
    size_t sz = 0;
    fmi2Byte byte[8] = {0};
    fmi2Status status;
    EXPECT_ERR_NOLOG(F.SetDebugLogging(NULL, fmi2True, 0, NULL));
    EXPECT_ERR_NOLOG(F.SetupExperiment(NULL, fmi2False, 0.0, 0.0, fmi2False, 0.0));
    EXPECT_ERR_NOLOG(F.EnterInitializationMode(NULL));
    EXPECT_ERR_NOLOG(F.ExitInitializationMode(NULL));
    EXPECT_ERR_NOLOG(F.Terminate(NULL));
    EXPECT_ERR_NOLOG(F.Reset(NULL));
    EXPECT_ERR_NOLOG(F.GetReal(NULL, vr, 1, r));
    EXPECT_ERR_NOLOG(F.GetInteger(NULL, vr, 1, i));
    EXPECT_ERR_NOLOG(F.GetBoolean(NULL, vr, 1, b));
    EXPECT_ERR_NOLOG(F.GetString(NULL, vr, 1, s));
    EXPECT_ERR_NOLOG(F.SetReal(NULL, vr, 1, r));
    EXPECT_ERR_NOLOG(F.SetInteger(NULL, vr, 1, i));
    EXPECT_ERR_NOLOG(F.SetBoolean(NULL, vr, 1, b));
    EXPECT_ERR_NOLOG(F.SetString(NULL, vr, 1, s));
    EXPECT_ERR_NOLOG(F.GetFMUstate(NULL, &st));
    EXPECT_ERR_NOLOG(F.SetFMUstate(NULL, st));
    EXPECT_ERR_NOLOG(F.FreeFMUstate(NULL, &st));
    EXPECT_ERR_NOLOG(F.SerializedFMUstateSize(NULL, st, &sz));
    EXPECT_ERR_NOLOG(F.SerializeFMUstate(NULL, st, byte, sizeof byte));
    EXPECT_ERR_NOLOG(F.DeSerializeFMUstate(NULL, byte, sizeof byte, &st));
    EXPECT_ERR_NOLOG(F.GetDirectionalDerivative(NULL, vr, 1, vr, 1, r, r));
    EXPECT_ERR_NOLOG(F.SetRealInputDerivatives(NULL, vr, 1, i, r));
    EXPECT_ERR_NOLOG(F.GetRealOutputDerivatives(NULL, vr, 1, i, r));
    EXPECT_ERR_NOLOG(F.DoStep(NULL, 0.0, 0.01, fmi2True));
    EXPECT_ERR_NOLOG(F.CancelStep(NULL));
    EXPECT_ERR_NOLOG(F.GetStatus(NULL, fmi2DoStepStatus, &status));
    EXPECT_ERR_NOLOG(F.GetRealStatus(NULL, fmi2LastSuccessfulTime, r));
    EXPECT_ERR_NOLOG(F.GetIntegerStatus(NULL, fmi2LastSuccessfulTime, i));
    EXPECT_ERR_NOLOG(F.GetBooleanStatus(NULL, fmi2Terminated, b));
    EXPECT_ERR_NOLOG(F.GetStringStatus(NULL, fmi2PendingStatus, s));
    F.FreeInstance(NULL); /* a no-op */
    /* a pointer that is not an instance of this FMU (a zeroed block) */
    void *foreign = calloc(1, 4096);
    EXPECT_ERR_NOLOG(F.DoStep(foreign, 0.0, 0.01, fmi2True));
    EXPECT_ERR_NOLOG(F.GetReal(foreign, vr, 1, r));
    F.FreeInstance(foreign);
    free(foreign);
}

static void bad_instantiate(void) {
    int before = n_log;
    fmi2Component c = F.Instantiate("x", fmi2CoSimulation, "{not-the-guid}", NULL, &CALLBACKS, fmi2False, fmi2False);
    CHECK(c == NULL && n_log > before, "wrong GUID accepted or not logged");
    c = F.Instantiate("", fmi2CoSimulation, MODEL_GUID, NULL, &CALLBACKS, fmi2False, fmi2False);
    CHECK(c == NULL, "empty instance name accepted");
    c = F.Instantiate(NULL, fmi2CoSimulation, MODEL_GUID, NULL, &CALLBACKS, fmi2False, fmi2False);
    CHECK(c == NULL, "NULL instance name accepted");
    c = F.Instantiate("x", fmi2CoSimulation, NULL, NULL, &CALLBACKS, fmi2False, fmi2False);
    CHECK(c == NULL, "NULL GUID accepted");
    c = F.Instantiate("x", (fmi2Type)7, MODEL_GUID, NULL, &CALLBACKS, fmi2False, fmi2False);
    CHECK(c == NULL, "fmuType 7 accepted");
    /* Model Exchange: accepted once the FMU provides it; either way nothing must break */
    c = F.Instantiate("me", fmi2ModelExchange, MODEL_GUID, NULL, &CALLBACKS, fmi2False, fmi2False);
    if (c) F.FreeInstance(c);
    /* NULL callbacks, and callbacks without a logger or memory functions, are tolerated */
    c = F.Instantiate("nocb", fmi2CoSimulation, MODEL_GUID, NULL, NULL, fmi2False, fmi2True);
    CHECK(c != NULL, "NULL callbacks not tolerated");
    if (c) {
        const fmi2ValueReference vr[1] = {VR_omega1};
        const fmi2Real nan[1] = {NAN};
        CHECK(F.SetReal(c, vr, 1, nan) == fmi2Error, "NaN accepted without logger");
        CHECK(F.DoStep(c, 0.0, 0.1, fmi2True) == fmi2Error, "doStep in instantiated state accepted");
        F.FreeInstance(c);
    }
    const fmi2CallbackFunctions half = {NULL, cb_alloc, NULL, NULL, NULL};
    c = F.Instantiate("half", fmi2CoSimulation, MODEL_GUID, NULL, &half, fmi2False, fmi2False);
    CHECK(c != NULL, "callbacks with only allocateMemory not tolerated");
    if (c) F.FreeInstance(c);
}

static void bad_calls(void) {
    fmi2Component c = instantiate("bad");
    if (!c) return;
    const fmi2ValueReference vr_in[1] = {VR_omega1};
    const fmi2ValueReference vr_out[1] = {VR_pos_n};
    const fmi2ValueReference vr_mass[1] = {VR_mass};
    const fmi2ValueReference vr_solver[1] = {VR_solver};
    const fmi2ValueReference vr_unknown[2] = {VR_omega1, 999999};
    const fmi2ValueReference vr_int_unknown[1] = {INTEGER_VR_BASE + N_INTEGER};   /* past the last integer */
    fmi2Real r[4] = {0};
    fmi2Integer iv[1] = {0};
    fmi2Boolean bv[1];
    fmi2String sv[1];
    fmi2Status status;

    /* illegal orders in the instantiated state */
    ERR(F.DoStep(c, 0.0, 0.01, fmi2True));
    ERR(F.ExitInitializationMode(c));
    ERR(F.Terminate(c));
    ERR(F.GetReal(c, vr_out, 1, r));
    ERR(F.GetRealStatus(c, fmi2LastSuccessfulTime, r));
    /* setup experiment arguments */
    ERR(F.SetupExperiment(c, fmi2True, NAN, 0.0, fmi2False, 0.0));
    ERR(F.SetupExperiment(c, fmi2True, -1.0, 0.0, fmi2False, 0.0));
    ERR(F.SetupExperiment(c, fmi2True, 2.0, 0.0, fmi2False, 0.0));
    ERR(F.SetupExperiment(c, fmi2False, 0.0, INFINITY, fmi2False, 0.0));
    ERR(F.SetupExperiment(c, fmi2False, 0.0, NAN, fmi2False, 0.0));
    OK(F.SetupExperiment(c, fmi2False, 0.0, 0.0, fmi2True, -5.0)); /* a stop time before start is ignored */
    /* debug logging */
    const fmi2String unknown_cat[2] = {"logCalls", "noSuchCategory"};
    const fmi2String null_cat[1] = {NULL};
    const fmi2String all_cat[3] = {"logStatusWarning", "logStatusError", "logCalls"};
    ERR(F.SetDebugLogging(c, fmi2True, 2, unknown_cat));
    ERR(F.SetDebugLogging(c, fmi2True, 1, null_cat));
    ERR(F.SetDebugLogging(c, fmi2True, 3, NULL));
    OK(F.SetDebugLogging(c, fmi2True, 3, all_cat));
    OK(F.SetDebugLogging(c, fmi2False, 0, NULL));
    /* set with bad arguments */
    const fmi2Real bad_values[3] = {NAN, INFINITY, -INFINITY};
    for (int k = 0; k < 3; k++) ERR(F.SetReal(c, vr_in, 1, &bad_values[k]));
    ERR(F.SetReal(c, NULL, 1, r));
    ERR(F.SetReal(c, vr_in, 1, NULL));
    ERR(F.SetReal(c, vr_unknown, 2, r));
    ERR(F.SetReal(c, vr_out, 1, r));
    ERR(F.SetInteger(c, vr_int_unknown, 1, iv));
    ERR(F.SetInteger(c, vr_in, 1, iv));
    ERR(F.SetInteger(c, NULL, 1, iv));
    ERR(F.SetBoolean(c, vr_in, 1, bv));
    ERR(F.SetString(c, vr_in, 1, sv));
    OK(F.SetReal(c, NULL, 0, NULL)); /* nvr = 0 with NULL arrays is a no-op */
    /* init mode: get works, bad parameters make exit fail and can be fixed */
    OK(F.EnterInitializationMode(c));
    ERR(F.EnterInitializationMode(c));
    ERR(F.SetupExperiment(c, fmi2False, 0.0, 0.0, fmi2False, 0.0));
    ERR(F.DoStep(c, 0.0, 0.01, fmi2True));
    OK(F.GetReal(c, vr_out, 1, r));
    ERR(F.GetReal(c, vr_unknown, 2, r));
    ERR(F.GetReal(c, NULL, 1, r));
    ERR(F.GetReal(c, vr_out, 1, NULL));
    ERR(F.GetInteger(c, vr_in, 1, iv));
    ERR(F.GetBoolean(c, vr_in, 1, bv));
    ERR(F.GetString(c, vr_in, 1, sv));
    const fmi2Real neg_mass[1] = {-1.0}, huge_mass[1] = {1e308}, good_mass[1] = {0.438};
    OK(F.SetReal(c, vr_mass, 1, neg_mass));
    ERR(F.ExitInitializationMode(c));
    OK(F.SetReal(c, vr_mass, 1, huge_mass));
    if (F.ExitInitializationMode(c) == fmi2OK) { /* a huge mass may be accepted: no crash either way */
        OK(F.DoStep(c, 0.0, 0.01, fmi2True));
        OK(F.Reset(c));
        OK(F.SetupExperiment(c, fmi2False, 0.0, 0.0, fmi2False, 0.0));
        OK(F.EnterInitializationMode(c));
    }
    const fmi2Integer bad_solver[1] = {7}, good_solver[1] = {1};
    OK(F.SetInteger(c, vr_solver, 1, bad_solver));
    ERR(F.ExitInitializationMode(c));
    OK(F.SetInteger(c, vr_solver, 1, good_solver));
    OK(F.SetReal(c, vr_mass, 1, good_mass));
    OK(F.ExitInitializationMode(c));
    /* step complete: parameters are fixed, bad steps are rejected and change nothing */
    ERR(F.SetReal(c, vr_mass, 1, good_mass));
    ERR(F.SetInteger(c, vr_solver, 1, good_solver));
    ERR(F.ExitInitializationMode(c));
    ERR(F.EnterInitializationMode(c));
    const double bad_h[5] = {0.0, -0.01, NAN, INFINITY, -INFINITY};
    for (int k = 0; k < 5; k++) ERR(F.DoStep(c, 0.0, bad_h[k], fmi2True));
    ERR(F.DoStep(c, 0.5, 0.01, fmi2True));
    ERR(F.DoStep(c, NAN, 0.01, fmi2True));
    ERR(F.DoStep(c, -INFINITY, 0.01, fmi2True));
    ERR(F.DoStep(c, 0.0, 1e308, fmi2True)); /* RK4: too many substeps, refused */
    const fmi2Real wh[2] = {-W_HOVER, W_HOVER};
    const fmi2ValueReference vr_om[2] = {VR_omega1, VR_omega2};
    OK(F.SetReal(c, vr_om, 2, wh));
    OK(F.DoStep(c, 0.0, 0.01, fmi2True));
    ERR(F.DoStep(c, 0.0, 0.01, fmi2True)); /* the FMU is at 0.01 now */
    OK(F.DoStep(c, 0.01, 0.01, fmi2False));
    /* saturation: a warning, once */
    const fmi2Real over[1] = {-1e308};
    OK(F.SetReal(c, vr_in, 1, over));
    OK(F.DoStep(c, 0.02, 0.01, fmi2True));
    OK(F.SetReal(c, vr_om, 2, wh));
    OK(F.GetReal(c, vr_out, 1, r));
    CHECK(isfinite(r[0]), "pos_n not finite after a saturated input");
    /* unsupported functions and status queries */
    fmi2Integer order[1] = {1};
    ERR(F.SetRealInputDerivatives(c, vr_in, 1, order, r));
    ERR(F.GetRealOutputDerivatives(c, vr_out, 1, order, r));
    ERR(F.CancelStep(c));
    EXPECT(fmi2Discard, F.GetStatus(c, fmi2DoStepStatus, &status));
    ERR(F.GetRealStatus(c, fmi2DoStepStatus, r));
    ERR(F.GetRealStatus(c, fmi2LastSuccessfulTime, NULL));
    EXPECT(fmi2Discard, F.GetIntegerStatus(c, fmi2LastSuccessfulTime, iv));
    OK(F.GetBooleanStatus(c, fmi2Terminated, bv));
    CHECK(bv[0] == fmi2False, "terminated status");
    EXPECT(fmi2Discard, F.GetBooleanStatus(c, fmi2DoStepStatus, bv));
    ERR(F.GetBooleanStatus(c, fmi2Terminated, NULL));
    EXPECT(fmi2Discard, F.GetStringStatus(c, fmi2PendingStatus, sv));
    /* FMU state: NULL pointers, foreign data, bad buffers */
    fmi2FMUstate st = NULL;
    ERR(F.GetFMUstate(c, NULL));
    ERR(F.SetFMUstate(c, NULL));
    ERR(F.FreeFMUstate(c, NULL));
    OK(F.GetFMUstate(c, &st));
    size_t sz = 0;
    ERR(F.SerializedFMUstateSize(c, st, NULL));
    ERR(F.SerializedFMUstateSize(c, NULL, &sz));
    OK(F.SerializedFMUstateSize(c, st, &sz));
    unsigned char *buf = malloc(sz + 16), *bad = malloc(sz + 16);
    ERR(F.SerializeFMUstate(c, st, (fmi2Byte *)buf, sz - 1));
    ERR(F.SerializeFMUstate(c, st, NULL, sz));
    ERR(F.SerializeFMUstate(c, NULL, (fmi2Byte *)buf, sz));
    OK(F.SerializeFMUstate(c, st, (fmi2Byte *)buf, sz + 16)); /* a larger buffer is fine */
    fmi2FMUstate st2 = NULL;
    ERR(F.DeSerializeFMUstate(c, (fmi2Byte *)buf, sz - 1, &st2)); /* truncated */
    ERR(F.DeSerializeFMUstate(c, (fmi2Byte *)buf, sz + 1, &st2)); /* trailing garbage */
    ERR(F.DeSerializeFMUstate(c, (fmi2Byte *)buf, 0, &st2));
    ERR(F.DeSerializeFMUstate(c, NULL, sz, &st2));
    ERR(F.DeSerializeFMUstate(c, (fmi2Byte *)buf, sz, NULL));
    CHECK(st2 == NULL, "a rejected deserialization produced a state");
    for (size_t k = 0; k < sz; k += 7) { /* every 7th byte flipped in turn: the checksum catches it */
        memcpy(bad, buf, sz);
        bad[k] ^= 0x5a;
        ERR(F.DeSerializeFMUstate(c, (fmi2Byte *)bad, sz, &st2));
    }
    srand(12345);
    for (int k = 0; k < 50; k++) { /* random bytes, with and without a valid tag */
        for (size_t j = 0; j < sz; j++) bad[j] = (unsigned char)(rand() & 0xff);
        if (k % 2) memcpy(bad, buf, 8);
        ERR(F.DeSerializeFMUstate(c, (fmi2Byte *)bad, sz, &st2));
    }
    CHECK(st2 == NULL, "a rejected deserialization produced a state");
    /* a foreign pointer where an existing state record is expected */
    void *foreign = calloc(1, 4096);
    fmi2FMUstate fst = foreign;
    ERR(F.SetFMUstate(c, fst));
    ERR(F.GetFMUstate(c, &fst));
    ERR(F.FreeFMUstate(c, &fst));
    ERR(F.DeSerializeFMUstate(c, (fmi2Byte *)buf, sz, &fst));
    ERR(F.SerializedFMUstateSize(c, fst, &sz));
    free(foreign);
    OK(F.DeSerializeFMUstate(c, (fmi2Byte *)buf, sz, &st2));
    OK(F.SetFMUstate(c, st2));
    OK(F.FreeFMUstate(c, &st2));
    /* directional derivatives: either provided (ME work) or a logged error; no crash either way */
    const fmi2ValueReference unk[1] = {VR_pos_n}, kn[1] = {VR_omega1};
    const fmi2Real dv[1] = {1.0};
    fmi2Real dz[1] = {0.0};
    (void)F.GetDirectionalDerivative(c, unk, 1, kn, 1, dv, dz);
    /* terminate: then only get, reset, free, state functions */
    OK(F.Terminate(c));
    ERR(F.Terminate(c));
    ERR(F.DoStep(c, 0.03, 0.01, fmi2True));
    ERR(F.SetReal(c, vr_om, 2, wh));
    ERR(F.EnterInitializationMode(c));
    ERR(F.SetupExperiment(c, fmi2False, 0.0, 0.0, fmi2False, 0.0));
    OK(F.GetReal(c, vr_out, 1, r));
    CHECK(isfinite(r[0]), "output not finite after terminate");
    OK(F.SetFMUstate(c, st)); /* back to step complete, at t = 0.03 */
    OK(F.DoStep(c, 0.03, 0.01, fmi2True));
    OK(F.FreeFMUstate(c, &st));
    /* logCalls on: every call logs; nothing else changes */
    const fmi2String calls_cat[1] = {"logCalls"};
    OK(F.SetDebugLogging(c, fmi2True, 1, calls_cat));
    int before = n_log;
    OK(F.GetReal(c, vr_out, 1, r));
    CHECK(n_log > before, "logCalls did not log");
    OK(F.Reset(c));
    OK(F.Reset(c));
    initialize(c, 0);
    OK(F.DoStep(c, 0.0, 0.05, fmi2True));
    free(buf);
    free(bad);
    F.FreeInstance(c); /* without fmi2Terminate: must still free everything */
}

static int orphan_state(void) {
    long a0 = n_alloc, f0 = n_free;
    fmi2Component c = instantiate("orphan");
    if (!c) return 1;
    initialize(c, 0);
    fmi2FMUstate st = NULL;
    OK(F.GetFMUstate(c, &st));
    F.FreeInstance(c);
    long leaked = (n_alloc - a0) - (n_free - f0);
    printf("orphan-state: %ld allocation(s) not released by fmi2FreeInstance\n", leaked);
    if (leaked) { /* give it back ourselves so that leak checkers report only the FMU's own leaks */
        cb_free(st);
        return 1;
    }
    return 0;
}

int main(int argc, char **argv) {
    if (argc < 2) {
        fprintf(stderr, "usage: %s <TailSitter.so> [all|orphan-state]\n", argv[0]);
        return 2;
    }
    const char *mode = argc > 2 ? argv[2] : "all";
    verbose = getenv("DRIVER_VERBOSE") != NULL;
    void *h = dlopen(argv[1], RTLD_NOW | RTLD_LOCAL);
    if (!h) {
        fprintf(stderr, "dlopen: %s\n", dlerror());
        return 2;
    }
    if (load_api(h)) return 2;
    CHECK(strcmp(F.GetVersion(), "2.0") == 0, "fmi2GetVersion = %s", F.GetVersion());
    CHECK(strcmp(F.GetTypesPlatform(), "default") == 0, "fmi2GetTypesPlatform = %s", F.GetTypesPlatform());
    collect_outputs();
    int rc = 0;
    if (strcmp(mode, "orphan-state") == 0) {
        rc = orphan_state();
    } else {
        scenario(0);
        scenario(1);
        bad_null_component();
        bad_instantiate();
        bad_calls();
        CHECK(n_alloc == n_free, "%ld allocations through the callbacks, %ld frees", n_alloc, n_free);
        printf("driver: %d checks, %d failures, %d log lines (%d errors), %ld allocations / %ld frees\n", checks,
               failures, n_log, n_log_error, n_alloc, n_free);
        rc = failures ? 1 : 0;
    }
    dlclose(h);
    return rc;
}
