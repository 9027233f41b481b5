/* Instantiates an FMI 2.0 TailSitter binary once per resource directory with a given GUID, for
 * tests/test_export.py (its start-value files fuzzed under ASan + UBSan):
 *
 *     start_driver <path/to/TailSitter.so> <GUID> <resource dir>...
 *
 * prints one line per directory: "OK <mass>" (instantiated; the instance's start value of mass, read
 * back after fmi2EnterInitializationMode) or "ERR <the last log line>" (fmi2Instantiate returned
 * NULL: it must have logged why).  Every allocation made through the callbacks must be freed.
 * Compile with -I <FMU>/sources -I fmpy/c-code; link with -ldl -lm. */
#define _POSIX_C_SOURCE 200809L
#include <dlfcn.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2FunctionTypes.h"
#include "variables.h"

static char last[1200];
static long live_allocations = 0;

static void logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status, fmi2String category,
                   fmi2String message, ...) {
    (void)env; (void)name; (void)status; (void)category;
    va_list ap;
    va_start(ap, message);
    vsnprintf(last, sizeof last, message, ap);
    va_end(ap);
}

static void *alloc(size_t n, size_t size) {
    void *p = calloc(n, size);
    if (p) live_allocations++;
    return p;
}

static void release(void *p) {
    if (p) live_allocations--;
    free(p);
}

int main(int argc, char **argv) {
    if (argc < 3) {
        fprintf(stderr, "usage: %s FMU.so GUID DIR...\n", argv[0]);
        return 2;
    }
    void *lib = dlopen(argv[1], RTLD_NOW | RTLD_LOCAL);
    if (!lib) {
        fprintf(stderr, "dlopen: %s\n", dlerror());
        return 2;
    }
    fmi2InstantiateTYPE *inst;
    fmi2FreeInstanceTYPE *free_instance;
    fmi2EnterInitializationModeTYPE *enter;
    fmi2GetRealTYPE *get_real;
    *(void **)&inst = dlsym(lib, "fmi2Instantiate");
    *(void **)&free_instance = dlsym(lib, "fmi2FreeInstance");
    *(void **)&enter = dlsym(lib, "fmi2EnterInitializationMode");
    *(void **)&get_real = dlsym(lib, "fmi2GetReal");
    if (!inst || !free_instance || !enter || !get_real) {
        fprintf(stderr, "missing FMI functions\n");
        return 2;
    }
    fmi2CallbackFunctions cb = {logger, alloc, release, NULL, NULL};
    for (int i = 3; i < argc; i++) {
        char uri[4200];
        snprintf(uri, sizeof uri, "file://%s/", argv[i]);
        last[0] = '\0';
        fmi2Component c = inst("fuzz", fmi2CoSimulation, argv[2], uri, &cb, fmi2False, fmi2False);
        if (!c) {
            if (!last[0]) {
                printf("FAIL no log line\n");
                return 1;
            }
            printf("ERR %s\n", last);
            continue;
        }
        const fmi2ValueReference vr = VR_mass;
        fmi2Real mass = 0.0;
        if (enter(c) != fmi2OK || get_real(c, &vr, 1, &mass) != fmi2OK) {
            printf("FAIL cannot read mass\n");
            return 1;
        }
        printf("OK %.17g\n", mass);
        free_instance(c);
    }
    dlclose(lib);
    if (live_allocations != 0) {
        printf("FAIL %ld allocations not freed\n", live_allocations);
        return 1;
    }
    return 0;
}
