/* The HZD gait as parameters of the RABBIT controller FMUs (io_l_rabbit, io_nmpc_rabbit; declared by
 * fmus/rabbit_gait.py): Bezier coefficients alpha_<row>_<k> of the virtual constraints (A.6) and the phase range
 * theta_begin, theta_end of (A.7). Compiled into each FMU with its own fmu_config.h (both declare these names). */
#ifndef RABBIT_GAIT_H
#define RABBIT_GAIT_H

#include "fmu_instance.h"

#define RABBIT_GAIT_LEN 26   /* [vec(alpha) (4 x 6, column-major: rows st_hip, st_knee, sw_hip, sw_knee), theta_begin,
                              * theta_end] */

/* The gait vector of the parameters, in the layout of the generated CasADi functions. */
FMU_HIDDEN void rabbit_gait_vector(const ModelVariables *v, double gait[RABBIT_GAIT_LEN]);

/* 1 if theta_end exceeds theta_begin by more than 1e-3 rad (the phase (A.7) is well defined); else logs an error
 * naming the FMU and returns 0. */
FMU_HIDDEN int rabbit_gait_valid(ModelInstance *inst, const char *fmu);

#endif
