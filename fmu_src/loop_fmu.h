/* An FMI 2.0 Co-Simulation binary loaded by a master that is not an FMU: the closed-loop master
 * (cosim_loop.c) and the ArduPilot SITL bridge (sitl_bridge.c) share it.  The binary is opened with
 * dlopen/LoadLibrary, its functions are looked up by name, its log lines land in a LogSink (the
 * last error line is kept for the master's own message).  Header-only: every function is static. */
#ifndef LOOP_FMU_H
#define LOOP_FMU_H

#if defined(_WIN32) && !defined(__USE_MINGW_ANSI_STDIO)
#define __USE_MINGW_ANSI_STDIO 1
#endif
#include <stdarg.h>
#include <stddef.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"

#ifdef _WIN32
#include <windows.h>
#define LOOP_EXPORT __declspec(dllexport)
typedef HMODULE Library;
static Library lib_open(const char *path) { return LoadLibraryA(path); }
static void *lib_sym(Library l, const char *name) { return (void *)(size_t)GetProcAddress(l, name); }
static void lib_close(Library l) { FreeLibrary(l); }
#else
#include <dlfcn.h>
#define LOOP_EXPORT __attribute__((visibility("default")))
typedef void *Library;
static Library lib_open(const char *path) { return dlopen(path, RTLD_NOW | RTLD_LOCAL); }
static void *lib_sym(Library l, const char *name) { return dlsym(l, name); }
static void lib_close(Library l) { dlclose(l); }
#endif

typedef struct {
    Library lib;
    fmi2Component c;
    const char *what;
    fmi2InstantiateTYPE *instantiate;
    fmi2FreeInstanceTYPE *free_instance;
    fmi2SetupExperimentTYPE *setup;
    fmi2EnterInitializationModeTYPE *enter;
    fmi2ExitInitializationModeTYPE *exit_init;
    fmi2TerminateTYPE *terminate;
    fmi2SetRealTYPE *set_real;
    fmi2GetRealTYPE *get_real;
    fmi2SetIntegerTYPE *set_integer;
    fmi2DoStepTYPE *do_step;
} Fmu;

typedef struct {
    char last[512];   /* the last error line an FMU logged */
} LogSink;

static void loop_logger(fmi2ComponentEnvironment env, fmi2String instance, fmi2Status status, fmi2String category,
                        fmi2String message, ...) {
    (void)category;
    LogSink *sink = (LogSink *)env;
    if (!sink || status < fmi2Error || !message) return;
    char text[480];
    va_list ap;
    va_start(ap, message);
    vsnprintf(text, sizeof text, message, ap);
    va_end(ap);
    snprintf(sink->last, sizeof sink->last, "%s: %s", instance ? instance : "?", text);
}

/* Opens `path` and looks up the functions; 0, or 1 with the reason in err. */
static int fmu_load(Fmu *f, const char *path, const char *what, char *err, size_t err_len) {
    memset(f, 0, sizeof *f);
    f->what = what;
    f->lib = lib_open(path);
    if (!f->lib) {
        snprintf(err, err_len, "cannot load the %s binary %s", what, path);
        return 1;
    }
#define LOOP_SYM(field, name)                                                             \
    if (!(f->field = (name##TYPE *)(size_t)lib_sym(f->lib, #name))) {                   \
        snprintf(err, err_len, "the %s binary exports no %s", what, #name);              \
        return 1;                                                                        \
    }
    LOOP_SYM(instantiate, fmi2Instantiate) LOOP_SYM(free_instance, fmi2FreeInstance)
    LOOP_SYM(setup, fmi2SetupExperiment) LOOP_SYM(enter, fmi2EnterInitializationMode)
    LOOP_SYM(exit_init, fmi2ExitInitializationMode) LOOP_SYM(terminate, fmi2Terminate)
    LOOP_SYM(set_real, fmi2SetReal) LOOP_SYM(get_real, fmi2GetReal) LOOP_SYM(set_integer, fmi2SetInteger)
    LOOP_SYM(do_step, fmi2DoStep)
#undef LOOP_SYM
    return 0;
}

/* Terminates and frees the instance, if any (the library stays open). */
static void fmu_free_instance(Fmu *f) {
    if (f->c) {
        f->terminate(f->c);
        f->free_instance(f->c);
        f->c = NULL;
    }
}

static void fmu_unload(Fmu *f) {
    fmu_free_instance(f);
    if (f->lib) lib_close(f->lib);
    f->lib = NULL;
}

#endif
