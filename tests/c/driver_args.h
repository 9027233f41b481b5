/* The C test drivers' argument parsing (tests/c/sitl_driver.c, sitl_px4_driver.c): comma-separated lists. */
#ifndef DRIVER_ARGS_H
#define DRIVER_ARGS_H

#include <stdlib.h>

/* "1,2,3" -> out[0..]: the number of values read (at most max) */
static size_t parse_vrs(const char *s, unsigned *out, size_t max) {
    size_t n = 0;
    while (*s && n < max) {
        char *end;
        out[n++] = (unsigned)strtoul(s, &end, 10);
        s = *end == ',' ? end + 1 : end;
    }
    return n;
}

#endif
