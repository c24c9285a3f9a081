/* plant_rabbit.fmu: the C interface between the C model file (model.c) and the C++ plant core.
 *
 * The plant core's C API (plant_c.h: create from a flat spec file, plain state array, torques, advance) is used
 * as is; this glue adds what the FMU needs beyond it: building the specification from the robot resource file
 * plus the FMU's terrain/integrator parameters, the torso push, and the plant outputs (CoM, angular momentum
 * about the stance contact, stance contact position, normal/tangential contact forces). All hidden symbols.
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

#define PG_MAX_CONTACTS 2

typedef struct {
    int kind;                   /* 0 flat, 1 slope, 2 stairs */
    double k_x, rise, run;      /* slope (1), stair rise and tread depth (m) */
    int count, direction;       /* number of steps, +1 up / -1 down */
    double start_x, mu;         /* first riser (m), friction coefficient */
    double fc_time, fc_mu;      /* friction change at fc_time (s) to fc_mu; fc_time < 0: none */
    double rtol, atol;          /* CVODE tolerances */
} PgTerrain;

typedef struct {
    double com[3], com_vel[3];
    int stance;                 /* stance contact index (see pg_outputs) */
    int n_contacts;             /* points not free */
    double p_st[3];             /* its world position (m) */
    double L_st[3];             /* angular momentum about it (kg m^2/s) */
    int mode[PG_MAX_CONTACTS];
    double f_n[PG_MAX_CONTACTS], f_t[PG_MAX_CONTACTS];
    double friction_ratio;      /* max |f_t|/f_n over points in contact with f_n > 0 */
} PgOutputs;

/* Creates the plant from the robot specification file `robot_spec` (records other than patch, friction_change
 * and option are used) and the terrain/options `tr`. NULL on error with the message in err. */
PG_HIDDEN PlantC *pg_create(const char *robot_spec, const PgTerrain *tr, char *err, int err_size);
/* Holds the external force (F_x, 0, F_z) N on the torso origin. -1 on error (plant_last_error). */
PG_HIDDEN int pg_push(PlantC *p, double fx, double fz);
/* Outputs at the current state. The stance contact is `held` (the previous one, -1 at initialisation) while
 * that point is not free; else the first point not free; else (flight) `held` is kept; at initialisation in
 * flight, the lowest point (first on ties). */
PG_HIDDEN int pg_outputs(PlantC *p, int held, PgOutputs *out);
/* Events logged by the plant since the last call, one line each in buf ("t = ...: kind contact value detail"),
 * then the plant's event log is cleared. Returns the number of events. */
PG_HIDDEN int pg_take_events(PlantC *p, char *buf, int buf_size);

#ifdef __cplusplus
}
#endif
#endif
