/* The four motor torque outputs tau_<joint> that every RABBIT controller FMU declares (io_l_rabbit,
 * io_nmpc_rabbit, joint_pd; joints in the order of models/robots/rabbit.toml's actuators). Compiled into each
 * FMU with its own fmu_config.h. */
#ifndef RABBIT_TORQUES_H
#define RABBIT_TORQUES_H

#include "fmu_instance.h"

/* tau = [right hip, right knee, left hip, left knee] (N m) into the outputs. */
FMU_HIDDEN void rabbit_set_torques(ModelVariables *v, const double tau[4]);

#endif
