/* The controller's data file, resources/controller.dat (docs/controller_fmu.md): a versioned,
 * checksummed container of named little-endian float64 tables and UTF-8 texts, written by
 * tailsitter_fmu/flight/controller_export.py from the Python design (the same linearisations and
 * LQR weights as flight/control.py).  Read once at instantiation and validated strictly: a missing,
 * truncated, corrupted or non-finite file, a table of the wrong shape or a design the law cannot fly
 * is refused with a message naming the file and the problem. */
#ifndef CTL_DATA_H
#define CTL_DATA_H

#include <stddef.h>

#include "ctl_format.h"   /* generated: magic, version, limits, S_* and PR_* (controller_format.py) */
#include "ctl_law.h"

typedef struct {
    const double *rows;        /* n x CTL_PROFILE_COLS, t strictly increasing */
    int n;
} CtlProfile;

typedef struct {
    CtlDesign design;
    double *values;            /* every decoded table (one allocation; design and profiles point into it) */
    int n_profiles;
    CtlProfile profile[CTL_MAX_PROFILES];
} CtlData;

typedef void *(*CtlAllocFn)(void *ctx, size_t size);   /* zeroed memory, or NULL */
typedef void (*CtlFreeFn)(void *ctx, void *p);

/* Parses and validates a data file image; 0 with *out filled (out->values allocated through alloc),
 * else non-zero with a message (without the file name) in msg and nothing allocated. */
int ctl_data_parse(const unsigned char *buf, size_t size, CtlData *out, CtlAllocFn alloc, CtlFreeFn release,
                   void *ctx, char *msg, size_t len);

/* Reads <dir>/controller.dat and parses it; a message naming the file on failure. */
int ctl_data_load(const char *dir, CtlData *out, CtlAllocFn alloc, CtlFreeFn release, void *ctx, char *msg,
                  size_t len);

#endif
