/* The lockstep bridge between ArduPilot SITL and the TailSitter FMU over ArduPilot's JSON physics
 * interface (libraries/SITL/examples/JSON/readme.md; its side: libraries/SITL/SIM_JSON.cpp): not
 * part of any FMU.  tailsitter_fmu/sitl/bridge.py loads it with ctypes (it is built into the host
 * library dist/loop/<platform>/tsloop.so beside the closed-loop master) and calls tss_serve in
 * chunks of simulated time; between two chunks Python records, talks MAVLink and watches the flight.
 *
 * Per servo packet (UDP, little endian: uint16 magic 18458, uint16 frame_rate, uint32 frame_count,
 * uint16 pwm[16]; or magic 29569 with pwm[32]):
 *
 *   - frame_count == the last one: ArduPilot re-sent a frame whose reply it missed: the same reply
 *     again, no step;
 *   - frame_count <  the last one: ArduPilot restarted: the FMU is instantiated afresh (start
 *     values, t = 0), then the frame is served;
 *   - otherwise: the mixer turns the PWM of four outputs into omega1 omega2 delta1 delta2
 *     (input = gain (pwm - zero), clamped to [lo, hi]; a PWM outside [accept_lo, accept_hi] is an
 *     error), the wind at t is interpolated from the table, one fmi2DoStep(t, 1/frame_rate), and the
 *     reply is one JSON line of the FMU's sensor outputs at t + 1/frame_rate, sent to the packet's
 *     sender.  The FMU, the mixer, the wind and the recording are sitl_core.h's, which the PX4 bridge
 *     (sitl_px4.c) shares.
 *
 * The JSON is written for ArduPilot's parser (compact: `"key":value`, vectors `[a,b,c]`):
 *   {"timestamp":t,"imu":{"gyro":[gyro_x,gyro_y,gyro_z],"accel_body":[accel_x,accel_y,accel_z]},
 *    "position":[pos_n,pos_e,pos_d],"velocity":[vel_n,vel_e,vel_d],
 *    "quaternion":[quat_w,quat_x,quat_y,quat_z],"airspeed":airspeed}
 * ArduPilot's body axes (x nose, y right wing, z belly) are the FMU's b1 b2 b3 and its quaternion
 * (q1 = scalar, body to NED) is the FMU's Hamilton quaternion: no conversion (docs/sitl.md).
 *
 * Nothing is allocated per packet; every wait is bounded (tss_serve's timeout and wall limit); the wait for the
 * next packet may spin first (TssConfig.spin_us, next_packet). */
#include "sitl_net.h"
#include "sitl_core.h"

#define TSS_MAGIC16 18458
#define TSS_MAGIC32 29569
#define TSS_SIZE16 (8 + 2 * 16)
#define TSS_SIZE32 (8 + 2 * 32)
#define TSS_N_SENSORS 17   /* gyro_x..z accel_x..z pos_n..d vel_n..d quat_w..z airspeed: the core's outputs */
#define TSS_REPLY_MAX 640  /* >= 116 + 18 x 24 (format_reply) */

/* tss_serve's results */
enum { TSS_CHUNK_DONE = 0, TSS_TIMEOUT = 1, TSS_RESTARTED = 2, TSS_WALL = 3, TSS_ERROR = -1 };

typedef struct {
    CoreConfig core;              /* the FMU (core.out_vr: the TSS_N_SENSORS sensors of the reply), the mixer
                                     (outputs: the servo channels' PWM), the wind, the recording */
    const char *address; int port;   /* the UDP socket to listen on */
    /* waiting for a packet: spin on non-blocking reads for up to spin_us before blocking in poll (0: block at
     * once; POSIX only).  A thread still running when its packet arrives needs no wake-up through the scheduler
     * (on a virtual machine whose idle cores halt, a wake-up costs tens of us: bench/README.md) */
    int spin_us;
} TssConfig;

typedef struct {
    double t;                     /* simulated time of the FMU */
    double frame_rate;            /* of the last packet, Hz */
    uint32_t frame_count;         /* of the last packet */
    uint64_t packets, steps, repeats, restarts;
    uint64_t busy_ns;             /* time spent serving packets (received -> reply sent) */
    uint64_t fmu_ns, json_ns, send_ns;   /* ... of which: the FMU (set, step, get), the JSON, sendto */
    uint64_t spin_hits;           /* packets read while spinning (cfg.spin_us) */
    uint64_t spin_misses;         /* ... the spin ran out and the wait went on in poll */
    uint64_t spin_ns;             /* time spent spinning (a core's time the spin costs) */
    uint64_t cpu_ns;              /* the CPU time of the thread serving (all tsp/tss_serve calls) */
    size_t rec_rows;              /* rows recorded by the last tss_serve call */
    uint16_t pwm[32];             /* of the last packet */
    int n_pwm;
    double inputs[4];             /* the model inputs of the last packet */
    char peer[64];                /* address:port of ArduPilot */
    char error[768];
} TssStatus;

typedef struct {
    TssConfig cfg;
    Core core;
    Socket sock;
    int started;                  /* a packet was served since the last instantiation */
    struct sockaddr_storage peer;
    socklen_t_ peer_len;
    char reply[TSS_REPLY_MAX];
    int reply_len;
    TssStatus st;
} Bridge;

static int fail(Bridge *b, const char *fmt, ...)
#if defined(__GNUC__) && !defined(_WIN32)
    __attribute__((format(printf, 2, 3)))
#endif
    ;
static int fail(Bridge *b, const char *fmt, ...) {
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(b->st.error, sizeof b->st.error, fmt, ap);
    va_end(ap);
    return TSS_ERROR;
}

/* x in fixed notation with 9 decimals (what ArduPilot's atof and sscanf("%f") read; 1e-9 is finer than
 * the float32 they read into, and than the double of its position): a few times faster than printf's
 * %.9g, which was a quarter of the bridge's time per frame.  |x| >= 1e9 (no state of this model) falls
 * back to %.9g.  Returns the characters written (at most 24). */
static int put_number(char *p, double x) {
    static const uint64_t E9 = 1000000000u;
    if (!(fabs(x) < 1e9)) return snprintf(p, 25, "%.9g", x);
    char *s = p;
    if (x < 0) {
        *p++ = '-';
        x = -x;
    }
    uint64_t v = (uint64_t)(x * 1e9 + 0.5);   /* < 1e18 + 1 < 2^64 */
    uint64_t ip = v / E9, fp = v % E9;
    char digits[20];
    int n = 0;
    do {
        digits[n++] = (char)('0' + (int)(ip % 10));
        ip /= 10;
    } while (ip);
    while (n) *p++ = digits[--n];
    *p++ = '.';
    for (int i = 8; i >= 0; i--) {
        p[i] = (char)('0' + (int)(fp % 10));
        fp /= 10;
    }
    return (int)(p + 9 - s);
}

static char *put_text(char *p, const char *text) {
    while (*text) *p++ = *text++;
    return p;
}

static char *put_vector(char *p, const char *key, const double *v, int n) {
    p = put_text(p, key);
    *p++ = '[';
    for (int i = 0; i < n; i++) {
        if (i) *p++ = ',';
        p += put_number(p, v[i]);
    }
    *p++ = ']';
    return p;
}

/* {"timestamp":t,"imu":{"gyro":[..],"accel_body":[..]},"position":[..],"velocity":[..],"quaternion":[..],
 *  "airspeed":a}\n -- 116 characters of keys, brackets and commas, 18 numbers of at most 24 */
static int format_reply(Bridge *b, const double *y) {
    char *p = b->reply;
    p = put_text(p, "{\"timestamp\":");
    p += put_number(p, b->core.t);
    p = put_vector(p, ",\"imu\":{\"gyro\":", y, 3);
    p = put_vector(p, ",\"accel_body\":", y + 3, 3);
    p = put_vector(p, "},\"position\":", y + 6, 3);
    p = put_vector(p, ",\"velocity\":", y + 9, 3);
    p = put_vector(p, ",\"quaternion\":", y + 12, 4);
    p = put_text(p, ",\"airspeed\":");
    p += put_number(p, y[16]);
    p = put_text(p, "}\n");
    b->reply_len = (int)(p - b->reply);
    return 0;
}

static int send_reply(Bridge *b) {
    int sent = (int)sendto(b->sock, b->reply, (size_t)b->reply_len, 0, (const struct sockaddr *)&b->peer, b->peer_len);
    if (sent != b->reply_len) return fail(b, "sending the JSON reply to %s failed", b->st.peer);
    return 0;
}

static void describe_peer(Bridge *b) {
    char host[48] = "?";
    int port = 0;
    if (b->peer.ss_family == AF_INET) {
        const struct sockaddr_in *a = (const struct sockaddr_in *)&b->peer;
        inet_ntop(AF_INET, &a->sin_addr, host, sizeof host);
        port = ntohs(a->sin_port);
    } else if (b->peer.ss_family == AF_INET6) {
        const struct sockaddr_in6 *a = (const struct sockaddr_in6 *)&b->peer;
        inet_ntop(AF_INET6, &a->sin6_addr, host, sizeof host);
        port = ntohs(a->sin6_port);
    }
    snprintf(b->st.peer, sizeof b->st.peer, "%s:%d", host, port);
}

/* One packet of n bytes: 0 (served), TSS_RESTARTED (served after a restart) or TSS_ERROR. */
static int serve_packet(Bridge *b, const unsigned char *p, int n) {
    unsigned magic = (unsigned)p[0] | ((unsigned)p[1] << 8);
    int n_pwm = 0;
    if (n >= 2 && magic == TSS_MAGIC16 && n == TSS_SIZE16) n_pwm = 16;
    else if (n >= 2 && magic == TSS_MAGIC32 && n == TSS_SIZE32) n_pwm = 32;
    else {
        describe_peer(b);
        return fail(b, "a packet of %d bytes with magic %u from %s is not an ArduPilot JSON servo packet (%d bytes "
                    "with magic %d, or %d bytes with magic %d)", n, n >= 2 ? magic : 0u, b->st.peer, TSS_SIZE16,
                    TSS_MAGIC16, TSS_SIZE32, TSS_MAGIC32);
    }
    unsigned rate = (unsigned)p[2] | ((unsigned)p[3] << 8);
    uint32_t count = (uint32_t)p[4] | ((uint32_t)p[5] << 8) | ((uint32_t)p[6] << 16) | ((uint32_t)p[7] << 24);
    if (rate == 0) return fail(b, "servo packet %lu from %s has frame rate 0", (unsigned long)count, b->st.peer);
    int restarted = 0;
    if (b->started && count == b->st.frame_count) {   /* a repeat: the same reply, no step */
        b->st.repeats++;
        return send_reply(b);
    }
    if (b->started && count < b->st.frame_count) {    /* ArduPilot restarted */
        describe_peer(b);
        if (core_instantiate(&b->core)) return TSS_ERROR;
        b->started = 0;
        b->st.restarts++;
        restarted = 1;
    }
    uint16_t pwm[32];
    double values[32];
    for (int i = 0; i < n_pwm; i++) {
        pwm[i] = (uint16_t)(p[8 + 2 * i] | (p[9 + 2 * i] << 8));
        values[i] = (double)pwm[i];
    }
    int m = core_mix(&b->core, values, n_pwm);
    if (m <= -100) {
        int ch = b->core.cfg.channel[-100 - m];
        return fail(b, "servo output %d (SERVO%d) = %u us at t = %.3f s is outside the mixer's accepted range "
                    "%g..%g us", ch + 1, ch + 1, (unsigned)pwm[ch], b->core.t, b->core.cfg.accept_lo[-100 - m],
                    b->core.cfg.accept_hi[-100 - m]);
    }
    if (m < 0) return fail(b, "the mixer reads servo output %d, the packets carry %d", b->core.cfg.channel[-2 - m] + 1,
                           n_pwm);
    uint64_t f0 = b->core.fmu_ns;
    if (core_step(&b->core, 1.0 / (double)rate)) return TSS_ERROR;   /* (its reason is in st.error) */
    uint64_t t1 = core_now_ns();
    if (format_reply(b, b->core.y)) return TSS_ERROR;
    uint64_t t2 = core_now_ns();
    if (send_reply(b)) return TSS_ERROR;
    uint64_t t3 = core_now_ns();
    b->st.steps++;
    b->st.fmu_ns += b->core.fmu_ns - f0;
    b->st.json_ns += t2 - t1;
    b->st.send_ns += t3 - t2;
    b->started = 1;
    b->st.frame_count = count;
    b->st.frame_rate = (double)rate;
    memcpy(b->st.pwm, pwm, (size_t)n_pwm * sizeof pwm[0]);
    b->st.n_pwm = n_pwm;
    memcpy(b->st.inputs, b->core.u, sizeof b->st.inputs);
    return restarted ? TSS_RESTARTED : 0;
}

LOOP_EXPORT void tss_close(Bridge *b);

/* Loads the FMU, instantiates it, binds the socket: the bridge, or NULL with the reason in err. */
LOOP_EXPORT Bridge *tss_open(const TssConfig *cfg, char *err, size_t err_len) {
    Bridge *b = (Bridge *)calloc(1, sizeof *b);
    if (!b) {
        snprintf(err, err_len, "out of memory");
        return NULL;
    }
    b->cfg = *cfg;
    b->sock = BAD_SOCKET;
    if (cfg->core.n_out != TSS_N_SENSORS) {
        snprintf(err, err_len, "the JSON reply needs %d sensor outputs, %u given", TSS_N_SENSORS,
                 (unsigned)cfg->core.n_out);
        free(b);
        return NULL;
    }
    for (int i = 0; i < 4; i++) {
        if (cfg->core.channel[i] < 0 || cfg->core.channel[i] >= 32) {
            snprintf(err, err_len, "mixer channel %d is not a servo output 1..32", cfg->core.channel[i] + 1);
            free(b);
            return NULL;
        }
    }
    if (core_open(&b->core, &cfg->core, b->st.error, sizeof b->st.error)) {
        snprintf(err, err_len, "%s", b->st.error);
        tss_close(b);
        return NULL;
    }
#ifdef _WIN32
    WSADATA wsa;
    if (WSAStartup(MAKEWORD(2, 2), &wsa) != 0) {
        snprintf(err, err_len, "WSAStartup failed");
        tss_close(b);
        return NULL;
    }
#endif
    struct sockaddr_in a;
    memset(&a, 0, sizeof a);
    a.sin_family = AF_INET;
    a.sin_port = htons((unsigned short)cfg->port);
    if (inet_pton(AF_INET, cfg->address, &a.sin_addr) != 1) {
        snprintf(err, err_len, "%s is not an IPv4 address", cfg->address);
        tss_close(b);
        return NULL;
    }
    b->sock = socket(AF_INET, SOCK_DGRAM, 0);
    if (b->sock == BAD_SOCKET || bind(b->sock, (struct sockaddr *)&a, sizeof a) != 0) {
#ifdef _WIN32
        const char *why = "bind failed (is another bridge or simulator using it?)";
#else
        const char *why = strerror(errno);
#endif
        snprintf(err, err_len, "cannot listen on UDP %s:%d: %s", cfg->address, cfg->port, why);
        tss_close(b);
        return NULL;
    }
    if (net_nonblocking(b->sock)) {   /* reads never block (the spin of next_packet); the waiting is poll's */
        snprintf(err, err_len, "cannot make the UDP socket non-blocking");
        tss_close(b);
        return NULL;
    }
    return b;
}

/* Waits for the next packet and reads it into buf: 0 with its size in *n, or
 * TSS_TIMEOUT (nothing for timeout_s), TSS_WALL (wall_end, when not 0, passed), TSS_ERROR.
 * The socket is non-blocking: with cfg.spin_us > 0 it first tries to read for up to spin_us (counted in
 * st.spin_*), then waits in poll as without it. */
static int next_packet(Bridge *b, unsigned char *buf, size_t size, double timeout_s, uint64_t wall_end, int *n) {
    if (b->cfg.spin_us > 0) {
        uint64_t t0 = core_now_ns(), t = t0, spin_end = t0 + (uint64_t)b->cfg.spin_us * 1000u;
        if (wall_end && spin_end > wall_end) spin_end = wall_end;
        do {
            b->peer_len = (socklen_t_)sizeof b->peer;
            *n = (int)recvfrom(b->sock, (char *)buf, size, 0, (struct sockaddr *)&b->peer, &b->peer_len);
            if (*n >= 0) {
                b->st.spin_hits++;
                b->st.spin_ns += core_now_ns() - t0;
                return 0;
            }
            if (!net_would_block()) return fail(b, "receiving a servo packet failed");
            t = core_now_ns();
        } while (t < spin_end);
        b->st.spin_misses++;
        b->st.spin_ns += t - t0;
    }
    for (;;) {
        uint64_t t0 = core_now_ns();
        if (wall_end && t0 >= wall_end) return TSS_WALL;
        int ready = net_wait(b->sock, 0, net_wait_ms(timeout_s, t0, wall_end));
        if (ready < 0) return fail(b, "waiting for ArduPilot's servo packets failed");
        if (ready == 0) {
            uint64_t now = core_now_ns();
            if (wall_end && now >= wall_end) return TSS_WALL;
            if ((double)(now - t0) * 1e-9 >= timeout_s - 1e-3) return TSS_TIMEOUT;
            continue;   /* (interrupted) */
        }
        b->peer_len = (socklen_t_)sizeof b->peer;
        *n = (int)recvfrom(b->sock, (char *)buf, size, 0, (struct sockaddr *)&b->peer, &b->peer_len);
        if (*n < 0 && net_would_block()) continue;
        if (*n < 0) return fail(b, "receiving a servo packet failed");
        return 0;
    }
}

/* Serves packets until the FMU's time reaches t_until (TSS_CHUNK_DONE), no packet came for
 * timeout_s (TSS_TIMEOUT), ArduPilot restarted (TSS_RESTARTED, after serving the first frame),
 * wall_s of wall time passed (TSS_WALL), or an error (TSS_ERROR, st.error).  Recorded rows start at
 * the beginning of cfg.core.rec on every call (st.rec_rows). */
LOOP_EXPORT int tss_serve(Bridge *b, double t_until, double timeout_s, double wall_s, TssStatus *out) {
    unsigned char buf[256];
    int rc = TSS_CHUNK_DONE;
    uint64_t wall_end = wall_s > 0 ? core_now_ns() + (uint64_t)(wall_s * 1e9) : 0;
    uint64_t cpu0 = core_thread_cpu_ns();
    b->st.error[0] = '\0';
    b->core.rows = 0;
    while (b->core.t < t_until - 1e-12) {
        if (core_rows_full(&b->core)) break;   /* the chunk's rows are full */
        int n = 0;
        int got = next_packet(b, buf, sizeof buf, timeout_s, wall_end, &n);
        if (got != 0) {
            rc = got;
            break;
        }
        uint64_t t1 = core_now_ns();
        if (!b->st.packets++) describe_peer(b);
        int r = serve_packet(b, buf, n);
        b->st.busy_ns += core_now_ns() - t1;
        if (r == TSS_ERROR || r == TSS_RESTARTED) {
            rc = r;
            break;
        }
    }
    b->st.cpu_ns += core_thread_cpu_ns() - cpu0;
    b->st.t = b->core.t;
    b->st.rec_rows = b->core.rows;
    if (out) *out = b->st;
    return rc;
}

LOOP_EXPORT void tss_close(Bridge *b) {
    if (!b) return;
    if (b->sock != BAD_SOCKET) close_socket(b->sock);
#ifdef _WIN32
    WSACleanup();
#endif
    core_close(&b->core);
    free(b);
}
