/* See rabbit_torques.h. */
#include "rabbit_torques.h"

void rabbit_set_torques(ModelVariables *v, const double tau[4]) {
    v->tau_right_hip = tau[0];
    v->tau_right_knee = tau[1];
    v->tau_left_hip = tau[2];
    v->tau_left_knee = tau[3];
}
