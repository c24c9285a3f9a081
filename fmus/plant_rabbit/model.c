/* plant_rabbit.fmu: the hybrid RABBIT plant (Simbody + SUNDIALS CVODE, plant/src) as FMI 2.0 Co-Simulation.
 *
 * The C++ plant object lives on the heap behind inst->model_data (model_instantiate/model_free). The FMU
 * state (ModelState) holds the plant's complete hybrid state as plain doubles (plant_get_state), so the
 * generic layer's fmi2Get/SetFMUstate and serialisation copy it like any other FMU state. A key (instance id,
 * step counter) tells whether the plant object already holds the snapshot's state; after fmi2SetFMUstate it
 * does not, and the state array is loaded (plant_set_state) before the next step or output calculation.
 */
#define _POSIX_C_SOURCE 200809L
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmu_instance.h"
#include "plant_glue.h"

#define SPEC_FILE "rabbit.spec"
#define N_COORD 7
#define N_ACT 4
#define EVENT_BUF 8192

typedef struct {
    PlantC *plant;
    PgTerrain built_with;       /* terrain/options the plant object was created with */
    char spec_path[4096];
    double id, count;           /* this instance's key source */
    double loaded_id, loaded_count;  /* key of the state the plant object holds */
    char events[EVENT_BUF];
} PlantFmu;

#define PF(inst) ((PlantFmu *)(inst)->model_data)

static const char *uri_path(const char *uri) {
    if (!uri) return NULL;
    if (strncmp(uri, "file:///", 8) == 0) return uri + 7;
    if (strncmp(uri, "file://localhost/", 17) == 0) return uri + 16;
    if (strncmp(uri, "file:/", 6) == 0) return uri + 5;
    return uri;
}

fmi2Status model_instantiate(ModelInstance *inst, const char *resource_location) {
    const char *dir = uri_path(resource_location);
    PlantFmu *pf;
    FILE *f;
    size_t n;
    if (!dir) {
        fmu_log(inst, fmi2Error, "logStatusError", "fmi2Instantiate: plant_rabbit needs fmuResourceLocation "
                "(the folder holding resources/" SPEC_FILE ")");
        return fmi2Error;
    }
    pf = (PlantFmu *)calloc(1, sizeof *pf);
    if (!pf) return fmi2Error;
    inst->model_data = pf;
    n = strlen(dir);
    while (n > 0 && dir[n - 1] == '/') --n;
    if (n + sizeof("/" SPEC_FILE) > sizeof pf->spec_path) {
        fmu_log(inst, fmi2Error, "logStatusError", "fmi2Instantiate: resource path too long");
        return fmi2Error;
    }
    memcpy(pf->spec_path, dir, n);
    strcpy(pf->spec_path + n, "/" SPEC_FILE);
    f = fopen(pf->spec_path, "r");
    if (!f) {
        fmu_log(inst, fmi2Error, "logStatusError", "fmi2Instantiate: cannot open the robot specification %s "
                "(from fmuResourceLocation %s)", pf->spec_path, resource_location);
        return fmi2Error;
    }
    fclose(f);
    pf->id = (double)(uintptr_t)pf;
    pf->loaded_id = -1.0;
    return fmi2OK;
}

void model_free(ModelInstance *inst) {
    PlantFmu *pf = PF(inst);
    if (!pf) return;
    if (pf->plant) plant_free(pf->plant);
    free(pf);
    inst->model_data = NULL;
}

static PgTerrain terrain_of(const ModelVariables *v) {
    PgTerrain t;
    memset(&t, 0, sizeof t);
    t.kind = v->terrain_kind;
    t.k_x = v->k_x;
    t.rise = v->rise;
    t.run = v->run;
    t.count = v->count;
    t.direction = v->direction;
    t.start_x = v->start_x;
    t.mu = v->mu;
    t.fc_time = v->friction_change_time;
    t.fc_mu = v->friction_change_mu;
    t.rtol = v->rtol;
    t.atol = v->atol;
    return t;
}

static fmi2Status plant_error(ModelInstance *inst, const char *what) {
    PlantFmu *pf = PF(inst);
    fmu_log(inst, fmi2Error, "logStatusError", "%s at t = %.17g: %s", what, plant_time(pf->plant),
            plant_last_error(pf->plant));
    pf->loaded_id = -1.0; /* the plant object may have moved: reload the FMU state before using it again */
    return fmi2Error;
}

static fmi2Status create_plant(ModelInstance *inst) {
    PlantFmu *pf = PF(inst);
    char err[1024];
    PgTerrain t = terrain_of(V(inst));
    if (pf->plant) {
        plant_free(pf->plant);
        pf->plant = NULL;
    }
    pf->loaded_id = -1.0;
    pf->plant = pg_create(pf->spec_path, &t, err, (int)sizeof err);
    if (!pf->plant) {
        fmu_log(inst, fmi2Error, "logStatusError", "creating the plant failed: %s", err);
        return fmi2Error;
    }
    if (plant_nq(pf->plant) != N_COORD || plant_nu(pf->plant) != N_COORD ||
        plant_num_actuators(pf->plant) != N_ACT || plant_num_contacts(pf->plant) != PG_MAX_CONTACTS ||
        plant_state_size(pf->plant) > (int)(sizeof S(inst)->plant_state / sizeof(double))) {
        fmu_log(inst, fmi2Error, "logStatusError", "%s does not describe RABBIT as declared (nq %d, actuators %d, "
                "contacts %d, state size %d)", pf->spec_path, plant_nq(pf->plant), plant_num_actuators(pf->plant),
                plant_num_contacts(pf->plant), plant_state_size(pf->plant));
        return fmi2Error;
    }
    pf->built_with = t;
    return fmi2OK;
}

static void save_state(ModelInstance *inst) {
    PlantFmu *pf = PF(inst);
    S(inst)->n_state = plant_state_size(pf->plant);
    plant_get_state(pf->plant, S(inst)->plant_state);
    pf->count += 1.0;
    S(inst)->key_id = pf->id;
    S(inst)->key_count = pf->count;
    pf->loaded_id = pf->id;
    pf->loaded_count = pf->count;
}

/* Make the plant object hold the FMU state's hybrid state (after fmi2SetFMUstate, or an error). */
static fmi2Status sync_state(ModelInstance *inst) {
    PlantFmu *pf = PF(inst);
    PgTerrain t;
    if (S(inst)->key_id == pf->loaded_id && S(inst)->key_count == pf->loaded_count && pf->plant) return fmi2OK;
    if (S(inst)->n_state <= 0) {
        fmu_log(inst, fmi2Error, "logStatusError", "the FMU state holds no plant state (not initialised)");
        return fmi2Error;
    }
    t = terrain_of(V(inst));
    if (!pf->plant || memcmp(&t, &pf->built_with, sizeof t) != 0) {
        fmi2Status s = create_plant(inst);
        if (s > fmi2Warning) return s;
    }
    if (S(inst)->n_state != plant_state_size(pf->plant)) {
        fmu_log(inst, fmi2Error, "logStatusError", "FMU state has %d plant values, the plant needs %d",
                S(inst)->n_state, plant_state_size(pf->plant));
        return fmi2Error;
    }
    if (plant_set_state(pf->plant, S(inst)->plant_state) != 0) return plant_error(inst, "restoring the plant state");
    pf->loaded_id = S(inst)->key_id;
    pf->loaded_count = S(inst)->key_count;
    return fmi2OK;
}

static fmi2Status apply_inputs(ModelInstance *inst) {
    PlantFmu *pf = PF(inst);
    const ModelVariables *v = V(inst);
    const double tau[N_ACT] = {v->tau_right_hip, v->tau_right_knee, v->tau_left_hip, v->tau_left_knee};
    if (plant_set_torques(pf->plant, tau) != 0) return plant_error(inst, "setting the joint torques");
    if (pg_push(pf->plant, v->F_push_x, v->F_push_z) != 0) return plant_error(inst, "setting the torso push");
    return fmi2OK;
}

static void log_events(ModelInstance *inst) {
    PlantFmu *pf = PF(inst);
    int n = pg_take_events(pf->plant, pf->events, EVENT_BUF);
    char *line, *save = NULL;
    if (n <= 0 || !inst->logging_on) return;
    for (line = strtok_r(pf->events, "\n", &save); line; line = strtok_r(NULL, "\n", &save))
        fmu_log(inst, fmi2OK, "logEvents", "%s", line);
}

fmi2Status model_exit_initialization(ModelInstance *inst) {
    PlantFmu *pf = PF(inst);
    const ModelVariables *v = V(inst);
    const double q[N_COORD] = {v->q0_x, v->q0_z, v->q0_pitch, v->q0_right_hip, v->q0_right_knee,
                               v->q0_left_hip, v->q0_left_knee};
    const double u[N_COORD] = {v->qd0_x, v->qd0_z, v->qd0_pitch, v->qd0_right_hip, v->qd0_right_knee,
                               v->qd0_left_hip, v->qd0_left_knee};
    fmi2Status s;
    if (v->terrain_kind == 2 && (v->rise <= 0 || v->run <= 0)) {
        fmu_log(inst, fmi2Error, "logStatusError", "stairs need rise > 0 and run > 0, got rise = %g, run = %g",
                v->rise, v->run);
        return fmi2Error;
    }
    if (v->atol <= 0 || v->rtol <= 0) {
        fmu_log(inst, fmi2Error, "logStatusError", "rtol and atol must be > 0, got %g, %g", v->rtol, v->atol);
        return fmi2Error;
    }
    s = create_plant(inst);
    if (s > fmi2Warning) return s;
    S(inst)->stance_contact = -1; /* chosen by the first output calculation */
    if (plant_set_configuration(pf->plant, inst->snap.time, q, u) != 0)
        return plant_error(inst, "setting the initial state");
    s = apply_inputs(inst);
    if (s > fmi2Warning) return s;
    log_events(inst);
    save_state(inst);
    return fmi2OK;
}

fmi2Status model_calculate_outputs(ModelInstance *inst) {
    PlantFmu *pf = PF(inst);
    ModelVariables *v = V(inst);
    double q[N_COORD], u[N_COORD];
    PgOutputs o;
    fmi2Status s = sync_state(inst);
    if (s > fmi2Warning) return s;
    plant_get_q(pf->plant, q);
    plant_get_u(pf->plant, u);
    if (pg_outputs(pf->plant, S(inst)->stance_contact, &o) != 0) return plant_error(inst, "computing the outputs");
    S(inst)->stance_contact = o.stance;
    v->q_x = q[0]; v->q_z = q[1]; v->q_pitch = q[2];
    v->q_right_hip = q[3]; v->q_right_knee = q[4]; v->q_left_hip = q[5]; v->q_left_knee = q[6];
    v->qd_x = u[0]; v->qd_z = u[1]; v->qd_pitch = u[2];
    v->qd_right_hip = u[3]; v->qd_right_knee = u[4]; v->qd_left_hip = u[5]; v->qd_left_knee = u[6];
    v->com_x = o.com[0]; v->com_z = o.com[2]; v->com_vx = o.com_vel[0]; v->com_vz = o.com_vel[2];
    v->stance = o.stance == 0 ? -1 : 1;
    v->n_contacts = o.n_contacts;
    v->p_st_x = o.p_st[0]; v->p_st_z = o.p_st[2];
    v->L_y = o.L_st[1];
    v->mode_right_foot = o.mode[0]; v->mode_left_foot = o.mode[1];
    v->F_n_right_foot = o.f_n[0]; v->F_t_right_foot = o.f_t[0];
    v->F_n_left_foot = o.f_n[1]; v->F_t_left_foot = o.f_t[1];
    v->friction_ratio = o.friction_ratio;
    v->impact_count = (int)plant_impact_count(pf->plant);
    return fmi2OK;
}

fmi2Status model_do_step(ModelInstance *inst, double t, double h) {
    PlantFmu *pf = PF(inst);
    fmi2Status s = sync_state(inst);
    if (s > fmi2Warning) return s;
    s = apply_inputs(inst);
    if (s > fmi2Warning) return s;
    if (h > 0 && plant_advance(pf->plant, t + h) != 0) {
        log_events(inst);
        return plant_error(inst, "plant integration failed");
    }
    log_events(inst);
    save_state(inst);
    return fmi2OK;
}
