/* joint_pd: tau = sat(K_p (q_ref - q - T_d qd), tau_max) per joint. Stateless (the other two hooks:
 * fmus/fmi2/stateless_model.c); see fmus/joint_pd/README.md. */
#include <math.h>

#include "fmu_instance.h"
#include "model_functions.h"
#include "rabbit_torques.h"

fmi2Status model_calculate_outputs(ModelInstance *inst) {
    ModelVariables *v = V(inst);
    const double q[4] = {v->q_right_hip, v->q_right_knee, v->q_left_hip, v->q_left_knee};
    const double qd[4] = {v->qd_right_hip, v->qd_right_knee, v->qd_left_hip, v->qd_left_knee};
    const double q_ref[4] = {v->q_ref_right_hip, v->q_ref_right_knee, v->q_ref_left_hip, v->q_ref_left_knee};
    const double p[3] = {v->K_p, v->T_d, v->tau_max};
    double tau[4], raw[4];
    const double *arg[4];
    double *res[2];
    int i, n_sat = 0;
    arg[0] = q; arg[1] = qd; arg[2] = q_ref; arg[3] = p;
    res[0] = tau; res[1] = raw;
    mf_pd(arg, res);
    for (i = 0; i < 4; ++i) {
        if (!isfinite(tau[i])) {
            fmu_log(inst, fmi2Error, "logStatusError", "joint_pd: non-finite torque at joint %d", i);
            return fmi2Error;
        }
        if (fabs(raw[i]) > v->tau_max) {
            ++n_sat;
        }
    }
    rabbit_set_torques(v, tau);
    v->saturated = n_sat;
    return fmi2OK;
}
