/* A C importer of the controller FMU (tests/test_controller_c.py): built with the sanitizers against
 * a sanitized controller binary, run under valgrind against the release one, cross-compiled with
 * mingw and run under wine against the win64 DLLs.  It includes fmu_src/cosim_loop.c, the compiled
 * master of the closed loop.
 *
 *   ctl_driver fly PLANT_LIB CTL_LIB RESOURCE_URI GUID_PLANT GUID_CTL SECONDS
 *       the closed loop from the TailSitter's hover (profile 1 = transition of the default design):
 *       prints every 10th row "t pos_n pos_d airspeed omega1 delta1" with %.17g
 *   ctl_driver bad CTL_LIB RESOURCE_DIR GUID_CTL
 *       bad calls and bad data files; prints "N failures" (0 expected)
 */
#include "../../fmu_src/cosim_loop.c"

#include <math.h>

static int failures = 0;
#define EXPECT(cond, what)                                              \
    do {                                                                \
        if (!(cond)) { printf("FAIL: %s (line %d)\n", what, __LINE__); failures++; } \
    } while (0)

static void quiet(fmi2ComponentEnvironment env, fmi2String instance, fmi2Status status, fmi2String category,
                  fmi2String message, ...) {
    (void)env; (void)instance; (void)status; (void)category; (void)message;
}

static int fly(int argc, char **argv) {
    if (argc < 8) return 2;
    const double h = 0.01;
    const size_t n = (size_t)(atof(argv[7]) / h + 0.5);
    /* value references of both FMUs' variable tables (asserted by the test against the modelDescriptions) */
    static const unsigned plant_obs[16] = {7, 8, 9, 13, 14, 15, 16, 17, 18, 19, 20, 21, 22, 26, 27, 28};
    static const unsigned ctl_obs[16] = {0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15};
    static const unsigned ctl_act[4] = {27, 28, 29, 30}, plant_act[4] = {0, 1, 2, 3}, plant_wind[3] = {4, 5, 6};
    static const unsigned rec_vr[4] = {7, 9, 26, 0};   /* pos_n, pos_d, airspeed, omega1 (plant) */
    static const unsigned ctl_rec_vr[1] = {29};         /* delta1 (controller) */
    double *wind = (double *)calloc(3 * (n + 1), sizeof(double));
    double *rec = (double *)calloc(4 * (n + 1), sizeof(double)), *crec = (double *)calloc(n + 1, sizeof(double));
    static const unsigned ivr[1] = {1000};   /* the controller's profile */
    static const int ival[1] = {1};
    static const unsigned pvr[2] = {39, 47};   /* pos_d0, pitch0 */
    const double pval[2] = {-50.0, 1.5707963267948966};
    char err[1024];
    TslRun r;
    memset(&r, 0, sizeof r);
    r.plant_library = argv[2]; r.ctl_library = argv[3];
    r.plant_resources = argv[4]; r.ctl_resources = argv[4];
    r.plant_guid = argv[5]; r.ctl_guid = argv[6];
    r.n_plant_real = 2; r.plant_real_vr = pvr; r.plant_real_value = pval;
    r.n_ctl_int = 1; r.ctl_int_vr = ivr; r.ctl_int_value = ival;
    r.t0 = 0.0; r.h = h; r.n_steps = n;
    r.n_obs = 16; r.plant_obs_vr = plant_obs; r.ctl_obs_vr = ctl_obs;
    r.ctl_act_vr = ctl_act; r.plant_act_vr = plant_act; r.plant_wind_vr = plant_wind; r.wind = wind;
    r.n_rec = 4; r.plant_rec_vr = rec_vr; r.rec = rec; r.rec_stride = 4;
    r.n_ctl_rec = 1; r.ctl_rec_vr = ctl_rec_vr; r.ctl_rec = crec; r.ctl_rec_stride = 1;
    r.error = err; r.error_len = sizeof err;
    const int rc = tsl_run(&r);
    if (rc != 0) printf("error: %s\n", err);
    for (size_t k = 0; k < r.rows_done; k += 10)
        printf("%.17g %.17g %.17g %.17g %.17g %.17g\n", (double)k * h, rec[4 * k], rec[4 * k + 1], rec[4 * k + 2],
               rec[4 * k + 3], crec[k]);
    free(wind); free(rec); free(crec);
    return rc;
}

static int bad(int argc, char **argv) {
    if (argc < 5) return 2;
    Fmu f;
    TslRun dummy;
    memset(&dummy, 0, sizeof dummy);
    char e[256];
    dummy.error = e; dummy.error_len = sizeof e;
    if (load(&dummy, &f, argv[2], "controller")) { printf("cannot load: %s\n", e); return 2; }
    fmi2CallbackFunctions cb = {quiet, calloc, free, NULL, NULL};
    const char *uri = argv[3], *guid = argv[4];
    /* refused instantiations: no resources, a missing directory, a wrong GUID */
    EXPECT(f.instantiate("c", fmi2CoSimulation, guid, NULL, &cb, 0, 0) == NULL, "no resource location");
    EXPECT(f.instantiate("c", fmi2CoSimulation, guid, "file:///nonexistent/dir/", &cb, 0, 0) == NULL, "missing data");
    EXPECT(f.instantiate("c", fmi2CoSimulation, "{bad}", uri, &cb, 0, 0) == NULL, "wrong GUID");
    EXPECT(f.instantiate("c", fmi2ModelExchange, guid, uri, &cb, 0, 0) == NULL, "Model Exchange");
    fmi2Component c = f.instantiate("c", fmi2CoSimulation, guid, uri, &cb, 0, 0);
    EXPECT(c != NULL, "instantiate");
    if (!c) { printf("%d failures\n", failures + 1); return 1; }
    const unsigned vr_in = 0, vr_out = 27, vr_profile = 1000, vr_unknown = 999999;
    double v = NAN, out = 0.0;
    int bad_profile = 77, one = 1;
    EXPECT(f.setup(c, fmi2False, 0.0, 0.0, fmi2False, 0.0) == fmi2OK, "setup");
    EXPECT(f.enter(c) == fmi2OK, "enter");
    EXPECT(f.set_real(c, &vr_in, 1, &v) == fmi2Error, "NaN input refused");
    v = 1.0;
    EXPECT(f.set_real(c, &vr_out, 1, &v) == fmi2Error, "an output cannot be set");
    EXPECT(f.set_real(c, &vr_unknown, 1, &v) == fmi2Error, "unknown vr");
    EXPECT(f.set_real(c, NULL, 1, &v) == fmi2Error, "NULL vr");
    EXPECT(f.set_integer(c, &vr_profile, 1, &bad_profile) == fmi2OK, "profile stored");
    EXPECT(f.exit_init(c) == fmi2Error, "profile 77 refused at exit");
    EXPECT(f.set_integer(c, &vr_profile, 1, &one) == fmi2OK, "profile fixed");
    EXPECT(f.exit_init(c) == fmi2OK, "exit after the fix");
    EXPECT(f.do_step(c, 0.0, -1.0, fmi2True) == fmi2Error, "negative step");
    EXPECT(f.do_step(c, 5.0, 0.01, fmi2True) == fmi2Error, "wrong communication point");
    /* a zero quaternion cannot be flown: the step fails, the state is kept, the next good step works */
    const unsigned q[4] = {9, 10, 11, 12};
    const double zero[4] = {0, 0, 0, 0}, unit[4] = {0.70710678118654757, 0, 0.70710678118654757, 0};
    EXPECT(f.set_real(c, q, 4, zero) == fmi2OK, "zero quaternion stored");
    EXPECT(f.do_step(c, 0.0, 0.01, fmi2True) == fmi2Error, "zero quaternion refused");
    EXPECT(f.set_real(c, q, 4, unit) == fmi2OK, "quaternion");
    for (int k = 0; k < 50; k++) EXPECT(f.do_step(c, 0.01 * k, 0.01, fmi2True) == fmi2OK, "step");
    EXPECT(f.get_real(c, &vr_out, 1, &out) == fmi2OK && isfinite(out) && out < 0.0, "omega1 < 0");
    /* FMU state: get, serialize, corrupt, deserialize, set, free */
    fmi2GetFMUstateTYPE *get_state = (fmi2GetFMUstateTYPE *)(size_t)lib_sym(f.lib, "fmi2GetFMUstate");
    fmi2SetFMUstateTYPE *set_state = (fmi2SetFMUstateTYPE *)(size_t)lib_sym(f.lib, "fmi2SetFMUstate");
    fmi2FreeFMUstateTYPE *free_state = (fmi2FreeFMUstateTYPE *)(size_t)lib_sym(f.lib, "fmi2FreeFMUstate");
    fmi2SerializedFMUstateSizeTYPE *ser_size = (fmi2SerializedFMUstateSizeTYPE *)(size_t)lib_sym(f.lib, "fmi2SerializedFMUstateSize");
    fmi2SerializeFMUstateTYPE *ser = (fmi2SerializeFMUstateTYPE *)(size_t)lib_sym(f.lib, "fmi2SerializeFMUstate");
    fmi2DeSerializeFMUstateTYPE *deser = (fmi2DeSerializeFMUstateTYPE *)(size_t)lib_sym(f.lib, "fmi2DeSerializeFMUstate");
    fmi2FMUstate s = NULL, s2 = NULL;
    size_t size = 0;
    EXPECT(get_state(c, &s) == fmi2OK && s, "get state");
    EXPECT(ser_size(c, s, &size) == fmi2OK && size > 0, "state size");
    fmi2Byte *buf = (fmi2Byte *)malloc(size);
    EXPECT(ser(c, s, buf, size) == fmi2OK, "serialize");
    double before = 0.0, after = 0.0;
    EXPECT(f.do_step(c, 0.5, 0.01, fmi2True) == fmi2OK && f.get_real(c, &vr_out, 1, &before) == fmi2OK, "step on");
    EXPECT(deser(c, buf, size, &s2) == fmi2OK && set_state(c, s2) == fmi2OK, "deserialize and set");
    EXPECT(f.do_step(c, 0.5, 0.01, fmi2True) == fmi2OK && f.get_real(c, &vr_out, 1, &after) == fmi2OK, "step again");
    EXPECT(before == after, "a restored state continues bitwise");
    buf[size / 2] ^= 0x10;
    fmi2FMUstate s3 = NULL;
    EXPECT(deser(c, buf, size, &s3) == fmi2Error && s3 == NULL, "corrupted state refused");
    EXPECT(deser(c, buf, size - 3, &s3) == fmi2Error, "truncated state refused");
    free(buf);
    EXPECT(free_state(c, &s) == fmi2OK && free_state(c, &s2) == fmi2OK, "free states");
    fmi2FMUstate leaked = NULL;
    EXPECT(get_state(c, &leaked) == fmi2OK, "a state left for fmi2FreeInstance to free");
    fmi2ResetTYPE *rst = (fmi2ResetTYPE *)(size_t)lib_sym(f.lib, "fmi2Reset");
    EXPECT(rst(c) == fmi2OK, "reset");
    EXPECT(f.terminate(c) == fmi2Error, "terminate is not allowed right after reset (instantiated)");
    EXPECT(f.setup(c, fmi2False, 0.0, 0.0, fmi2False, 0.0) == fmi2OK && f.enter(c) == fmi2OK &&
           f.exit_init(c) == fmi2OK && f.do_step(c, 0.0, 0.01, fmi2True) == fmi2OK, "a second run after reset");
    EXPECT(f.terminate(c) == fmi2OK, "terminate");
    f.free_instance(c);
    f.c = NULL;
    fmu_unload(&f);
    printf("%d failures\n", failures);
    return failures != 0;
}

int main(int argc, char **argv) {
    if (argc >= 2 && strcmp(argv[1], "fly") == 0) return fly(argc, argv);
    if (argc >= 2 && strcmp(argv[1], "bad") == 0) return bad(argc, argv);
    fprintf(stderr, "usage: ctl_driver fly|bad ...\n");
    return 2;
}
