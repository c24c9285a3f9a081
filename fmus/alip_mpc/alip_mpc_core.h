/* ALIP-MPC foot placement (Gibson 2023, (3.13)-(3.16), (3.20), (3.21), (4.6), (4.9)-(4.14)), C99, no allocation.
 *
 * The problem is defined in controllers/alip_mpc.py (module docstring); this file builds it in closed form
 * with two constraint samples per step (just after each impact and just before the next), which bound the
 * whole step exactly because the ALIP CoM path between impacts is a sum of two exponentials, and solves it with
 * the shared Goldfarb-Idnani QP of fmus/qp/dense_qp.c. All state is in AlipMpcWork (plain data, memcpy-able).
 */
#ifndef ALIP_MPC_CORE_H
#define ALIP_MPC_CORE_H

#include <stddef.h>

#include "dense_qp.h"

#define ALIP_MPC_HIDDEN DENSE_QP_HIDDEN
#define ALIP_MPC_NMAX 8          /* longest horizon N_s */
#define ALIP_MPC_NSLACK 5        /* slack kinds: x_com, slip_x, slip_y, fp_x, fp_y */
#define ALIP_MPC_QP_NMAX 56      /* QP variables: 2 N_s foot placements + 5 N_s slacks */
#define ALIP_MPC_QP_MMAX 168     /* QP rows: 21 N_s */
#if ALIP_MPC_QP_NMAX > DENSE_QP_NMAX || ALIP_MPC_QP_MMAX > DENSE_QP_MMAX
#error "the ALIP-MPC QP does not fit the shared solver (dense_qp.h)"
#endif

enum { ALIP_MPC_FORM_CASSIE = 0, ALIP_MPC_FORM_DIGIT = 1 };      /* cost (3.16) or (4.6) */
enum { ALIP_MPC_IMPACT_312 = 0, ALIP_MPC_IMPACT_412 = 1 };        /* impact map (3.12) or (4.12) */
enum { ALIP_MPC_SOLVED = 0, ALIP_MPC_SLACK = 1, ALIP_MPC_FALLBACK = 2 };  /* status output */

typedef struct {
    double m, z_H, T_s, W, g;        /* kg, m, s, m, m/s^2 */
    int N_s;                         /* robot-step horizon, 1..8 */
    int form;                        /* ALIP_MPC_FORM_* */
    int impact_map;                  /* ALIP_MPC_IMPACT_* */
    int terminal_period;             /* period of the DARE (4.11); 0 = N_s */
    double Q[16], R[4];              /* row-major state (4x4) and foot-placement (2x2) weights */
    double x_com_min, x_com_max;     /* m, mechanical CoM bounds (Table 4.2) */
    double u_x_min, u_x_max;         /* m, sagittal foot placement */
    double u_y_min, u_y_max;         /* m, magnitudes of the lateral step (4.14) */
    double S[ALIP_MPC_NSLACK];       /* slack penalties (4.13), Table 4.2 */
    double slack_max[ALIP_MPC_NSLACK]; /* m, slack limits */
    int slack_policy;                /* 0: hard problem first; 1: always the slack problem */
    double slack_tol;                /* m, slack above which status 1 is reported (policy 1) */
    int warm_start;                  /* 1: start from the previous active set */
    int max_iter;                    /* active-set iterations per QP */
} AlipMpcConfig;

typedef struct {
    double x[4];                     /* measured [x_c (m), y_c (m), L_x, L_y (kg m^2/s)] */
    double t_in_step;                /* s since the last impact (>= 0; prediction max(T_s - t, 0)) */
    int stance;                      /* +1 left, -1 right */
    double v_x_des, v_y_des;         /* m/s */
    double k_x, k_y, mu;             /* current step's slopes and friction ((4.12) at impact 0) */
    double terrain[ALIP_MPC_NMAX][3];/* per horizon step j: k_x_j, k_y_j, mu_j */
} AlipMpcInput;

typedef struct {
    double u[2];                               /* m, foot placement to apply */
    double U[ALIP_MPC_NMAX][2];                /* m, predicted foot placements */
    double slack[ALIP_MPC_NMAX][ALIP_MPC_NSLACK]; /* m */
    double slack_kind_max[ALIP_MPC_NSLACK];    /* m, largest slack of each kind over the horizon */
    double objective;                          /* cost (3.16)/(4.6) incl. slack penalties and constants */
    int status;                                /* ALIP_MPC_SOLVED / _SLACK / _FALLBACK */
    int iterations;                            /* active-set iterations (both phases) */
    int qp_code;                               /* last DENSE_QP_* code */
    int slack_columns;                         /* slack variables of the slack problem (0: hard problem only) */
    int qp_solves;                             /* QPs solved (hard, then the slack problem) */
} AlipMpcOutput;

typedef struct {
    AlipMpcConfig cfg;
    double ell;                      /* 1/s */
    double tanh_half;                /* tanh(ell T_s / 2) of the periodic orbit (3.21) */
    double Abar[16];                 /* exp(A T_s) */
    double P[16];                    /* terminal cost Q_f / Q_term */
    int warm_hard[ALIP_MPC_QP_NMAX], n_warm_hard;   /* previous active sets (warm start); of the hard problem at
                                                     * most 2 N_s + 1 rows: an optimal active set, or an
                                                     * infeasibility proof (its active rows, the violated row last) */
    int warm_soft[ALIP_MPC_QP_NMAX], n_warm_soft;
    int warm_hard_optimal;                          /* warm_hard is an optimal active set (not a proof) */
    /* problem data of the current call */
    double c[ALIP_MPC_NMAX + 1][4];                       /* constant part of pre-impact states */
    double G[ALIP_MPC_NMAX + 1][4][2 * ALIP_MPC_NMAX];    /* d(pre-impact state)/d(u) */
    double B[ALIP_MPC_NMAX][8];                           /* impact matrices (4x2 row-major) */
    double xdes[ALIP_MPC_NMAX + 1][4], uper[ALIP_MPC_NMAX][2];
    double lb[ALIP_MPC_NMAX][3][2];                       /* m, per step [mechanical x_c, slip x_c, slip y_c][lo, hi] */
    double Hu[4 * ALIP_MPC_NMAX * ALIP_MPC_NMAX], hu[2 * ALIP_MPC_NMAX]; /* cost in the foot placements */
    double H[ALIP_MPC_QP_NMAX * ALIP_MPC_QP_NMAX], h[ALIP_MPC_QP_NMAX];
    double C[ALIP_MPC_QP_MMAX * ALIP_MPC_QP_NMAX], b[ALIP_MPC_QP_MMAX];
    int row_prefix[ALIP_MPC_QP_MMAX], row_extra[ALIP_MPC_QP_MMAX];  /* sparsity of C (DenseQpStructure) */
    double Hu_factored[4 * ALIP_MPC_NMAX * ALIP_MPC_NMAX];  /* the Hu that fac factorises (fac.nc = -1: none) */
    DenseQpFactor fac;                /* kept across calls: Hu depends on the inputs only through (4.12) */
    int n_active;                                    /* size of `active` after the last phase */
    double z[ALIP_MPC_QP_NMAX];
    int active[ALIP_MPC_QP_NMAX + 1];
    DenseQpWork qp;
} AlipMpcWork;

/* Length and layout of the flat configuration vector (the FMU's robot presets are generated in this layout by
 * controllers/alip_mpc.py: preset_function): m, z_H, T_s, W, g, N_s, form, impact_map, terminal_period,
 * Q (16, row-major), R (4), x_com_min, x_com_max, u_x_min, u_x_max, u_y_min, u_y_max, S (5), slack_max (5),
 * slack_policy, slack_tol, warm_start, max_iter. */
#define ALIP_MPC_CFG_LEN 49
ALIP_MPC_HIDDEN void alip_mpc_config_from_vector(const double *v, AlipMpcConfig *c);

/* One input set as a flat vector of ALIP_MPC_IN_LEN doubles: x (4), t_in_step, stance, v_x_des, v_y_des, k_x, k_y,
 * mu, terrain (8 x 3, row-major). Used as the FMU's cache key (bitwise comparison) and by the ctypes harness. */
#define ALIP_MPC_IN_LEN 35
ALIP_MPC_HIDDEN void alip_mpc_input_to_vector(const AlipMpcInput *in, double *v);
ALIP_MPC_HIDDEN void alip_mpc_input_from_vector(const double *v, AlipMpcInput *in);

/* Derive constants (transition matrix, DARE terminal cost). Returns 0, or -1 with a message in msg. */
ALIP_MPC_HIDDEN int alip_mpc_init(AlipMpcWork *w, const AlipMpcConfig *cfg, char *msg, size_t len);

/* Check one input set (finite values, t_in_step range, stance, mu > |k| and mu |k| < 1 for every step). */
ALIP_MPC_HIDDEN int alip_mpc_check_input(const AlipMpcWork *w, const AlipMpcInput *in, char *msg, size_t len);

/* One MPC solve; returns out->status. The input must have passed alip_mpc_check_input. */
ALIP_MPC_HIDDEN int alip_mpc_solve(AlipMpcWork *w, const AlipMpcInput *in, AlipMpcOutput *out);

/* Exact two-sided slip bounds (3.17)-(3.19): -(mu+k) z_H/(1+k^2) <= x <= (mu-k) z_H/(1+k^2). */
ALIP_MPC_HIDDEN void alip_mpc_slip_bounds(double mu, double k, double z_H, double *lo, double *hi);

#endif /* ALIP_MPC_CORE_H */
