/* See rabbit_gait.h. */
#include "rabbit_gait.h"

void rabbit_gait_vector(const ModelVariables *v, double gait[RABBIT_GAIT_LEN]) {
    const double g[RABBIT_GAIT_LEN] = {
        v->alpha_st_hip_0, v->alpha_st_knee_0, v->alpha_sw_hip_0, v->alpha_sw_knee_0,
        v->alpha_st_hip_1, v->alpha_st_knee_1, v->alpha_sw_hip_1, v->alpha_sw_knee_1,
        v->alpha_st_hip_2, v->alpha_st_knee_2, v->alpha_sw_hip_2, v->alpha_sw_knee_2,
        v->alpha_st_hip_3, v->alpha_st_knee_3, v->alpha_sw_hip_3, v->alpha_sw_knee_3,
        v->alpha_st_hip_4, v->alpha_st_knee_4, v->alpha_sw_hip_4, v->alpha_sw_knee_4,
        v->alpha_st_hip_5, v->alpha_st_knee_5, v->alpha_sw_hip_5, v->alpha_sw_knee_5,
        v->theta_begin, v->theta_end};
    int i;
    for (i = 0; i < RABBIT_GAIT_LEN; ++i) gait[i] = g[i];
}

int rabbit_gait_valid(ModelInstance *inst, const char *fmu) {
    const ModelVariables *v = V(inst);
    if (!(v->theta_end - v->theta_begin > 1e-3)) {
        fmu_log(inst, fmi2Error, "logStatusError", "%s: theta_end (%g) must exceed theta_begin (%g) by more than "
                "1e-3 rad", fmu, v->theta_end, v->theta_begin);
        return 0;
    }
    return 1;
}
