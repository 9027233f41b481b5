/* The model-independent instance core shared by the FMI 2.0 and FMI 3.0 layers (fmi2.c, fmi3.c):
 * the instance, a state machine with a mask of allowed states per function, argument checks,
 * logging, get/set by value reference, the step driver, FMU state save/restore/serialisation and the
 * plumbing of directional and adjoint derivatives.  It knows no FMI header and no model: the model
 * comes in through the generated fmu_config.h (its variable table and its ModelData) and the
 * functions of fmu_model.h.  No globals; nothing allocated after instantiation except FMU states.
 *
 * Every function takes the caller's FMI function name (`fn`) for its log lines, so that a message
 * names the function the importer called. */
#ifndef FMU_CORE_H
#define FMU_CORE_H

#include <stddef.h>
#include <stdint.h>

#include "fmu_config.h"
#include "fmu_model.h"

/* C99 has no zero-length arrays: a model without integers, states or persistent data still has one. */
#define FMU_DIM(n) ((n) > 0 ? (n) : 1)

typedef enum { FMU_OK = 0, FMU_WARNING = 1, FMU_DISCARD = 2, FMU_ERROR = 3, FMU_FATAL = 4 } FmuStatus;

typedef enum {
    ST_INSTANTIATED = 1 << 0,
    ST_INIT_MODE = 1 << 1,
    ST_STEP_COMPLETE = 1 << 2,   /* Co-Simulation: FMI 2 "step complete", FMI 3 "step mode" */
    ST_STEP_FAILED = 1 << 3,
    ST_TERMINATED = 1 << 4,
    ST_ERROR = 1 << 5,
    ST_EVENT_MODE = 1 << 6,      /* Model Exchange */
    ST_CONT_MODE = 1 << 7,       /* Model Exchange: continuous-time mode */
} FmuState;

#define ST_ANY (ST_INSTANTIATED | ST_INIT_MODE | ST_STEP_COMPLETE | ST_STEP_FAILED | ST_TERMINATED | ST_ERROR | \
                ST_EVENT_MODE | ST_CONT_MODE)
#define ST_ME (ST_EVENT_MODE | ST_CONT_MODE)
#define ST_INITIALIZED (ST_STEP_COMPLETE | ST_STEP_FAILED)

enum { LOG_WARNING = 0, LOG_ERROR = 1, LOG_CALLS = 2, N_LOG_CATEGORIES = 3 };
extern const char *const FMU_LOG_CATEGORY_NAMES[N_LOG_CATEGORIES];

struct FmuInstance;
/* The layer's logger: status, category name, the finished message. */
typedef void (*FmuLogFn)(const struct FmuInstance *c, FmuStatus status, const char *category, const char *message);
typedef void *(*FmuAllocFn)(size_t n, size_t size);
typedef void (*FmuFreeFn)(void *p);
typedef void (*FmuAnyFn)(void);   /* storage for the layer's own callback (cast back by the layer) */

struct FmuSavedState;

typedef struct FmuInstance {
    uint32_t magic;
    char *name;
    const char *api;               /* "fmi2" or "fmi3": the prefix of function names in log lines */
    FmuLogFn log;
    FmuAnyFn layer_logger;         /* the importer's logger, called by the layer's FmuLogFn */
    void *layer_env;               /* the importer's environment pointer */
    FmuAllocFn alloc;
    FmuFreeFn free_mem;
    int log_on[N_LOG_CATEGORIES];
    const char *const *state_names;   /* the layer's names of the FmuState bits, in bit order */

    FmuState state;
    int is_me;                     /* instantiated as Model Exchange */
    int has_time_variable;         /* FMI 3: VR_TIME is the independent variable `time` */
    double real[N_REAL];
    int integer[FMU_DIM(N_INTEGER)];
    double real_start[N_REAL];     /* the start values: the table's, or an exported FMU's (fmu_start.c) */
    int integer_start[FMU_DIM(N_INTEGER)];
    double x[FMU_DIM(N_STATES)];
    double x_backup[FMU_DIM(N_STATES)];
    double time;
    double start_time;
    int tolerance_defined;
    double tolerance;
    int outputs_valid;             /* real[] outputs match x and the inputs */
    int const_valid;               /* the model's derived constants match the parameters */
    ModelData model;
    struct FmuSavedState *states;  /* FMU states handed out and not yet freed (freed with the instance) */
} FmuInstance;

/* ---- instance life ------------------------------------------------------------------------- */

/* A new instance with the start values (NULL when out of memory: the caller reports it). */
FmuInstance *fmu_create(const char *name, const char *api, int is_me, FmuLogFn log, FmuAnyFn layer_logger,
                        void *layer_env, FmuAllocFn alloc, FmuFreeFn free_mem, const char *const *state_names);
/* A native path from an FMI 2 resource location (a file: URI, percent-encoded; a plain path is taken
 * as it is) into buf, or NULL when there is none or it does not fit. */
const char *fmu_path_from_uri(const char *uri, char *buf, size_t len);
/* Loads the model's resources (if it has any) from a native directory path; FMU_ERROR with a log line. */
FmuStatus fmu_load_resources(FmuInstance *c, const char *fn, const char *resource_dir);
void fmu_free(FmuInstance *c);
/* An exported FMU (its token is not MODEL_GUID): its start values from <resource_dir>/start_values.dat
 * (fmu_start.c), then the instance reset to them and the model's parameter check on them; FMU_ERROR
 * with a log line naming the problem, the instance unchanged. */
FmuStatus fmu_load_start_values(FmuInstance *c, const char *fn, const char *resource_dir, const char *token);
/* The parser behind it (no I/O, no allocation): 0, or 1 with a message. */
int fmu_parse_start_values(const unsigned char *buf, size_t size, const char *token, double *real_start,
                           int *integer_start, char *msg, size_t len);
/* The instance's values back to its start values (as after instantiation). */
void fmu_restart_values(FmuInstance *c);
void *fmu_alloc(const FmuInstance *c, size_t size);   /* zeroed, through the importer's allocator if any */
void fmu_release(const FmuInstance *c, void *p);

/* The instance behind an FMI handle if it is one and the call is allowed in its state (else NULL, and
 * a log line for a call out of sequence).  Logs the call under logCalls. */
FmuInstance *fmu_check(void *handle, const char *fn, unsigned allowed);

void fmu_log(const FmuInstance *c, FmuStatus status, int category, const char *fmt, ...)
#if defined(__GNUC__) && !defined(_WIN32)   /* (mingw checks formats against msvcrt's printf) */
    __attribute__((format(printf, 4, 5)))
#endif
    ;
#define FMU_ERR(c, ...) fmu_log((c), FMU_ERROR, LOG_ERROR, __VA_ARGS__)

/* ---- common functions ---------------------------------------------------------------------- */

FmuStatus fmu_set_debug_logging(FmuInstance *c, const char *fn, int on, size_t n, const char *const categories[]);
FmuStatus fmu_setup_experiment(FmuInstance *c, const char *fn, int tolerance_defined, double tolerance,
                               double start_time);
FmuStatus fmu_enter_initialization(FmuInstance *c);
FmuStatus fmu_exit_initialization(FmuInstance *c, const char *fn);
FmuStatus fmu_terminate(FmuInstance *c);
FmuStatus fmu_reset(FmuInstance *c);

/* ---- values -------------------------------------------------------------------------------- */

int fmu_bad_vr_args(const FmuInstance *c, const char *fn, const unsigned vr[], size_t nvr, const void *value);
FmuStatus fmu_get_real(FmuInstance *c, const char *fn, const unsigned vr[], size_t nvr, double value[]);
FmuStatus fmu_set_real(FmuInstance *c, const char *fn, const unsigned vr[], size_t nvr, const double value[]);
FmuStatus fmu_get_integer(FmuInstance *c, const char *fn, const unsigned vr[], size_t nvr, int value[]);
FmuStatus fmu_set_integer(FmuInstance *c, const char *fn, const unsigned vr[], size_t nvr, const int value[]);
/* A type the model has no variable of: any value reference is unknown. */
FmuStatus fmu_no_variables(const FmuInstance *c, const char *fn, const char *type, const unsigned vr[], size_t nvr,
                           const void *value);

/* ---- FMU state ----------------------------------------------------------------------------- */

FmuStatus fmu_get_state(FmuInstance *c, const char *fn, void **state);
FmuStatus fmu_set_state(FmuInstance *c, const char *fn, const void *state);
FmuStatus fmu_free_state(FmuInstance *c, const char *fn, void **state);
FmuStatus fmu_state_size(FmuInstance *c, const char *fn, const void *state, size_t *size);
FmuStatus fmu_serialize_state(FmuInstance *c, const char *fn, const void *state, unsigned char *buf, size_t size);
FmuStatus fmu_deserialize_state(FmuInstance *c, const char *fn, const unsigned char *buf, size_t size, void **state);

/* ---- derivatives --------------------------------------------------------------------------- */

/* sensitivity[i] = sum_j d unknown_i / d known_j seed_j (directional), or, with adjoint != 0,
 * sensitivity[j] = sum_i seed_i d unknown_i / d known_j.  Knowns: continuous states and inputs;
 * unknowns: outputs and calculated locals (state derivatives). */
FmuStatus fmu_derivatives(FmuInstance *c, const char *fn, const unsigned unknowns[], size_t n_unknown,
                          const unsigned knowns[], size_t n_known, const double seed[], double sensitivity[],
                          int adjoint);

/* ---- Model Exchange ------------------------------------------------------------------------ */

FmuStatus fmu_set_time(FmuInstance *c, const char *fn, double time);
int fmu_check_nx(const FmuInstance *c, const char *fn, const void *p, size_t nx);
FmuStatus fmu_set_states(FmuInstance *c, const char *fn, const double x[], size_t nx);
FmuStatus fmu_get_states(FmuInstance *c, const char *fn, double x[], size_t nx);
FmuStatus fmu_get_state_derivatives(FmuInstance *c, const char *fn, double dx[], size_t nx);
FmuStatus fmu_get_nominals(FmuInstance *c, const char *fn, double x[], size_t nx);
FmuStatus fmu_get_event_indicators(FmuInstance *c, const char *fn, size_t ni);

/* ---- Co-Simulation ------------------------------------------------------------------------- */

/* One communication step from t0 over h, inputs held; FMU_ERROR leaves the state at t0. */
FmuStatus fmu_do_step(FmuInstance *c, const char *fn, double t0, double h);

#endif
