/* The plant FMUs' interface to the C++ plant core (shared by plant_rabbit, plant_cassie, plant_digit).
 *
 * The plant core's C API (plant_c.h: create from a flat spec file, plain state array, torques, advance, names)
 * is used as is; this glue adds what the FMUs need beyond it: building the specification from the robot
 * resource file plus the FMU's terrain/integrator parameters, the push on the base body, and the plant outputs
 * (CoM, stance foot and stance contact point, angular momentum about it, normal/tangential contact forces).
 * Nothing here depends on the robot: feet are recognised by contact names ("left..." / "right..."). All symbols
 * hidden.
 */
#ifndef PLANT_GLUE_H
#define PLANT_GLUE_H

#include "plant_c.h"

#ifdef __cplusplus
extern "C" {
#endif

#if defined(__GNUC__)
#define PG_HIDDEN __attribute__((visibility("hidden")))
#else
#define PG_HIDDEN
#endif

#define PG_MAX_CONTACTS 16
#define PG_MAX_PATCHES 8   /* terrain_kind 3: at most this many patches */

/* One terrain patch z = z_0 + k_x x + k_y y over [x_min, x_max) x [y_min, y_max), friction mu. */
typedef struct {
    double x_min, x_max, y_min, y_max, z_0, k_x, k_y, mu;
} PgPatch;

typedef struct {
    int kind;                   /* 0 flat, 1 slope, 2 stairs, 3 patches */
    double k_x, k_y, rise, run; /* slope z = k_x x + k_y y (1), stair rise and tread depth (m) */
    int count, direction;       /* number of steps, +1 up / -1 down */
    double start_x, mu;         /* first riser (m), friction coefficient */
    double fc_time, fc_mu;      /* friction change at fc_time (s) to fc_mu; fc_time < 0: none */
    int n_patches;              /* kind 3: patches used (first containing patch wins; the last extends) */
    PgPatch patch[PG_MAX_PATCHES];
    double rtol, atol;          /* CVODE tolerances */
    long max_num_steps;         /* integrator steps allowed in one advance (one fmi2DoStep) */
    double init_step;           /* CVODE's first step after every restart (s), 0: its own estimate */
    double continue_tol;        /* input jumps continued without a CVODE restart up to this estimate; < 0: default */
    int method;                 /* integrator: 0 adams, 1 bdf, 2 erk (plant option method); < 0: default */
} PgTerrain;

typedef struct {
    double com[3], com_vel[3];
    int stance;                 /* stance foot: -1 right, +1 left (see pg_outputs) */
    int n_contacts;             /* points not free (both feet) */
    double p_st[3];             /* the stance contact point, world frame (m) */
    double com_rel[3];          /* com - p_st, world axes (m) */
    double L_st[3];             /* angular momentum about p_st, world axes (kg m^2/s) */
    int mode[PG_MAX_CONTACTS];
    double f_n[PG_MAX_CONTACTS], f_t1[PG_MAX_CONTACTS], f_t2[PG_MAX_CONTACTS];
    double friction_ratio;      /* max |f_t|/f_n over points in contact with f_n > 0 */
} PgOutputs;

/* Creates the plant from the robot specification file `robot_spec` (records other than patch, friction_change
 * and option are used) and the terrain/options `tr`. NULL on error with the message in err. */
PG_HIDDEN PlantC *pg_create(const char *robot_spec, const PgTerrain *tr, char *err, int err_size);
/* Holds the external force (f_x, f_y, f_z) N, world frame, on the base body's origin. -1 on error. */
PG_HIDDEN int pg_push(PlantC *p, double fx, double fy, double fz);
/* Foot of contact i: -1 right, +1 left (the contact name starts with "right" / "left"), 0 neither. */
PG_HIDDEN int pg_contact_side(const PlantC *p, int i);
/* Outputs at the current state. Foot = the contact points of one side. The stance foot is `held` (the previous
 * one, 0 at initialisation) while one of its points is not free; else the foot of the first point (contact
 * order) not free; else (flight) `held` is kept; at initialisation in flight, the foot of the lowest point
 * (first on ties). The stance contact point is the mean of the ground points c_i - r_i n_i (sphere centre c_i,
 * radius r_i, terrain normal n_i) of the stance foot's points in contact, or of all its points in flight. */
PG_HIDDEN int pg_outputs(PlantC *p, int held, PgOutputs *out);
/* Events logged by the plant since the last call, one line each in buf ("t = ...: kind contact (detail)"),
 * then the plant's event log is cleared. Returns the number of events. */
PG_HIDDEN int pg_take_events(PlantC *p, char *buf, int buf_size);

#ifdef __cplusplus
}
#endif
#endif
