/* Reading and validating resources/controller.dat (ctl_data.h, docs/controller_fmu.md). */
#if defined(_WIN32) && !defined(__USE_MINGW_ANSI_STDIO)
#define __USE_MINGW_ANSI_STDIO 1   /* C99 printf (%zu) from mingw rather than msvcrt's */
#endif
#include "ctl_data.h"

#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <string.h>

#define PY_PI 3.141592653589793
#define DEG_TO_RAD (PY_PI / 180.0)

/* The names of the "settings" table, in its order (S_*). */
static const char *const SETTINGS[N_SETTINGS] = {CTL_SETTING_NAMES};
typedef char check_trim_cols[(CTL_TRIM_COLS == CTL_FORMAT_TRIM_COLS) ? 1 : -1];

static uint32_t get_u32(const unsigned char *p) {
    return (uint32_t)p[0] | (uint32_t)p[1] << 8 | (uint32_t)p[2] << 16 | (uint32_t)p[3] << 24;
}

static uint64_t get_u64(const unsigned char *p) {
    uint64_t v = 0;
    for (int i = 7; i >= 0; i--) v = (v << 8) | p[i];
    return v;
}

static double get_f64(const unsigned char *p) {
    const uint64_t v = get_u64(p);
    double d;
    memcpy(&d, &v, 8);
    return d;
}

/* CRC-32 (IEEE 802.3, zlib's crc32: reflected polynomial 0xEDB88320), slicing by 4 bytes. */
static uint32_t crc32(const unsigned char *p, size_t n) {
    uint32_t t[4][256];
    for (uint32_t i = 0; i < 256; i++) {
        uint32_t c = i;
        for (int k = 0; k < 8; k++) c = (c & 1u) ? 0xEDB88320u ^ (c >> 1) : c >> 1;
        t[0][i] = c;
    }
    for (int k = 1; k < 4; k++)
        for (uint32_t i = 0; i < 256; i++) t[k][i] = (t[k - 1][i] >> 8) ^ t[0][t[k - 1][i] & 0xFFu];
    uint32_t crc = 0xFFFFFFFFu;
    for (; n >= 4; n -= 4, p += 4) {
        crc ^= get_u32(p);
        crc = t[3][crc & 0xFFu] ^ t[2][(crc >> 8) & 0xFFu] ^ t[1][(crc >> 16) & 0xFFu] ^ t[0][crc >> 24];
    }
    for (; n > 0; n--, p++) crc = t[0][(crc ^ *p) & 0xFFu] ^ (crc >> 8);
    return crc ^ 0xFFFFFFFFu;
}

static int little_endian(void) {
    const uint32_t one = 1;
    unsigned char b[4];
    memcpy(b, &one, 4);
    return b[0] == 1;
}

typedef struct {
    char name[64];
    char kind;                   /* 'd' float64 table, 's' text */
    uint32_t rows, cols;
    const unsigned char *payload;
    int used;
} Block;

#define MAX_BLOCKS (8 + 3 * CTL_MAX_PROFILES)   /* profile.k, profile.k.name, profile.k.plant */

/* "<where>: <name> = <value> <rule>" into msg; returns 1. */
static int fail(char *msg, size_t len, const char *where, const char *name, double value, const char *rule) {
    snprintf(msg, len, "%s: %s = %.17g %s", where, name, value, rule);
    return 1;
}

static const Block *find(Block *blocks, int n, const char *name) {
    for (int i = 0; i < n; i++)
        if (strcmp(blocks[i].name, name) == 0) {
            blocks[i].used = 1;
            return &blocks[i];
        }
    return NULL;
}

/* An optional text block: 0 if absent or a text (marked used), else 1 with a message. */
static int optional_text(Block *blocks, int n, const char *name, char *msg, size_t len) {
    const Block *b = find(blocks, n, name);
    if (b && b->kind != 's') {
        snprintf(msg, len, "'%s' must be a text", name);
        return 1;
    }
    return 0;
}

/* The table `name` with the given shape (cols; rows if rows > 0, else at least min_rows), decoded into
 * values[*at..]; NULL with a message otherwise. */
static const double *table(Block *blocks, int n, const char *name, uint32_t rows, uint32_t min_rows, uint32_t cols,
                           double *values, size_t *at, char *msg, size_t len) {
    const Block *b = find(blocks, n, name);
    if (!b) { snprintf(msg, len, "table '%s' is missing", name); return NULL; }
    if (b->kind != 'd') { snprintf(msg, len, "'%s' must be a float64 table", name); return NULL; }
    if (b->cols != cols || (rows > 0 && b->rows != rows) || b->rows < min_rows) {
        snprintf(msg, len, "table '%s' is %u x %u, expected %s%u x %u", name, (unsigned)b->rows, (unsigned)b->cols,
                 rows > 0 ? "" : "at least ", (unsigned)(rows > 0 ? rows : min_rows), (unsigned)cols);
        return NULL;
    }
    double *out = values + *at;
    const size_t count = (size_t)b->rows * b->cols;
    if (little_endian()) memcpy(out, b->payload, 8 * count);   /* the file's byte order */
    else for (size_t i = 0; i < count; i++) out[i] = get_f64(b->payload + 8 * i);
    for (size_t i = 0; i < count; i++) {
        if (!isfinite(out[i])) {
            snprintf(msg, len, "table '%s': row %zu, column %zu is not finite (%g)", name, i / b->cols + 1,
                     i % b->cols + 1, out[i]);
            return NULL;
        }
    }
    *at += (size_t)b->rows * b->cols;
    return out;
}

/* A text block equal to `want`. */
static int names_match(Block *blocks, int n, const char *name, const char *const *want, int n_want, char *msg,
                       size_t len) {
    const Block *b = find(blocks, n, name);
    if (!b || b->kind != 's') { snprintf(msg, len, "text '%s' is missing", name); return 1; }
    size_t pos = 0;
    for (int i = 0; i < n_want; i++) {
        const size_t l = strlen(want[i]);
        if (pos + l > b->rows || memcmp(b->payload + pos, want[i], l) != 0 ||
            (i + 1 < n_want ? (pos + l >= b->rows || b->payload[pos + l] != ',') : pos + l != b->rows)) {
            snprintf(msg, len, "'%s' does not list %s as entry %d: the file was written for another version of the "
                               "controller or the vehicle table", name, want[i], i + 1);
            return 1;
        }
        pos += l + 1;
    }
    return 0;
}

static int increasing(const double *t, uint32_t n, int cols, const char *name, char *msg, size_t len) {
    for (uint32_t i = 1; i < n; i++)
        if (!(t[(size_t)i * cols] > t[(size_t)(i - 1) * cols])) {
            snprintf(msg, len, "table '%s': row %u: the first column must increase (%.17g after %.17g)", name,
                     (unsigned)i + 1, t[(size_t)i * cols], t[(size_t)(i - 1) * cols]);
            return 1;
        }
    return 0;
}

static int check_settings(const double *s, const double omega_max, char *msg, size_t len) {
    if (!(s[S_OMEGA_MIN] >= 0.0 && s[S_OMEGA_MIN] < omega_max))
        return fail(msg, len, "settings", "omega_min", s[S_OMEGA_MIN], "must be >= 0 and below omega_max");
    if (!(s[S_WIND_TAU] >= 0.0)) return fail(msg, len, "settings", "wind_tau", s[S_WIND_TAU], "must be >= 0");
    for (int k = S_POSITION_CLIP; k <= S_INTEGRAL_CLIP; k++)
        if (!(s[k] > 0.0)) return fail(msg, len, "settings", SETTINGS[k], s[k], "must be > 0");
    if (s[S_WEATHERVANE] != 0.0 && s[S_WEATHERVANE] != 1.0)
        return fail(msg, len, "settings", "weathervane", s[S_WEATHERVANE], "must be 0 or 1");
    /* the rules of HeadingLaw.check (flight/heading.py) */
    static const int positive[] = {S_ENGAGE_SPEED, S_MAX_RATE_DEG, S_MAX_ACCEL_DEG, S_TIME_CONSTANT};
    static const int non_negative[] = {S_RELEASE_SPEED, S_WIND_FILTER, S_BLEND_START, S_DEAD_BAND_DEG};
    for (size_t i = 0; i < sizeof positive / sizeof positive[0]; i++)
        if (!(s[positive[i]] > 0.0)) return fail(msg, len, "settings", SETTINGS[positive[i]], s[positive[i]], "must be > 0");
    for (size_t i = 0; i < sizeof non_negative / sizeof non_negative[0]; i++)
        if (!(s[non_negative[i]] >= 0.0))
            return fail(msg, len, "settings", SETTINGS[non_negative[i]], s[non_negative[i]], "must be >= 0");
    if (!(s[S_RELEASE_SPEED] < s[S_ENGAGE_SPEED]))
        return fail(msg, len, "settings", "release_speed", s[S_RELEASE_SPEED], "must be below engage_speed (the hysteresis)");
    if (!(s[S_DEAD_BAND_DEG] < 90.0)) return fail(msg, len, "settings", "dead_band_deg", s[S_DEAD_BAND_DEG], "must be below 90");
    if (!(s[S_BLEND_START] < s[S_BLEND_END]))
        return fail(msg, len, "settings", "blend_end", s[S_BLEND_END], "must be above blend_start");
    if (s[S_MAX_ACCEL_DEG] * s[S_TIME_CONSTANT] < s[S_MAX_RATE_DEG])
        return fail(msg, len, "settings", "max_accel_deg", s[S_MAX_ACCEL_DEG],
                    "is below max_rate_deg / time_constant: the heading would overshoot its target");
    return 0;
}

int ctl_data_parse(const unsigned char *buf, size_t size, CtlData *out, CtlAllocFn alloc, CtlFreeFn release,
                   void *ctx, char *msg, size_t len) {
    memset(out, 0, sizeof *out);
    if (size < 8 + 8 + 4) { snprintf(msg, len, "truncated: %zu bytes", size); return 1; }
    if (memcmp(buf, CTL_DATA_MAGIC, 8) != 0) { snprintf(msg, len, "not a controller data file (bad magic)"); return 1; }
    if (get_u32(buf + size - 4) != crc32(buf, size - 4)) {
        snprintf(msg, len, "checksum mismatch: the file is truncated or corrupted");
        return 1;
    }
    const uint32_t version = get_u32(buf + 8), n_blocks = get_u32(buf + 12);
    if (version != CTL_DATA_VERSION) {
        snprintf(msg, len, "format version %u, this controller reads version %u", (unsigned)version,
                 (unsigned)CTL_DATA_VERSION);
        return 1;
    }
    if (n_blocks > MAX_BLOCKS) { snprintf(msg, len, "%u blocks (at most %d)", (unsigned)n_blocks, MAX_BLOCKS); return 1; }
    Block blocks[MAX_BLOCKS];
    memset(blocks, 0, sizeof blocks);
    size_t pos = 16, end = size - 4, n_values = 0;
    for (uint32_t i = 0; i < n_blocks; i++) {
        Block *b = &blocks[i];
        if (end - pos < 2) { snprintf(msg, len, "truncated in block %u", (unsigned)i + 1); return 1; }
        b->kind = (char)buf[pos];
        const size_t nl = buf[pos + 1];
        pos += 2;
        if (nl == 0 || nl >= sizeof b->name || end - pos < nl + 8) {
            snprintf(msg, len, "block %u: bad name length %zu or truncated", (unsigned)i + 1, nl);
            return 1;
        }
        for (size_t k = 0; k < nl; k++) {
            const char ch = (char)buf[pos + k];
            if (!((ch >= 'a' && ch <= 'z') || (ch >= '0' && ch <= '9') || ch == '_' || ch == '.')) {
                snprintf(msg, len, "block %u: the name has a character other than a-z 0-9 _ .", (unsigned)i + 1);
                return 1;
            }
            b->name[k] = ch;
        }
        pos += nl;
        b->rows = get_u32(buf + pos);
        b->cols = get_u32(buf + pos + 4);
        pos += 8;
        size_t bytes;
        if (b->kind == 'd') {
            if (b->cols == 0 || b->rows > (end - pos) / 8 / b->cols) {
                snprintf(msg, len, "block '%s': %u x %u values run past the end of the file", b->name,
                         (unsigned)b->rows, (unsigned)b->cols);
                return 1;
            }
            bytes = (size_t)b->rows * b->cols * 8;
            n_values += (size_t)b->rows * b->cols;
        } else if (b->kind == 's') {
            if (b->cols != 1 || b->rows > end - pos) {
                snprintf(msg, len, "text '%s' of %u bytes runs past the end of the file", b->name, (unsigned)b->rows);
                return 1;
            }
            bytes = b->rows;
        } else {
            snprintf(msg, len, "block '%s': unknown kind %d", b->name, (int)(unsigned char)b->kind);
            return 1;
        }
        for (uint32_t k = 0; k < i; k++)
            if (strcmp(blocks[k].name, b->name) == 0) {
                snprintf(msg, len, "block '%s' appears twice", b->name);
                return 1;
            }
        b->payload = buf + pos;
        pos += bytes;
    }
    if (pos != end) { snprintf(msg, len, "%zu bytes after the last block", end - pos); return 1; }

    double *values = (double *)alloc(ctx, sizeof(double) * (n_values > 0 ? n_values : 1));
    if (!values) { snprintf(msg, len, "out of memory (%zu values)", n_values); return 1; }
    size_t at = 0;
    CtlDesign *d = &out->design;
    const int n = (int)n_blocks;
    const double *veh, *set, *trim, *gain;
    if (names_match(blocks, n, "vehicle.names", VEHICLE_PARAM_NAMES, N_VEHICLE_PARAMS, msg, len) ||
        names_match(blocks, n, "settings.names", SETTINGS, N_SETTINGS, msg, len) ||
        !(veh = table(blocks, n, "vehicle", 1, 1, N_VEHICLE_PARAMS, values, &at, msg, len)) ||
        !(set = table(blocks, n, "settings", 1, 1, N_SETTINGS, values, &at, msg, len)) ||
        !(trim = table(blocks, n, "trim", 0, 2, CTL_TRIM_COLS, values, &at, msg, len)) ||
        !(gain = table(blocks, n, "gains", 0, 1, CTL_GAIN_COLS, values, &at, msg, len)))
        goto bad;
    VehicleParams vp;
    memcpy(vp.v, veh, sizeof vp.v);
    char why[400];
    if (vehicle_check(&vp, why, sizeof why) != 0) {
        snprintf(msg, len, "vehicle: %s", why);
        goto bad;
    }
    if (check_settings(set, VP(&vp, omega_max), msg, len)) goto bad;
    vehicle_setup(&d->mc, &vp);
    d->m = VP(&vp, mass);
    d->g = VP(&vp, g);
    d->omega_max = VP(&vp, omega_max);
    d->delta_max = VP(&vp, delta_max);
    d->omega_min = set[S_OMEGA_MIN];
    d->wind_tau = set[S_WIND_TAU];
    d->position_clip = set[S_POSITION_CLIP];
    d->integral_clip = set[S_INTEGRAL_CLIP];
    CtlHeadingLaw *h = &d->heading;
    h->weathervane = set[S_WEATHERVANE] != 0.0;
    h->engage_speed = set[S_ENGAGE_SPEED];
    h->release_speed = set[S_RELEASE_SPEED];
    h->dead_band = set[S_DEAD_BAND_DEG] * DEG_TO_RAD;
    h->max_rate = set[S_MAX_RATE_DEG] * DEG_TO_RAD;
    h->max_accel = set[S_MAX_ACCEL_DEG] * DEG_TO_RAD;
    h->time_constant = set[S_TIME_CONSTANT];
    h->wind_filter = set[S_WIND_FILTER];
    h->blend_start = set[S_BLEND_START];
    h->blend_end = set[S_BLEND_END];
    const Block *tb = find(blocks, n, "trim"), *gb = find(blocks, n, "gains");
    d->trim = trim;
    d->n_trim = (int)tb->rows;
    d->gain = gain;
    d->n_gain = (int)gb->rows;
    if (!(trim[0] >= 0.0)) { fail(msg, len, "table 'trim'", "the first airspeed", trim[0], "is negative"); goto bad; }
    if (increasing(trim, tb->rows, CTL_TRIM_COLS, "trim", msg, len) || increasing(gain, gb->rows, CTL_GAIN_COLS, "gains", msg, len))
        goto bad;
    if (!(gain[0] >= 0.0)) { fail(msg, len, "table 'gains'", "the first airspeed", gain[0], "is negative"); goto bad; }
    for (int k = 0; k < CTL_MAX_PROFILES; k++) {
        char name[32];
        snprintf(name, sizeof name, "profile.%d", k + 1);
        const Block *pb = NULL;
        for (int i = 0; i < n; i++)
            if (strcmp(blocks[i].name, name) == 0) pb = &blocks[i];
        if (!pb) break;
        CtlProfile *p = &out->profile[k];
        if (!(p->rows = table(blocks, n, name, 0, 1, CTL_PROFILE_COLS, values, &at, msg, len))) goto bad;
        p->n = (int)pb->rows;
        if (increasing(p->rows, pb->rows, CTL_PROFILE_COLS, name, msg, len)) goto bad;
        for (int r = 0; r < p->n; r++) {
            const double cut = p->rows[(size_t)r * CTL_PROFILE_COLS + PR_CUT];
            const double ph = p->rows[(size_t)r * CTL_PROFILE_COLS + PR_PHASE];
            if ((cut != 0.0 && cut != 1.0) || !(ph == floor(ph) && ph >= -1.0 && ph <= 1000.0)) {
                snprintf(msg, len, "table '%s': row %d: cut = %g must be 0 or 1 and phase = %g an integer code", name,
                         r + 1, cut, ph);
                goto bad;
            }
        }
        /* the profile's name and plant settings are for people and the system files (Python): checked, not read */
        snprintf(name, sizeof name, "profile.%d.plant", k + 1);
        if (optional_text(blocks, n, name, msg, len)) goto bad;
        snprintf(name, sizeof name, "profile.%d.name", k + 1);
        if (optional_text(blocks, n, name, msg, len)) goto bad;
        out->n_profiles = k + 1;
    }
    if (optional_text(blocks, n, "plant_guid", msg, len) || optional_text(blocks, n, "description", msg, len)) goto bad;
    for (int i = 0; i < n; i++)
        if (!blocks[i].used) {
            snprintf(msg, len, "unknown block '%s' (a profile must be numbered 1, 2, ... without gaps)", blocks[i].name);
            goto bad;
        }
    out->values = values;
    return 0;
bad:
    release(ctx, values);
    memset(out, 0, sizeof *out);
    return 1;
}

int ctl_data_load(const char *dir, CtlData *out, CtlAllocFn alloc, CtlFreeFn release, void *ctx, char *msg,
                  size_t len) {
    char path[4200];
    if (!dir) {
        snprintf(msg, len, "no resource location given: the controller needs resources/%s", CTL_DATA_FILE);
        return 1;
    }
    const size_t dl = strlen(dir);
    const int sep = dl > 0 && dir[dl - 1] != '/' && dir[dl - 1] != '\\';
    if (dl + 2 + sizeof CTL_DATA_FILE > sizeof path) {
        snprintf(msg, len, "the resource path is too long (%zu characters)", dl);
        return 1;
    }
    snprintf(path, sizeof path, "%s%s%s", dir, sep ? "/" : "", CTL_DATA_FILE);
    FILE *f = fopen(path, "rb");
    if (!f) {
        snprintf(msg, len, "cannot open %s", path);
        return 1;
    }
    unsigned char *buf = NULL;
    size_t size = 0;
    int rc = 1;
    if (fseek(f, 0, SEEK_END) == 0) {
        const long sz = ftell(f);
        if (sz >= 0 && (unsigned long)sz <= CTL_DATA_MAX_BYTES && fseek(f, 0, SEEK_SET) == 0) {
            size = (size_t)sz;
            buf = (unsigned char *)alloc(ctx, size > 0 ? size : 1);
            if (buf && fread(buf, 1, size, f) == size) rc = 0;
        } else if (sz > 0) {
            snprintf(msg, len, "%s: %ld bytes is more than the %u allowed", path, sz, CTL_DATA_MAX_BYTES);
            fclose(f);
            return 1;
        }
    }
    fclose(f);
    if (rc != 0) {
        release(ctx, buf);
        snprintf(msg, len, "cannot read %s", path);
        return 1;
    }
    char why[480];
    rc = ctl_data_parse(buf, size, out, alloc, release, ctx, why, sizeof why);
    release(ctx, buf);
    if (rc != 0) snprintf(msg, len, "%s: %s", path, why);
    return rc;
}
