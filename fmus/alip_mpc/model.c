/* alip_mpc: ALIP-MPC foot placement (Gibson 2023, (3.16)/(4.6)). Thin model file: parameters -> configuration
 * (robot presets generated from models/data/alip_<robot>.toml as mf_preset), inputs -> one QP solve in
 * alip_mpc_core.c (Goldfarb-Idnani, fmus/qp/dense_qp.c), outputs. Equations: fmus/alip_mpc/README.md. */
#include <math.h>
#include <string.h>

#include "alip_mpc_core.h"
#include "fmu_instance.h"
#include "model_functions.h"

/* The solver workspace lives in ModelState (plain data): check at compile time that it fits. */
typedef char alip_mpc_work_fits[(sizeof(AlipMpcWork) <= sizeof(((ModelState *)0)->work)) ? 1 : -1];

static AlipMpcWork *work_of(ModelInstance *inst) { return (AlipMpcWork *)(void *)S(inst)->work; }

fmi2Status model_exit_initialization(ModelInstance *inst) {
    ModelVariables *v = V(inst);
    double preset[ALIP_MPC_CFG_LEN], robot = (double)v->robot;
    const double *arg[1] = {&robot};
    double *res[1] = {preset};
    AlipMpcConfig cfg;
    char msg[256];
    mf_preset(arg, res);
    alip_mpc_config_from_vector(preset, &cfg);
    if (v->N_s > 0) cfg.N_s = v->N_s;
    if (v->form >= 0) cfg.form = v->form;
    if (v->impact_map >= 0) cfg.impact_map = v->impact_map;
    if (v->terminal_period >= 0) cfg.terminal_period = v->terminal_period;
    if (v->m > 0.0) cfg.m = v->m;
    if (v->z_H > 0.0) cfg.z_H = v->z_H;
    if (v->T_s > 0.0) cfg.T_s = v->T_s;
    if (v->W >= 0.0) cfg.W = v->W;
    if (v->g > 0.0) cfg.g = v->g;
    if (v->u_x_max > 0.0) {          /* symmetric sagittal foot-placement box, as the data files' */
        cfg.u_x_min = -v->u_x_max;
        cfg.u_x_max = v->u_x_max;
    }
    if (v->x_com_max > 0.0) {        /* symmetric mechanical box on x_c */
        cfg.x_com_min = -v->x_com_max;
        cfg.x_com_max = v->x_com_max;
    }
    cfg.slack_policy = v->slack_policy;
    cfg.warm_start = v->warm_start;
    cfg.max_iter = v->max_iter;
    double n_dt = floor(cfg.T_s / v->dt + 0.5);
    if (n_dt < 1.0 || fabs(n_dt * v->dt - cfg.T_s) > 1e-9 * cfg.T_s) {
        fmu_log(inst, fmi2Error, "logStatusError", "alip_mpc: dt = %g s must divide T_s = %g s into an integer "
                "number of samples (3.14)", v->dt, cfg.T_s);
        return fmi2Error;
    }
    if (alip_mpc_init(work_of(inst), &cfg, msg, sizeof msg) != 0) {
        fmu_log(inst, fmi2Error, "logStatusError", "alip_mpc: %s", msg);
        return fmi2Error;
    }
    S(inst)->n_warm_hard = S(inst)->n_warm_soft = 0;
    S(inst)->n_pending_hard = S(inst)->n_pending_soft = 0;
    S(inst)->warm_hard_optimal = S(inst)->pending_hard_optimal = 0;
    S(inst)->solved = 0;       /* parameters may have changed: no cached solve */
    v->solves = 0;
    return fmi2OK;
}

fmi2Status model_calculate_outputs(ModelInstance *inst) {
    ModelVariables *v = V(inst);
    ModelState *s = S(inst);
    AlipMpcWork *w = work_of(inst);
    const double kx[ALIP_MPC_NMAX] = {v->k_x_0, v->k_x_1, v->k_x_2, v->k_x_3, v->k_x_4, v->k_x_5, v->k_x_6, v->k_x_7};
    const double ky[ALIP_MPC_NMAX] = {v->k_y_0, v->k_y_1, v->k_y_2, v->k_y_3, v->k_y_4, v->k_y_5, v->k_y_6, v->k_y_7};
    const double mu[ALIP_MPC_NMAX] = {v->mu_0, v->mu_1, v->mu_2, v->mu_3, v->mu_4, v->mu_5, v->mu_6, v->mu_7};
    double *ux[ALIP_MPC_NMAX] = {&v->u_x_0, &v->u_x_1, &v->u_x_2, &v->u_x_3, &v->u_x_4, &v->u_x_5, &v->u_x_6, &v->u_x_7};
    double *uy[ALIP_MPC_NMAX] = {&v->u_y_0, &v->u_y_1, &v->u_y_2, &v->u_y_3, &v->u_y_4, &v->u_y_5, &v->u_y_6, &v->u_y_7};
    AlipMpcInput in;
    AlipMpcOutput out;
    char msg[256];
    in.x[0] = v->x_c;
    in.x[1] = v->y_c;
    in.x[2] = v->L_x;
    in.x[3] = v->L_y;
    in.t_in_step = v->t_in_step;
    in.stance = v->stance;
    in.v_x_des = v->v_x_des;
    in.v_y_des = v->v_y_des;
    in.k_x = v->k_x;
    in.k_y = v->k_y;
    in.mu = v->mu / v->mu_margin;   /* the under-approximated friction coefficient of (3.20), Sect. 3.3.2 */
    for (int j = 0; j < ALIP_MPC_NMAX; ++j) {    /* per-step terrain (Fig. 3.5) or the current one repeated */
        in.terrain[j][0] = v->per_step_terrain ? kx[j] : v->k_x;
        in.terrain[j][1] = v->per_step_terrain ? ky[j] : v->k_y;
        in.terrain[j][2] = (v->per_step_terrain ? mu[j] : v->mu) / v->mu_margin;
    }
    /* One solve per distinct input set: the outputs (and the pending warm start) still hold the solve of these
     * very inputs, e.g. when a master reads the outputs and then calls doStep with unchanged inputs. Parameters
     * cannot change after initialisation, which clears the cache. */
    double key[ALIP_MPC_IN_LEN];
    alip_mpc_input_to_vector(&in, key);
    if (s->solved && memcmp(key, s->solved_input, sizeof key) == 0) return fmi2OK;
    if (alip_mpc_check_input(w, &in, msg, sizeof msg) != 0) {
        fmu_log(inst, fmi2Error, "logStatusError", "alip_mpc: %s", msg);
        return fmi2Error;
    }
    /* warm start from the active sets committed at the last doStep: outputs depend on inputs and state only */
    memcpy(w->warm_hard, s->warm_hard, sizeof s->warm_hard);
    memcpy(w->warm_soft, s->warm_soft, sizeof s->warm_soft);
    w->n_warm_hard = s->n_warm_hard;
    w->warm_hard_optimal = s->warm_hard_optimal;
    w->n_warm_soft = s->n_warm_soft;
    alip_mpc_solve(w, &in, &out);
    memcpy(s->solved_input, key, sizeof key);
    s->solved = 1;
    v->solves++;
    memcpy(s->pending_hard, w->warm_hard, sizeof s->pending_hard);
    memcpy(s->pending_soft, w->warm_soft, sizeof s->pending_soft);
    s->n_pending_hard = w->n_warm_hard;
    s->pending_hard_optimal = w->warm_hard_optimal;
    s->n_pending_soft = w->n_warm_soft;
    v->u_x = out.u[0];
    v->u_y = out.u[1];
    for (int j = 0; j < ALIP_MPC_NMAX; ++j) {
        *ux[j] = out.U[j][0];
        *uy[j] = out.U[j][1];
    }
    v->status = out.status;
    v->iterations = out.iterations;
    v->objective = out.objective;
    v->slack_x_com = out.slack_kind_max[0];
    v->slack_slip_x = out.slack_kind_max[1];
    v->slack_slip_y = out.slack_kind_max[2];
    v->slack_fp_x = out.slack_kind_max[3];
    v->slack_fp_y = out.slack_kind_max[4];
    if (out.status == ALIP_MPC_FALLBACK)
        fmu_log(inst, fmi2OK, "logEvents", "alip_mpc: QP infeasible (code %d) at t = %g s, fallback foot placement "
                "(%g, %g) m", out.qp_code, inst->snap.time, out.u[0], out.u[1]);
    return fmi2OK;
}

fmi2Status model_do_step(ModelInstance *inst, double t, double h) {
    ModelState *s = S(inst);
    (void)t;
    (void)h;
    memcpy(s->warm_hard, s->pending_hard, sizeof s->warm_hard);   /* commit the last solve's active sets */
    memcpy(s->warm_soft, s->pending_soft, sizeof s->warm_soft);
    s->n_warm_hard = s->n_pending_hard;
    s->warm_hard_optimal = s->pending_hard_optimal;
    s->n_warm_soft = s->n_pending_soft;
    return fmi2OK;
}
