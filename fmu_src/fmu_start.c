/* The start values of an exported FMU (tailsitter-fmu export, docs/export.md): its modelDescription
 * carries the user's start values and its own GUID / instantiation token; the same binary reads the
 * values from resources/start_values.dat (format: tailsitter_fmu/start_format.py, start_format.h).
 * The file names the binary's token (it was written for this build) and the exported token (the
 * importer asked for this FMU); every parameter of the variable table is listed once, in table order,
 * with its value reference and name, and a finite value (integral for an Integer).  Anything else is
 * refused with a message: the importer's fmiInstantiate fails, nothing is changed. */
#if defined(_WIN32) && !defined(__USE_MINGW_ANSI_STDIO)
#define __USE_MINGW_ANSI_STDIO 1   /* C99 printf (%zu) from mingw rather than msvcrt's */
#endif
#include "fmu_core.h"

#include <limits.h>
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "start_format.h"

static uint32_t rd_u32(const unsigned char *p) {
    return (uint32_t)p[0] | (uint32_t)p[1] << 8 | (uint32_t)p[2] << 16 | (uint32_t)p[3] << 24;
}

static double rd_f64(const unsigned char *p) {
    uint64_t v = 0;
    for (int i = 7; i >= 0; i--) v = (v << 8) | p[i];
    double d;
    memcpy(&d, &v, 8);
    return d;
}

/* CRC-32 of zlib (reflected polynomial 0xEDB88320), bit by bit: the file is a few kB, read once. */
static uint32_t crc32_bytes(const unsigned char *p, size_t n) {
    uint32_t crc = 0xFFFFFFFFu;
    for (size_t i = 0; i < n; i++) {
        crc ^= p[i];
        for (int k = 0; k < 8; k++) crc = (crc >> 1) ^ (0xEDB88320u & (0u - (crc & 1u)));
    }
    return crc ^ 0xFFFFFFFFu;
}

/* A length-prefixed text at *pos (u8 length): 0 and its start and length, or 1 past the end. */
static int text_at(const unsigned char *buf, size_t end, size_t *pos, const char **s, size_t *n) {
    if (*pos + 1 > end) return 1;
    *n = buf[*pos];
    if (*pos + 1 + *n > end) return 1;
    *s = (const char *)buf + *pos + 1;
    *pos += 1 + *n;
    return 0;
}

static int same(const char *s, size_t n, const char *z) { return strlen(z) == n && memcmp(s, z, n) == 0; }

/* A text of the file for a message: at most 60 characters, anything but printable ASCII as '?'. */
static const char *shown(const char *s, size_t n, char *out) {
    size_t k = 0;
    for (; k < n && k < 60; k++) out[k] = (s[k] >= 0x20 && s[k] < 0x7f) ? s[k] : '?';
    out[k] = '\0';
    return out;
}

int fmu_parse_start_values(const unsigned char *buf, size_t size, const char *token, double *real_start,
                           int *integer_start, char *msg, size_t len) {
    const size_t head = sizeof START_MAGIC - 1 + 8;
    if (size < head + 2 + 4 || memcmp(buf, START_MAGIC, sizeof START_MAGIC - 1) != 0) {
        snprintf(msg, len, "not a start-value file (bad magic or %zu bytes: truncated)", size);
        return 1;
    }
    if (rd_u32(buf + size - 4) != crc32_bytes(buf, size - 4)) {
        snprintf(msg, len, "checksum mismatch: the file is truncated or corrupted");
        return 1;
    }
    const uint32_t version = rd_u32(buf + 8), count = rd_u32(buf + 12);
    if (version != START_VERSION) {
        snprintf(msg, len, "format version %u, this binary reads version %u", (unsigned)version, START_VERSION);
        return 1;
    }
    const size_t end = size - 4;
    size_t pos = head;
    const char *base, *tok;
    size_t nb, nt;
    if (text_at(buf, end, &pos, &base, &nb) || text_at(buf, end, &pos, &tok, &nt)) {
        snprintf(msg, len, "the tokens run past the end of the file");
        return 1;
    }
    char text[61];
    if (!same(base, nb, MODEL_GUID)) {
        snprintf(msg, len, "written for the binary '%s', this binary is '%s' (export again from this build)",
                 shown(base, nb, text), MODEL_GUID);
        return 1;
    }
    if (!token || !same(tok, nt, token)) {
        snprintf(msg, len, "it belongs to the FMU '%s', not to '%s' (the modelDescription and the file differ)",
                 shown(tok, nt, text), token ? token : "(null)");
        return 1;
    }
    uint32_t expected = 0;
    for (int vr = 0; vr < N_REAL; vr++) expected += REAL_CAUSALITY[vr] == CAUSALITY_PARAMETER;
    for (int i = 0; i < N_INTEGER; i++) expected += INTEGER_CAUSALITY[i] == CAUSALITY_PARAMETER;
    if (count != expected) {
        snprintf(msg, len, "%u entries, the model has %u parameters", (unsigned)count, (unsigned)expected);
        return 1;
    }
    /* the parameters in table order: the Reals (value references 0, 1, ...), then the Integers */
    int next_real = 0, next_int = 0;
    for (uint32_t k = 0; k < count; k++) {
        while (next_real < N_REAL && REAL_CAUSALITY[next_real] != CAUSALITY_PARAMETER) next_real++;
        while (next_int < N_INTEGER && INTEGER_CAUSALITY[next_int] != CAUSALITY_PARAMETER) next_int++;
        const int is_real = next_real < N_REAL;
        const char *want = is_real ? REAL_NAMES[next_real] : INTEGER_NAMES[next_int];
        const unsigned want_vr = is_real ? (unsigned)next_real : (unsigned)(INTEGER_VR_BASE + next_int);
        if (pos + 5 > end) {
            snprintf(msg, len, "entry %u runs past the end of the file", (unsigned)k + 1);
            return 1;
        }
        const unsigned char kind = buf[pos];
        const uint32_t vr = rd_u32(buf + pos + 1);
        pos += 5;
        const char *name;
        size_t nn;
        if (text_at(buf, end, &pos, &name, &nn) || pos + 8 > end) {
            snprintf(msg, len, "entry %u runs past the end of the file", (unsigned)k + 1);
            return 1;
        }
        const double v = rd_f64(buf + pos);
        pos += 8;
        if (kind != (is_real ? 'r' : 'i') || vr != want_vr || !same(name, nn, want)) {
            snprintf(msg, len, "entry %u is '%s' (%zu characters, %s, value reference %u), the model's parameter %u "
                     "is '%s' (%s, value reference %u)", (unsigned)k + 1, shown(name, nn, text), nn,
                     kind == 'r' ? "Real" : kind == 'i' ? "Integer" : "unknown kind", (unsigned)vr, (unsigned)k + 1,
                     want, is_real ? "Real" : "Integer", want_vr);
            return 1;
        }
        if (!isfinite(v)) {
            snprintf(msg, len, "start value of %s is not finite (%g)", want, v);
            return 1;
        }
        if (is_real) {
            real_start[next_real++] = v;
        } else {
            if (v != floor(v) || v < (double)INT_MIN || v > (double)INT_MAX) {
                snprintf(msg, len, "start value of %s = %.17g is not an Integer", want, v);
                return 1;
            }
            integer_start[next_int++] = (int)v;
        }
    }
    if (pos != end) {
        snprintf(msg, len, "%zu bytes after the last entry", end - pos);
        return 1;
    }
    return 0;
}

FmuStatus fmu_load_start_values(FmuInstance *c, const char *fn, const char *resource_dir, const char *token) {
    char path[4200];
    const char *what = strcmp(c->api, "fmi3") == 0 ? "instantiationToken" : "GUID";
    if (!resource_dir) {
        FMU_ERR(c, "%s: %s '%s' does not match this binary's '%s', and no resource location was given (an "
                "exported FMU reads its start values from resources/%s)", fn, what, token, MODEL_GUID, START_FILE);
        return FMU_ERROR;
    }
    const size_t dl = strlen(resource_dir);
    const int sep = dl > 0 && resource_dir[dl - 1] != '/' && resource_dir[dl - 1] != '\\';
    if (dl + 2 + sizeof START_FILE > sizeof path) {
        FMU_ERR(c, "%s: the resource path is too long (%zu characters)", fn, dl);
        return FMU_ERROR;
    }
    snprintf(path, sizeof path, "%s%s%s", resource_dir, sep ? "/" : "", START_FILE);
    FILE *f = fopen(path, "rb");
    if (!f) {
        FMU_ERR(c, "%s: %s '%s' does not match this binary's '%s', and %s (the start values of an exported FMU) "
                "cannot be opened", fn, what, token, MODEL_GUID, path);
        return FMU_ERROR;
    }
    unsigned char *buf = NULL;
    size_t size = 0;
    int ok = 0;
    long sz = -1;
    if (fseek(f, 0, SEEK_END) == 0 && (sz = ftell(f)) >= 0 && (unsigned long)sz <= START_MAX_BYTES &&
        fseek(f, 0, SEEK_SET) == 0) {
        size = (size_t)sz;
        buf = (unsigned char *)fmu_alloc(c, size > 0 ? size : 1);
        ok = buf && fread(buf, 1, size, f) == size;
    }
    fclose(f);
    if (!ok) {
        fmu_release(c, buf);
        if (sz > (long)START_MAX_BYTES) FMU_ERR(c, "%s: %s: %ld bytes is more than the %u allowed", fn, path, sz, START_MAX_BYTES);
        else FMU_ERR(c, "%s: cannot read %s", fn, path);
        return FMU_ERROR;
    }
    double real_start[N_REAL];
    int integer_start[FMU_DIM(N_INTEGER)];
    memcpy(real_start, c->real_start, sizeof real_start);
    memcpy(integer_start, c->integer_start, sizeof integer_start);
    char why[400];
    const int rc = fmu_parse_start_values(buf, size, token, real_start, integer_start, why, sizeof why);
    fmu_release(c, buf);
    if (rc != 0) {
        FMU_ERR(c, "%s: %s: %s", fn, path, why);
        return FMU_ERROR;
    }
    memcpy(c->real_start, real_start, sizeof real_start);
    memcpy(c->integer_start, integer_start, sizeof integer_start);
    fmu_restart_values(c);
    char reason[400];
    if (FMU_MODEL.check(c, reason, sizeof reason) != 0) {
        FMU_ERR(c, "%s: %s: the start values are refused: %s", fn, path, reason);
        return FMU_ERROR;
    }
    return FMU_OK;
}
