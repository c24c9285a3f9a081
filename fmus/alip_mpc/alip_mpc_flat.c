/* Flat-array entry points of the ALIP-MPC core for tests and benchmarks (ctypes), not part of the FMU.
 * Layouts (doubles): see controllers/alip_mpc_c.py, which packs and unpacks them. */
#include <string.h>
#include <time.h>

#include "alip_mpc_core.h"

#define OUT_LEN 69

static void pack_out(const AlipMpcOutput *o, double *v)
{
    v[0] = o->u[0]; v[1] = o->u[1];
    memcpy(v + 2, o->U, 16 * sizeof(double));
    memcpy(v + 18, o->slack, 40 * sizeof(double));
    memcpy(v + 58, o->slack_kind_max, 5 * sizeof(double));
    v[63] = o->objective; v[64] = o->status; v[65] = o->iterations; v[66] = o->qp_code;
    v[67] = o->slack_columns; v[68] = o->qp_solves;
}

static AlipMpcWork work;   /* test harness only: one instance per loaded library */

/* Initialise, then solve k input sets in sequence (warm starts carry over), each timed `repeats` times
 * (times in microseconds, k * repeats). Returns 0, -1 on a configuration error, -2 - i if input i is invalid. */
int alip_mpc_flat_run(const double *cfgv, const double *inputs, int k, int repeats, double *outs, double *times,
                      char *msg, int len)
{
    AlipMpcConfig cfg;
    alip_mpc_config_from_vector(cfgv, &cfg);
    if (alip_mpc_init(&work, &cfg, msg, (size_t)len) != 0) return -1;
    for (int i = 0; i < k; ++i) {
        AlipMpcInput in;
        AlipMpcOutput o;
        alip_mpc_input_from_vector(inputs + (size_t)i * ALIP_MPC_IN_LEN, &in);
        if (alip_mpc_check_input(&work, &in, msg, (size_t)len) != 0) return -2 - i;
        for (int r = 0; r < (repeats > 0 ? repeats : 1); ++r) {
            /* each repeat starts from the warm-start state left by the previous input set */
            int nh = work.n_warm_hard, ns = work.n_warm_soft, ho = work.warm_hard_optimal;
            int wh[ALIP_MPC_QP_NMAX], ws[ALIP_MPC_QP_NMAX];
            memcpy(wh, work.warm_hard, sizeof wh);
            memcpy(ws, work.warm_soft, sizeof ws);
            struct timespec t0, t1;
            clock_gettime(CLOCK_MONOTONIC, &t0);
            alip_mpc_solve(&work, &in, &o);
            clock_gettime(CLOCK_MONOTONIC, &t1);
            if (times) times[(size_t)i * repeats + r] = (t1.tv_sec - t0.tv_sec) * 1e6 + (t1.tv_nsec - t0.tv_nsec) * 1e-3;
            if (r + 1 < repeats) {
                work.n_warm_hard = nh; work.n_warm_soft = ns; work.warm_hard_optimal = ho;
                memcpy(work.warm_hard, wh, sizeof wh);
                memcpy(work.warm_soft, ws, sizeof ws);
            }
        }
        pack_out(&o, outs + (size_t)i * OUT_LEN);
    }
    return 0;
}

static DenseQpWork qp_work;

/* The QP solver alone (tests): min 1/2 x'Hx + g'x s.t. C x <= b; returns the DENSE_QP_* code. */
int alip_mpc_flat_qp(int n, int m, const double *H, const double *g, const double *C, const double *b, double *x,
                     int *iters, int *n_active)
{
    int active[ALIP_MPC_QP_NMAX + 1];
    return dense_qp_solve(&qp_work, n, m, H, g, C, b, NULL, x, NULL, 0, 1000, active, n_active, iters);
}
