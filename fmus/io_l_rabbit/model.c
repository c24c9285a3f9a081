/* io_l_rabbit: IO-L control of RABBIT, (A.8)-(A.11); see fmus/io_l_rabbit/README.md. Stateless. */
#include <math.h>

#include "fmu_instance.h"
#include "model_functions.h"
#include "rabbit_gait.h"
#include "rabbit_torques.h"

#define NQ 7

fmi2Status model_exit_initialization(ModelInstance *inst) {
    return rabbit_gait_valid(inst, "io_l_rabbit") ? fmi2OK : fmi2Error;
}

fmi2Status model_calculate_outputs(ModelInstance *inst) {
    ModelVariables *v = V(inst);
    const double q[NQ] = {v->q_x, v->q_z, v->q_pitch, v->q_right_hip, v->q_right_knee, v->q_left_hip,
                          v->q_left_knee};
    const double dq[NQ] = {v->qd_x, v->qd_z, v->qd_pitch, v->qd_right_hip, v->qd_right_knee, v->qd_left_hip,
                           v->qd_left_knee};
    double gait[RABBIT_GAIT_LEN], gains[2], u[4], y[4], dy[4], s, lam[2];
    const double *arg[4];
    double *res[5];
    double wn;
    int i, n_sat = 0;
    rabbit_gait_vector(v, gait);
    wn = 4.0 / (v->damping * v->settling_time);  /* (A.11) gains from settling time and damping ratio */
    gains[0] = wn * wn;
    gains[1] = 2.0 * v->damping * wn;
    arg[0] = q; arg[1] = dq; arg[2] = gait; arg[3] = gains;
    res[0] = u; res[1] = y; res[2] = dy; res[3] = &s; res[4] = lam;
    if (v->stance == 1) {
        mf_iol_left(arg, res);
    } else {
        mf_iol_right(arg, res);
    }
    for (i = 0; i < 4; ++i) {
        if (!isfinite(u[i])) {
            fmu_log(inst, fmi2Error, "logStatusError",
                    "io_l_rabbit: non-finite torque at joint %d (singular decoupling matrix?)", i);
            return fmi2Error;
        }
        if (fabs(u[i]) > v->tau_max) {
            ++n_sat;
            u[i] = u[i] > 0 ? v->tau_max : -v->tau_max;
        }
    }
    rabbit_set_torques(v, u);
    v->y_st_hip = y[0];
    v->y_st_knee = y[1];
    v->y_sw_hip = y[2];
    v->y_sw_knee = y[3];
    v->s = s;
    v->lam_x = lam[0];
    v->lam_z = lam[1];
    v->saturated = n_sat;
    return fmi2OK;
}

fmi2Status model_do_step(ModelInstance *inst, double t, double h) {
    (void)inst; (void)t; (void)h;
    return fmi2OK;
}
