/* C API of the hybrid plant, for FMU wrappers and other C importers.
 *
 * A plant is created from a flat specification file written by plant.robot.write_flat_spec() (robot, terrain
 * and options as whitespace-separated records, one per line; see plant_c.cpp). Every function returns 0 on
 * success and -1 on error; plant_last_error() then gives the message. The complete hybrid state is a plain
 * array of doubles (plant_state_size / plant_get_state / plant_set_state), so an FMU's state get/set is a copy.
 */
#ifndef PLANT_C_H
#define PLANT_C_H

#ifdef __cplusplus
extern "C" {
#endif

typedef struct PlantC PlantC;

#if defined(__GNUC__)
#define PLANT_C_API __attribute__((visibility("default")))
#else
#define PLANT_C_API
#endif

PLANT_C_API PlantC *plant_create(const char *spec_path);           /* NULL on error: see plant_create_error */
PLANT_C_API const char *plant_create_error(void);                  /* message of the last failed create     */
PLANT_C_API void plant_free(PlantC *p);
PLANT_C_API const char *plant_last_error(const PlantC *p);
PLANT_C_API int plant_nq(const PlantC *p);
PLANT_C_API int plant_nu(const PlantC *p);
PLANT_C_API int plant_num_contacts(const PlantC *p);
PLANT_C_API int plant_num_actuators(const PlantC *p);
PLANT_C_API int plant_set_configuration(PlantC *p, double t, const double *q, const double *u);
PLANT_C_API int plant_set_torques(PlantC *p, const double *tau);   /* non-finite -> -1, torques unchanged  */
PLANT_C_API int plant_advance(PlantC *p, double t_end);            /* all events inside                      */
PLANT_C_API double plant_time(const PlantC *p);
PLANT_C_API int plant_get_q(const PlantC *p, double *q);
PLANT_C_API int plant_get_u(const PlantC *p, double *u);
PLANT_C_API int plant_get_contact(PlantC *p, int i, int *mode, double *force3);  /* mode 0 free 1 stick 2 slip */
/* Names (NULL when i is out of range): coordinate i of q, speed i of u, the joint of actuator i, contact i. */
PLANT_C_API const char *plant_coordinate_name(const PlantC *p, int i);
PLANT_C_API const char *plant_speed_name(const PlantC *p, int i);
PLANT_C_API const char *plant_actuator_joint(const PlantC *p, int i);
PLANT_C_API const char *plant_contact_name(const PlantC *p, int i);
/* At the current state: the mass matrix D(q) (nu x nu, row-major; with reflected rotor inertia when enabled)
 * and the constrained accelerations udot (nu) under the current modes, torques and pushes. */
PLANT_C_API int plant_mass_matrix(PlantC *p, double *D);
PLANT_C_API int plant_get_udot(PlantC *p, double *udot);
PLANT_C_API long plant_impact_count(const PlantC *p);
/* Impacts whose impulse needed the impact map's frictionless fallback (off the Coulomb cone by mu). */
PLANT_C_API long plant_frictionless_fallback_count(const PlantC *p);
PLANT_C_API int plant_state_size(const PlantC *p);
PLANT_C_API int plant_get_state(const PlantC *p, double *data);
PLANT_C_API int plant_set_state(PlantC *p, const double *data);
/* The next plant_advance restarts CVODE (a snapshot holds no integrator history: call this when taking a state
 * that may be restored later, so that this plant and a restored one continue bit-identically). */
PLANT_C_API void plant_restart_integrator(PlantC *p);

#ifdef __cplusplus
}
#endif
#endif
