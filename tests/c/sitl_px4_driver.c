/* The PX4 SITL bridge (fmu_src/sitl_px4.c) from C, for the sanitizers and valgrind (tests/test_sitl_px4_c.py).
 * It plays PX4's side of simulator_mavlink in the same process, single-threaded: a non-blocking TCP client
 * of the bridge's port; before each one-frame tsp_serve call it sends the HIL_ACTUATOR_CONTROLS answering the
 * HIL_SENSOR that call is about to send (time_usec = llround((t + dt) 1e6)), encoded with sitl_mavlink.h's
 * helpers, and waits until those bytes are readable on the bridge's socket; after the call it reads and
 * parses (with sitl_mavlink.h's parser) what the bridge sent.  The parser's functions are also run directly
 * on crafted byte streams, and on frames pymavlink wrote (passed by the test).
 *
 *   sitl_px4_driver LIB GUID RESOURCE_URI PORTS INPUT_VRS SENSOR_VRS RECORD_VRS REAL_STARTS INT_STARTS FRAMES
 *     PORTS: three free TCP ports, comma-separated;
 *     VRS: comma-separated value references: the 7 inputs, the 16 sensors of sitl_px4.c, the recorded ones
 *       (the 7 inputs, then the 16 sensors, first);
 *     STARTS: vr=value,... (the vehicle standing on its tail);
 *     FRAMES: name=hex,... pymavlink's frames: v2, v1, trunc, signed (HIL_ACTUATOR_CONTROLS of time_usec
 *       123456789012, flags 1, controls[i] = (i + 1) / 32, mode 129, seq 7, system 1, component 1; trunc:
 *       controls 0.25, 0.5, the rest 0, mode 0), attitude (ATTITUDE, a message the bridge does not read),
 *       heartbeat and command (PX4's HEARTBEAT and COMMAND_LONG asking for HIL_STATE_QUATERNION)
 *   prints "N checks, M failures" (0 failures expected)
 */
#include "../../fmu_src/sitl_px4.c"
#include "driver_args.h"

#include <ctype.h>

static int failures = 0, checks = 0;
#define EXPECT(cond, what)                                                            \
    do {                                                                              \
        checks++;                                                                     \
        if (!(cond)) { printf("FAIL: %s (line %d)\n", what, __LINE__); failures++; } \
    } while (0)

#define DT 0.004
#define N_REC 23                /* recorded: omega1 omega2 delta1 delta2 wind_n wind_e wind_d, then the sensors */
#define R_IN 1                  /* row[0] is the time */
#define R_GYRO 8
#define R_ACC 11

static size_t parse_starts(const char *s, unsigned *vr, double *value, size_t max) {
    size_t n = 0;
    while (*s && n < max) {
        char *end;
        vr[n] = (unsigned)strtoul(s, &end, 10);
        if (*end != '=') break;
        value[n++] = strtod(end + 1, &end);
        s = *end == ',' ? end + 1 : end;
    }
    return n;
}

/* --- pymavlink's frames -------------------------------------------------------------------------- */
typedef struct {
    char name[16];
    uint8_t b[MAV_MAX_FRAME];
    int n;
} Ref;

static Ref refs[8];
static int n_refs = 0;

static void parse_frames(const char *s) {
    while (*s && n_refs < 8) {
        Ref *r = &refs[n_refs];
        size_t k = 0;
        while (*s && *s != '=' && k + 1 < sizeof r->name) r->name[k++] = *s++;
        r->name[k] = '\0';
        if (*s++ != '=') return;
        r->n = 0;
        while (isxdigit((unsigned char)s[0]) && isxdigit((unsigned char)s[1]) && r->n < MAV_MAX_FRAME) {
            char hex[3] = {s[0], s[1], 0};
            r->b[r->n++] = (uint8_t)strtoul(hex, NULL, 16);
            s += 2;
        }
        n_refs++;
        if (*s == ',') s++;
    }
}

static const Ref *ref(const char *name) {
    for (int i = 0; i < n_refs; i++)
        if (!strcmp(refs[i].name, name)) return &refs[i];
    printf("FAIL: no frame %s given\n", name);
    failures++;
    static Ref none;
    return &none;
}

/* --- PX4's frames, written here ------------------------------------------------------------------------ */
enum { V2 = 0, V1 = 1, TRUNCATED = 2, SIGNED = 4 };

/* HIL_ACTUATOR_CONTROLS' payload (wire order: time_usec, flags, controls[16], mode) */
static void actuator_payload(uint8_t *pl, uint64_t t_us, const double *controls, int mode) {
    Put w = {pl};
    put_u64(&w, t_us);
    put_u64(&w, 1);   /* flags: lockstep */
    for (int i = 0; i < 16; i++) put_f32(&w, controls[i]);
    put_u8(&w, (unsigned)mode);
}

/* A frame of msgid around payload pl[0..len): MAVLink 1, or 2 (its trailing zeros dropped when TRUNCATED,
 * signed when SIGNED: the incompatibility flag and 13 bytes of a signature nobody checks); its length. */
static int frame_of(uint8_t *out, int how, uint32_t msgid, const uint8_t *pl, int len, uint8_t seq) {
    if (how & V1) {
        out[0] = MAV_STX1;
        out[1] = (uint8_t)len;
        out[2] = seq;
        out[3] = 1;
        out[4] = 1;
        out[5] = (uint8_t)msgid;
        memcpy(out + 6, pl, (size_t)len);
        uint16_t crc = crc_accumulate((uint8_t)mav_crc_extra(msgid), crc_block(out + 1, (size_t)(5 + len), 0xFFFF));
        out[6 + len] = (uint8_t)crc;
        out[7 + len] = (uint8_t)(crc >> 8);
        return 8 + len;
    }
    if (how & TRUNCATED)
        while (len > 1 && pl[len - 1] == 0) len--;
    memcpy(out + 10, pl, (size_t)len);
    int n = mav_finish(out, len, msgid, seq, 1, 1);
    if (how & SIGNED) {
        out[2] = 0x01;
        uint16_t crc = crc_accumulate((uint8_t)mav_crc_extra(msgid), crc_block(out + 1, (size_t)(9 + len), 0xFFFF));
        out[10 + len] = (uint8_t)crc;
        out[11 + len] = (uint8_t)(crc >> 8);
        for (int i = 0; i < 13; i++) out[n + i] = (uint8_t)(0xA0 + i);
        n += 13;
    }
    return n;
}

static int actuator_frame(uint8_t *out, int how, uint64_t t_us, const double *controls, int mode, uint8_t seq) {
    uint8_t pl[LEN_HIL_ACTUATOR_CONTROLS];
    actuator_payload(pl, t_us, controls, mode);
    return frame_of(out, how, MSG_HIL_ACTUATOR_CONTROLS, pl, LEN_HIL_ACTUATOR_CONTROLS, seq);
}

/* --- PX4's end of the link ------------------------------------------------------------------------------ */
typedef struct {
    int fd;
    uint8_t seq;
    MavParser ps;
    MavMessage m;
    uint64_t sensors, gps, states, others;   /* messages read */
    uint64_t time_errors;     /* HIL_SENSORs whose time_usec is not 4000 us after the previous one's */
    uint64_t bad_fields;      /* HIL_SENSORs without fields_updated 0x1FFF and id 0 */
    uint64_t gps_us0, gps_us; /* HIL_GPS time_usec: the first, the last */
    float acc[3], gyro[3];    /* of the last HIL_SENSOR */
    float state_gyro[3];      /* of the last HIL_STATE_QUATERNION */
    int32_t lat, lon;         /* of the last HIL_GPS */
    int fix, satellites;
} Px4Side;

static void take(Px4Side *c) {
    while (mav_next(&c->ps, &c->m)) {
        const uint8_t *p = c->m.payload;
        switch (c->m.msgid) {
        case MSG_HIL_SENSOR:
            if (get_u64(p) != 4000u * (c->sensors + 1)) c->time_errors++;
            for (int i = 0; i < 3; i++) {
                c->acc[i] = get_f32(p + 8 + 4 * i);
                c->gyro[i] = get_f32(p + 20 + 4 * i);
            }
            if (get_u32(p + 60) != 0x1FFFu || p[64] != 0 || c->m.len != LEN_HIL_SENSOR) c->bad_fields++;
            c->sensors++;
            break;
        case MSG_HIL_GPS:
            if (!c->gps) c->gps_us0 = get_u64(p);
            c->gps_us = get_u64(p);
            c->lat = (int32_t)get_u32(p + 8);
            c->lon = (int32_t)get_u32(p + 12);
            c->fix = p[34];
            c->satellites = p[35];
            c->gps++;
            break;
        case MSG_HIL_STATE_QUATERNION:
            for (int i = 0; i < 3; i++) c->state_gyro[i] = get_f32(p + 24 + 4 * i);
            c->states++;
            break;
        default:
            c->others++;
        }
    }
}

/* reads what is there (waiting up to ms for the first byte) and parses it */
static void pump(Px4Side *c, int ms) {
    struct pollfd pfd = {c->fd, POLLIN, 0};
    if (poll(&pfd, 1, ms) <= 0) return;
    for (;;) {
        if (c->ps.n >= sizeof c->ps.buf) return;
        ssize_t k = recv(c->fd, (char *)c->ps.buf + c->ps.n, sizeof c->ps.buf - c->ps.n, 0);
        if (k <= 0) break;
        c->ps.n += (size_t)k;
        take(c);
    }
    take(c);
}

/* waits (up to 5 s) until every message the bridge says it sent has been read here: 1, or 0 */
static int sync_with(Px4Side *c, const TspStatus *st) {
    uint64_t end = core_now_ns() + 5000000000u;
    while (c->sensors != st->frames || c->gps != st->gps_sent || c->states != st->state_sent) {
        if (core_now_ns() > end) return 0;
        pump(c, 50);
    }
    pump(c, 0);
    return c->sensors == st->frames && c->gps == st->gps_sent && c->states == st->state_sent;
}

/* bytes readable on the bridge's end of the connection */
static size_t queued(Px4 *b) {
    static uint8_t tmp[16384];
    if (b->sock == BAD_SOCKET) return 0;
    ssize_t k = recv(b->sock, (char *)tmp, sizeof tmp, MSG_PEEK);
    return k > 0 ? (size_t)k : 0;
}

/* sends n bytes to the bridge and waits (up to 5 s) until they are readable on its socket */
static void send_to_bridge(Px4Side *c, Px4 *b, const uint8_t *p, int n) {
    size_t before = queued(b);
    ssize_t k = send(c->fd, (const char *)p, (size_t)n, MSG_NOSIGNAL);
    EXPECT(k == n, "PX4's bytes sent");
    uint64_t end = core_now_ns() + 5000000000u;
    while (b->sock != BAD_SOCKET && queued(b) < before + (size_t)n && core_now_ns() < end) {
        struct pollfd pfd = {b->sock, POLLIN, 0};
        poll(&pfd, 1, 10);
    }
}

/* time_usec of the HIL_SENSOR the next frame sends (or re-awaits, once sent and not yet answered) */
static uint64_t next_us(const Px4 *b) {
    return b->sent ? b->st.waiting_us : (uint64_t)llround((b->core.t + b->cfg.dt) * 1e6);
}

static void answer(Px4Side *c, Px4 *b, int how, uint64_t t_us, const double *controls, int mode) {
    uint8_t f[MAV_MAX_FRAME];
    int n = actuator_frame(f, how, t_us, controls, mode, c->seq++);
    send_to_bridge(c, b, f, n);
}

static int one_frame(Px4 *b, double timeout, double wall, TspStatus *st) {
    return tsp_serve(b, b->core.t + 0.5 * b->cfg.dt, timeout, wall, st);
}

/* a non-blocking client connected to port (the handshake done) */
static int connect_px4(int port) {
    int fd = socket(AF_INET, SOCK_STREAM, 0);
    struct sockaddr_in a;
    memset(&a, 0, sizeof a);
    a.sin_family = AF_INET;
    a.sin_port = htons((unsigned short)port);
    inet_pton(AF_INET, "127.0.0.1", &a.sin_addr);
    net_nonblocking(fd);
    int r = connect(fd, (struct sockaddr *)&a, sizeof a);
    if (r != 0 && errno != EINPROGRESS) return -1;
    struct pollfd pfd = {fd, POLLOUT, 0};
    int err = 0;
    socklen_t len = sizeof err;
    if (poll(&pfd, 1, 5000) != 1 || getsockopt(fd, SOL_SOCKET, SO_ERROR, &err, &len) != 0 || err != 0) {
        close(fd);
        return -1;
    }
    int one = 1;
    setsockopt(fd, IPPROTO_TCP, TCP_NODELAY, &one, sizeof one);
    return fd;
}

static int has(const char *s, const char *part) { return strstr(s, part) != NULL; }

/* the MAVion's PX4 mixer (mavion-px4-mixer.toml): omega1 = -850 c[0], omega2 = 850 c[1], delta1 = -0.5 c[4],
 * delta2 = -0.5 c[5]; motors accepted in 0..1, servos in -1..1, to 1e-6 */
static void mavion_mixer(CoreConfig *k) {
    const int channel[4] = {0, 1, 4, 5};
    const double gain[4] = {-850.0, 850.0, -0.5, -0.5};
    for (int i = 0; i < 4; i++) {
        k->channel[i] = channel[i];
        k->zero[i] = 0.0;
        k->gain[i] = gain[i];
        k->lo[i] = i == 0 ? -850.0 : i == 1 ? 0.0 : -0.5;
        k->hi[i] = i == 0 ? 0.0 : i == 1 ? 850.0 : 0.5;
        k->accept_lo[i] = i < 2 ? -1e-6 : -1.0 - 1e-6;
        k->accept_hi[i] = 1.0 + 1e-6;
    }
}

/* --- the parser on crafted byte streams ------------------------------------------------------------- */
static void feed(MavParser *ps, const uint8_t *p, size_t n) {
    memcpy(ps->buf + ps->n, p, n);
    ps->n += n;
}

/* the reference HIL_ACTUATOR_CONTROLS read back: time, flags, controls (i + 1) / 32, mode 129 */
static int is_reference(const MavMessage *m) {
    if (m->msgid != MSG_HIL_ACTUATOR_CONTROLS || m->sysid != 1 || m->compid != 1) return 0;
    if (get_u64(m->payload) != 123456789012ull || get_u64(m->payload + 8) != 1 || m->payload[80] != 129) return 0;
    for (int i = 0; i < 16; i++)
        if (get_f32(m->payload + 16 + 4 * i) != (float)(i + 1) / 32.0f) return 0;
    return 1;
}

static void parser_tests(void) {
    static MavParser ps;
    MavMessage m;
    const Ref *v2 = ref("v2"), *v1 = ref("v1"), *tr = ref("trunc"), *sg = ref("signed"), *att = ref("attitude"),
              *hb = ref("heartbeat"), *cmd = ref("command");
    /* the checksum: CRC-16/MCRF4XX (MAVLink's X.25) of "123456789" is 0x6F91 */
    EXPECT(crc_block((const uint8_t *)"123456789", 9, 0xFFFF) == 0x6F91, "the X.25 checksum's check value");
    EXPECT(mav_crc_extra(30) == -1 && mav_payload_len(30) == 0, "ATTITUDE is not a message the bridge knows");
    /* the frames written here are pymavlink's, byte for byte */
    double ctl[16];
    for (int i = 0; i < 16; i++) ctl[i] = (i + 1) / 32.0;
    uint8_t f[MAV_MAX_FRAME];
    int n = actuator_frame(f, V2, 123456789012ull, ctl, 129, 7);
    EXPECT(n == v2->n && !memcmp(f, v2->b, (size_t)n), "a MAVLink 2 frame as pymavlink writes it");
    n = actuator_frame(f, V1, 123456789012ull, ctl, 129, 7);
    EXPECT(n == v1->n && !memcmp(f, v1->b, (size_t)n), "a MAVLink 1 frame as pymavlink writes it");
    n = actuator_frame(f, SIGNED, 123456789012ull, ctl, 129, 7);
    EXPECT(n == sg->n && !memcmp(f, sg->b, (size_t)n - 13), "a signed frame as pymavlink writes it (but the signature)");
    double two[16] = {0.25, 0.5};
    n = actuator_frame(f, TRUNCATED, 123456789012ull, two, 0, 7);
    EXPECT(n == tr->n && !memcmp(f, tr->b, (size_t)n), "a truncated frame as pymavlink writes it");

    /* pymavlink's frames read: MAVLink 2, 1, signed, one after the other in one buffer */
    memset(&ps, 0, sizeof ps);
    feed(&ps, v2->b, (size_t)v2->n);
    feed(&ps, v1->b, (size_t)v1->n);
    feed(&ps, sg->b, (size_t)sg->n);
    feed(&ps, v2->b, (size_t)v2->n);
    for (int k = 0; k < 4; k++) EXPECT(mav_next(&ps, &m) == 1 && is_reference(&m) && m.len == 81, "v2, v1, signed, v2 read");
    EXPECT(mav_next(&ps, &m) == 0 && ps.n == 0 && ps.frames == 4 && ps.bad_crc == 0 && ps.skipped_bytes == 0,
           "the buffer used up, nothing dropped");
    /* a truncated payload: zero-filled beyond its length */
    memset(&ps, 0, sizeof ps);
    memset(&m, 0xAA, sizeof m);
    feed(&ps, tr->b, (size_t)tr->n);
    EXPECT(mav_next(&ps, &m) == 1 && m.len == 24 && get_f32(m.payload + 16) == 0.25f && get_f32(m.payload + 20) == 0.5f,
           "a truncated frame read");
    int zero = 1;
    for (int i = 24; i < MAV_MAX_PAYLOAD; i++) zero &= m.payload[i] == 0;
    EXPECT(zero, "a truncated payload zero-filled");
    /* split frames: every cut of a frame, and one byte at a time */
    for (int cut = 1; cut < v2->n; cut++) {
        memset(&ps, 0, sizeof ps);
        feed(&ps, v2->b, (size_t)cut);
        int early = mav_next(&ps, &m);
        feed(&ps, v2->b + cut, (size_t)(v2->n - cut));
        if (early != 0 || mav_next(&ps, &m) != 1 || !is_reference(&m) || ps.n != 0) {
            printf("FAIL: a frame cut after %d bytes\n", cut);
            failures++;
        }
    }
    checks++;
    memset(&ps, 0, sizeof ps);
    int got = 0;
    for (int i = 0; i < sg->n; i++) {
        feed(&ps, sg->b + i, 1);
        got += mav_next(&ps, &m);
    }
    EXPECT(got == 1 && is_reference(&m) && ps.n == 0, "a signed frame fed one byte at a time");
    /* a bad checksum: the frame dropped (counted), the next one read */
    memset(&ps, 0, sizeof ps);
    memcpy(f, v2->b, (size_t)v2->n);
    f[v2->n - 1] ^= 0x01;
    feed(&ps, f, (size_t)v2->n);
    EXPECT(mav_next(&ps, &m) == 0 && ps.bad_crc >= 1, "a bad checksum refused");
    memcpy(f, v2->b, (size_t)v2->n);
    f[40] ^= 0x10;   /* a payload byte */
    feed(&ps, f, (size_t)v2->n);
    feed(&ps, v2->b, (size_t)v2->n);
    EXPECT(mav_next(&ps, &m) == 1 && is_reference(&m) && ps.n == 0 && ps.frames == 1, "the good frame after two bad ones");
    /* a frame of a message the bridge does not read, then PX4's: passed over (counted) */
    memset(&ps, 0, sizeof ps);
    feed(&ps, att->b, (size_t)att->n);
    feed(&ps, v2->b, (size_t)v2->n);
    EXPECT(mav_next(&ps, &m) == 1 && is_reference(&m) && ps.unknown >= 1 && ps.frames == 1 && ps.n == 0,
           "an unknown message passed over");
    /* PX4's HEARTBEAT and its truncated COMMAND_LONG: read (the bridge counts them as others) */
    memset(&ps, 0, sizeof ps);
    feed(&ps, hb->b, (size_t)hb->n);
    feed(&ps, cmd->b, (size_t)cmd->n);
    EXPECT(mav_next(&ps, &m) == 1 && m.msgid == MSG_HEARTBEAT && m.len == LEN_HEARTBEAT, "PX4's HEARTBEAT read");
    EXPECT(mav_next(&ps, &m) == 1 && m.msgid == MSG_COMMAND_LONG && m.len < LEN_COMMAND_LONG &&
           m.payload[28] == (511 & 0xFF) && m.payload[29] == (511 >> 8), "PX4's truncated COMMAND_LONG read");
    /* garbage: skipped, counted, nothing kept */
    memset(&ps, 0, sizeof ps);
    uint8_t junk[1000];
    for (int i = 0; i < 1000; i++) junk[i] = (uint8_t)(i * 7 % 250);   /* never 0xFD or 0xFE */
    feed(&ps, junk, sizeof junk);
    EXPECT(mav_next(&ps, &m) == 0 && ps.skipped_bytes == 1000 && ps.n == 0, "garbage skipped");
    /* a well-formed frame of a known message whose payload is longer than the message: refused */
    memset(&ps, 0, sizeof ps);
    uint8_t pl[82] = {0};
    n = frame_of(f, V2, MSG_HIL_ACTUATOR_CONTROLS, pl, 82, 0);
    feed(&ps, f, (size_t)n);
    feed(&ps, v2->b, (size_t)v2->n);
    EXPECT(mav_next(&ps, &m) == 1 && is_reference(&m) && ps.frames == 1 && ps.n == 0, "an oversized payload refused");
    /* two stray bytes that look like the start of a long MAVLink 2 frame (0xFD, length 240), then PX4's answer,
     * and nothing more: the stray header names no message the bridge reads, so it must be passed over at once,
     * not waited on for the 252 bytes it announces (PX4 sends nothing more until it is answered) */
    memset(&ps, 0, sizeof ps);
    const uint8_t stray[2] = {MAV_STX2, 240};
    feed(&ps, stray, 2);
    feed(&ps, v2->b, (size_t)v2->n);
    EXPECT(mav_next(&ps, &m) == 1 && is_reference(&m) && ps.n == 0, "a stray long header does not hold the answer back");
    memset(&ps, 0, sizeof ps);
    const uint8_t stray1[2] = {MAV_STX1, 250};   /* (MAVLink 1: its msgid is the answer's compat_flags, 0: a
                                                    HEARTBEAT of 250 bytes, longer than any HEARTBEAT) */
    feed(&ps, stray1, 2);
    feed(&ps, v2->b, (size_t)v2->n);
    EXPECT(mav_next(&ps, &m) == 1 && is_reference(&m) && ps.n == 0, "a stray long MAVLink 1 header neither");
}

/* --- the bridge ----------------------------------------------------------------------------------------------- */
static int close_to(double a, double b, double tol) { return fabs(a - b) <= tol; }

/* the HIL_SENSOR just read is the FMU's IMU of row (the state it was computed from) in PX4's frame */
static int sensor_matches(const Px4Side *c, const double *row) {
    const double *g = row + R_GYRO, *a = row + R_ACC;
    return close_to(c->gyro[0], g[2], 1e-5) && close_to(c->gyro[1], g[1], 1e-5) && close_to(c->gyro[2], -g[0], 1e-5) &&
           close_to(c->acc[0], a[2], 1e-4) && close_to(c->acc[1], a[1], 1e-4) && close_to(c->acc[2], -a[0], 1e-4);
}

int main(int argc, char **argv) {
    if (argc < 11) {
        fprintf(stderr, "usage: sitl_px4_driver LIB GUID RESOURCE_URI PORTS INPUT_VRS SENSOR_VRS RECORD_VRS REAL_STARTS "
                        "INT_STARTS FRAMES\n");
        return 2;
    }
    unsigned ports[3] = {0, 0, 0};
    EXPECT(parse_vrs(argv[4], ports, 3) == 3, "three ports");
    unsigned in_vr[CORE_N_INPUTS], sensor_vr[TSP_N_SENSORS], rec_vr[N_REC], real_vr[8], int_vr[8];
    double real_value[8], int_d[8];
    int int_value[8];
    EXPECT(parse_vrs(argv[5], in_vr, CORE_N_INPUTS) == CORE_N_INPUTS, "7 input value references");
    EXPECT(parse_vrs(argv[6], sensor_vr, TSP_N_SENSORS) == TSP_N_SENSORS, "16 sensor value references");
    EXPECT(parse_vrs(argv[7], rec_vr, N_REC) == N_REC, "23 recorded value references");
    size_t n_real = parse_starts(argv[8], real_vr, real_value, 8), n_int = parse_starts(argv[9], int_vr, int_d, 8);
    for (size_t i = 0; i < n_int; i++) int_value[i] = (int)int_d[i];
    parse_frames(argv[10]);
    parser_tests();

    double *rec = (double *)calloc(64 * (N_REC + 1), sizeof(double));
    double wind[9] = {0, 0, 0, 3, 0, 0, 0, 0, 0};   /* a gust: 0 at t = 0, 3 m/s north at 0.05 s, 0 from 0.1 s on */
    TspConfig cfg;
    memset(&cfg, 0, sizeof cfg);
    CoreConfig *k = &cfg.core;
    k->library = argv[1]; k->guid = argv[2]; k->resources = argv[3];
    k->n_real = n_real; k->real_vr = real_vr; k->real_value = real_value;
    k->n_int = n_int; k->int_vr = int_vr; k->int_value = int_value;
    k->input_vr = in_vr;
    k->n_out = TSP_N_SENSORS; k->out_vr = sensor_vr;
    mavion_mixer(k);
    k->n_wind = 3; k->wind_dt = 0.05; k->wind = wind;
    k->n_rec = N_REC; k->rec_vr = rec_vr; k->rec = rec; k->rec_capacity = 64; k->rec_every = 1;
    cfg.address = "127.0.0.1"; cfg.port = (int)ports[0];
    cfg.dt = DT; cfg.gps_every = 25; cfg.state_every = 5; cfg.pace_s = 0.002;
    cfg.home_lat = 43.565; cfg.home_lon = 1.475; cfg.home_alt = 150.0;
    cfg.mag_ned[0] = 0.2386; cfg.mag_ned[1] = 0.0077; cfg.mag_ned[2] = 0.4002;
    cfg.rho = 1.225;
    cfg.gps_epoch_us = 1767225600000000ull;   /* 2026-01-01 */
    cfg.eph = 0.5; cfg.epv = 0.8;
    cfg.seed = 4; cfg.sysid = 1; cfg.compid = 200;
    char err[768];

    /* refused configurations: each names the problem */
    TspConfig bad = cfg;
    bad.dt = 0.0;
    EXPECT(tsp_open(&bad, err, sizeof err) == NULL && has(err, "bad frame settings: dt 0 s"), "dt 0");
    bad = cfg;
    bad.gps_every = 0;
    EXPECT(tsp_open(&bad, err, sizeof err) == NULL && has(err, "gps_every 0"), "gps_every 0");
    bad = cfg;
    bad.core.library = "/nonexistent/TailSitter.so";
    EXPECT(tsp_open(&bad, err, sizeof err) == NULL && has(err, "cannot load the TailSitter binary"), "missing binary");
    bad = cfg;
    bad.address = "not-an-address";
    EXPECT(tsp_open(&bad, err, sizeof err) == NULL && has(err, "not-an-address is not an IPv4 address"), "bad address");
    bad = cfg;
    bad.core.channel[2] = 40;
    EXPECT(tsp_open(&bad, err, sizeof err) == NULL && has(err, "mixer channel 41 is not an output 1..32"), "bad channel");
    bad = cfg;
    bad.core.guid = "{not-the-guid}";
    EXPECT(tsp_open(&bad, err, sizeof err) == NULL && has(err, "fmi2Instantiate failed"), "wrong GUID");

    Px4 *b = tsp_open(&cfg, err, sizeof err);
    if (!b) { printf("cannot open: %s\n", err); return 2; }
    bad = cfg;
    char want[96];
    snprintf(want, sizeof want, "cannot listen on TCP 127.0.0.1:%u", ports[0]);
    EXPECT(tsp_open(&bad, err, sizeof err) == NULL && has(err, want), "a port in use");
    TspStatus st;

    /* nobody connects: the timeout, the wall limit; nothing sent, nothing stepped */
    EXPECT(tsp_serve(b, 1.0, 0.05, 0.0, &st) == TSP_TIMEOUT && !st.connected && st.frames == 0 && st.steps == 0,
           "no connection: the timeout");
    EXPECT(tsp_serve(b, 1.0, 5.0, 0.05, &st) == TSP_WALL && !st.connected && st.frames == 0, "no connection: the wall");

    Px4Side px4;
    memset(&px4, 0, sizeof px4);
    px4.fd = connect_px4((int)ports[0]);
    EXPECT(px4.fd >= 0, "connected to the bridge");
    if (px4.fd < 0) return 2;
    /* as PX4 does on connecting: one HEARTBEAT, one COMMAND_LONG asking for HIL_STATE_QUATERNION */
    EXPECT(send(px4.fd, (const char *)ref("heartbeat")->b, (size_t)ref("heartbeat")->n, MSG_NOSIGNAL) == ref("heartbeat")->n &&
           send(px4.fd, (const char *)ref("command")->b, (size_t)ref("command")->n, MSG_NOSIGNAL) == ref("command")->n,
           "PX4's greeting sent");

    /* before PX4's first answer: 20 frames, none waited on (a timeout of 10 ms is never hit), paced at
     * pace_s each, stepped with the motors stopped */
    uint64_t w0 = core_now_ns();
    double prev[N_REC + 1];
    int ok = 1, matched = 1, zero = 1, winds = 1;
    for (int f = 0; f < 20; f++) {
        ok &= one_frame(b, 0.01, 0.0, &st) == TSP_CHUNK_DONE && st.rec_rows == 1 && st.steps == (uint64_t)f + 1;
        ok &= sync_with(&px4, &st);
        for (int i = 0; i < 4; i++) zero &= rec[R_IN + i] == 0.0;
        double t0 = f * DT, wn = t0 < 0.05 ? 3.0 * t0 / 0.05 : 3.0 * (0.1 - t0) / 0.05;   /* the wind of the step from t0 */
        winds &= close_to(rec[R_IN + 4], wn, 1e-12) && rec[R_IN + 5] == 0.0 && rec[R_IN + 6] == 0.0;
        if (f > 0) matched &= sensor_matches(&px4, prev);
        memcpy(prev, rec, sizeof prev);
    }
    double paced_s = (double)(core_now_ns() - w0) * 1e-9;
    EXPECT(ok, "20 frames before PX4's first answer, each stepped, none waited on");
    EXPECT(zero, "the motors stopped before PX4's first answer");
    EXPECT(winds, "the wind table: 0 at t = 0, 3 m/s north at 0.05 s, linear in between");
    EXPECT(matched, "HIL_SENSOR: the FMU's gyro (r, q, -p) and accelerometer (a_z, a_y, -a_x)");
    EXPECT(paced_s >= 20 * cfg.pace_s - 0.0015, "the frames paced at pace_s of wall time");
    EXPECT(!st.locked && st.answers == 0 && st.frames == 20 && st.connected, "not locked yet");
    EXPECT(fabs(st.t - 20 * DT) < 1e-12 && fabs(rec[0] - 20 * DT) < 1e-12, "t = 20 dt");
    EXPECT(px4.gps == 1 && px4.states == 4 && px4.time_errors == 0 && px4.bad_fields == 0,
           "HIL_GPS every 25 frames, HIL_STATE_QUATERNION every 5, time_usec 4000 us apart");
    EXPECT(px4.gps_us0 == cfg.gps_epoch_us && px4.fix == 3 && px4.satellites == 10 &&
           abs(px4.lat - 435650000) <= 1 && abs(px4.lon - 14750000) <= 1, "HIL_GPS: the home, a 3D fix");

    /* PX4's first answer, sent before the frame it answers: the lockstep from this frame on.  Before it, a
     * flood of PX4's HEARTBEATs (192, 4032 bytes: the answer straddles the end of the bridge's 4 KB read
     * buffer), read as messages, not as garbage, and the answer with them */
    {
        uint8_t flood[21 * 192];
        for (int i = 0; i < 192; i++) memcpy(flood + 21 * i, ref("heartbeat")->b, 21);
        send_to_bridge(&px4, b, flood, (int)sizeof flood);
    }
    const double stand[16] = {0};
    answer(&px4, b, V2, next_us(b), stand, 129);
    EXPECT(one_frame(b, 5.0, 0.0, &st) == TSP_CHUNK_DONE && st.locked && st.answers == 1 && st.steps == 21,
           "locked on PX4's first answer");
    EXPECT(st.others == 194 && st.skipped_bytes == 0 && st.bad_crc == 0,
           "PX4's 193 HEARTBEATs and its COMMAND_LONG read as messages, nothing as garbage");
    EXPECT(st.mode == 129 && st.last_answer_us == st.waiting_us && st.waiting_us == 84000, "the answer's time and mode");
    sync_with(&px4, &st);
    memcpy(prev, rec, sizeof prev);

    /* 250 frames standing with the motors stopped, in lockstep: on its tail PX4 reads -g along z */
    ok = 1;
    matched = 1;
    for (int f = 0; f < 250; f++) {
        answer(&px4, b, V2, next_us(b), stand, 129);
        ok &= one_frame(b, 5.0, 0.0, &st) == TSP_CHUNK_DONE && st.rec_rows == 1;
        ok &= sync_with(&px4, &st);
        matched &= sensor_matches(&px4, prev);
        memcpy(prev, rec, sizeof prev);
    }
    EXPECT(ok && st.steps == 271 && st.answers == 251 && st.frames == 271, "250 frames in lockstep");
    EXPECT(matched, "every HIL_SENSOR the FMU's IMU in PX4's frame");
    EXPECT(close_to(px4.acc[0], 0.0, 2e-3) && close_to(px4.acc[1], 0.0, 2e-3) && close_to(px4.acc[2], -9.81, 2e-3),
           "standing on its tail: accelerometer (0, 0, -9.81)");
    EXPECT(fabs(px4.gyro[0]) < 1e-5 && fabs(px4.gyro[1]) < 1e-5 && fabs(px4.gyro[2]) < 1e-5, "standing: gyro 0");
    EXPECT(fabs(px4.state_gyro[0] - px4.gyro[0]) < 1e-5 && fabs(px4.state_gyro[1] - px4.gyro[1]) < 1e-5 &&
           fabs(px4.state_gyro[2] - px4.gyro[2]) < 1e-5, "HIL_STATE_QUATERNION's rates: the gyro's");

    /* 300 frames, each answered with its own controls: each stepped with the mixer's inputs of its answer */
    ok = 1;
    int mixed = 1;
    for (int f = 0; f < 300; f++) {
        double c[16] = {0};
        c[0] = 0.3 + 0.2 * sin(f / 9.0);
        c[1] = 0.3 + 0.2 * cos(f / 11.0);
        c[2] = 0.9; c[3] = -0.7;             /* outputs the mixer does not read */
        c[4] = 0.8 * sin(f / 7.0);
        c[5] = -0.8 * cos(f / 5.0);
        answer(&px4, b, f % 2 ? V2 : TRUNCATED, next_us(b), c, f % 2 ? 129 : 0);   /* (mode 0: truncated) */
        ok &= one_frame(b, 5.0, 0.0, &st) == TSP_CHUNK_DONE && st.rec_rows == 1;
        ok &= sync_with(&px4, &st);
        const double want_u[4] = {-850.0 * (double)(float)c[0], 850.0 * (double)(float)c[1], -0.5 * (double)(float)c[4],
                                  -0.5 * (double)(float)c[5]};
        for (int i = 0; i < 4; i++) mixed &= rec[R_IN + i] == want_u[i] && st.inputs[i] == want_u[i];
    }
    EXPECT(ok && st.steps == 571 && st.answers == 551, "300 frames more");
    EXPECT(mixed, "each frame stepped with the mixer's inputs of its own answer");
    EXPECT(px4.time_errors == 0 && px4.bad_fields == 0 && px4.ps.bad_crc == 0 && px4.ps.skipped_bytes == 0 &&
           px4.ps.unknown == 0, "every frame the bridge sent read, one HIL_SENSOR per frame");

    /* the mixer's known answer, and its edges */
    const double known[16] = {0.5, 0.8, 0, 0, 0.4, -1.0};
    answer(&px4, b, V2, next_us(b), known, 129);
    EXPECT(one_frame(b, 5.0, 0.0, &st) == TSP_CHUNK_DONE, "served");
    EXPECT(rec[R_IN] == -425.0 && rec[R_IN + 1] == (double)(float)0.8 * 850.0 && rec[R_IN + 2] == (double)(float)0.4 * -0.5 &&
           rec[R_IN + 3] == 0.5, "(0.5, 0.8, 0.4, -1) -> omega1 -425, omega2 680, delta1 -0.2, delta2 0.5");
    const double edge[16] = {-5e-7, 1.0 + 5e-7, 0, 0, -1.0 - 5e-7, 1.0 + 5e-7};
    answer(&px4, b, V2, next_us(b), edge, 129);
    EXPECT(one_frame(b, 5.0, 0.0, &st) == TSP_CHUNK_DONE, "within the tolerance: accepted");
    EXPECT(rec[R_IN] == 0.0 && rec[R_IN + 1] == 850.0 && rec[R_IN + 2] == 0.5 && rec[R_IN + 3] == -0.5,
           "within the tolerance: clamped to the ends");

    /* refusals: each an error naming the output and the value; the same HIL_SENSOR answered again is served */
    struct { int out; double v; const char *words; } refused[] = {
        {0, 1.5, "PX4 output 1 (HIL_ACTUATOR_CONTROLS controls[0], omega1) = 1.5 at t = "},
        {1, -0.01, "PX4 output 2 (HIL_ACTUATOR_CONTROLS controls[1], omega2) = -0.01 at t = "},
        {5, 1.5, "PX4 output 6 (HIL_ACTUATOR_CONTROLS controls[5], delta2) = 1.5 at t = "},
        {4, NAN, "PX4 output 5 (HIL_ACTUATOR_CONTROLS controls[4], delta1) = nan at t = "},
        {1, INFINITY, "PX4 output 2 (HIL_ACTUATOR_CONTROLS controls[1], omega2) = inf at t = "},
        {5, -INFINITY, "PX4 output 6 (HIL_ACTUATOR_CONTROLS controls[5], delta2) = -inf at t = "},
    };
    for (size_t r = 0; r < sizeof refused / sizeof refused[0]; r++) {
        double c[16] = {0.5, 0.5};
        c[refused[r].out] = refused[r].v;
        uint64_t steps = st.steps, frames = st.frames;
        answer(&px4, b, V2, next_us(b), c, 129);
        int rc = one_frame(b, 5.0, 0.0, &st);
        if (rc != TSP_ERROR || !has(st.error, refused[r].words) || !has(st.error, "outside the mixer's accepted range") ||
            st.steps != steps) {
            printf("FAIL: refusal %d: rc %d, error '%s'\n", (int)r, rc, st.error);
            failures++;
        }
        answer(&px4, b, V2, next_us(b), known, 129);
        rc = one_frame(b, 5.0, 0.0, &st);
        if (rc != TSP_CHUNK_DONE || st.steps != steps + 1 || st.frames != frames + 1 || st.error[0]) {
            printf("FAIL: served after refusal %d: rc %d\n", (int)r, rc);
            failures++;
        }
        checks += 2;
    }
    const double wild_unused[16] = {0.5, 0.5, 7.0, NAN, 0, 0, -9.0};
    answer(&px4, b, V2, next_us(b), wild_unused, 129);
    EXPECT(one_frame(b, 5.0, 0.0, &st) == TSP_CHUNK_DONE, "outputs the mixer does not read are not checked");

    /* an answer from the future: refused; an older one (PX4 catching up) only updates the outputs */
    uint64_t t_now = next_us(b);
    answer(&px4, b, V2, t_now + 4000, known, 129);
    EXPECT(one_frame(b, 5.0, 0.0, &st) == TSP_ERROR && has(st.error, "before it was sent") &&
           has(st.error, "time_usec") && st.waiting_us == t_now, "an answer from the future refused");
    char t_words[64];
    snprintf(t_words, sizeof t_words, "time_usec %llu, the last HIL_SENSOR's %llu", (unsigned long long)(t_now + 4000),
             (unsigned long long)t_now);
    EXPECT(has(st.error, t_words), "the future answer's time and the HIL_SENSOR's in the error");
    uint64_t steps = st.steps;
    const double older[16] = {0.25, 0.25};
    answer(&px4, b, V2, t_now - 4000, older, 1);
    EXPECT(one_frame(b, 0.05, 0.0, &st) == TSP_TIMEOUT && st.steps == steps && st.last_answer_us == t_now - 4000 &&
           st.controls[0] == 0.25 && st.mode == 1, "an older answer alone: its outputs taken, no step");
    answer(&px4, b, V2, t_now - 4000, older, 129);
    answer(&px4, b, V2, t_now, known, 129);
    EXPECT(one_frame(b, 5.0, 0.0, &st) == TSP_CHUNK_DONE && st.steps == steps + 1 && rec[R_IN] == -425.0,
           "an older answer, then this frame's: stepped with this frame's");

    /* the parser in the lockstep: MAVLink 1, truncated, signed, split across writes, after garbage, after a
     * frame of another message, after a copy with a bad checksum */
    double c[16] = {0};
    for (int how = 0; how < 9; how++) {
        c[0] = c[1] = 0.1 * (how + 1);
        c[4] = how % 2 ? 0.0 : 0.5;   /* (the truncated frames drop the zero servos: zero-filled, as they were) */
        c[5] = 0.0;
        uint8_t buf[2 * MAV_MAX_FRAME + 64];
        int n = 0;
        uint64_t tu = next_us(b);
        uint64_t bad_crc = st.bad_crc, skipped = st.skipped_bytes, unknown = st.unknown;
        int timeouts = 0;
        if (how == 0) n = actuator_frame(buf, V1, tu, c, 129, px4.seq++);
        if (how == 1) n = actuator_frame(buf, TRUNCATED, tu, c, 0, px4.seq++);   /* (24 bytes of payload) */
        if (how == 2) n = actuator_frame(buf, SIGNED, tu, c, 129, px4.seq++);
        if (how == 3) n = actuator_frame(buf, SIGNED | TRUNCATED, tu, c, 0, px4.seq++);
        if (how == 4) {   /* garbage: bytes that are no frame, a stray 0xFD with a short length, then the frame */
            static const char g[] = "\x00\xfd\x07garbage";
            memcpy(buf, g, sizeof g - 1);
            n = (int)sizeof g - 1;
            n += actuator_frame(buf + n, V2, tu, c, 129, px4.seq++);
        }
        if (how == 5) {   /* a frame of a message the bridge does not read (ATTITUDE), then the answer */
            memcpy(buf, ref("attitude")->b, (size_t)ref("attitude")->n);
            n = ref("attitude")->n;
            n += actuator_frame(buf + n, V2, tu, c, 129, px4.seq++);
        }
        if (how == 6) {   /* a damaged copy, then the answer */
            n = actuator_frame(buf, V2, tu, known, 129, px4.seq);
            buf[30] ^= 0x04;
            n += actuator_frame(buf + n, V2, tu, c, 129, px4.seq++);
        }
        if (how == 7) {   /* the frame in two writes: the first half alone is not an answer */
            n = actuator_frame(buf, V2, tu, c, 129, px4.seq++);
            send_to_bridge(&px4, b, buf, 7);
            timeouts += one_frame(b, 0.05, 0.0, &st) == TSP_TIMEOUT;
            memmove(buf, buf + 7, (size_t)(n - 7));
            n -= 7;
        }
        if (how == 8) {   /* two stray bytes announcing a long frame, then the answer, and nothing more */
            buf[0] = MAV_STX2;
            buf[1] = 240;
            n = 2 + actuator_frame(buf + 2, V2, tu, c, 129, px4.seq++);
        }
        send_to_bridge(&px4, b, buf, n);
        int rc = one_frame(b, how == 8 ? 0.5 : 5.0, 0.0, &st);
        int good = rc == TSP_CHUNK_DONE && rec[R_IN + 1] == 850.0 * (double)(float)c[1] &&
                   rec[R_IN + 2] == -0.5 * (double)(float)c[4] && st.waiting_us == tu && st.last_answer_us == tu;
        if (how == 4) good &= st.skipped_bytes > skipped && st.unknown > unknown;
        if (how == 5) good &= st.unknown > unknown;
        if (how == 1 || how == 3) good &= st.mode == 0;
        if (how == 6) good &= st.bad_crc > bad_crc;
        if (how == 7) good &= timeouts == 1;
        if (!good) {
            printf("FAIL: PX4's answer of kind %d: rc %d, omega2 %g, delta1 %g, %s\n", how, rc, rec[R_IN + 1],
                   rec[R_IN + 2], st.error);
            failures++;
        }
        checks++;
    }
    EXPECT(sync_with(&px4, &st) && px4.time_errors == 0, "still one HIL_SENSOR per frame");

    /* no answer: the timeout (the HIL_SENSOR is not sent again), the wall limit, the spin before blocking */
    steps = st.steps;
    uint64_t frames = st.frames;
    t_now = next_us(b);
    EXPECT(one_frame(b, 0.05, 0.0, &st) == TSP_TIMEOUT && st.waiting_us == t_now && st.steps == steps &&
           st.frames == frames + 1, "no answer: the timeout");
    EXPECT(one_frame(b, 5.0, 0.05, &st) == TSP_WALL && st.frames == frames + 1, "no answer: the wall limit");
    b->cfg.spin_us = 200;
    EXPECT(one_frame(b, 0.05, 0.0, &st) == TSP_TIMEOUT && st.spin_misses == 1 && st.spin_ns >= 200000u,
           "no answer: the spin, then the timeout");
    answer(&px4, b, V2, t_now, known, 129);
    EXPECT(one_frame(b, 5.0, 0.0, &st) == TSP_CHUNK_DONE && st.steps == steps + 1 && st.frames == frames + 1,
           "answered at last: served");
    b->cfg.spin_us = 0;
    EXPECT(sync_with(&px4, &st) && px4.time_errors == 0, "the HIL_SENSOR waited on was sent once");

    /* PX4 closes the connection while the bridge waits for it */
    EXPECT(one_frame(b, 0.05, 0.0, &st) == TSP_TIMEOUT, "waiting");
    close(px4.fd);
    EXPECT(one_frame(b, 5.0, 0.0, &st) == TSP_CLOSED, "the connection closed: TSP_CLOSED");
    EXPECT(one_frame(b, 5.0, 0.0, &st) == TSP_CLOSED, "and again");
    tsp_close(b);
    tsp_close(NULL);

    /* a mixer reading an output PX4 does not send: refused on PX4's first answer, naming it */
    cfg.port = (int)ports[1];
    cfg.core.channel[2] = 19;
    b = tsp_open(&cfg, err, sizeof err);
    EXPECT(b != NULL, "a bridge reading output 20");
    if (b) {
        memset(&px4, 0, sizeof px4);
        px4.fd = connect_px4((int)ports[1]);
        EXPECT(px4.fd >= 0 && one_frame(b, 5.0, 0.0, &st) == TSP_CHUNK_DONE, "one frame before PX4's answer");
        answer(&px4, b, V2, next_us(b), known, 129);
        EXPECT(one_frame(b, 5.0, 0.0, &st) == TSP_ERROR &&
               has(st.error, "the mixer reads PX4 output 20 for delta1: HIL_ACTUATOR_CONTROLS carries 16"), "output 20");
        close(px4.fd);
        tsp_close(b);
    }
    cfg.core.channel[2] = 4;

    /* the null model (benchmarks): no FMU step, the vehicle standing still on its tail */
    cfg.port = (int)ports[2];
    cfg.null_model = 1;
    b = tsp_open(&cfg, err, sizeof err);
    EXPECT(b != NULL, "a null-model bridge");
    if (b) {
        memset(&px4, 0, sizeof px4);
        px4.fd = connect_px4((int)ports[2]);
        ok = px4.fd >= 0;
        int still = 1;
        const double thrust[16] = {0.7, 0.7, 0, 0, 0.2, -0.2};
        for (int f = 0; f < 100; f++) {
            if (f >= 3) answer(&px4, b, V2, next_us(b), thrust, 129);
            ok &= one_frame(b, 5.0, 0.0, &st) == TSP_CHUNK_DONE && sync_with(&px4, &st);
            still &= close_to(px4.acc[0], 0.0, 1e-4) && close_to(px4.acc[1], 0.0, 1e-4) &&
                     close_to(px4.acc[2], -9.81, 1e-4) && fabs(px4.gyro[0]) < 1e-5 && fabs(px4.gyro[1]) < 1e-5 &&
                     fabs(px4.gyro[2]) < 1e-5;
        }
        EXPECT(ok && st.steps == 100 && st.answers == 97 && st.locked && fabs(st.t - 100 * DT) < 1e-9,
               "the null model: 100 frames");
        EXPECT(still, "the null model: standing still, -g along PX4's z, no rotation");
        EXPECT(st.fmu_ns == 0 && st.rec_rows == 0 && b->core.steps == 0, "the null model: the FMU never stepped");
        EXPECT(st.inputs[0] == -850.0 * (double)(float)0.7 && st.inputs[3] == -0.5 * (double)(float)-0.2,
               "the null model: the mixer still runs");
        EXPECT(px4.gps == 4 && abs(px4.lat - 435650000) <= 1 && abs(px4.lon - 14750000) <= 1, "the null model: at home");
        close(px4.fd);
        tsp_close(b);
    }
    free(rec);
    printf("%d checks, %d failures\n", checks, failures);
    return failures ? 1 : 0;
}
