/* Generic FMI 2.0 Co-Simulation layer: the instance struct and the interface a model file implements.
 *
 * Hand-written, shared by every FMU of this project (see fmus/README.md). The per-FMU header
 * "fmu_config.h" is generated from the FMU's declaration (fmus/<name>/declaration.py) and defines
 *   MODEL_IDENTIFIER, INSTANTIATION_TOKEN, N_VARIABLES, the ValueReference enum (VR_<name>),
 *   ModelVariables (one field per declared variable, SI units) and ModelState (internal state).
 * A model file (fmus/<name>/model.c) implements the four model_* functions below; it never touches the
 * FMI state machine, argument checks or logging plumbing, which live only in fmi2_functions.c.
 */
#ifndef FMU_INSTANCE_H
#define FMU_INSTANCE_H

#include <stddef.h>

#include "fmi2Functions.h"
#include "fmu_config.h"

/* Variable kinds of the declaration, mirrored in the generated variable table. */
typedef enum { FMU_REAL = 0, FMU_INTEGER = 1 } FmuType;
typedef enum { FMU_PARAMETER = 0, FMU_INPUT = 1, FMU_OUTPUT = 2, FMU_LOCAL = 3 } FmuCausality;

#define FMU_MAX_ALLOWED 8

/* Internal symbols are hidden even when the sources are rebuilt without -fvisibility=hidden. */
#if defined(__GNUC__)
#define FMU_HIDDEN __attribute__((visibility("hidden")))
#else
#define FMU_HIDDEN
#endif

/* One row of the generated variable table (fmu_variables.c), indexed by value reference. */
typedef struct {
    const char *name;       /* variable name as in modelDescription.xml */
    FmuType type;
    FmuCausality causality;
    size_t offset;          /* offsetof(ModelVariables, <name>) */
    int has_min, has_max;   /* declared bounds (inclusive) */
    double min, max;
    int n_allowed;          /* > 0: an Integer that must be one of allowed[0 .. n_allowed-1] */
    int allowed[FMU_MAX_ALLOWED];
    const char *unit;       /* for messages */
} VariableInfo;

extern FMU_HIDDEN const VariableInfo fmu_variable_info[N_VARIABLES];
FMU_HIDDEN void fmu_set_start_values(ModelVariables *v);

/* FMI state machine states (bit masks so that allowed-state sets are one integer). */
typedef enum {
    FMU_INSTANTIATED = 1 << 0,
    FMU_INITIALIZATION_MODE = 1 << 1,
    FMU_STEP_COMPLETE = 1 << 2,
    FMU_TERMINATED = 1 << 3,
    FMU_ERROR = 1 << 4
} FmuState;

/* Everything mutable of one instance. fmi2GetFMUstate copies `snap` (plain data, no pointers). */
typedef struct {
    FmuState state;
    double start_time;          /* s, from fmi2SetupExperiment */
    double time;                /* s, current communication point */
    int stop_time_defined;
    double stop_time;           /* s */
    int dirty;                  /* inputs changed since the outputs were last calculated */
    ModelVariables v;           /* declared variables */
    ModelState s;               /* model-internal state */
} InstanceSnapshot;

typedef struct ModelInstance {
    char *instance_name;
    fmi2CallbackLogger logger;
    fmi2ComponentEnvironment env;
    int logging_on;
    void *model_data;           /* FMU_MODEL_HOOKS only: heap data of the model file, not part of the FMU state */
    InstanceSnapshot snap;
} ModelInstance;

/* Shorthands used by model files. */
#define V(inst) (&(inst)->snap.v)
#define S(inst) (&(inst)->snap.s)

/* Logging: printf-style; errors and warnings are always passed to the logger, info only with logging on. */
FMU_HIDDEN void fmu_log(ModelInstance *inst, fmi2Status status, const char *category, const char *fmt, ...)
#if defined(__GNUC__)
    __attribute__((format(printf, 4, 5)))
#endif
    ;

/* Relative/absolute closeness of two times (s), the one comparison used for communication points and events. */
FMU_HIDDEN int fmu_is_close(double a, double b);

/* ---- implemented by each model file ---------------------------------------------------------------- */

/* Called by fmi2ExitInitializationMode (and after fmi2Reset + re-initialisation): derive the internal state
 * from parameters and start values; check parameter combinations the table cannot express. */
FMU_HIDDEN fmi2Status model_exit_initialization(ModelInstance *inst);

/* Compute outputs from inputs and state (direct feedthrough). Called lazily before any get after a set. */
FMU_HIDDEN fmi2Status model_calculate_outputs(ModelInstance *inst);

/* Advance from t (s) by h (s, >= 0). The layer sets inst->snap.time = t + h afterwards on success. */
FMU_HIDDEN fmi2Status model_do_step(ModelInstance *inst, double t, double h);

#ifdef FMU_MODEL_HOOKS
/* Optional (declaration model_hooks=True): called by fmi2Instantiate after the instance is set up, with the
 * fmuResourceLocation URI (may be NULL); an error fails the instantiation. model_free is called by
 * fmi2FreeInstance. inst->model_data belongs to the model file and is not copied by fmi2GetFMUstate. */
FMU_HIDDEN fmi2Status model_instantiate(ModelInstance *inst, const char *resource_location);
FMU_HIDDEN void model_free(ModelInstance *inst);
/* Called by fmi2GetFMUstate before it copies the snapshot (the model data may hold more than the snapshot, e.g.
 * an integrator's history, that a restored state cannot have). */
FMU_HIDDEN void model_state_taken(ModelInstance *inst);
#endif

#endif /* FMU_INSTANCE_H */
