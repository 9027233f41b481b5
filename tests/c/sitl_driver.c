/* The ArduPilot SITL bridge (fmu_src/sitl_bridge.c) from C, for the sanitizers and valgrind
 * (tests/test_sitl_c.py): it plays ArduPilot's side of the JSON protocol in the same process (the
 * packets are queued on the bridge's socket before each tss_serve call) and checks the answers.
 *
 *   sitl_driver LIB GUID RESOURCE_URI PORT INPUT_VRS SENSOR_VRS RECORD_VRS
 *       (VRS: comma-separated value references: 7 inputs, 17 sensors, any number recorded)
 *   prints "N failures" (0 expected)
 */
#include "../../fmu_src/sitl_bridge.c"
#include "driver_args.h"

static int failures = 0;
#define EXPECT(cond, what)                                                            \
    do {                                                                              \
        if (!(cond)) { printf("FAIL: %s (line %d)\n", what, __LINE__); failures++; } \
    } while (0)

static void packet(unsigned char *p, unsigned magic, unsigned rate, uint32_t frame, const uint16_t *pwm, int n) {
    p[0] = (unsigned char)(magic & 0xff); p[1] = (unsigned char)(magic >> 8);
    p[2] = (unsigned char)(rate & 0xff); p[3] = (unsigned char)(rate >> 8);
    for (int i = 0; i < 4; i++) p[4 + i] = (unsigned char)(frame >> (8 * i));
    for (int i = 0; i < n; i++) { p[8 + 2 * i] = (unsigned char)(pwm[i] & 0xff); p[9 + 2 * i] = (unsigned char)(pwm[i] >> 8); }
}

static int client(int port, struct sockaddr_in *to) {
    int s = socket(AF_INET, SOCK_DGRAM, 0);
    memset(to, 0, sizeof *to);
    to->sin_family = AF_INET;
    to->sin_port = htons((unsigned short)port);
    inet_pton(AF_INET, "127.0.0.1", &to->sin_addr);
    return s;
}

/* sends frames first .. first + n - 1, serves them, reads the n replies; the number of replies read */
static int exchange(Bridge *b, int s, struct sockaddr_in *to, uint32_t first, int n, const uint16_t *pwm, TssStatus *st,
                    char *last, size_t last_len) {
    unsigned char p[TSS_SIZE16];
    for (int k = 0; k < n; k++) {
        packet(p, TSS_MAGIC16, 1200, first + (uint32_t)k, pwm, 16);
        sendto(s, (const char *)p, sizeof p, 0, (struct sockaddr *)to, sizeof *to);
    }
    int rc = tss_serve(b, b->core.t + n / 1200.0 - 1e-9, 2.0, 0.0, st);
    if (rc != TSS_CHUNK_DONE && rc != TSS_RESTARTED) return -rc - 10;
    int got = 0;
    for (int k = 0; k < n; k++) {
        struct pollfd pfd = {s, POLLIN, 0};
        if (poll(&pfd, 1, 1000) != 1) break;
        int m = (int)recv(s, last, last_len - 1, 0);
        if (m <= 0) break;
        last[m] = '\0';
        got++;
    }
    return got;
}

int main(int argc, char **argv) {
    if (argc < 8) {
        fprintf(stderr, "usage: sitl_driver LIB GUID RESOURCE_URI PORT INPUT_VRS SENSOR_VRS RECORD_VRS\n");
        return 2;
    }
    unsigned in_vr[CORE_N_INPUTS], sensor_vr[TSS_N_SENSORS], rec_vr[128];
    EXPECT(parse_vrs(argv[5], in_vr, CORE_N_INPUTS) == CORE_N_INPUTS, "7 input value references");
    EXPECT(parse_vrs(argv[6], sensor_vr, TSS_N_SENSORS) == TSS_N_SENSORS, "17 sensor value references");
    size_t n_rec = parse_vrs(argv[7], rec_vr, 128);
    double *rec = (double *)calloc(64 * (n_rec + 1), sizeof(double));
    double wind[6] = {0, 0, 0, 3, 0, 0};
    TssConfig cfg;
    memset(&cfg, 0, sizeof cfg);
    CoreConfig *c = &cfg.core;
    c->library = argv[1]; c->guid = argv[2]; c->resources = argv[3];
    c->input_vr = in_vr; c->n_out = TSS_N_SENSORS; c->out_vr = sensor_vr;
    const int channel[4] = {2, 3, 0, 1};
    for (int i = 0; i < 4; i++) {
        c->channel[i] = channel[i];
        c->zero[i] = i < 2 ? 1000.0 : 1500.0;
        c->gain[i] = i == 0 ? -0.85 : i == 1 ? 0.85 : -0.001;
        c->lo[i] = i == 0 ? -850.0 : i == 1 ? 0.0 : -0.5;
        c->hi[i] = i == 0 ? 0.0 : i == 1 ? 850.0 : 0.5;
        c->accept_lo[i] = 800.0; c->accept_hi[i] = 2200.0;
    }
    c->n_wind = 2; c->wind_dt = 0.05; c->wind = wind;
    cfg.address = "127.0.0.1"; cfg.port = atoi(argv[4]);
    c->n_rec = n_rec; c->rec_vr = rec_vr; c->rec = rec; c->rec_capacity = 64; c->rec_every = 12;
    char err[768];

    /* refused configurations: a missing binary, a bad address, a bad channel */
    TssConfig bad = cfg;
    bad.core.library = "/nonexistent/TailSitter.so";
    EXPECT(tss_open(&bad, err, sizeof err) == NULL && strstr(err, "cannot load"), "missing binary");
    bad = cfg;
    bad.address = "not-an-address";
    EXPECT(tss_open(&bad, err, sizeof err) == NULL && strstr(err, "not an IPv4 address"), "bad address");
    bad = cfg;
    bad.core.channel[2] = 40;
    EXPECT(tss_open(&bad, err, sizeof err) == NULL && strstr(err, "not a servo output"), "bad channel");

    Bridge *b = tss_open(&cfg, err, sizeof err);
    if (!b) { printf("cannot open: %s\n", err); return 2; }
    bad = cfg;
    EXPECT(tss_open(&bad, err, sizeof err) == NULL && strstr(err, "cannot listen"), "port in use");
    struct sockaddr_in to;
    int s = client(cfg.port, &to);
    TssStatus st;
    char reply[TSS_REPLY_MAX + 1];
    const uint16_t hover[16] = {1500, 1500, 1850, 1850};
    /* 600 frames (0.5 s) in chunks: steps, JSON, recording every 12th frame */
    for (int c = 0; c < 12; c++)
        EXPECT(exchange(b, s, &to, (uint32_t)(50 * c), 50, hover, &st, reply, sizeof reply) == 50, "50 replies");
    EXPECT(st.steps == 600 && fabs(st.t - 0.5) < 1e-9, "600 steps, t = 0.5 s");
    EXPECT(strstr(reply, "\"timestamp\":0.500000000") != NULL, "the reply's timestamp");
    EXPECT(strstr(reply, "\"accel_body\":[") && strstr(reply, "\"quaternion\":[") && strstr(reply, "\"airspeed\":"),
           "the reply's fields");
    /* a repeat: the same reply, no step */
    char before[TSS_REPLY_MAX + 1];
    memcpy(before, reply, sizeof before);
    unsigned char p[TSS_SIZE32];
    packet(p, TSS_MAGIC16, 1200, 599, hover, 16);
    sendto(s, (const char *)p, TSS_SIZE16, 0, (struct sockaddr *)&to, sizeof to);
    EXPECT(tss_serve(b, b->core.t + 1e-3, 0.2, 0.0, &st) == TSS_TIMEOUT, "a repeat does not step");
    EXPECT(recv(s, reply, sizeof reply - 1, 0) > 0, "the repeat is answered");
    EXPECT(st.repeats == 1 && st.steps == 600, "one repeat");
    /* a restart */
    EXPECT(exchange(b, s, &to, 0, 1, hover, &st, reply, sizeof reply) == 1 && st.restarts == 1, "restart");
    EXPECT(strstr(reply, "\"timestamp\":0.000833333") != NULL, "fresh time after the restart");
    /* 32 channels */
    uint16_t hover32[32] = {1500, 1500, 1850, 1850};
    packet(p, TSS_MAGIC32, 1200, 1, hover32, 32);
    sendto(s, (const char *)p, TSS_SIZE32, 0, (struct sockaddr *)&to, sizeof to);
    EXPECT(tss_serve(b, b->core.t + 1e-4, 1.0, 0.0, &st) == TSS_CHUNK_DONE && st.n_pwm == 32, "32 channels");
    EXPECT(recv(s, reply, sizeof reply - 1, 0) > 0, "the 32-channel packet is answered");
    /* refusals: each an error naming the problem; the bridge stays usable */
    packet(p, 4242, 1200, 2, hover, 16);
    sendto(s, (const char *)p, TSS_SIZE16, 0, (struct sockaddr *)&to, sizeof to);
    EXPECT(tss_serve(b, b->core.t + 1e-4, 1.0, 0.0, &st) == TSS_ERROR && strstr(st.error, "magic 4242"), "bad magic");
    sendto(s, (const char *)p, 7, 0, (struct sockaddr *)&to, sizeof to);
    EXPECT(tss_serve(b, b->core.t + 1e-4, 1.0, 0.0, &st) == TSS_ERROR && strstr(st.error, "7 bytes"), "short packet");
    packet(p, TSS_MAGIC16, 0, 2, hover, 16);
    sendto(s, (const char *)p, TSS_SIZE16, 0, (struct sockaddr *)&to, sizeof to);
    EXPECT(tss_serve(b, b->core.t + 1e-4, 1.0, 0.0, &st) == TSS_ERROR && strstr(st.error, "frame rate 0"), "rate 0");
    const uint16_t wild[16] = {1500, 1500, 2500, 1850};
    packet(p, TSS_MAGIC16, 1200, 2, wild, 16);
    sendto(s, (const char *)p, TSS_SIZE16, 0, (struct sockaddr *)&to, sizeof to);
    EXPECT(tss_serve(b, b->core.t + 1e-4, 1.0, 0.0, &st) == TSS_ERROR && strstr(st.error, "SERVO3"), "PWM range");
    EXPECT(exchange(b, s, &to, 2, 1, hover, &st, reply, sizeof reply) == 1, "still serving after refusals");
    /* the wall limit and the timeout */
    EXPECT(tss_serve(b, 1e9, 5.0, 0.05, &st) == TSS_WALL, "wall limit");
    EXPECT(tss_serve(b, 1e9, 0.05, 0.0, &st) == TSS_TIMEOUT, "timeout");
    /* spinning before it blocks: queued packets are read by the spin, an empty socket runs the spin out and the
     * wait goes on in poll (the timeout and the wall limit as without it) */
    b->cfg.spin_us = 200;
    uint64_t steps = st.steps;
    EXPECT(exchange(b, s, &to, 3, 10, hover, &st, reply, sizeof reply) == 10, "served while spinning");
    EXPECT(st.steps == steps + 10 && st.spin_hits == 10 && st.spin_misses == 0, "10 packets caught spinning");
    EXPECT(tss_serve(b, 1e9, 0.05, 0.0, &st) == TSS_TIMEOUT && st.spin_misses == 1, "spin, then the timeout");
    EXPECT(st.spin_ns >= 200000u, "the spin's time counted");
    EXPECT(tss_serve(b, 1e9, 5.0, 0.05, &st) == TSS_WALL, "spin, then the wall limit");
    b->cfg.spin_us = 0;
    close(s);
    tss_close(b);
    tss_close(NULL);
    free(rec);
    printf("%d failures\n", failures);
    return failures ? 1 : 0;
}
