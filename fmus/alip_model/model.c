/* alip_model: 3D-ALIP hybrid reduced plant. Flow (3.10) in closed form, reset (3.11) at t_k = t_first + k T_s,
 * applied at its exact time inside a communication step. Equations: fmus/alip_model/README.md. */
#include <math.h>

#include "fmu_instance.h"
#include "model_functions.h"

#define MAX_IMPACTS_PER_STEP 100000

static int finite4(const double *x) { return isfinite(x[0]) && isfinite(x[1]) && isfinite(x[2]) && isfinite(x[3]); }

fmi2Status model_exit_initialization(ModelInstance *inst) {
    ModelVariables *v = V(inst);
    ModelState *s = S(inst);
    if (!(v->t_in_step0 < v->T_s)) {
        fmu_log(inst, fmi2Error, "logStatusError", "alip_model: parameter t_in_step0 = %g s must be < T_s = %g s",
                v->t_in_step0, v->T_s);
        return fmi2Error;
    }
    s->x[0] = v->x_c0;
    s->x[1] = v->y_c0;
    s->x[2] = v->L_x0;
    s->x[3] = v->L_y0;
    s->p[0] = s->p[1] = s->p[2] = 0.0;
    s->stance = v->stance0;
    s->n_impacts = 0;
    s->t_first_impact = inst->snap.start_time + (v->T_s - v->t_in_step0);
    return fmi2OK;
}

fmi2Status model_calculate_outputs(ModelInstance *inst) {
    ModelVariables *v = V(inst);
    ModelState *s = S(inst);
    v->x_c = s->x[0];
    v->y_c = s->x[1];
    v->L_x = s->x[2];
    v->L_y = s->x[3];
    /* Right after an impact applied within fmu_is_close of the step end, round-off can give -2e-16 s:
     * the step started at the impact by construction, so clamp at 0 (consumers require t_in_step >= 0). */
    v->t_in_step = inst->snap.time - (s->t_first_impact + (s->n_impacts - 1) * v->T_s);
    if (v->t_in_step < 0.0) v->t_in_step = 0.0;
    v->stance = s->stance;
    v->impact_count = s->n_impacts;
    v->p_st_x = s->p[0];
    v->p_st_y = s->p[1];
    v->p_st_z = s->p[2];
    return fmi2OK;
}

/* x <- exp(A dt) x */
static void flow(ModelInstance *inst, double dt) {
    ModelVariables *v = V(inst);
    double xin[4], par[3];
    const double *arg[3];
    double *res[1];
    int i;
    for (i = 0; i < 4; i++) xin[i] = S(inst)->x[i];
    par[0] = v->m; par[1] = v->z_H; par[2] = v->g;
    arg[0] = xin; arg[1] = &dt; arg[2] = par;
    res[0] = S(inst)->x;
    mf_flow(arg, res);
}

/* x <- x + B u, stance alternates, contact advances on the slope plane. */
static void impact(ModelInstance *inst) {
    ModelVariables *v = V(inst);
    ModelState *s = S(inst);
    double xin[4], u[2], k[2], par[3];
    double *res[1];
    int i;
    for (i = 0; i < 4; i++) xin[i] = s->x[i];
    u[0] = v->u_x; u[1] = v->u_y;
    k[0] = v->k_x; k[1] = v->k_y;
    par[0] = v->m; par[1] = v->z_H; par[2] = v->g;
    res[0] = s->x;
    if (v->impact_model == 1) {
        const double *arg[4];
        arg[0] = xin; arg[1] = u; arg[2] = k; arg[3] = par;
        mf_impact_412(arg, res);
    } else {
        const double *arg[2];
        arg[0] = xin; arg[1] = u;
        mf_impact_312(arg, res);
    }
    s->p[0] += u[0];
    s->p[1] += u[1];
    s->p[2] += k[0] * u[0] + k[1] * u[1];
    s->stance = -s->stance;
    s->n_impacts++;
}

fmi2Status model_do_step(ModelInstance *inst, double t, double h) {
    ModelVariables *v = V(inst);
    ModelState *s = S(inst);
    const double t_end = t + h;
    double t_cur = t;
    int n = 0;
    for (;;) {
        /* Guard: the impact time of step n_impacts; the reset fires when it is inside (t, t_end] (or within
         * fmu_is_close of t_end). Impact times come from the index, so they never drift. */
        double t_imp = s->t_first_impact + s->n_impacts * v->T_s;
        if (!(t_imp < t_end || fmu_is_close(t_imp, t_end))) break;
        if (++n > MAX_IMPACTS_PER_STEP) {
            fmu_log(inst, fmi2Error, "logStatusError", "alip_model: more than %d impacts in one communication step "
                    "(h = %g s, T_s = %g s)", MAX_IMPACTS_PER_STEP, h, v->T_s);
            return fmi2Error;
        }
        flow(inst, t_imp > t_cur ? t_imp - t_cur : 0.0);
        impact(inst);
        t_cur = t_imp;
        fmu_log(inst, fmi2OK, "logEvents", "impact %d at t = %.17g s, u = (%g, %g) m, new stance %+d", s->n_impacts,
                t_imp, v->u_x, v->u_y, s->stance);
    }
    flow(inst, t_end - t_cur);
    if (!finite4(s->x)) {
        fmu_log(inst, fmi2Error, "logStatusError", "alip_model: the state became non-finite at t = %g s", t_end);
        return fmi2Error;
    }
    return fmi2OK;
}
