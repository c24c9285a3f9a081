/* Generic FMI 2.0 Co-Simulation layer: every fmi2* entry point, implemented once for all FMUs.
 *
 * State machine, call-sequence checks, argument checks (finite values, declared min/max, allowed Integer
 * values), logging, FMU-state copy and (de)serialisation live here. The model file only supplies
 * model_exit_initialization, model_calculate_outputs and model_do_step (fmu_instance.h).
 *
 * Only the fmi2* functions are exported: they carry FMI2_Export (visibility "default") and everything is
 * compiled with -fvisibility=hidden. Model Exchange entry points exist (so that every FMI 2.0 function is
 * present) but return fmi2Error: these FMUs are Co-Simulation only.
 */
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmu_instance.h"

#define SERIAL_MAGIC 0x464d5532u /* "FMU2" */

/* ---- helpers ---------------------------------------------------------------------------------------- */

int fmu_is_close(double a, double b) {
    /* 1e-12 relative to the larger magnitude (at least 1 s): ~4000 ulp at t = 1 s, far below any step. */
    double scale = fabs(a) > fabs(b) ? fabs(a) : fabs(b);
    if (scale < 1.0) scale = 1.0;
    return fabs(a - b) <= 1e-12 * scale;
}

static const char *status_category(fmi2Status s) {
    switch (s) {
        case fmi2OK: return "logInfo";
        case fmi2Warning: return "logStatusWarning";
        case fmi2Discard: return "logStatusDiscard";
        case fmi2Error: return "logStatusError";
        default: return "logStatusFatal";
    }
}

void fmu_log(ModelInstance *inst, fmi2Status status, const char *category, const char *fmt, ...) {
    char msg[1024], escaped[2048];
    size_t i, j;
    va_list ap;
    if (!inst || !inst->logger) return;
    if (status == fmi2OK && !inst->logging_on) return;
    va_start(ap, fmt);
    vsnprintf(msg, sizeof msg, fmt, ap);
    va_end(ap);
    /* The logger treats the message as a printf format: escape '%'. */
    for (i = 0, j = 0; msg[i] && j + 2 < sizeof escaped; i++) {
        if (msg[i] == '%') escaped[j++] = '%';
        escaped[j++] = msg[i];
    }
    escaped[j] = '\0';
    inst->logger(inst->env, inst->instance_name, status, category ? category : status_category(status),
                 escaped);
}

static const char *state_name(FmuState s) {
    switch (s) {
        case FMU_INSTANTIATED: return "instantiated";
        case FMU_INITIALIZATION_MODE: return "initialization mode";
        case FMU_STEP_COMPLETE: return "step complete";
        case FMU_TERMINATED: return "terminated";
        case FMU_ERROR: return "error";
    }
    return "unknown";
}

/* Check the call sequence; on violation log and move to the error state. */
static int check_state(ModelInstance *inst, const char *fn, int allowed) {
    if (!inst) return 0;
    if (inst->snap.state & allowed) return 1;
    fmu_log(inst, fmi2Error, "logStatusError", "%s must not be called in state '%s'", fn,
            state_name(inst->snap.state));
    inst->snap.state = FMU_ERROR;
    return 0;
}

static fmi2Status fail(ModelInstance *inst) {
    inst->snap.state = FMU_ERROR;
    return fmi2Error;
}

/* Record a model function's status: anything worse than Warning puts the instance in the error state. */
static fmi2Status model_status(ModelInstance *inst, fmi2Status s) {
    if (s == fmi2Error || s == fmi2Fatal) inst->snap.state = FMU_ERROR;
    return s;
}

static fmi2Status update_outputs(ModelInstance *inst) {
    fmi2Status s = fmi2OK;
    if (!inst->snap.dirty) return fmi2OK;
    if (inst->snap.state == FMU_INITIALIZATION_MODE) s = model_exit_initialization(inst);
    if (s <= fmi2Warning) s = model_calculate_outputs(inst);
    if (s <= fmi2Warning) inst->snap.dirty = 0;
    return model_status(inst, s);
}

static int vr_ok(ModelInstance *inst, const char *fn, fmi2ValueReference vr, FmuType type) {
    if (vr >= N_VARIABLES || fmu_variable_info[vr].type != type) {
        fmu_log(inst, fmi2Error, "logStatusError", "%s: unknown value reference %u for type %s (valid: the %s "
                "variables of modelDescription.xml)", fn, (unsigned)vr, type == FMU_REAL ? "Real" : "Integer",
                type == FMU_REAL ? "Real" : "Integer");
        return 0;
    }
    return 1;
}

/* May variable `vi` be set in the current state? Parameters (fixed) only before initialisation ends. */
static int settable(ModelInstance *inst, const char *fn, const VariableInfo *vi) {
    FmuState st = inst->snap.state;
    if (vi->causality == FMU_INPUT && (st & (FMU_INSTANTIATED | FMU_INITIALIZATION_MODE | FMU_STEP_COMPLETE)))
        return 1;
    if (vi->causality == FMU_PARAMETER && (st & (FMU_INSTANTIATED | FMU_INITIALIZATION_MODE))) return 1;
    fmu_log(inst, fmi2Error, "logStatusError", "%s: variable '%s' (causality %s) cannot be set in state '%s'",
            fn, vi->name, vi->causality == FMU_PARAMETER ? "parameter" : vi->causality == FMU_INPUT ? "input"
            : vi->causality == FMU_OUTPUT ? "output" : "local", state_name(st));
    return 0;
}

static int value_ok(ModelInstance *inst, const char *fn, const VariableInfo *vi, double value) {
    if (!isfinite(value)) {
        fmu_log(inst, fmi2Error, "logStatusError", "%s: variable '%s' must be finite, got %g", fn, vi->name,
                value);
        return 0;
    }
    if ((vi->has_min && value < vi->min) || (vi->has_max && value > vi->max)) {
        fmu_log(inst, fmi2Error, "logStatusError", "%s: variable '%s' = %.17g%s%s is out of its range [%g, %g]",
                fn, vi->name, value, vi->unit[0] ? " " : "", vi->unit, vi->has_min ? vi->min : -INFINITY,
                vi->has_max ? vi->max : INFINITY);
        return 0;
    }
    if (vi->n_allowed > 0) {
        int k, ok = 0;
        char list[256] = "";
        for (k = 0; k < vi->n_allowed; k++) {
            char item[32];
            if (value == (double)vi->allowed[k]) ok = 1;
            snprintf(item, sizeof item, k ? ", %d" : "%d", vi->allowed[k]);
            strncat(list, item, sizeof list - strlen(list) - 1);
        }
        if (!ok) {
            fmu_log(inst, fmi2Error, "logStatusError", "%s: variable '%s' = %g is invalid; valid values: [%s]", fn,
                    vi->name, value, list);
            return 0;
        }
    }
    return 1;
}

#define INST(c) ((ModelInstance *)(c))

/* ---- common functions ------------------------------------------------------------------------------- */

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[]) {
    ModelInstance *inst = INST(c);
    (void)nCategories;
    (void)categories;
    if (!inst) return fmi2Error;
    inst->logging_on = loggingOn ? 1 : 0;
    return fmi2OK;
}

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation, const fmi2CallbackFunctions *functions,
                              fmi2Boolean visible, fmi2Boolean loggingOn) {
    ModelInstance *inst;
#ifndef FMU_MODEL_HOOKS
    (void)fmuResourceLocation;
#endif
    (void)visible;
    if (!functions || !functions->logger) return NULL;
    if (!instanceName || !instanceName[0]) {
        functions->logger(functions->componentEnvironment, "?", fmi2Error, "logStatusError",
                          "fmi2Instantiate: missing instance name");
        return NULL;
    }
    if (fmuType != fmi2CoSimulation) {
        functions->logger(functions->componentEnvironment, instanceName, fmi2Error, "logStatusError",
                          "fmi2Instantiate: " MODEL_IDENTIFIER " supports Co-Simulation only");
        return NULL;
    }
    if (!fmuGUID || strcmp(fmuGUID, INSTANTIATION_TOKEN) != 0) {
        functions->logger(functions->componentEnvironment, instanceName, fmi2Error, "logStatusError",
                          "fmi2Instantiate: wrong GUID %s, expected " INSTANTIATION_TOKEN,
                          fmuGUID ? fmuGUID : "(null)");
        return NULL;
    }
    inst = (ModelInstance *)calloc(1, sizeof *inst);
    if (!inst) return NULL;
    inst->instance_name = (char *)malloc(strlen(instanceName) + 1);
    if (!inst->instance_name) {
        free(inst);
        return NULL;
    }
    strcpy(inst->instance_name, instanceName);
    inst->logger = functions->logger;
    inst->env = functions->componentEnvironment;
    inst->logging_on = loggingOn ? 1 : 0;
    inst->snap.state = FMU_INSTANTIATED;
    fmu_set_start_values(&inst->snap.v);
    inst->snap.dirty = 1;
#ifdef FMU_MODEL_HOOKS
    if (model_instantiate(inst, fmuResourceLocation) > fmi2Warning) {
        fmi2FreeInstance(inst); /* model_free, then the instance */
        return NULL;
    }
#endif
    return inst;
}

void fmi2FreeInstance(fmi2Component c) {
    ModelInstance *inst = INST(c);
    if (!inst) return;
#ifdef FMU_MODEL_HOOKS
    model_free(inst);
#endif
    free(inst->instance_name);
    free(inst);
}

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                               fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime) {
    ModelInstance *inst = INST(c);
    (void)toleranceDefined;
    (void)tolerance;
    if (!check_state(inst, "fmi2SetupExperiment", FMU_INSTANTIATED)) return fmi2Error;
    if (!isfinite(startTime) || (stopTimeDefined && (!isfinite(stopTime) || stopTime < startTime))) {
        fmu_log(inst, fmi2Error, "logStatusError", "fmi2SetupExperiment: expected finite startTime <= stopTime, "
                "got startTime = %g, stopTime = %g", startTime, stopTime);
        return fail(inst);
    }
    inst->snap.start_time = startTime;
    inst->snap.time = startTime;
    inst->snap.stop_time_defined = stopTimeDefined ? 1 : 0;
    inst->snap.stop_time = stopTime;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c) {
    ModelInstance *inst = INST(c);
    if (!check_state(inst, "fmi2EnterInitializationMode", FMU_INSTANTIATED)) return fmi2Error;
    inst->snap.state = FMU_INITIALIZATION_MODE;
    inst->snap.dirty = 1;
    return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    ModelInstance *inst = INST(c);
    fmi2Status s;
    if (!check_state(inst, "fmi2ExitInitializationMode", FMU_INITIALIZATION_MODE)) return fmi2Error;
    s = model_exit_initialization(inst);
    if (s <= fmi2Warning) s = model_calculate_outputs(inst);
    if (s > fmi2Warning) return model_status(inst, s);
    inst->snap.dirty = 0;
    inst->snap.state = FMU_STEP_COMPLETE;
    return s;
}

fmi2Status fmi2Terminate(fmi2Component c) {
    ModelInstance *inst = INST(c);
    if (!check_state(inst, "fmi2Terminate", FMU_STEP_COMPLETE | FMU_INITIALIZATION_MODE)) return fmi2Error;
    inst->snap.state = FMU_TERMINATED;
    return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component c) {
    ModelInstance *inst = INST(c);
    if (!inst) return fmi2Error;
    memset(&inst->snap, 0, sizeof inst->snap);
    inst->snap.state = FMU_INSTANTIATED;
    fmu_set_start_values(&inst->snap.v);
    inst->snap.dirty = 1;
    return fmi2OK;
}

#define GET_STATES (FMU_INSTANTIATED | FMU_INITIALIZATION_MODE | FMU_STEP_COMPLETE | FMU_TERMINATED | FMU_ERROR)
#define SET_STATES (FMU_INSTANTIATED | FMU_INITIALIZATION_MODE | FMU_STEP_COMPLETE)

/* Address of variable `vr` inside the instance's ModelVariables struct. */
static char *variable_address(ModelInstance *inst, fmi2ValueReference vr) {
    return (char *)&inst->snap.v + fmu_variable_info[vr].offset;
}

/* The checks every get/set of values makes first: the call sequence, then the arrays. 0: rejected (logged). */
static int value_call_ok(ModelInstance *inst, const char *fn, int allowed_states, const fmi2ValueReference vr[],
                         size_t nvr, const void *value) {
    if (!check_state(inst, fn, allowed_states)) return 0;
    if (nvr > 0 && (!vr || !value)) {
        fmu_log(inst, fmi2Error, "logStatusError", "%s: NULL vr or value array", fn);
        fail(inst);
        return 0;
    }
    return 1;
}

/* Bytes of one value of `type` in the ModelVariables struct and the value arrays. */
static size_t value_size(FmuType type) { return type == FMU_REAL ? sizeof(fmi2Real) : sizeof(fmi2Integer); }

/* fmi2GetReal / fmi2GetInteger: `value` holds `nvr` elements of the C type of `type` (double or int). */
static fmi2Status get_values(fmi2Component c, const char *fn, FmuType type, const fmi2ValueReference vr[],
                             size_t nvr, void *value) {
    ModelInstance *inst = INST(c);
    size_t i;
    if (!value_call_ok(inst, fn, GET_STATES, vr, nvr, value)) return fmi2Error;
    if (inst->snap.state & (FMU_INITIALIZATION_MODE | FMU_STEP_COMPLETE)) {
        if (update_outputs(inst) > fmi2Warning) return fmi2Error;
    }
    for (i = 0; i < nvr; i++) {
        if (!vr_ok(inst, fn, vr[i], type)) return fail(inst);
        memcpy((char *)value + i * value_size(type), variable_address(inst, vr[i]), value_size(type));
    }
    return fmi2OK;
}

/* fmi2SetReal / fmi2SetInteger, `value` as in get_values. Every value is validated first, so that a rejected
 * call changes nothing. */
static fmi2Status set_values(fmi2Component c, const char *fn, FmuType type, const fmi2ValueReference vr[],
                             size_t nvr, const void *value) {
    ModelInstance *inst = INST(c);
    size_t i;
    if (!value_call_ok(inst, fn, SET_STATES, vr, nvr, value)) return fmi2Error;
    for (i = 0; i < nvr; i++) {
        const VariableInfo *vi;
        const double v = type == FMU_REAL ? ((const fmi2Real *)value)[i] : (double)((const fmi2Integer *)value)[i];
        if (!vr_ok(inst, fn, vr[i], type)) return fail(inst);
        vi = &fmu_variable_info[vr[i]];
        if (!settable(inst, fn, vi) || !value_ok(inst, fn, vi, v)) return fail(inst);
    }
    for (i = 0; i < nvr; i++)
        memcpy(variable_address(inst, vr[i]), (const char *)value + i * value_size(type), value_size(type));
    if (nvr) inst->snap.dirty = 1;
    return fmi2OK;
}

/* Get/set of Boolean and String variables: no FMU here has any, so only an empty call succeeds. */
static fmi2Status no_variables(fmi2Component c, const char *fn, int allowed_states, const char *type_name,
                               size_t nvr) {
    ModelInstance *inst = INST(c);
    if (!check_state(inst, fn, allowed_states)) return fmi2Error;
    if (nvr == 0) return fmi2OK;
    fmu_log(inst, fmi2Error, "logStatusError", "%s: " MODEL_IDENTIFIER " has no %s variables", fn, type_name);
    return fail(inst);
}

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Real value[]) {
    return get_values(c, "fmi2GetReal", FMU_REAL, vr, nvr, value);
}

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Integer value[]) {
    return get_values(c, "fmi2GetInteger", FMU_INTEGER, vr, nvr, value);
}

fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Boolean value[]) {
    (void)vr; (void)value;
    return no_variables(c, "fmi2GetBoolean", GET_STATES, "Boolean", nvr);
}

fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2String value[]) {
    (void)vr; (void)value;
    return no_variables(c, "fmi2GetString", GET_STATES, "String", nvr);
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Real value[]) {
    return set_values(c, "fmi2SetReal", FMU_REAL, vr, nvr, value);
}

fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Integer value[]) {
    return set_values(c, "fmi2SetInteger", FMU_INTEGER, vr, nvr, value);
}

fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Boolean value[]) {
    (void)vr; (void)value;
    return no_variables(c, "fmi2SetBoolean", SET_STATES, "Boolean", nvr);
}

fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2String value[]) {
    (void)vr; (void)value;
    return no_variables(c, "fmi2SetString", SET_STATES, "String", nvr);
}

/* ---- FMU state: one copy of the snapshot struct ----------------------------------------------------- */

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *FMUstate) {
    ModelInstance *inst = INST(c);
    InstanceSnapshot *copy;
    if (!check_state(inst, "fmi2GetFMUstate", GET_STATES)) return fmi2Error;
    if (!FMUstate) {
        fmu_log(inst, fmi2Error, "logStatusError", "fmi2GetFMUstate: NULL FMUstate pointer");
        return fail(inst);
    }
    copy = (InstanceSnapshot *)(*FMUstate ? *FMUstate : malloc(sizeof *copy));
    if (!copy) {
        fmu_log(inst, fmi2Error, "logStatusError", "fmi2GetFMUstate: out of memory");
        return fail(inst);
    }
#ifdef FMU_MODEL_HOOKS
    model_state_taken(inst);
#endif
    *copy = inst->snap;
    *FMUstate = copy;
    return fmi2OK;
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate FMUstate) {
    ModelInstance *inst = INST(c);
    if (!check_state(inst, "fmi2SetFMUstate", GET_STATES)) return fmi2Error;
    if (!FMUstate) {
        fmu_log(inst, fmi2Error, "logStatusError", "fmi2SetFMUstate: NULL FMUstate");
        return fail(inst);
    }
    inst->snap = *(const InstanceSnapshot *)FMUstate;
    return fmi2OK;
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *FMUstate) {
    ModelInstance *inst = INST(c);
    if (!inst) return fmi2Error;
    if (FMUstate && *FMUstate) {
        free(*FMUstate);
        *FMUstate = NULL;
    }
    return fmi2OK;
}

#define SERIAL_SIZE (2 * sizeof(unsigned) + sizeof(InstanceSnapshot))

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate FMUstate, size_t *size) {
    ModelInstance *inst = INST(c);
    (void)FMUstate;
    if (!inst) return fmi2Error;
    if (!size) {
        fmu_log(inst, fmi2Error, "logStatusError", "fmi2SerializedFMUstateSize: NULL size pointer");
        return fail(inst);
    }
    *size = SERIAL_SIZE;
    return fmi2OK;
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate FMUstate, fmi2Byte serializedState[],
                                 size_t size) {
    ModelInstance *inst = INST(c);
    unsigned header[2];
    if (!inst) return fmi2Error;
    if (!FMUstate || !serializedState || size < SERIAL_SIZE) {
        fmu_log(inst, fmi2Error, "logStatusError", "fmi2SerializeFMUstate: need a state and a buffer of %u bytes, "
                "got %u", (unsigned)SERIAL_SIZE, (unsigned)size);
        return fail(inst);
    }
    header[0] = SERIAL_MAGIC;
    header[1] = (unsigned)sizeof(InstanceSnapshot);
    memcpy(serializedState, header, sizeof header);
    memcpy(serializedState + sizeof header, FMUstate, sizeof(InstanceSnapshot));
    return fmi2OK;
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte serializedState[], size_t size,
                                   fmi2FMUstate *FMUstate) {
    ModelInstance *inst = INST(c);
    unsigned header[2];
    InstanceSnapshot *copy;
    if (!inst) return fmi2Error;
    if (!serializedState || !FMUstate || size != SERIAL_SIZE) {
        fmu_log(inst, fmi2Error, "logStatusError", "fmi2DeSerializeFMUstate: expected %u bytes, got %u",
                (unsigned)SERIAL_SIZE, (unsigned)size);
        return fail(inst);
    }
    memcpy(header, serializedState, sizeof header);
    if (header[0] != SERIAL_MAGIC || header[1] != sizeof(InstanceSnapshot)) {
        fmu_log(inst, fmi2Error, "logStatusError", "fmi2DeSerializeFMUstate: data was not serialized by "
                MODEL_IDENTIFIER);
        return fail(inst);
    }
    copy = (InstanceSnapshot *)(*FMUstate ? *FMUstate : malloc(sizeof *copy));
    if (!copy) return fail(inst);
    memcpy(copy, serializedState + sizeof header, sizeof *copy);
    *FMUstate = copy;
    return fmi2OK;
}

fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference vUnknown_ref[],
                                        size_t nUnknown, const fmi2ValueReference vKnown_ref[], size_t nKnown,
                                        const fmi2Real dvKnown[], fmi2Real dvUnknown[]) {
    ModelInstance *inst = INST(c);
    (void)vUnknown_ref; (void)nUnknown; (void)vKnown_ref; (void)nKnown; (void)dvKnown; (void)dvUnknown;
    if (!inst) return fmi2Error;
    fmu_log(inst, fmi2Error, "logStatusError", "fmi2GetDirectionalDerivative is not supported "
            "(providesDirectionalDerivative=false)");
    return fail(inst);
}

/* ---- Co-Simulation ---------------------------------------------------------------------------------- */

/* Input and output derivatives: not supported (the capability flag `why` says so), an empty call succeeds. */
static fmi2Status no_derivatives(fmi2Component c, const char *fn, const char *why, size_t nvr) {
    ModelInstance *inst = INST(c);
    if (!inst) return fmi2Error;
    if (nvr == 0) return fmi2OK;
    fmu_log(inst, fmi2Error, "logStatusError", "%s is not supported (%s)", fn, why);
    return fail(inst);
}

fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                       const fmi2Integer order[], const fmi2Real value[]) {
    (void)vr; (void)order; (void)value;
    return no_derivatives(c, "fmi2SetRealInputDerivatives", "canInterpolateInputs=false", nvr);
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                        const fmi2Integer order[], fmi2Real value[]) {
    (void)vr; (void)order; (void)value;
    return no_derivatives(c, "fmi2GetRealOutputDerivatives", "maxOutputDerivativeOrder=0", nvr);
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint, fmi2Real communicationStepSize,
                      fmi2Boolean noSetFMUStatePriorToCurrentPoint) {
    ModelInstance *inst = INST(c);
    fmi2Status s;
    (void)noSetFMUStatePriorToCurrentPoint;
    if (!check_state(inst, "fmi2DoStep", FMU_STEP_COMPLETE)) return fmi2Error;
    if (!isfinite(communicationStepSize) || communicationStepSize < 0.0) {
        fmu_log(inst, fmi2Error, "logStatusError", "fmi2DoStep: communicationStepSize must be finite and >= 0, "
                "got %g", communicationStepSize);
        return fail(inst);
    }
    if (!isfinite(currentCommunicationPoint) || !fmu_is_close(currentCommunicationPoint, inst->snap.time)) {
        fmu_log(inst, fmi2Error, "logStatusError", "fmi2DoStep: expected currentCommunicationPoint = %.17g "
                "but was %.17g", inst->snap.time, currentCommunicationPoint);
        return fail(inst);
    }
    if (inst->snap.stop_time_defined &&
        currentCommunicationPoint + communicationStepSize > inst->snap.stop_time &&
        !fmu_is_close(currentCommunicationPoint + communicationStepSize, inst->snap.stop_time)) {
        fmu_log(inst, fmi2Error, "logStatusError", "fmi2DoStep: step to %.17g exceeds stopTime %.17g",
                currentCommunicationPoint + communicationStepSize, inst->snap.stop_time);
        return fail(inst);
    }
    s = model_do_step(inst, currentCommunicationPoint, communicationStepSize);
    if (s > fmi2Warning) {
        if (s == fmi2Discard) return fmi2Discard;
        return model_status(inst, s);
    }
    inst->snap.time = currentCommunicationPoint + communicationStepSize;
    inst->snap.dirty = 1;
    s = update_outputs(inst);
    return s;
}

fmi2Status fmi2CancelStep(fmi2Component c) {
    ModelInstance *inst = INST(c);
    if (!inst) return fmi2Error;
    fmu_log(inst, fmi2Error, "logStatusError", "fmi2CancelStep: fmi2DoStep never runs asynchronously here");
    return fail(inst);
}

static fmi2Status no_status(ModelInstance *inst, const char *fn) {
    if (!inst) return fmi2Error;
    fmu_log(inst, fmi2Discard, "logStatusDiscard", "%s: no asynchronous or pending status to report", fn);
    return fmi2Discard;
}

/* The three status getters of the form fn(c, s, *value) that never have anything to report: one body. */
#define NO_STATUS(fn, element) \
    fmi2Status fn(fmi2Component c, const fmi2StatusKind s, element *value) { \
        (void)s; (void)value; return no_status(INST(c), #fn); }
NO_STATUS(fmi2GetStatus, fmi2Status)
NO_STATUS(fmi2GetIntegerStatus, fmi2Integer)
NO_STATUS(fmi2GetStringStatus, fmi2String)

fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value) {
    ModelInstance *inst = INST(c);
    if (inst && s == fmi2LastSuccessfulTime && value) {
        *value = inst->snap.time;
        return fmi2OK;
    }
    return no_status(inst, "fmi2GetRealStatus");
}

fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value) {
    ModelInstance *inst = INST(c);
    if (inst && s == fmi2Terminated && value) {
        *value = fmi2False;
        return fmi2OK;
    }
    return no_status(inst, "fmi2GetBooleanStatus");
}

/* ---- Model Exchange: not supported (Co-Simulation only), present so every fmi2* symbol exists -------- */

static fmi2Status no_me(fmi2Component c, const char *fn) {
    ModelInstance *inst = INST(c);
    if (!inst) return fmi2Error;
    fmu_log(inst, fmi2Error, "logStatusError", "%s: " MODEL_IDENTIFIER " is a Co-Simulation FMU only", fn);
    return fail(inst);
}

fmi2Status fmi2EnterEventMode(fmi2Component c) { return no_me(c, "fmi2EnterEventMode"); }

fmi2Status fmi2NewDiscreteStates(fmi2Component c, fmi2EventInfo *info) {
    (void)info;
    return no_me(c, "fmi2NewDiscreteStates");
}

fmi2Status fmi2EnterContinuousTimeMode(fmi2Component c) { return no_me(c, "fmi2EnterContinuousTimeMode"); }

fmi2Status fmi2CompletedIntegratorStep(fmi2Component c, fmi2Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi2Boolean *enterEventMode, fmi2Boolean *terminateSimulation) {
    (void)noSetFMUStatePriorToCurrentPoint; (void)enterEventMode; (void)terminateSimulation;
    return no_me(c, "fmi2CompletedIntegratorStep");
}

fmi2Status fmi2SetTime(fmi2Component c, fmi2Real time) {
    (void)time;
    return no_me(c, "fmi2SetTime");
}

/* The five Model Exchange functions of the form fn(c, x[], n): one body. */
#define NO_ME_ARRAY(fn, element) \
    fmi2Status fn(fmi2Component c, element x[], size_t n) { (void)x; (void)n; return no_me(c, #fn); }
NO_ME_ARRAY(fmi2SetContinuousStates, const fmi2Real)
NO_ME_ARRAY(fmi2GetDerivatives, fmi2Real)
NO_ME_ARRAY(fmi2GetEventIndicators, fmi2Real)
NO_ME_ARRAY(fmi2GetContinuousStates, fmi2Real)
NO_ME_ARRAY(fmi2GetNominalsOfContinuousStates, fmi2Real)
