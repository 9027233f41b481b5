/* The lockstep bridge between PX4 SITL and the TailSitter FMU: the simulator side of PX4's
 * simulator_mavlink module (src/modules/simulation/simulator_mavlink/SimulatorMavlink.cpp), not part of
 * any FMU.  tailsitter_fmu/sitl/px4_bridge.py loads it from the host library tsloop and calls tsp_serve in
 * chunks of simulated time, as it does the ArduPilot bridge (sitl_bridge.c); both share sitl_core.h.
 *
 * PX4 is the TCP client: it connects to port 4560 + instance, where the bridge listens.  Then, frame after
 * frame of dt (1/250 s: PX4's IMU_INTEG_RATE):
 *
 *   - the bridge sends HIL_SENSOR of time t (and HIL_GPS every gps_every frames, HIL_STATE_QUATERNION every
 *     state_every frames), computed from the FMU's outputs at t;
 *   - once PX4 has answered a first time, it waits for the HIL_ACTUATOR_CONTROLS whose time_usec is that
 *     HIL_SENSOR's (PX4 sends one per control cycle, after its whole chain of that time step has run);
 *     before that first answer PX4's boot runs on the wall clock and must not be waited on: the frames
 *     are then paced at pace_s of wall time each, with the vehicle's controls at zero;
 *   - the mixer turns the answer's controls[16] into omega1 omega2 delta1 delta2 (sitl_core.h: a value
 *     outside the accepted range, or not a number, is an error naming the output), and the FMU steps dt.
 *
 * Frames (docs/sitl-px4.md; PX4's tailsitter body frame is its hover frame, FRD, level when the vehicle
 * stands on its tail): x_px4 = b3 (the belly), y_px4 = b2 (the right wing), z_px4 = -b1 (nose to tail),
 * i.e. v_px4 = (v_z, v_y, -v_x) of the FMU's body components, the rotation PX4's SIH applies to a
 * tailsitter's wing segments (_R_S2B = Ry(+90 deg)).  The attitude is q_px4 = q_fmu (x) q(Ry(-90 deg)).
 *
 * The sensors (HIL_SENSOR, every frame, fields_updated 0x1FFF):
 *   accelerometer and gyro: the FMU's IMU outputs in PX4's frame (+ white noise of accel_sd, gyro_sd);
 *   magnetometer: the field at the home (NED, gauss, from Python: WMM2025) in PX4's frame (+ mag_sd);
 *   barometer: the ISA standard atmosphere at the height home_alt - pos_d (101325 Pa, 288.15 K, 6.5 K/km)
 *     (+ baro_sd Pa), its temperature, and the height as pressure_alt;
 *   differential pressure: a pitot along the nose, 0.5 rho u_a |u_a| (u_a the air-relative speed along b1,
 *     rho the FMU's air density) (+ dpres_sd Pa): PX4's airspeed is then u_a;
 * HIL_GPS: the latitude and longitude of the position about the home by the azimuthal equidistant projection
 *   on a sphere of 6371 km that PX4's own MapProjection inverts (src/lib/geo: reproject), so that PX4's local
 *   position is the FMU's; the velocity, the course, fix 3D, 10 satellites, eph and epv; + a first-order
 *   Gauss-Markov bias (gps_bias_sd_h/_v, time constant gps_bias_tau) and white noise (gps_sd_h/_v, gps_vel_sd);
 * HIL_STATE_QUATERNION: the truth (attitude, rates, position, velocity, airspeed, acceleration) in PX4's
 *   frame: PX4 logs it as its ground truth.
 * With every noise at 0 a dither of 1e-6 of each value's scale is added: PX4's sensor validator takes a
 * value repeated exactly 100 times for a stuck sensor.
 *
 * Nothing is allocated per frame; every wait is bounded (tsp_serve's timeout and wall limit). */
#include "sitl_net.h"
#include "sitl_core.h"
#include "sitl_mavlink.h"

#define TSP_N_SENSORS 16   /* gyro_x..z accel_x..z pos_n..d vel_n..d quat_w..z */
#define TSP_N_CONTROLS 16
#define TSP_PI 3.14159265358979323846

/* tsp_serve's results */
enum { TSP_CHUNK_DONE = 0, TSP_TIMEOUT = 1, TSP_CLOSED = 2, TSP_WALL = 3, TSP_ERROR = -1 };

typedef struct {
    CoreConfig core;              /* the FMU, the mixer (outputs: controls[0..15]), the wind, the recording */
    const char *address; int port;   /* where the bridge listens for PX4 (TCP) */
    double dt;                    /* s of physics per frame (one HIL_SENSOR) */
    int gps_every;                /* frames per HIL_GPS */
    int state_every;              /* frames per HIL_STATE_QUATERNION (0: none) */
    double pace_s;                /* wall seconds per frame until PX4's first answer */
    double home_lat, home_lon, home_alt;   /* deg, deg, m above mean sea level */
    double mag_ned[3];            /* the geomagnetic field at the home, gauss */
    double rho;                   /* air density of the FMU, kg/m^3 (the pitot's) */
    uint64_t gps_epoch_us;        /* HIL_GPS.time_usec at t = 0 (UNIX time: PX4's UTC clock and log names) */
    double accel_sd, gyro_sd, mag_sd, baro_sd, dpres_sd;   /* white noise per sample: m/s^2, rad/s, gauss, Pa, Pa */
    double gps_sd_h, gps_sd_v, gps_vel_sd;                 /* m, m, m/s */
    double gps_bias_sd_h, gps_bias_sd_v, gps_bias_tau;     /* m, m, s */
    double eph, epv;              /* m: the accuracies HIL_GPS reports */
    uint64_t seed;
    int sysid, compid;            /* of the bridge's messages */
    int spin_us;                  /* waiting for PX4's answer: spin this long on non-blocking reads first */
    int null_model;               /* benchmarks only (bench/sitl_px4_bench.py): no FMU step, the vehicle stands
                                     still (the cheapest backend there is: PX4's own limit) */
} TspConfig;

typedef struct {
    double t;                     /* simulated time of the FMU */
    uint64_t frames, answers, steps, gps_sent, state_sent;
    uint64_t busy_ns, fmu_ns, encode_ns, send_ns, wait_ns;
    uint64_t spin_hits, spin_misses, spin_ns;
    uint64_t cpu_ns;              /* the CPU time of the thread serving (all tsp/tss_serve calls) */
    size_t rec_rows;              /* rows recorded by the last tsp_serve call */
    double controls[TSP_N_CONTROLS];   /* of PX4's last answer */
    int mode;                     /* its mode (bit 7: armed) */
    int connected, locked;        /* PX4 connected; PX4 answered a first time (lockstep) */
    uint64_t last_answer_us, waiting_us;   /* time_usec of the last answer; of the HIL_SENSOR waited for */
    double inputs[4];             /* the model inputs of the last step */
    uint64_t bad_crc, skipped_bytes, unknown, others;   /* what PX4 sent besides its answers */
    char peer[64];
    char error[768];
} TspStatus;

typedef struct {
    uint64_t s[4];
    int have;
    double spare;
} Rng;

typedef struct {
    TspConfig cfg;
    Core core;
    Socket listener, sock;
    MavParser parser;
    MavMessage msg;
    Rng rng;
    uint8_t seq;
    int sent;                     /* the HIL_SENSOR of the current t is sent */
    uint64_t pace_start_ns, paced;
    double bias[3];               /* the GPS position bias, m (N, E, D) */
    uint8_t frame[3 * MAV_MAX_FRAME];
    TspStatus st;
} Px4;

static int fail(Px4 *b, const char *fmt, ...)
#if defined(__GNUC__) && !defined(_WIN32)
    __attribute__((format(printf, 2, 3)))
#endif
    ;
static int fail(Px4 *b, const char *fmt, ...) {
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(b->st.error, sizeof b->st.error, fmt, ap);
    va_end(ap);
    return TSP_ERROR;
}

/* --- noise: xoshiro256+ (seeded by splitmix64), normal deviates by the polar method --------------- */
static uint64_t splitmix(uint64_t *x) {
    uint64_t z = (*x += 0x9E3779B97F4A7C15ull);
    z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
    z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
    return z ^ (z >> 31);
}

static void rng_seed(Rng *r, uint64_t seed) {
    for (int i = 0; i < 4; i++) r->s[i] = splitmix(&seed);
    r->have = 0;
}

static double rng_uniform(Rng *r) {   /* [0, 1) */
    uint64_t *s = r->s;
    uint64_t out = s[0] + s[3], t = s[1] << 17;
    s[2] ^= s[0];
    s[3] ^= s[1];
    s[1] ^= s[2];
    s[0] ^= s[3];
    s[2] ^= t;
    s[3] = (s[3] << 45) | (s[3] >> 19);
    return (double)(out >> 11) * 0x1.0p-53;
}

static double rng_normal(Rng *r) {
    if (r->have) {
        r->have = 0;
        return r->spare;
    }
    double u, v, q;
    do {
        u = 2.0 * rng_uniform(r) - 1.0;
        v = 2.0 * rng_uniform(r) - 1.0;
        q = u * u + v * v;
    } while (q >= 1.0 || q == 0.0);
    double f = sqrt(-2.0 * log(q) / q);
    r->spare = v * f;
    r->have = 1;
    return u * f;
}

/* white noise of standard deviation sd, or the dither of a value of this scale when sd is 0 */
static double noise(Px4 *b, double sd, double scale) {
    return sd > 0.0 ? sd * rng_normal(&b->rng) : 1e-6 * scale * (rng_uniform(&b->rng) - 0.5);
}

/* --- the physics to PX4's sensors ------------------------------------------------------------------------ */
static void rotation(const double q[4], double R[3][3]) {   /* body (b1 b2 b3) to NED, Hamilton, scalar first */
    double w = q[0], x = q[1], y = q[2], z = q[3];
    R[0][0] = 1 - 2 * (y * y + z * z); R[0][1] = 2 * (x * y - w * z);     R[0][2] = 2 * (x * z + w * y);
    R[1][0] = 2 * (x * y + w * z);     R[1][1] = 1 - 2 * (x * x + z * z); R[1][2] = 2 * (y * z - w * x);
    R[2][0] = 2 * (x * z - w * y);     R[2][1] = 2 * (y * z + w * x);     R[2][2] = 1 - 2 * (x * x + y * y);
}

static void to_body(double R[3][3], const double v[3], double out[3]) {   /* R^T v */
    for (int i = 0; i < 3; i++) out[i] = R[0][i] * v[0] + R[1][i] * v[1] + R[2][i] * v[2];
}

/* the FMU's body components to PX4's tailsitter (hover) frame: (z, y, -x) */
static void to_px4(const double v[3], double out[3]) {
    out[0] = v[2];
    out[1] = v[1];
    out[2] = -v[0];
}

/* PX4's MapProjection::reproject: the latitude and longitude (deg) of n, e metres from (lat0, lon0) */
static void reproject(double lat0_deg, double lon0_deg, double n, double e, double *lat, double *lon) {
    const double R = 6371000.0, k = TSP_PI / 180.0;
    double la0 = lat0_deg * k, lo0 = lon0_deg * k, x = n / R, y = e / R, c = sqrt(x * x + y * y);
    if (c > 0.0) {
        double sc = sin(c), cc = cos(c);
        *lat = asin(cc * sin(la0) + x * sc * cos(la0) / c) / k;
        *lon = (lo0 + atan2(y * sc, c * cos(la0) * cc - x * sin(la0) * sc)) / k;
    } else {
        *lat = lat0_deg;
        *lon = lon0_deg;
    }
}

/* ISA troposphere: pressure (Pa) and temperature (K) at a height h above mean sea level (m) */
static void isa(double h, double *p, double *T) {
    *T = 288.15 - 0.0065 * h;
    *p = 101325.0 * pow(*T / 288.15, 5.25588);
}

static int send_all(Px4 *b, const uint8_t *p, int n) {
    uint64_t t0 = core_now_ns();
    while (n > 0) {
        int k = (int)send(b->sock, (const char *)p, (size_t)n, SEND_FLAGS);
        if (k <= 0) {
            if (k < 0 && net_would_block()) {   /* the send buffer is full: PX4 reads it */
                net_wait(b->sock, 1, 100);
                continue;
            }
            return fail(b, "sending to PX4 (%s) failed: the connection is gone", b->st.peer);
        }
        p += k;
        n -= k;
    }
    b->st.send_ns += core_now_ns() - t0;
    return 0;
}

/* HIL_SENSOR (and HIL_GPS, HIL_STATE_QUATERNION when due) of the FMU's state at t, in one send */
static int send_sensors(Px4 *b) {
    uint64_t t0 = core_now_ns();
    const TspConfig *c = &b->cfg;
    const double *y = b->core.y;
    double R[3][3], tmp[3], v[3];
    rotation(y + 12, R);
    uint64_t t_us = (uint64_t)llround((b->core.t + c->dt) * 1e6);   /* > 0 from the first frame on */
    int len = 0;
    Put w;

    double gyro[3], acc[3], mag[3];
    to_px4(y, gyro);
    to_px4(y + 3, acc);
    to_body(R, c->mag_ned, tmp);
    to_px4(tmp, mag);
    double h = c->home_alt - y[8], p, T;
    isa(h, &p, &T);
    double wind[3] = {b->core.u[4], b->core.u[5], b->core.u[6]};
    double air[3] = {y[9] - wind[0], y[10] - wind[1], y[11] - wind[2]};
    to_body(R, air, v);                            /* air-relative velocity in b1 b2 b3 */
    double dp = 0.5 * c->rho * v[0] * fabs(v[0]);  /* the pitot along the nose */

    w.p = b->frame + len + 10;
    put_u64(&w, t_us);
    for (int i = 0; i < 3; i++) put_f32(&w, acc[i] + noise(b, c->accel_sd, 10.0));
    for (int i = 0; i < 3; i++) put_f32(&w, gyro[i] + noise(b, c->gyro_sd, 1.0));
    for (int i = 0; i < 3; i++) put_f32(&w, mag[i] + noise(b, c->mag_sd, 0.5));
    put_f32(&w, (p + noise(b, c->baro_sd, 1e3)) * 0.01);    /* abs_pressure, hPa */
    put_f32(&w, (dp + noise(b, c->dpres_sd, 1.0)) * 0.01);  /* diff_pressure, hPa */
    put_f32(&w, h);                                           /* pressure_alt, m */
    put_f32(&w, T - 273.15);                                  /* temperature, degC */
    put_u32(&w, 0x1FFFu);                                     /* fields_updated: every sensor */
    put_u8(&w, 0);                                            /* id */
    len += mav_finish(b->frame + len, LEN_HIL_SENSOR, MSG_HIL_SENSOR, b->seq++, (uint8_t)c->sysid, (uint8_t)c->compid);

    if (c->gps_every > 0 && b->st.frames % (uint64_t)c->gps_every == 0) {
        double dt_gps = c->dt * c->gps_every;
        double k = c->gps_bias_tau > 0.0 ? exp(-dt_gps / c->gps_bias_tau) : 0.0;
        const double bsd[3] = {c->gps_bias_sd_h, c->gps_bias_sd_h, c->gps_bias_sd_v};
        for (int i = 0; i < 3; i++)   /* a first-order Gauss-Markov process of stationary deviation bsd */
            b->bias[i] = k * b->bias[i] + (bsd[i] > 0.0 ? bsd[i] * sqrt(1.0 - k * k) * rng_normal(&b->rng) : 0.0);
        double n = y[6] + b->bias[0] + noise(b, c->gps_sd_h, 1.0);
        double e = y[7] + b->bias[1] + noise(b, c->gps_sd_h, 1.0);
        double d = y[8] + b->bias[2] + noise(b, c->gps_sd_v, 1.0);
        double vn = y[9] + noise(b, c->gps_vel_sd, 1.0), ve = y[10] + noise(b, c->gps_vel_sd, 1.0);
        double vd = y[11] + noise(b, c->gps_vel_sd, 1.0);
        double lat, lon;
        reproject(c->home_lat, c->home_lon, n, e, &lat, &lon);
        double gs = hypot(vn, ve);
        double cog = atan2(ve, vn) * 180.0 / TSP_PI;
        if (cog < 0) cog += 360.0;
        w.p = b->frame + len + 10;
        put_u64(&w, c->gps_epoch_us + (uint64_t)llround(b->core.t * 1e6));
        put_i32(&w, llround(lat * 1e7));
        put_i32(&w, llround(lon * 1e7));
        put_i32(&w, llround((c->home_alt - d) * 1000.0));
        put_u16(&w, (unsigned)llround(c->eph * 100.0));
        put_u16(&w, (unsigned)llround(c->epv * 100.0));
        put_u16(&w, (unsigned)llround(fmin(gs * 100.0, 65534.0)));
        put_i16(&w, lround(fmax(-32767.0, fmin(32767.0, vn * 100.0))));
        put_i16(&w, lround(fmax(-32767.0, fmin(32767.0, ve * 100.0))));
        put_i16(&w, lround(fmax(-32767.0, fmin(32767.0, vd * 100.0))));
        put_u16(&w, gs > 0.1 ? (unsigned)lround(cog * 100.0) % 36000u : 65535u);
        put_u8(&w, 3);      /* fix_type: 3D */
        put_u8(&w, 10);     /* satellites_visible */
        put_u8(&w, 0);      /* id */
        put_u16(&w, 0);     /* yaw: not given */
        len += mav_finish(b->frame + len, LEN_HIL_GPS, MSG_HIL_GPS, b->seq++, (uint8_t)c->sysid, (uint8_t)c->compid);
        b->st.gps_sent++;
    }
    if (c->state_every > 0 && b->st.frames % (uint64_t)c->state_every == 0) {
        /* q_px4 = q_fmu (x) (cos 45, 0, -sin 45, 0) */
        const double h2 = sqrt(0.5);
        double qw = y[12], qx = y[13], qy = y[14], qz = y[15];
        double q[4] = {h2 * (qw + qy), h2 * (qx + qz), h2 * (qy - qw), h2 * (qz - qx)};
        double accm[3] = {acc[0] / 9.80665 * 1000.0, acc[1] / 9.80665 * 1000.0, acc[2] / 9.80665 * 1000.0};
        double V = sqrt(air[0] * air[0] + air[1] * air[1] + air[2] * air[2]);
        w.p = b->frame + len + 10;
        put_u64(&w, t_us);
        for (int i = 0; i < 4; i++) put_f32(&w, q[i]);
        for (int i = 0; i < 3; i++) put_f32(&w, gyro[i]);
        double lat, lon;
        reproject(c->home_lat, c->home_lon, y[6], y[7], &lat, &lon);
        put_i32(&w, llround(lat * 1e7));
        put_i32(&w, llround(lon * 1e7));
        put_i32(&w, llround((c->home_alt - y[8]) * 1000.0));
        for (int i = 0; i < 3; i++) put_i16(&w, lround(fmax(-32767.0, fmin(32767.0, y[9 + i] * 100.0))));
        put_u16(&w, (unsigned)llround(fmin(fmax(v[0], 0.0) * 100.0, 65535.0)));   /* indicated: the pitot's */
        put_u16(&w, (unsigned)llround(fmin(V * 100.0, 65535.0)));
        for (int i = 0; i < 3; i++) put_i16(&w, lround(fmax(-32767.0, fmin(32767.0, accm[i]))));
        len += mav_finish(b->frame + len, LEN_HIL_STATE_QUATERNION, MSG_HIL_STATE_QUATERNION, b->seq++,
                          (uint8_t)c->sysid, (uint8_t)c->compid);
        b->st.state_sent++;
    }
    b->st.encode_ns += core_now_ns() - t0;
    if (send_all(b, b->frame, len)) return TSP_ERROR;
    b->st.frames++;
    b->st.waiting_us = t_us;
    b->sent = 1;
    return 0;
}

/* --- the connection ---------------------------------------------------------------------------------------- */
static void describe_peer(Px4 *b, const struct sockaddr_storage *ss) {
    char host[48] = "?";
    int port = 0;
    if (ss->ss_family == AF_INET) {
        const struct sockaddr_in *a = (const struct sockaddr_in *)ss;
        inet_ntop(AF_INET, &a->sin_addr, host, sizeof host);
        port = ntohs(a->sin_port);
    }
    snprintf(b->st.peer, sizeof b->st.peer, "%s:%d", host, port);
}

/* Accepts PX4's connection: 0, TSP_TIMEOUT (none within timeout_s), TSP_WALL or TSP_ERROR. */
static int accept_px4(Px4 *b, double timeout_s, uint64_t wall_end) {
    int ready = net_wait(b->listener, 0, net_wait_ms(timeout_s, core_now_ns(), wall_end));
    if (ready < 0) return fail(b, "waiting for PX4 to connect failed");
    if (ready == 0) return wall_end && core_now_ns() >= wall_end ? TSP_WALL : TSP_TIMEOUT;
    struct sockaddr_storage ss;
    socklen_t_ len = (socklen_t_)sizeof ss;
    Socket s = accept(b->listener, (struct sockaddr *)&ss, &len);
    if (s == BAD_SOCKET) return TSP_TIMEOUT;   /* (the connection went again before it was taken) */
    int one = 1;
    setsockopt(s, IPPROTO_TCP, TCP_NODELAY, (const char *)&one, sizeof one);
#if defined(SO_NOSIGPIPE)
    setsockopt(s, SOL_SOCKET, SO_NOSIGPIPE, (const char *)&one, sizeof one);
#endif
    if (net_nonblocking(s)) {
        close_socket(s);
        return fail(b, "cannot make PX4's connection non-blocking");
    }
    b->sock = s;
    describe_peer(b, &ss);
    b->st.connected = 1;
    b->pace_start_ns = core_now_ns();
    b->paced = 0;
    return 0;
}

/* Reads what PX4 sent into the parser: 1 (bytes came), 0 (none yet), TSP_CLOSED, TSP_ERROR. */
static int read_some(Px4 *b) {
    MavParser *ps = &b->parser;
    if (ps->n >= sizeof ps->buf) {   /* a full buffer without a frame: drop it (counted) */
        ps->skipped_bytes += ps->n;
        ps->n = 0;
    }
    int k = (int)recv(b->sock, (char *)ps->buf + ps->n, sizeof ps->buf - ps->n, 0);
    if (k > 0) {
        ps->n += (size_t)k;
        return 1;
    }
    if (k == 0) return TSP_CLOSED;
    if (net_would_block()) return 0;
    return TSP_CLOSED;   /* reset by the peer */
}

/* Folds PX4's messages in the parser: 1 if the answer to the HIL_SENSOR being waited for (or, before the
 * lockstep, any answer) came, 0 otherwise, TSP_ERROR on an answer from the future. */
static int take_messages(Px4 *b) {
    int answered = 0;
    while (mav_next(&b->parser, &b->msg)) {
        if (b->msg.msgid != MSG_HIL_ACTUATOR_CONTROLS) {
            b->st.others++;
            continue;
        }
        const uint8_t *p = b->msg.payload;   /* time_usec u64, flags u64, controls f32[16], mode u8 */
        uint64_t t_us = get_u64(p);
        if (b->st.locked && t_us > b->st.waiting_us)
            return fail(b, "PX4 answered the HIL_SENSOR of t = %.6f s before it was sent (HIL_ACTUATOR_CONTROLS "
                        "time_usec %llu, the last HIL_SENSOR's %llu)", (double)t_us * 1e-6 - b->cfg.dt,
                        (unsigned long long)t_us, (unsigned long long)b->st.waiting_us);
        for (int i = 0; i < TSP_N_CONTROLS; i++) b->st.controls[i] = (double)get_f32(p + 16 + 4 * i);
        b->st.mode = p[80];
        b->st.last_answer_us = t_us;
        b->st.answers++;
        if (!b->st.locked || t_us == b->st.waiting_us) answered = 1;
        b->st.locked = 1;
    }
    b->st.bad_crc = b->parser.bad_crc;
    b->st.skipped_bytes = b->parser.skipped_bytes;
    b->st.unknown = b->parser.unknown;
    return answered;
}

/* Waits for PX4's answer to the HIL_SENSOR just sent: 0, TSP_TIMEOUT, TSP_WALL, TSP_CLOSED, TSP_ERROR. */
static int wait_answer(Px4 *b, double timeout_s, uint64_t wall_end) {
    uint64_t t0 = core_now_ns();
    uint64_t deadline = t0 + (uint64_t)(timeout_s * 1e9);
    int spun = 0;
    for (;;) {
        int got = take_messages(b);
        if (got < 0) return got;
        if (got) break;
        int r = read_some(b);
        if (r < 0 || r == TSP_CLOSED) return r == TSP_CLOSED ? TSP_CLOSED : r;
        if (r == 1) continue;
        uint64_t now = core_now_ns();
        if (!spun && b->cfg.spin_us > 0) {   /* spin first: a running thread needs no wake-up */
            uint64_t end = now + (uint64_t)b->cfg.spin_us * 1000u;
            while ((r = read_some(b)) == 0 && core_now_ns() < end) {
            }
            b->st.spin_ns += core_now_ns() - now;
            spun = 1;
            if (r == 1) {
                b->st.spin_hits++;
                continue;
            }
            b->st.spin_misses++;
            if (r == TSP_CLOSED) return TSP_CLOSED;
            now = core_now_ns();
        }
        if (now >= deadline) {
            b->st.wait_ns += now - t0;
            return TSP_TIMEOUT;
        }
        if (wall_end && now >= wall_end) {
            b->st.wait_ns += now - t0;
            return TSP_WALL;
        }
        int ready = net_wait(b->sock, 0, net_wait_ms((double)(deadline - now) * 1e-9, now, wall_end));
        if (ready < 0) return fail(b, "waiting for PX4's HIL_ACTUATOR_CONTROLS failed");
    }
    b->st.wait_ns += core_now_ns() - t0;
    return 0;
}

/* Reads everything PX4 sent and folds its messages: 0, TSP_CLOSED, TSP_ERROR.  The messages are taken after
 * each read, before the next: a read fills the parser's buffer at most, and read_some drops a full one
 * (PX4's messages beyond 4 KB before its first answer were dropped as garbage, its answer with them when it
 * straddled the buffer's end: tests/c/sitl_px4_driver.c, "a flood of PX4's HEARTBEATs"). */
static int take_all(Px4 *b) {
    int r;
    while ((r = read_some(b)) == 1)
        if (take_messages(b) < 0) return TSP_ERROR;
    if (r == TSP_CLOSED) return TSP_CLOSED;
    return take_messages(b) < 0 ? TSP_ERROR : 0;
}

/* Before PX4's first answer: take whatever it sent, and let the frame last pace_s of wall time. */
static int pace(Px4 *b, uint64_t wall_end) {
    int r = take_all(b);
    if (r) return r;
    if (b->st.locked) return 0;
    b->paced++;
    uint64_t due = b->pace_start_ns + (uint64_t)((double)b->paced * b->cfg.pace_s * 1e9);
    uint64_t now = core_now_ns();
    if (wall_end && due > wall_end) due = wall_end;
    if (due > now) {
        net_wait(b->sock, 0, (int)((due - now) / 1000000u));   /* (woken early by PX4's first answer) */
        return take_all(b);
    }
    return 0;
}

/* The controls of PX4's last answer into the model's inputs (0 or TSP_ERROR naming the output). */
static int mix(Px4 *b) {
    int r = core_mix(&b->core, b->st.controls, TSP_N_CONTROLS);
    if (r == 0) {
        memcpy(b->st.inputs, b->core.u, sizeof b->st.inputs);
        return 0;
    }
    static const char *const names[4] = {"omega1", "omega2", "delta1", "delta2"};
    if (r <= -100) {
        int i = -100 - r, ch = b->core.cfg.channel[i];
        return fail(b, "PX4 output %d (HIL_ACTUATOR_CONTROLS controls[%d], %s) = %g at t = %.3f s is outside the "
                    "mixer's accepted range %g..%g", ch + 1, ch, names[i], b->st.controls[ch], b->core.t,
                    b->core.cfg.accept_lo[i], b->core.cfg.accept_hi[i]);
    }
    int i = -2 - r;
    return fail(b, "the mixer reads PX4 output %d for %s: HIL_ACTUATOR_CONTROLS carries 16", b->core.cfg.channel[i] + 1,
                names[i]);
}

LOOP_EXPORT void tsp_close(Px4 *b);

/* Loads the FMU, instantiates it, listens on the TCP port: the bridge, or NULL with the reason in err. */
LOOP_EXPORT Px4 *tsp_open(const TspConfig *cfg, char *err, size_t err_len) {
    Px4 *b = (Px4 *)calloc(1, sizeof *b);
    if (!b) {
        snprintf(err, err_len, "out of memory");
        return NULL;
    }
    b->cfg = *cfg;
    b->listener = b->sock = BAD_SOCKET;
    if (!(cfg->dt > 0.0 && cfg->dt <= 0.1) || cfg->gps_every < 1 || cfg->state_every < 0 || !(cfg->pace_s >= 0.0)) {
        snprintf(err, err_len, "bad frame settings: dt %g s, gps_every %d, state_every %d, pace %g s", cfg->dt,
                 cfg->gps_every, cfg->state_every, cfg->pace_s);
        free(b);
        return NULL;
    }
    rng_seed(&b->rng, cfg->seed);
    if (core_open(&b->core, &cfg->core, b->st.error, sizeof b->st.error)) {
        snprintf(err, err_len, "%s", b->st.error);
        tsp_close(b);
        return NULL;
    }
    if (cfg->null_model) {   /* standing on its tail: +g along the nose, at rest */
        memset(b->core.y, 0, 12 * sizeof b->core.y[0]);
        b->core.y[3] = 9.81;
    }
#ifdef _WIN32
    WSADATA wsa;
    if (WSAStartup(MAKEWORD(2, 2), &wsa) != 0) {
        snprintf(err, err_len, "WSAStartup failed");
        tsp_close(b);
        return NULL;
    }
#endif
    struct sockaddr_in a;
    memset(&a, 0, sizeof a);
    a.sin_family = AF_INET;
    a.sin_port = htons((unsigned short)cfg->port);
    if (inet_pton(AF_INET, cfg->address, &a.sin_addr) != 1) {
        snprintf(err, err_len, "%s is not an IPv4 address", cfg->address);
        tsp_close(b);
        return NULL;
    }
    b->listener = socket(AF_INET, SOCK_STREAM, 0);
    int one = 1;
    if (b->listener != BAD_SOCKET)
        setsockopt(b->listener, SOL_SOCKET, SO_REUSEADDR, (const char *)&one, sizeof one);
    if (b->listener == BAD_SOCKET || bind(b->listener, (struct sockaddr *)&a, sizeof a) != 0 ||
        listen(b->listener, 1) != 0 || net_nonblocking(b->listener)) {
#ifdef _WIN32
        const char *why = "bind failed (is another bridge or simulator using it?)";
#else
        const char *why = strerror(errno);
#endif
        snprintf(err, err_len, "cannot listen on TCP %s:%d: %s", cfg->address, cfg->port, why);
        tsp_close(b);
        return NULL;
    }
    return b;
}

/* Serves PX4 until the FMU's time reaches t_until (TSP_CHUNK_DONE), PX4 did not connect or answer within
 * timeout_s (TSP_TIMEOUT: st.connected and st.waiting_us say which), PX4 closed the connection (TSP_CLOSED),
 * wall_s of wall time passed (TSP_WALL), or an error (TSP_ERROR, st.error).  Recorded rows start at the
 * beginning of cfg.core.rec on every call (st.rec_rows). */
LOOP_EXPORT int tsp_serve(Px4 *b, double t_until, double timeout_s, double wall_s, TspStatus *out) {
    int rc = TSP_CHUNK_DONE;
    uint64_t wall_end = wall_s > 0 ? core_now_ns() + (uint64_t)(wall_s * 1e9) : 0;
    uint64_t cpu0 = core_thread_cpu_ns();
    b->st.error[0] = '\0';
    b->core.rows = 0;
    while (b->core.t < t_until - 1e-12) {
        if (core_rows_full(&b->core)) break;
        if (b->sock == BAD_SOCKET) {
            rc = accept_px4(b, timeout_s, wall_end);
            if (rc) break;
        }
        uint64_t t0 = core_now_ns();
        if (!b->sent && (rc = send_sensors(b)) != 0) break;
        b->st.busy_ns += core_now_ns() - t0;
        if (b->st.locked) {
            rc = wait_answer(b, timeout_s, wall_end);
        } else {
            rc = pace(b, wall_end);   /* (if PX4's first answer came, it is this frame's) */
        }
        if (rc) break;
        t0 = core_now_ns();
        if (b->st.locked && (rc = mix(b)) != 0) break;
        uint64_t f0 = b->core.fmu_ns;
        if (b->cfg.null_model) {
            b->core.t += b->cfg.dt;
        } else if (core_step(&b->core, b->cfg.dt)) {   /* (its reason is in st.error) */
            rc = TSP_ERROR;
            break;
        }
        b->st.fmu_ns += b->core.fmu_ns - f0;
        b->st.steps++;
        b->sent = 0;
        b->st.busy_ns += core_now_ns() - t0;
    }
    b->st.cpu_ns += core_thread_cpu_ns() - cpu0;
    b->st.t = b->core.t;
    b->st.rec_rows = b->core.rows;
    if (out) *out = b->st;
    return rc;
}

LOOP_EXPORT void tsp_close(Px4 *b) {
    if (!b) return;
    if (b->sock != BAD_SOCKET) close_socket(b->sock);
    if (b->listener != BAD_SOCKET) close_socket(b->listener);
#ifdef _WIN32
    WSACleanup();
#endif
    core_close(&b->core);
    free(b);
}
