/* io_nmpc_rabbit: IO-NMPC of RABBIT, (A.12)-(A.18). Thin model file: parameters -> IonmpcConfig, inputs -> one
 * SQP solve in ionmpc_core.c (warm-started from the shifted solution committed at the last doStep), outputs.
 * Equations: fmus/io_nmpc_rabbit/README.md. */
#include <math.h>
#include <string.h>

#include "fmu_instance.h"
#include "ionmpc_core.h"
#include "model_functions.h"
#include "rabbit_gait.h"
#include "rabbit_torques.h"

typedef char ionmpc_work_fits[(sizeof(IonmpcWork) <= sizeof(((ModelState *)0)->work)) ? 1 : -1];
typedef char ionmpc_gait_layout[(IONMPC_NGAIT == RABBIT_GAIT_LEN) ? 1 : -1];

static IonmpcWork *work_of(ModelInstance *inst) { return (IonmpcWork *)(void *)S(inst)->work; }

static void config_of(const ModelVariables *v, IonmpcConfig *c) {
    double wn = 4.0 / (v->damping * v->settling_time);   /* (A.11) gains from settling time and damping */
    rabbit_gait_vector(v, c->gait);
    c->Kp = wn * wn;
    c->Kd = 2.0 * v->damping * wn;
    c->N = v->N; c->dt = v->dt; c->mu = v->mu; c->u_max = v->u_max; c->z_min = v->z_min;
    c->s_lo = v->s_lo; c->s_hi = v->s_hi; c->swing_constraint = v->swing_constraint;
    c->q_y = v->q_y; c->q_dy = v->q_dy; c->r = v->r; c->w_term = v->w_term;
    c->max_iter = v->max_iter; c->tol = v->tol;
}

fmi2Status model_exit_initialization(ModelInstance *inst) {
    if (!rabbit_gait_valid(inst, "io_nmpc_rabbit")) return fmi2Error;
    S(inst)->n_warm = S(inst)->n_pending = 0;
    S(inst)->warm_stance = S(inst)->pending_stance = 0;
    return fmi2OK;
}

fmi2Status model_calculate_outputs(ModelInstance *inst) {
    ModelVariables *v = V(inst);
    ModelState *st = S(inst);
    IonmpcConfig cfg;
    IonmpcResult r;
    const double x0[IONMPC_NX] = {v->q_x, v->q_z, v->q_pitch, v->q_right_hip, v->q_right_knee, v->q_left_hip,
                                  v->q_left_knee, v->qd_x, v->qd_z, v->qd_pitch, v->qd_right_hip,
                                  v->qd_right_knee, v->qd_left_hip, v->qd_left_knee};
    const double pw[IONMPC_NX] = {v->preview_w_q_x, v->preview_w_q_z, v->preview_w_q_pitch,
                                  v->preview_w_q_right_hip, v->preview_w_q_right_knee, v->preview_w_q_left_hip,
                                  v->preview_w_q_left_knee, v->preview_w_qd_x, v->preview_w_qd_z,
                                  v->preview_w_qd_pitch, v->preview_w_qd_right_hip, v->preview_w_qd_right_knee,
                                  v->preview_w_qd_left_hip, v->preview_w_qd_left_knee};
    const int use_warm = v->warm_start && st->warm_stance == v->stance && st->n_warm > 0;
    int i, N;
    config_of(v, &cfg);
    N = ionmpc_solve(work_of(inst), &cfg, x0, v->stance == 1, v->preview_step, pw,
                     use_warm ? st->u_warm : NULL, use_warm ? st->n_warm : 0, &r);
    for (i = 0; i < 4; ++i) {
        if (!isfinite(r.tau[i])) {
            fmu_log(inst, fmi2Error, "logStatusError", "io_nmpc_rabbit: non-finite torque at joint %d", i);
            return fmi2Error;
        }
    }
    /* pending warm start: the solution shifted by one node (last node repeated) */
    if (N > 0) {
        const double *U = work_of(inst)->U;
        memcpy(st->u_pending, U + 4, sizeof(double) * 4 * (N - 1));
        memcpy(st->u_pending + 4 * (N - 1), U + 4 * (N - 1), sizeof(double) * 4);
    }
    st->n_pending = N;
    st->pending_stance = v->stance;
    rabbit_set_torques(v, r.tau);
    v->status = r.status;
    v->iterations = r.iterations;
    v->qp_iterations = r.qp_iterations;
    v->horizon = r.horizon;
    v->s = r.s;
    v->lam_x = r.lam[0];
    v->lam_z = r.lam[1];
    if (r.status == 2) {
        fmu_log(inst, fmi2Warning, "logStatusWarning", "io_nmpc_rabbit: QP failed, IO-L torque returned");
    }
    return fmi2OK;
}

fmi2Status model_do_step(ModelInstance *inst, double t, double h) {
    ModelState *st = S(inst);
    (void)t; (void)h;
    memcpy(st->u_warm, st->u_pending, sizeof st->u_warm);   /* commit the last solve's warm start */
    st->n_warm = st->n_pending;
    st->warm_stance = st->pending_stance;
    return fmi2OK;
}
