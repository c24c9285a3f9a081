/* alip_1step: one-step-ahead deadbeat ALIP foot placement [8]. Stateless, direct feedthrough (the other two hooks:
 * fmus/fmi2/stateless_model.c); the numerics are controllers/alip_1step.py generated to C (mf_foot_placement).
 * Equations: fmus/alip_1step/README.md. */
#include <math.h>

#include "fmu_instance.h"
#include "model_functions.h"

fmi2Status model_calculate_outputs(ModelInstance *inst) {
    ModelVariables *v = V(inst);
    const double x[4] = {v->x_c, v->y_c, v->L_x, v->L_y};
    const double sigma = (double)v->stance;
    const double k[2] = {v->k_x, v->k_y};
    const double vd[2] = {v->v_x_des, v->v_y_des};
    const double p[5] = {v->m, v->z_H, v->T_s, v->W, v->g};
    double u[2];
    const double *arg[6];
    double *res[1];
    arg[0] = x; arg[1] = &v->t_in_step; arg[2] = &sigma; arg[3] = k; arg[4] = vd; arg[5] = p;
    res[0] = u;
    mf_foot_placement(arg, res);
    if (!(isfinite(u[0]) && isfinite(u[1]))) {
        /* Only reachable for a singular slope-aware impact map (det of C exp(A T_s) B = 0). */
        fmu_log(inst, fmi2Error, "logStatusError", "alip_1step: no finite foot placement (singular impact map for "
                "k = (%g, %g))", v->k_x, v->k_y);
        return fmi2Error;
    }
    v->u_x = u[0];
    v->u_y = u[1];
    v->status = 0;
    v->iterations = 0;
    return fmi2OK;
}
