/* The TailSitterController model's part of an FMU instance (fmu_model.h): the design read from
 * resources/controller.dat at instantiation (ctl_data.h) and the law's discrete state (ctl_law.h).
 * Included by the core through the generated fmu_config.h. */
#ifndef CONTROLLER_H
#define CONTROLLER_H

#include "variables.h"
#include "ctl_data.h"

typedef struct {
    CtlData data;     /* the design and the profiles (constant after instantiation) */
    CtlState st;      /* the law's state after the last sample */
    int sampled;      /* a sample was taken: the outputs hold it (else they are the initial trim) */
} ModelData;

/* Carried in FMU states: the law's state and the sampled flag. */
#define MODEL_PERSIST_REALS CTL_STATE_REALS
#define MODEL_PERSIST_INTS (CTL_STATE_INTS + 1)

#endif
