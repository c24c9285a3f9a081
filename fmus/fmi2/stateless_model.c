/* The two model-file hooks of a stateless, direct-feedthrough FMU, whose outputs are a function of its parameters
 * and inputs alone (computed by its model_calculate_outputs): nothing to derive or check at the end of
 * initialisation, nothing to advance in a step. Such an FMU lists this file in its declaration's extra_sources
 * instead of writing the two hooks (the generic stubs of the Reference-FMUs' layer). */
#include "fmu_instance.h"

fmi2Status model_exit_initialization(ModelInstance *inst) {
    (void)inst;
    return fmi2OK;
}

fmi2Status model_do_step(ModelInstance *inst, double t, double h) {
    (void)inst;
    (void)t;
    (void)h;
    return fmi2OK;
}
