/* walking_cassie: the walking law of controllers/walking.py in C (Gibson 2023, Sect. 3.4): step management,
 * references (3.23), outputs (3.22) and their Jacobian, IK (capped Newton steps, least squares by Householder QR,
 * stance foot pinned), joint PD + stance gravity feedforward + torso feedback, ALIP state. The kinematics are
 * generated from models/robots/cassie.toml (mf_walking_kinematics, mf_walking_angular_momentum, mf_layout).
 * Equations: fmus/walking_cassie/README.md. Every expression follows the Python reference term by term. */
#include <math.h>
#include <string.h>

#include "fmu_instance.h"
#include "model_functions.h"

#define NQ 35
#define NU 32
#define NC 15   /* IK unknowns: base (6), stance hip roll/yaw/pitch/knee, swing hip roll/yaw/pitch/knee/toe */
#define NP 6    /* points: left toe, heel, pin, right toe, heel, pin */
#define NOUT 9
#define NPIN 9
#define NROW (NOUT + NPIN)
#define PI 3.14159265358979323846

typedef struct {
    double p[NP][3];
    double J[NP][3 * NU];     /* column-major 3 x NU */
    double com[3];
    double Jcom[3 * NU];
    double R[9];              /* pelvis rotation (unused here: the law uses the quaternion formula) */
} Kin;
/* the cache field ModelState.kin (declaration.py) holds one Kin: fails to compile if the sizes differ */
typedef char kin_cache_size_matches[sizeof(Kin) == 702 * sizeof(double) ? 1 : -1];

typedef struct {              /* robot layout (indices) per leg, from mf_layout */
    int iq[2][5], iu[2][5], iq_tarsus[2], iu_tarsus[2], iq_spring[2][2];
} Layout;

typedef struct {              /* the committed law state (ModelState mirrors it) */
    int started, stance, has_q_d, steps, guard_steps, dpsi_set;
    double t_start, t0, z_init, h_init[NOUT], q_d[NQ], psi_des, dpsi;
} Law;

typedef struct {              /* one call's results */
    double tau[10], alip[4], err[NOUT], ik_residual, t_in_step;
} LawOut;

typedef struct {
    const ModelVariables *v;
    ModelState *cache;        /* the instance's kinematics caches (kin_*, am_* of ModelState) */
    Layout L;
    double sens[2][NU];       /* IK sensitivity of the joints to torso pitch, roll */
} Ctx;

/* ---------------------------------------------------------------------------------------------- helpers */
static double getr(const ModelVariables *v, int vr) {
    return *(const double *)((const char *)v + fmu_variable_info[vr].offset);
}
static int geti(const ModelVariables *v, int vr) {
    return *(const int *)((const char *)v + fmu_variable_info[vr].offset);
}
static void setr(ModelVariables *v, int vr, double x) { *(double *)((char *)v + fmu_variable_info[vr].offset) = x; }

static void kin_eval(const double *q, Kin *K) {
    const double *arg[1];
    double *res[15];
    int i;
    arg[0] = q;
    for (i = 0; i < NP; i++) { res[2 * i] = K->p[i]; res[2 * i + 1] = K->J[i]; }
    res[12] = K->com; res[13] = K->Jcom; res[14] = K->R;
    mf_walking_kinematics(arg, res);
}

static void angular_momentum(const double *q, const double *u, const double *about, double *Lw) {
    const double *arg[3];
    double *res[1];
    arg[0] = q; arg[1] = u; arg[2] = about; res[0] = Lw;
    mf_walking_angular_momentum(arg, res);
}

/* The kinematics at the measured state, from the cache when q is bitwise the last measured q: the commit at a
 * communication point and the output calculation that follows it read the same plant state. */
static void kin_measured(ModelState *cache, const double *q, Kin *K) {
    if (cache->kin_valid && memcmp(cache->kin_q, q, sizeof cache->kin_q) == 0) {
        memcpy(K, cache->kin, sizeof *K);
        return;
    }
    kin_eval(q, K);
    memcpy(cache->kin_q, q, sizeof cache->kin_q);
    memcpy(cache->kin, K, sizeof *K);
    cache->kin_valid = 1;
}

/* angular_momentum with the same cache rule on (q, u, about). */
static void angular_momentum_cached(ModelState *cache, const double *q, const double *u, const double *about,
                                    double *Lw) {
    double key[NQ + NU + 3];
    memcpy(key, q, NQ * sizeof *q);
    memcpy(key + NQ, u, NU * sizeof *u);
    memcpy(key + NQ + NU, about, 3 * sizeof *about);
    if (cache->am_valid && memcmp(cache->am_key, key, sizeof key) == 0) {
        memcpy(Lw, cache->am, sizeof cache->am);
        return;
    }
    angular_momentum(q, u, about, Lw);
    memcpy(cache->am_key, key, sizeof key);
    memcpy(cache->am, Lw, sizeof cache->am);
    cache->am_valid = 1;
}

static void layout(Layout *L) {
    double one = 0.0, lay[28];
    const double *arg[1];
    double *res[1];
    int leg, k;
    arg[0] = &one; res[0] = lay;
    mf_layout(arg, res);
    for (leg = 0; leg < 2; leg++) {
        const double *b = lay + 14 * leg;
        for (k = 0; k < 5; k++) { L->iq[leg][k] = (int)b[k]; L->iu[leg][k] = (int)b[5 + k]; }
        L->iq_tarsus[leg] = (int)b[10]; L->iu_tarsus[leg] = (int)b[11];
        L->iq_spring[leg][0] = (int)b[12]; L->iq_spring[leg][1] = (int)b[13];
    }
}

static void quat_matrix(const double *qt, double R[3][3]) {
    double w = qt[0], x = qt[1], y = qt[2], z = qt[3];
    R[0][0] = 1 - 2 * (y * y + z * z); R[0][1] = 2 * (x * y - w * z); R[0][2] = 2 * (x * z + w * y);
    R[1][0] = 2 * (x * y + w * z); R[1][1] = 1 - 2 * (x * x + z * z); R[1][2] = 2 * (y * z - w * x);
    R[2][0] = 2 * (x * z - w * y); R[2][1] = 2 * (y * z + w * x); R[2][2] = 1 - 2 * (x * x + y * y);
}

static void euler_zyx(const double *qt, double *yaw, double *pitch, double *roll) {
    double R[3][3], s;
    quat_matrix(qt, R);
    s = -R[2][0];
    s = s > 1.0 ? 1.0 : (s < -1.0 ? -1.0 : s);
    *yaw = atan2(R[1][0], R[0][0]);
    *pitch = asin(s);
    *roll = atan2(R[2][1], R[2][2]);
}

/* Rows (pitch, roll) of the map from the world angular velocity to the Z-Y-X Euler rates. */
static void euler_rate_rows(double yaw, double pitch, double er[2][3]) {
    double cz = cos(yaw), sz = sin(yaw), cy = cos(pitch);
    er[0][0] = -sz; er[0][1] = cz; er[0][2] = 0.0;
    er[1][0] = cz / cy; er[1][1] = sz / cy; er[1][2] = 0.0;
}

static void rot_zT(double psi, const double *a, double *b) {  /* b = R_z(psi)^T a */
    double c = cos(psi), s = sin(psi);
    double a0 = a[0], a1 = a[1], a2 = a[2];
    b[0] = c * a0 + s * a1 + 0.0 * a2;
    b[1] = -s * a0 + c * a1 + 0.0 * a2;
    b[2] = 0.0 * a0 + 0.0 * a1 + 1.0 * a2;
}

static double heading(const double *q) {
    double y, p, r;
    euler_zyx(q, &y, &p, &r);
    return y;
}

/* point indices of a foot: toe, heel, pin */
static int pt_toe(int sigma) { return sigma > 0 ? 0 : 3; }
static int leg_of(int sigma) { return sigma > 0 ? 0 : 1; }

static void normal_of(double kx, double ky, double *n) {
    double d = sqrt(1 + kx * kx + ky * ky);
    n[0] = -kx / d; n[1] = -ky / d; n[2] = 1.0 / d;
}

/* the foot point heel + f (toe - heel) of a toe and a heel value (position or Jacobian entry) */
static double foot_point(const ModelVariables *v, double toe, double heel) {
    return v->foot_point_fraction * toe + (1.0 - v->foot_point_fraction) * heel;
}

static void stance_point(const ModelVariables *v, const Kin *K, int sigma, double kx, double ky, double *p) {
    double n[3];
    int i, a = pt_toe(sigma);
    normal_of(kx, ky, n);
    for (i = 0; i < 3; i++) p[i] = foot_point(v, K->p[a][i], K->p[a + 1][i]) - v->contact_radius * n[i];
}

/* IK column k -> (speed a, tarsus speed b or -1) */
static void column(const Ctx *c, int sigma, int k, int *a, int *b) {
    int st = leg_of(sigma), sw = leg_of(-sigma);
    *b = -1;
    if (k < 6) { *a = k; return; }
    if (k < 10) { *a = c->L.iu[st][k - 6]; if (k == 9) *b = c->L.iu_tarsus[st]; return; }
    *a = c->L.iu[sw][k - 10];
    if (k == 13) *b = c->L.iu_tarsus[sw];
}

static void colJ(const double *J, int a, int b, double *out) {  /* (J S)[:, k] for a 3 x NU column-major J */
    int r;
    for (r = 0; r < 3; r++) out[r] = b >= 0 ? J[r + 3 * a] - J[r + 3 * b] : J[r + 3 * a];
}

/* ---------------------------------------------------------------------------------------------- outputs */
static void outputs(const Ctx *c, const double *q, const Kin *K, int sigma, double kx, double ky, double psi,
                    double *h, double J[NOUT][NC]) {
    const ModelVariables *v = c->v;
    int st = leg_of(sigma), sw = leg_of(-sigma), a = pt_toe(sigma), w = pt_toe(-sigma), i, k;
    double yaw, pitch, roll, p_st[3], n[3], p_sw[3], p_st_c[3], rel[3], dvec[3], d[3], tmp[3];
    euler_zyx(q, &yaw, &pitch, &roll);
    stance_point(v, K, sigma, kx, ky, p_st);
    normal_of(kx, ky, n);
    for (i = 0; i < 3; i++) {
        p_sw[i] = foot_point(v, K->p[w][i], K->p[w + 1][i]);
        p_st_c[i] = p_st[i] + v->contact_radius * n[i];
        rel[i] = K->com[i] - p_st[i];
        dvec[i] = K->p[w][i] - K->p[w + 1][i];
    }
    rot_zT(psi, dvec, d);
    h[0] = pitch; h[1] = roll;
    h[2] = q[c->L.iq[st][1]]; h[3] = q[c->L.iq[sw][1]];
    h[4] = rel[2] - kx * rel[0] - ky * rel[1];
    for (i = 0; i < 3; i++) tmp[i] = p_sw[i] - p_st_c[i];
    rot_zT(psi, tmp, h + 5);
    h[8] = atan2(d[2], d[0]);
    if (!J) return;
    {
        double er[2][3], Jm[3 * NU];
        euler_rate_rows(yaw, pitch, er);
        for (i = 0; i < 3 * NU; i++) Jm[i] = foot_point(v, K->J[a][i], K->J[a + 1][i]);
        for (k = 0; k < NC; k++) {
            int ca, cb;
            double jst[3], jt[3], jh[3], jc[3], x[3], y[3];
            column(c, sigma, k, &ca, &cb);
            J[0][k] = k < 3 ? er[0][k] : 0.0;
            J[1][k] = k < 3 ? er[1][k] : 0.0;
            J[2][k] = ca == c->L.iu[st][1] ? 1.0 : 0.0;
            J[3][k] = ca == c->L.iu[sw][1] ? 1.0 : 0.0;
            colJ(Jm, ca, cb, jst);
            colJ(K->J[w], ca, cb, jt);
            colJ(K->J[w + 1], ca, cb, jh);
            colJ(K->Jcom, ca, cb, jc);
            J[4][k] = -kx * (jc[0] - jst[0]) + -ky * (jc[1] - jst[1]) + 1.0 * (jc[2] - jst[2]);
            for (i = 0; i < 3; i++) x[i] = foot_point(v, jt[i], jh[i]) - jst[i];
            rot_zT(psi, x, y);
            J[5][k] = y[0]; J[6][k] = y[1]; J[7][k] = y[2];
            for (i = 0; i < 3; i++) x[i] = jt[i] - jh[i];
            rot_zT(psi, x, y);
            J[8][k] = (d[0] * y[2] - d[2] * y[0]) / (d[0] * d[0] + d[2] * d[2]);
        }
    }
}

static void pins(const Ctx *c, const Kin *K, int sigma, double *pos, double J[NPIN][NC]) {
    int a = pt_toe(sigma), j, i, k;
    for (j = 0; j < 3; j++)
        for (i = 0; i < 3; i++) pos[3 * j + i] = K->p[a + j][i];
    if (!J) return;
    for (k = 0; k < NC; k++) {
        int ca, cb;
        double col[3];
        column(c, sigma, k, &ca, &cb);
        for (j = 0; j < 3; j++) {
            colJ(K->J[a + j], ca, cb, col);
            for (i = 0; i < 3; i++) J[3 * j + i][k] = col[i];
        }
    }
}

/* ---------------------------------------------------------------------------------------------- IK */
static void quat_mul(const double *a, const double *b, double *o) {
    double w1 = a[0], x1 = a[1], y1 = a[2], z1 = a[3], w2 = b[0], x2 = b[1], y2 = b[2], z2 = b[3];
    o[0] = w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2;
    o[1] = w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2;
    o[2] = w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2;
    o[3] = w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2;
}

static void quat_exp(const double *w, double *o) {
    double a = sqrt(w[0] * w[0] + w[1] * w[1] + w[2] * w[2]);
    if (a < 1e-12) {
        double d = sqrt(1.0 + 0.25 * a * a);
        o[0] = 1.0 / d; o[1] = 0.5 * w[0] / d; o[2] = 0.5 * w[1] / d; o[3] = 0.5 * w[2] / d;
    } else {
        double s = sin(0.5 * a) / a;
        o[0] = cos(0.5 * a); o[1] = s * w[0]; o[2] = s * w[1]; o[3] = s * w[2];
    }
}

static void apply_step(const Ctx *c, double *q, const double *dz, int sigma) {
    double e[4], qt[4], nrm;
    int k, i, st = leg_of(sigma), sw = leg_of(-sigma);
    quat_exp(dz, e);
    quat_mul(e, q, qt);
    nrm = sqrt(qt[0] * qt[0] + qt[1] * qt[1] + qt[2] * qt[2] + qt[3] * qt[3]);
    for (i = 0; i < 4; i++) q[i] = qt[i] / nrm;
    for (i = 0; i < 3; i++) q[4 + i] += dz[3 + i];
    for (k = 6; k < NC; k++) {
        int leg = k < 10 ? st : sw, role = k < 10 ? k - 6 : k - 10;
        q[c->L.iq[leg][role]] += dz[k];
        if (role == 3) q[c->L.iq_tarsus[leg]] -= dz[k];
    }
}

/* the closed chain's slope anchored at the measured state: q_tarsus = q_tarsus,meas - (q_knee - q_knee,meas) */
static void chain_from_measured(const Ctx *c, double *q, const double *q_meas) {
    int leg;
    for (leg = 0; leg < 2; leg++) {
        int t = c->L.iq_tarsus[leg], k = c->L.iq[leg][3];
        q[t] = q_meas[t] - (q[k] - q_meas[k]);
    }
}

/* Least squares min |A x - B| (A: NROW x NC, full column rank; B: NROW x nrhs) by Householder QR. GCC
 * vectorises its row-outer loops (independent lanes, no reassociation, no FMA contraction: the same results);
 * the attribute is GCC's, other compilers build the plain loops. */
#if defined(__GNUC__) && !defined(__clang__)
__attribute__((optimize("tree-vectorize")))
#endif
static void lsq(double A[NROW][NC], double B[NROW][4], int nrhs, double X[NC][4]) {
    int j, i, r, k;
    for (j = 0; j < NC; j++) {
        double nrm = 0.0, alpha, vnorm2, vk[NROW];
        for (i = j; i < NROW; i++) nrm += A[i][j] * A[i][j];
        nrm = sqrt(nrm);
        alpha = A[j][j] > 0 ? -nrm : nrm;
        for (i = 0; i < NROW; i++) vk[i] = i < j ? 0.0 : A[i][j];
        vk[j] -= alpha;
        vnorm2 = 0.0;
        for (i = j; i < NROW; i++) vnorm2 += vk[i] * vk[i];
        if (vnorm2 == 0.0) continue;
        {
            /* s_k = v^T A[:, k] for every k at once, rows outermost: each s_k sums its terms in the same order
             * (i ascending) as a column-by-column loop would, but the k loop runs along contiguous memory */
            double sk[NC];
            for (k = j; k < NC; k++) sk[k] = 0.0;
            for (i = j; i < NROW; i++)
                for (k = j; k < NC; k++) sk[k] += vk[i] * A[i][k];
            for (k = j; k < NC; k++) sk[k] = 2.0 * sk[k] / vnorm2;
            for (i = j; i < NROW; i++)
                for (k = j; k < NC; k++) A[i][k] -= sk[k] * vk[i];
        }
        for (r = 0; r < nrhs; r++) {
            double s = 0.0;
            for (i = j; i < NROW; i++) s += vk[i] * B[i][r];
            s = 2.0 * s / vnorm2;
            for (i = j; i < NROW; i++) B[i][r] -= s * vk[i];
        }
    }
    for (r = 0; r < nrhs; r++)
        for (j = NC - 1; j >= 0; j--) {
            double s = B[j][r];
            for (k = j + 1; k < NC; k++) s -= A[j][k] * X[k][r];
            X[j][r] = s / A[j][j];
        }
}

static void assemble(double Jh[NOUT][NC], double Jp[NPIN][NC], double A[NROW][NC]) {
    int i, k;
    for (i = 0; i < NOUT; i++) for (k = 0; k < NC; k++) A[i][k] = Jh[i][k];
    for (i = 0; i < NPIN; i++) for (k = 0; k < NC; k++) A[NOUT + i][k] = Jp[i][k];
}

static double inverse_kinematics(Ctx *c, const double *q_meas, const Kin *K_meas, const double *q_warm,
                                 const double *hd, const double *dhd, const double *ddhd, int sigma, double kx,
                                 double ky, double psi, double *q_out, double *qd_out, double *qdd_out) {
    const ModelVariables *v = c->v;
    double q[NQ], target[NPIN], h[NOUT], Jh[NOUT][NC], pp[NPIN], Jp[NPIN][NC], A[NROW][NC], B[NROW][4],
        X[NC][4], res = 0.0, cap = v->ik_step_cap;
    int it, i, k, st = leg_of(sigma), sw = leg_of(-sigma);
    Kin K;
    memcpy(q, q_meas, sizeof q);
    if (q_warm) {
        for (k = 6; k < NC; k++) {
            int leg = k < 10 ? st : sw, role = k < 10 ? k - 6 : k - 10;
            q[c->L.iq[leg][role]] = q_warm[c->L.iq[leg][role]];
        }
    }
    chain_from_measured(c, q, q_meas);
    pins(c, K_meas, sigma, target, NULL);
    for (it = 0; it < v->ik_iterations; it++) {
        double dz[NC];
        kin_eval(q, &K);
        outputs(c, q, &K, sigma, kx, ky, psi, h, Jh);
        pins(c, &K, sigma, pp, Jp);
        assemble(Jh, Jp, A);
        for (i = 0; i < NOUT; i++) B[i][0] = hd[i] - h[i];
        for (i = 0; i < NPIN; i++) B[NOUT + i][0] = target[i] - pp[i];
        lsq(A, B, 1, X);
        for (k = 0; k < NC; k++) dz[k] = X[k][0] > cap ? cap : (X[k][0] < -cap ? -cap : X[k][0]);
        apply_step(c, q, dz, sigma);
    }
    kin_eval(q, &K);
    outputs(c, q, &K, sigma, kx, ky, psi, h, Jh);
    pins(c, &K, sigma, pp, Jp);
    for (i = 0; i < NOUT; i++) res = fmax(res, fabs(hd[i] - h[i]));
    {
        double rp = 0.0;
        for (i = 0; i < NPIN; i++) rp = fmax(rp, fabs(target[i] - pp[i]));
        res = fmax(res, rp);
    }
    assemble(Jh, Jp, A);
    for (i = 0; i < NROW; i++) {
        B[i][0] = i < NOUT ? dhd[i] : 0.0; B[i][1] = 0.0; B[i][2] = 0.0; B[i][3] = i < NOUT ? ddhd[i] : 0.0;
    }
    B[0][1] = 1.0; B[1][2] = 1.0;
    lsq(A, B, 4, X);
    for (i = 0; i < NU; i++) { qd_out[i] = 0.0; c->sens[0][i] = 0.0; c->sens[1][i] = 0.0; qdd_out[i] = 0.0; }
    for (k = 0; k < NC; k++) {
        int ca, cb;
        column(c, sigma, k, &ca, &cb);
        qd_out[ca] += X[k][0]; c->sens[0][ca] += X[k][1]; c->sens[1][ca] += X[k][2]; qdd_out[ca] += X[k][3];
        if (cb >= 0) {
            qd_out[cb] -= X[k][0]; c->sens[0][cb] -= X[k][1]; c->sens[1][cb] -= X[k][2]; qdd_out[cb] -= X[k][3];
        }
    }
    memcpy(q_out, q, sizeof q);
    return res;
}

/* ---------------------------------------------------------------------------------------------- references */
static double comb(int n, int k) {
    double r = 1.0;
    int i;
    for (i = 1; i <= k; i++) r = r * (n - k + i) / i;
    return r;
}

static void references(const ModelVariables *v, double t_in, double t, const double *h_init, double ux, double uy,
                       double kx, double ky, double dpsi, double psi, double z_init, double *hd, double *dhd,
                       double *ddhd) {
    double T_s = v->T_s, s = t_in / T_s, ds, c, sn, D, b1, b2, b3;
    const double coefs[6] = {v->height_bezier_0, v->height_bezier_1, v->height_bezier_2, v->height_bezier_3,
                             v->height_bezier_4, v->height_bezier_5};
    int i;
    s = s < 0.0 ? 0.0 : (s > 1.0 ? 1.0 : s);
    ds = (0.0 < t_in / T_s && t_in / T_s < 1.0) ? 1.0 / T_s : 0.0;
    for (i = 0; i < NOUT; i++) { hd[i] = 0.0; dhd[i] = 0.0; ddhd[i] = 0.0; }
    hd[2] = (1 - s) * h_init[2] - s * 0.5 * dpsi;
    dhd[2] = (-h_init[2] - 0.5 * dpsi) * ds;
    hd[3] = (1 - s) * h_init[3] + s * 0.5 * dpsi;
    dhd[3] = (-h_init[3] + 0.5 * dpsi) * ds;
    if (v->height_blend_s <= 0.0 || t >= v->height_blend_s) {
        hd[4] = v->z_H; dhd[4] = 0.0;
    } else {
        double tau = t / v->height_blend_s, val = 0.0, der = 0.0;
        int n = 5, k;
        tau = tau < 0.0 ? 0.0 : (tau > 1.0 ? 1.0 : tau);
        for (k = 0; k <= n; k++) val += coefs[k] * comb(n, k) * pow(tau, k) * pow(1 - tau, n - k);
        for (k = 0; k < n; k++)
            der += n * (coefs[k + 1] - coefs[k]) * comb(n - 1, k) * pow(tau, k) * pow(1 - tau, n - 1 - k);
        hd[4] = z_init + (v->z_H - z_init) * val;
        dhd[4] = (v->z_H - z_init) * der / v->height_blend_s;
    }
    c = cos(PI * s); sn = sin(PI * s);
    hd[5] = 0.5 * ((1 + c) * h_init[5] + (1 - c) * ux);
    dhd[5] = 0.5 * PI * sn * (ux - h_init[5]) * ds;
    hd[6] = 0.5 * ((1 + c) * h_init[6] + (1 - c) * uy);
    dhd[6] = 0.5 * PI * sn * (uy - h_init[6]) * ds;
    D = kx * (cos(psi) * ux - sin(psi) * uy) + ky * (sin(psi) * ux + cos(psi) * uy);
    b1 = -((1.0 - v->s_cl) * (D - h_init[7]) + v->z_cl) / (v->s_cl * (1.0 - v->s_cl));
    b2 = D - h_init[7] - b1;
    b3 = h_init[7];
    hd[7] = b1 * s * s + b2 * s + b3;
    dhd[7] = (2 * b1 * s + b2) * ds;
    hd[8] = atan(kx * cos(psi) + ky * sin(psi));
    /* the swing rows' accelerations (the inertial feedforward) */
    ddhd[5] = 0.5 * PI * PI * c * (ux - h_init[5]) * ds * ds;
    ddhd[6] = 0.5 * PI * PI * c * (uy - h_init[6]) * ds * ds;
    ddhd[7] = 2 * b1 * ds * ds;
}

/* ---------------------------------------------------------------------------------------------- the law */
/* The yaw of the law's heading frame (controllers/walking.py, "Heading frame"): the desired heading
 * psi_des + turn_rate t_in, or the pelvis yaw. */
static double frame_heading(const ModelVariables *v, const Law *w, const double *q, double t_in, double turn_rate) {
    return v->heading_frame ? w->psi_des + turn_rate * t_in : heading(q);
}

static void new_step(Ctx *c, Law *w, double t, const double *q, const Kin *K, double kx, double ky, int first) {
    w->t_start = t;
    outputs(c, q, K, w->stance, kx, ky, frame_heading(c->v, w, q, 0.0, 0.0), w->h_init, NULL);
    if (first) w->z_init = w->h_init[4];
}

/* The turn of a step that starts at q: turn_rate T_s plus the clipped heading feedback (controllers/walking.py,
 * "Turning"). */
static double step_turn(const ModelVariables *v, const Law *w, const double *q) {
    double psi = heading(q), e = atan2(sin(w->psi_des - psi), cos(w->psi_des - psi)), g = v->heading_gain * e,
        cmax = v->heading_correction_max;
    return v->turn_rate * v->T_s + (g < -cmax ? -cmax : (g > cmax ? cmax : g));
}

static void law_start(Ctx *c, Law *w, double t, const double *q, const Kin *K) {
    w->t0 = t;
    w->stance = c->v->stance0;
    w->psi_des = heading(q);
    w->dpsi = 0.0;
    w->dpsi_set = 0;  /* the first step's turn is set by the first law step */
    new_step(c, w, t, q, K, c->v->k_x, c->v->k_y, 1);
    w->has_q_d = 0;
    w->steps = 0;
    w->guard_steps = 0;
    w->started = 1;
}

static void law_step(Ctx *c, Law *w, double t, const double *q, const double *u, const int *down, LawOut *o) {
    const ModelVariables *v = c->v;
    double kx = v->k_x, ky = v->k_y, T_s = v->T_s, t_in = t - w->t_start, psi, hd[NOUT], dhd[NOUT], ddhd[NOUT],
        h[NOUT], q_d[NQ], qd_d[NU], qdd_d[NU], kp[10], kd[10], yaw, pitch, roll, er[2][3], rates[2], p_st[3], rel[3], Lw[3], tmp[3];
    int sw_pt = pt_toe(-w->stance), touched = down[sw_pt / 3 * 2] || down[sw_pt / 3 * 2 + 1], sigma, st, sw, k, r;
    Kin K;
    kin_measured(c->cache, q, &K);
    if ((touched && t_in >= v->step_time_min * T_s) || t_in >= v->step_time_max * T_s) {
        int guard = !touched;
        w->psi_des += v->turn_rate * t_in;  /* the desired heading advances over the step that ends */
        w->dpsi_set = 0;
        w->stance = -w->stance;
        w->steps += 1;
        w->guard_steps += guard;
        new_step(c, w, t, q, &K, kx, ky, 0);
        t_in = 0.0;
    }
    if (!w->dpsi_set) {
        w->dpsi = step_turn(v, w, q);
        w->dpsi_set = 1;
    }
    sigma = w->stance; st = leg_of(sigma); sw = leg_of(-sigma);
    psi = frame_heading(v, w, q, t_in, v->turn_rate);
    references(v, t_in, t - w->t0, w->h_init, v->u_x, v->u_y, kx, ky, w->dpsi, psi, w->z_init, hd, dhd, ddhd);
    outputs(c, q, &K, sigma, kx, ky, psi, h, NULL);
    o->ik_residual = inverse_kinematics(c, q, &K, w->has_q_d ? w->q_d : NULL, hd, dhd, ddhd, sigma, kx, ky, psi, q_d,
                                        qd_d, qdd_d);
    memcpy(w->q_d, q_d, sizeof q_d);
    w->has_q_d = 1;
    /* gains: swing values on every motor, the stance leg's own on the stance hip and knee */
    {
        const double kps[5] = {v->kp_hip_roll, v->kp_hip_yaw, v->kp_hip_pitch, v->kp_knee, v->kp_foot};
        const double kds[5] = {v->kd_hip_roll, v->kd_hip_yaw, v->kd_hip_pitch, v->kd_knee, v->kd_foot};
        const double kpst[4] = {v->kp_stance_hip_roll, v->kp_stance_hip_yaw, v->kp_stance_hip_pitch, v->kp_stance_knee};
        const double kdst[4] = {v->kd_stance_hip_roll, v->kd_stance_hip_yaw, v->kd_stance_hip_pitch, v->kd_stance_knee};
        for (k = 0; k < 10; k++) { kp[k] = kps[k % 5]; kd[k] = kds[k % 5]; }
        for (r = 0; r < 4; r++) { kp[5 * st + r] = kpst[r]; kd[5 * st + r] = kdst[r]; }
    }
    for (k = 0; k < 10; k++) {
        int leg = k / 5, role = k % 5, iq = c->L.iq[leg][role], iu = c->L.iu[leg][role];
        o->tau[k] = kp[k] * (q_d[iq] - q[iq]) + kd[k] * (qd_d[iu] - u[iu]);
    }
    /* stance gravity feedforward along the ALIP ground force */
    {
        double Jst[3 * NU], F[3], g[10] = {0};
        int a = pt_toe(sigma), i;
        for (i = 0; i < 3 * NU; i++) Jst[i] = foot_point(v, K.J[a][i], K.J[a + 1][i]);
        stance_point(v, &K, sigma, kx, ky, p_st);
        for (i = 0; i < 3; i++) rel[i] = K.com[i] - p_st[i];
        for (i = 0; i < 3; i++) F[i] = v->m * v->g * rel[i] / rel[2];
        for (r = 0; r < 4; r++) {
            double col[3];
            colJ(Jst, c->L.iu[st][r], r == 3 ? c->L.iu_tarsus[st] : -1, col);
            g[5 * st + r] = -(col[0] * F[0] + col[1] * F[1] + col[2] * F[2]);
        }
        for (k = 0; k < 10; k++) o->tau[k] = o->tau[k] + g[k];
    }
    /* torso feedback on the stance hip */
    euler_zyx(q, &yaw, &pitch, &roll);
    euler_rate_rows(yaw, pitch, er);
    for (k = 0; k < 2; k++) rates[k] = er[k][0] * u[0] + er[k][1] * u[1] + er[k][2] * u[2];
    {
        double tt[10] = {0};
        int jp = 5 * st + 2, jr = 5 * st + 0;
        double cp = c->sens[0][c->L.iu[st][2]], cr = c->sens[1][c->L.iu[st][0]];
        tt[jp] += -copysign(1.0, cp) * (v->kp_torso_pitch * pitch + v->kd_torso_pitch * rates[0]);
        tt[jr] += -copysign(1.0, cr) * (v->kp_torso_roll * roll + v->kd_torso_roll * rates[1]);
        for (k = 0; k < 10; k++) o->tau[k] += tt[k];
    }
    /* the swing leg's inertial feedforward: sagittal 2 x 2 block (hip pitch, knee) and the hip roll diagonal */
    {
        double ti[10] = {0};
        double a_hp = qdd_d[c->L.iu[sw][2]], a_kn = qdd_d[c->L.iu[sw][3]], a_hr = qdd_d[c->L.iu[sw][0]];
        ti[5 * sw + 2] = v->swing_inertia_hip_pitch * a_hp + v->swing_inertia_hip_pitch_knee * a_kn;
        ti[5 * sw + 3] = v->swing_inertia_hip_pitch_knee * a_hp + v->swing_inertia_knee * a_kn;
        ti[5 * sw + 0] = v->swing_inertia_hip_roll * a_hr;
        for (k = 0; k < 10; k++) o->tau[k] += ti[k];
    }
    if (v->swing_reaction) {
        o->tau[5 * st + 2] -= o->tau[5 * sw + 2];
        o->tau[5 * st + 0] -= o->tau[5 * sw + 0];
    }
    o->tau[5 * st + 4] = 0.0;  /* stance toe passive */
    for (k = 0; k < NOUT; k++) o->err[k] = h[k] - hd[k];
    o->t_in_step = t_in;
    /* ALIP state about the stance point, heading frame */
    stance_point(v, &K, sigma, kx, ky, p_st);
    for (k = 0; k < 3; k++) tmp[k] = K.com[k] - p_st[k];
    rot_zT(psi, tmp, rel);
    angular_momentum_cached(c->cache, q, u, p_st, Lw);
    rot_zT(psi, Lw, tmp);
    o->alip[0] = rel[0]; o->alip[1] = rel[1]; o->alip[2] = tmp[0]; o->alip[3] = tmp[1];
}

/* ---------------------------------------------------------------------------------------------- FMU glue */
/* 55 = 8 + NOUT + NQ + 3 doubles: the declaration's "law" and "c_law" state fields */

/* The law state as the flat array of ModelState (ints stored exactly as doubles). */
static void law_pack(const Law *w, double *a) {
    a[0] = w->started; a[1] = w->stance; a[2] = w->has_q_d; a[3] = w->steps; a[4] = w->guard_steps;
    a[5] = w->t_start; a[6] = w->t0; a[7] = w->z_init;
    memcpy(a + 8, w->h_init, sizeof w->h_init);
    memcpy(a + 8 + NOUT, w->q_d, sizeof w->q_d);
    a[8 + NOUT + NQ] = w->psi_des; a[9 + NOUT + NQ] = w->dpsi; a[10 + NOUT + NQ] = w->dpsi_set;
}

static void law_unpack(const double *a, Law *w) {
    w->started = (int)a[0]; w->stance = (int)a[1]; w->has_q_d = (int)a[2]; w->steps = (int)a[3];
    w->guard_steps = (int)a[4]; w->t_start = a[5]; w->t0 = a[6]; w->z_init = a[7];
    memcpy(w->h_init, a + 8, sizeof w->h_init);
    memcpy(w->q_d, a + 8 + NOUT, sizeof w->q_d);
    w->psi_des = a[8 + NOUT + NQ]; w->dpsi = a[9 + NOUT + NQ]; w->dpsi_set = (int)a[10 + NOUT + NQ];
}

/* Reads and checks the plant state; runs the law at time t on the law state w. */
static fmi2Status run_law(ModelInstance *inst, double t, Law *w, LawOut *o) {
    const ModelVariables *v = V(inst);
    double q[NQ], u[NU], nrm;
    int down[4], i;
    Ctx c;
    c.v = v;
    c.cache = S(inst);
    layout(&c.L);
    for (i = 0; i < NQ; i++) q[i] = getr(v, VR_q_qw + i);
    for (i = 0; i < NU; i++) u[i] = getr(v, VR_qd_wx + i);
    for (i = 0; i < 4; i++) down[i] = geti(v, VR_mode_left_toe + i) != 0;
    nrm = sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]);
    if (!(fabs(nrm - 1.0) <= 1e-3)) {
        fmu_log(inst, fmi2Error, "logStatusError", "walking_cassie: the base quaternion q_qw..q_qz has norm %g; "
                "expected a unit quaternion (within 1e-3)", nrm);
        return fmi2Error;
    }
    if (!w->started) {
        Kin K;
        kin_measured(c.cache, q, &K);
        law_start(&c, w, t, q, &K);
    }
    law_step(&c, w, t, q, u, down, o);
    for (i = 0; i < 10; i++)
        if (!isfinite(o->tau[i])) {
            fmu_log(inst, fmi2Error, "logStatusError", "walking_cassie: motor torque %d is not finite at t = %g "
                    "(degenerate state: IK or stance geometry)", i, t);
            return fmi2Error;
        }
    return fmi2OK;
}

fmi2Status model_exit_initialization(ModelInstance *inst) {
    ModelState *s = S(inst);
    if (!(V(inst)->step_time_min <= V(inst)->step_time_max)) {
        fmu_log(inst, fmi2Error, "logStatusError", "walking_cassie: step_time_min = %g must not exceed "
                "step_time_max = %g", V(inst)->step_time_min, V(inst)->step_time_max);
        return fmi2Error;
    }
    memset(s, 0, sizeof *s);
    return fmi2OK;
}

fmi2Status model_calculate_outputs(ModelInstance *inst) {
    ModelVariables *v = V(inst);
    Law w;
    LawOut o;
    fmi2Status st;
    int i;
    law_unpack(S(inst)->law, &w);
    st = run_law(inst, inst->snap.time, &w, &o);
    if (st != fmi2OK) return st;
    for (i = 0; i < 10; i++) setr(v, VR_tau_left_hip_roll + i, o.tau[i]);
    for (i = 0; i < NOUT; i++) setr(v, VR_err_0 + i, o.err[i]);
    v->stance = w.stance;
    v->t_in_step = o.t_in_step;
    v->x_c = o.alip[0]; v->y_c = o.alip[1]; v->L_x = o.alip[2]; v->L_y = o.alip[3];
    v->ik_residual = o.ik_residual;
    v->steps = w.steps;
    v->guard_steps = w.guard_steps;
    law_pack(&w, S(inst)->c_law);
    S(inst)->c_valid = 1;
    S(inst)->c_time = inst->snap.time;
    return fmi2OK;
}

fmi2Status model_do_step(ModelInstance *inst, double t, double h) {
    Law w;
    LawOut o;
    fmi2Status st;
    (void)h;
    if (!inst->snap.dirty && S(inst)->c_valid && S(inst)->c_time == t) {
        /* the outputs were calculated at this very time from these inputs and this state: the same law run */
        law_unpack(S(inst)->c_law, &w);
    } else {
        law_unpack(S(inst)->law, &w);
        st = run_law(inst, t, &w, &o);
        if (st != fmi2OK) return st;
    }
    law_pack(&w, S(inst)->law);
    S(inst)->c_valid = 0;
    return fmi2OK;
}
