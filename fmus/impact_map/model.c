/* impact_map: x+ = x- + B u, (3.11) with (3.12) or (4.12). Stateless (the other two hooks:
 * fmus/fmi2/stateless_model.c); see fmus/impact_map/README.md. */
#include <math.h>

#include "fmu_instance.h"
#include "model_functions.h"

fmi2Status model_calculate_outputs(ModelInstance *inst) {
    ModelVariables *v = V(inst);
    const double x[4] = {v->x_c, v->y_c, v->L_x, v->L_y};
    const double u[2] = {v->u_x, v->u_y};
    const double k[2] = {v->k_x, v->k_y};
    const double vel[3] = {v->v_x_eos, v->v_y_eos, v->v_z_eos};
    double xp[4];
    double *res[1];
    res[0] = xp;
    if (v->impact_model == 1) {
        const double *arg[5];
        arg[0] = x; arg[1] = u; arg[2] = k; arg[3] = vel; arg[4] = &v->m;
        mf_impact_412(arg, res);
    } else {
        const double *arg[2];
        arg[0] = x; arg[1] = u;
        mf_impact_312(arg, res);
    }
    if (!(isfinite(xp[0]) && isfinite(xp[1]) && isfinite(xp[2]) && isfinite(xp[3]))) {
        fmu_log(inst, fmi2Error, "logStatusError", "impact_map: non-finite post-impact state");
        return fmi2Error;
    }
    v->x_c_plus = xp[0];
    v->y_c_plus = xp[1];
    v->L_x_plus = xp[2];
    v->L_y_plus = xp[3];
    return fmi2OK;
}
