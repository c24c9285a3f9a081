// The model file of every plant FMU (plant_rabbit, plant_cassie, plant_digit): the FMI side of the hybrid plant.
//
// Robot-independent: the FMU's variables are found by name in the generated variable table, from the plant's
// own coordinate, speed, actuator and contact names (sanitised: '-' and ':' become '_'):
//   parameters  terrain_kind k_x [k_y] rise run count direction start_x mu friction_change_time
//               friction_change_mu rtol atol max_num_steps init_step, q0_<coordinate>, qd0_<speed>  (all required but
//               k_y; continue_tol optional)
//               n_patches, patch_<i>_{x_min,x_max,y_min,y_max,z_0,k_x,k_y,mu}, i < 8 (terrain_kind 3; optional)
//   inputs      tau_<actuated joint> (required), F_push_x [F_push_y] F_push_z (base body origin, world)
//   outputs     q_<coordinate>, qd_<speed>, com_{x,y,z}, com_v{x,y,z}, stance, n_contacts, p_st_{x,y,z},
//               com_rel_{x,y,z}, L_{x,y,z}, mode_<contact>, F_n_<contact>, F_t_<contact> (= F_t1),
//               F_t1_<contact>, F_t2_<contact>, friction_ratio, impact_count,
//               frictionless_fallbacks     (each one if declared)
// The per-FMU model.c only names the robot resource (plant_fmu_spec_file).
//
// The C++ plant object lives on the heap behind inst->model_data (model_instantiate/model_free). The FMU
// state (ModelState) holds the plant's complete hybrid state as plain doubles (plant_get_state), so the
// generic layer's fmi2Get/SetFMUstate and serialisation copy it like any other FMU state. A key (instance id,
// step counter) tells whether the plant object already holds the snapshot's state; after fmi2SetFMUstate it
// does not, and the state array is loaded (plant_set_state) before the next step or output calculation.
extern "C" {
#include "fmu_instance.h"
}

#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <string>
#include <vector>

#include "plant_glue.h"

extern "C" FMU_HIDDEN const char plant_fmu_spec_file[];  // model.c: the resource file name, e.g. "cassie.spec"

namespace {

constexpr int EVENT_BUF = 16384;
constexpr const char* PATCH_KEYS[8] = {"x_min", "x_max", "y_min", "y_max", "z_0", "k_x", "k_y", "mu"};

struct Bindings {
  bool done = false;
  // parameters
  int terrain_kind = -1, k_x = -1, k_y = -1, rise = -1, run = -1, count = -1, direction = -1, start_x = -1,
      mu = -1, fc_time = -1, fc_mu = -1, rtol = -1, atol = -1, max_num_steps = -1, init_step = -1;
  int continue_tol = -1;                 // optional (-1: not declared, the plant's default)
  int method = -1;                       // optional (-1: not declared, the plant's default)
  int n_patches = -1;                    // terrain_kind 3 (-1: the FMU has no patch parameters)
  int patch[PG_MAX_PATCHES][8];          // patch_<i>_<PATCH_KEYS[k]> (-1: not declared, planar: no y keys)
  std::vector<int> q0, qd0;
  // inputs
  std::vector<int> tau;
  int push[3] = {-1, -1, -1};
  // outputs (-1: not declared)
  std::vector<int> q, qd, mode, f_n, f_t, f_t1, f_t2;
  int com[3], com_v[3], p_st[3], com_rel[3], L[3];
  int stance = -1, n_contacts = -1, friction_ratio = -1, impact_count = -1, frictionless_fallbacks = -1;
};

struct PlantFmu {
  PlantC* plant = nullptr;
  PgTerrain built_with{};     // terrain/options the plant object was created with
  std::string spec_path;
  double id = 0, count = 0;   // this instance's key source
  double loaded_id = -1, loaded_count = 0;  // key of the state the plant object holds
  Bindings vars;
  std::vector<double> q, u, tau;
  char events[EVENT_BUF];
};

PlantFmu* PF(ModelInstance* inst) { return static_cast<PlantFmu*>(inst->model_data); }

std::string sanitised(const char* name) {
  std::string s(name);
  for (char& c : s)
    if (c == '-' || c == ':') c = '_';
  return s;
}

int find_var(const std::string& name) {
  for (int vr = 0; vr < N_VARIABLES; ++vr)
    if (name == fmu_variable_info[vr].name) return vr;
  return -1;
}

double get_value(ModelInstance* inst, int vr) {
  const char* base = reinterpret_cast<const char*>(V(inst)) + fmu_variable_info[vr].offset;
  if (fmu_variable_info[vr].type == FMU_INTEGER) return double(*reinterpret_cast<const int*>(base));
  return *reinterpret_cast<const double*>(base);
}

void set_value(ModelInstance* inst, int vr, double value) {
  if (vr < 0) return;
  char* base = reinterpret_cast<char*>(V(inst)) + fmu_variable_info[vr].offset;
  if (fmu_variable_info[vr].type == FMU_INTEGER)
    *reinterpret_cast<int*>(base) = int(value);
  else
    *reinterpret_cast<double*>(base) = value;
}

struct Missing {
  std::string names;
  int operator()(const std::string& name) {
    const int vr = find_var(name);
    if (vr < 0) names += (names.empty() ? "" : ", ") + name;
    return vr;
  }
};

// The robot-independent variables (terrain, options, push); required ones missing: fmi2Error.
fmi2Status bind_fixed(ModelInstance* inst) {
  Bindings& b = PF(inst)->vars;
  Missing need;
  b.terrain_kind = need("terrain_kind"); b.k_x = need("k_x"); b.k_y = find_var("k_y");
  b.rise = need("rise"); b.run = need("run"); b.count = need("count"); b.direction = need("direction");
  b.start_x = need("start_x"); b.mu = need("mu"); b.fc_time = need("friction_change_time");
  b.fc_mu = need("friction_change_mu"); b.rtol = need("rtol"); b.atol = need("atol");
  b.max_num_steps = need("max_num_steps"); b.init_step = need("init_step");
  b.continue_tol = find_var("continue_tol");
  b.method = find_var("method");
  b.n_patches = find_var("n_patches");
  for (int i = 0; i < PG_MAX_PATCHES; ++i)
    for (int k = 0; k < 8; ++k) b.patch[i][k] = find_var("patch_" + std::to_string(i) + "_" + PATCH_KEYS[k]);
  b.push[0] = need("F_push_x"); b.push[1] = find_var("F_push_y"); b.push[2] = need("F_push_z");
  if (!need.names.empty()) {
    fmu_log(inst, fmi2Error, "logStatusError", "the FMU lacks the plant variables %s", need.names.c_str());
    return fmi2Error;
  }
  return fmi2OK;
}

// The variables named after the plant's coordinates, speeds, actuators and contacts (once, from the first plant
// object); required ones missing: fmi2Error.
fmi2Status bind_plant(ModelInstance* inst) {
  PlantFmu* pf = PF(inst);
  Bindings& b = pf->vars;
  if (b.done) return fmi2OK;
  Missing need;
  PlantC* p = pf->plant;
  for (int i = 0; i < plant_nq(p); ++i) {
    const std::string n = sanitised(plant_coordinate_name(p, i));
    b.q0.push_back(need("q0_" + n));
    b.q.push_back(find_var("q_" + n));
  }
  for (int i = 0; i < plant_nu(p); ++i) {
    const std::string n = sanitised(plant_speed_name(p, i));
    b.qd0.push_back(need("qd0_" + n));
    b.qd.push_back(find_var("qd_" + n));
  }
  for (int i = 0; i < plant_num_actuators(p); ++i)
    b.tau.push_back(need("tau_" + sanitised(plant_actuator_joint(p, i))));
  for (int i = 0; i < plant_num_contacts(p); ++i) {
    const std::string n = sanitised(plant_contact_name(p, i));
    b.mode.push_back(find_var("mode_" + n));
    b.f_n.push_back(find_var("F_n_" + n));
    b.f_t.push_back(find_var("F_t_" + n));
    b.f_t1.push_back(find_var("F_t1_" + n));
    b.f_t2.push_back(find_var("F_t2_" + n));
  }
  const char* xyz[3] = {"x", "y", "z"};
  for (int r = 0; r < 3; ++r) {
    b.com[r] = find_var(std::string("com_") + xyz[r]);
    b.com_v[r] = find_var(std::string("com_v") + xyz[r]);
    b.p_st[r] = find_var(std::string("p_st_") + xyz[r]);
    b.com_rel[r] = find_var(std::string("com_rel_") + xyz[r]);
    b.L[r] = find_var(std::string("L_") + xyz[r]);
  }
  b.stance = find_var("stance");
  b.n_contacts = find_var("n_contacts");
  b.friction_ratio = find_var("friction_ratio");
  b.impact_count = find_var("impact_count");
  b.frictionless_fallbacks = find_var("frictionless_fallbacks");
  if (!need.names.empty()) {
    fmu_log(inst, fmi2Error, "logStatusError", "%s does not match the FMU's variables: missing %s",
            pf->spec_path.c_str(), need.names.c_str());
    b.q0.clear(); b.qd0.clear(); b.q.clear(); b.qd.clear(); b.tau.clear();
    b.mode.clear(); b.f_n.clear(); b.f_t.clear(); b.f_t1.clear(); b.f_t2.clear();
    return fmi2Error;
  }
  if (plant_state_size(p) > int(sizeof S(inst)->plant_state / sizeof(double)) ||
      plant_num_contacts(p) > PG_MAX_CONTACTS) {
    fmu_log(inst, fmi2Error, "logStatusError", "%s: plant state size %d / %d contacts exceed the FMU's %d / %d",
            pf->spec_path.c_str(), plant_state_size(p), plant_num_contacts(p),
            int(sizeof S(inst)->plant_state / sizeof(double)), PG_MAX_CONTACTS);
    return fmi2Error;
  }
  pf->q.resize(size_t(plant_nq(p)));
  pf->u.resize(size_t(plant_nu(p)));
  pf->tau.resize(size_t(plant_num_actuators(p)));
  b.done = true;
  return fmi2OK;
}

const char* uri_path(const char* uri) {
  if (!uri) return nullptr;
  if (std::strncmp(uri, "file:///", 8) == 0) return uri + 7;
  if (std::strncmp(uri, "file://localhost/", 17) == 0) return uri + 16;
  if (std::strncmp(uri, "file:/", 6) == 0) return uri + 5;
  return uri;
}

// Patch parameter of terrain_kind 3 (variable patch_<i>_<key>), or its default when the FMU does not declare it
// (planar robots have no y bounds and no k_y).
double patch_value(ModelInstance* inst, int i, int k) {
  static const double DEFAULTS[8] = {-1e300, 1e300, -1e300, 1e300, 0.0, 0.0, 0.0, 1.0};
  const int vr = PF(inst)->vars.patch[i][k];
  return vr >= 0 ? get_value(inst, vr) : DEFAULTS[k];
}

PgTerrain terrain_of(ModelInstance* inst) {
  const Bindings& b = PF(inst)->vars;
  PgTerrain t;
  std::memset(&t, 0, sizeof t);
  t.kind = int(get_value(inst, b.terrain_kind));
  t.k_x = get_value(inst, b.k_x);
  t.k_y = b.k_y >= 0 ? get_value(inst, b.k_y) : 0.0;
  t.rise = get_value(inst, b.rise);
  t.run = get_value(inst, b.run);
  t.count = int(get_value(inst, b.count));
  t.direction = int(get_value(inst, b.direction));
  t.start_x = get_value(inst, b.start_x);
  t.mu = get_value(inst, b.mu);
  t.fc_time = get_value(inst, b.fc_time);
  t.fc_mu = get_value(inst, b.fc_mu);
  t.rtol = get_value(inst, b.rtol);
  t.atol = get_value(inst, b.atol);
  t.max_num_steps = long(get_value(inst, b.max_num_steps));
  t.init_step = get_value(inst, b.init_step);
  t.continue_tol = b.continue_tol >= 0 ? get_value(inst, b.continue_tol) : -1.0;
  t.method = b.method >= 0 ? int(get_value(inst, b.method)) : -1;
  if (t.kind == 3 && b.n_patches >= 0) {
    t.n_patches = int(get_value(inst, b.n_patches));
    for (int i = 0; i < t.n_patches && i < PG_MAX_PATCHES; ++i) {
      PgPatch& p = t.patch[i];
      double* v[8] = {&p.x_min, &p.x_max, &p.y_min, &p.y_max, &p.z_0, &p.k_x, &p.k_y, &p.mu};
      for (int k = 0; k < 8; ++k) *v[k] = patch_value(inst, i, k);
    }
  }
  return t;
}

fmi2Status plant_error(ModelInstance* inst, const char* what) {
  PlantFmu* pf = PF(inst);
  fmu_log(inst, fmi2Error, "logStatusError", "%s at t = %.17g: %s", what, plant_time(pf->plant),
          plant_last_error(pf->plant));
  pf->loaded_id = -1.0;  // the plant object may have moved: reload the FMU state before using it again
  return fmi2Error;
}

// Builds the plant object for the current terrain parameters (and binds the plant's variables the first time).
fmi2Status create_plant(ModelInstance* inst) {
  PlantFmu* pf = PF(inst);
  char err[1024];
  const PgTerrain t = terrain_of(inst);
  if (pf->plant) {
    plant_free(pf->plant);
    pf->plant = nullptr;
  }
  pf->loaded_id = -1.0;
  pf->plant = pg_create(pf->spec_path.c_str(), &t, err, int(sizeof err));
  if (!pf->plant) {
    fmu_log(inst, fmi2Error, "logStatusError", "creating the plant failed: %s", err);
    return fmi2Error;
  }
  const fmi2Status s = bind_plant(inst);
  if (s > fmi2Warning) return s;
  pf->built_with = t;
  return fmi2OK;
}

void save_state(ModelInstance* inst) {
  PlantFmu* pf = PF(inst);
  S(inst)->n_state = plant_state_size(pf->plant);
  plant_get_state(pf->plant, S(inst)->plant_state);
  pf->count += 1.0;
  S(inst)->key_id = pf->id;
  S(inst)->key_count = pf->count;
  pf->loaded_id = pf->id;
  pf->loaded_count = pf->count;
}

// Makes the plant object hold the FMU state's hybrid state (after fmi2SetFMUstate, or an error).
fmi2Status sync_state(ModelInstance* inst) {
  PlantFmu* pf = PF(inst);
  if (S(inst)->key_id == pf->loaded_id && S(inst)->key_count == pf->loaded_count && pf->plant) return fmi2OK;
  if (S(inst)->n_state <= 0 || !pf->vars.done) {
    fmu_log(inst, fmi2Error, "logStatusError", "the FMU state holds no plant state (not initialised)");
    return fmi2Error;
  }
  const PgTerrain t = terrain_of(inst);
  if (!pf->plant || std::memcmp(&t, &pf->built_with, sizeof t) != 0) {
    const fmi2Status s = create_plant(inst);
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

fmi2Status apply_inputs(ModelInstance* inst) {
  PlantFmu* pf = PF(inst);
  const Bindings& b = pf->vars;
  for (size_t k = 0; k < b.tau.size(); ++k) pf->tau[k] = get_value(inst, b.tau[k]);
  if (plant_set_torques(pf->plant, pf->tau.data()) != 0) return plant_error(inst, "setting the joint torques");
  const double fy = b.push[1] >= 0 ? get_value(inst, b.push[1]) : 0.0;
  if (pg_push(pf->plant, get_value(inst, b.push[0]), fy, get_value(inst, b.push[2])) != 0)
    return plant_error(inst, "setting the push on the base");
  return fmi2OK;
}

void log_events(ModelInstance* inst) {
  PlantFmu* pf = PF(inst);
  const int n = pg_take_events(pf->plant, pf->events, EVENT_BUF);
  char *line, *save = nullptr;
  if (n <= 0 || !inst->logging_on) return;
  for (line = strtok_r(pf->events, "\n", &save); line; line = strtok_r(nullptr, "\n", &save))
    fmu_log(inst, fmi2OK, "logEvents", "%s", line);
}

}  // namespace

fmi2Status model_instantiate(ModelInstance* inst, const char* resource_location) {
  const char* dir = uri_path(resource_location);
  if (!dir) {
    fmu_log(inst, fmi2Error, "logStatusError", "fmi2Instantiate: %s needs fmuResourceLocation (the folder holding "
            "resources/%s)", MODEL_IDENTIFIER, plant_fmu_spec_file);
    return fmi2Error;
  }
  PlantFmu* pf = new (std::nothrow) PlantFmu;
  if (!pf) return fmi2Error;
  inst->model_data = pf;
  std::string d(dir);
  while (!d.empty() && d.back() == '/') d.pop_back();
  pf->spec_path = d + "/" + plant_fmu_spec_file;
  std::FILE* f = std::fopen(pf->spec_path.c_str(), "r");
  if (!f) {
    fmu_log(inst, fmi2Error, "logStatusError", "fmi2Instantiate: cannot open the robot specification %s "
            "(from fmuResourceLocation %s)", pf->spec_path.c_str(), resource_location);
    return fmi2Error;
  }
  std::fclose(f);
  pf->id = double(reinterpret_cast<std::uintptr_t>(pf));
  return bind_fixed(inst);
}

// The FMU state holds no CVODE history: the running plant restarts CVODE at its next step, as a restored one does.
void model_state_taken(ModelInstance* inst) {
  PlantFmu* pf = PF(inst);
  if (pf && pf->plant) plant_restart_integrator(pf->plant);
}

void model_free(ModelInstance* inst) {
  PlantFmu* pf = PF(inst);
  if (!pf) return;
  if (pf->plant) plant_free(pf->plant);
  delete pf;
  inst->model_data = nullptr;
}

fmi2Status model_exit_initialization(ModelInstance* inst) {
  PlantFmu* pf = PF(inst);
  const PgTerrain t = terrain_of(inst);
  if (t.kind == 2 && (t.rise <= 0 || t.run <= 0)) {
    fmu_log(inst, fmi2Error, "logStatusError", "stairs need rise > 0 and run > 0, got rise = %g, run = %g",
            t.rise, t.run);
    return fmi2Error;
  }
  if (t.kind == 3) {
    if (PF(inst)->vars.n_patches < 0 || t.n_patches < 1 || t.n_patches > PG_MAX_PATCHES) {
      fmu_log(inst, fmi2Error, "logStatusError", "terrain_kind 3 (patches) needs n_patches in 1..%d, got %d",
              PG_MAX_PATCHES, t.n_patches);
      return fmi2Error;
    }
    for (int i = 0; i < t.n_patches; ++i) {
      const PgPatch& p = t.patch[i];
      if (!(p.x_min < p.x_max) || !(p.y_min < p.y_max)) {
        fmu_log(inst, fmi2Error, "logStatusError", "patch_%d: expected x_min < x_max and y_min < y_max, got "
                "[%g, %g] x [%g, %g]", i, p.x_min, p.x_max, p.y_min, p.y_max);
        return fmi2Error;
      }
      if (!std::isfinite(p.z_0) || !std::isfinite(p.k_x) || !std::isfinite(p.k_y) || !(p.mu >= 0)) {
        fmu_log(inst, fmi2Error, "logStatusError", "patch_%d: expected finite z_0, k_x, k_y and mu >= 0, got "
                "z_0 = %g, k_x = %g, k_y = %g, mu = %g", i, p.z_0, p.k_x, p.k_y, p.mu);
        return fmi2Error;
      }
    }
  }
  if (t.atol <= 0 || t.rtol <= 0) {
    fmu_log(inst, fmi2Error, "logStatusError", "rtol and atol must be > 0, got %g, %g", t.rtol, t.atol);
    return fmi2Error;
  }
  if (!(t.init_step >= 0) || !std::isfinite(t.init_step)) {
    fmu_log(inst, fmi2Error, "logStatusError", "init_step must be a finite number >= 0 (s), got %g", t.init_step);
    return fmi2Error;
  }
  if (pf->vars.continue_tol >= 0 && (!(t.continue_tol >= 0) || !std::isfinite(t.continue_tol))) {
    fmu_log(inst, fmi2Error, "logStatusError", "continue_tol must be a finite number >= 0, got %g", t.continue_tol);
    return fmi2Error;
  }
  if (pf->vars.method >= 0 && !(t.method >= 0 && t.method <= 2)) {
    fmu_log(inst, fmi2Error, "logStatusError", "method must be 0 (adams), 1 (bdf) or 2 (erk), got %d", t.method);
    return fmi2Error;
  }
  if (t.max_num_steps < 1) {
    fmu_log(inst, fmi2Error, "logStatusError", "max_num_steps must be >= 1, got %ld", t.max_num_steps);
    return fmi2Error;
  }
  fmi2Status s = create_plant(inst);
  if (s > fmi2Warning) return s;
  const Bindings& b = pf->vars;
  S(inst)->stance_side = 0;  // chosen by the first output calculation
  for (size_t i = 0; i < b.q0.size(); ++i) pf->q[i] = get_value(inst, b.q0[i]);
  for (size_t i = 0; i < b.qd0.size(); ++i) pf->u[i] = get_value(inst, b.qd0[i]);
  if (plant_set_configuration(pf->plant, inst->snap.time, pf->q.data(), pf->u.data()) != 0)
    return plant_error(inst, "setting the initial state");
  s = apply_inputs(inst);
  if (s > fmi2Warning) return s;
  log_events(inst);
  save_state(inst);
  return fmi2OK;
}

fmi2Status model_calculate_outputs(ModelInstance* inst) {
  PlantFmu* pf = PF(inst);
  fmi2Status s = sync_state(inst);
  if (s > fmi2Warning) return s;
  const Bindings& b = pf->vars;
  PgOutputs o;
  plant_get_q(pf->plant, pf->q.data());
  plant_get_u(pf->plant, pf->u.data());
  if (pg_outputs(pf->plant, S(inst)->stance_side, &o) != 0) return plant_error(inst, "computing the outputs");
  S(inst)->stance_side = o.stance;
  for (size_t i = 0; i < b.q.size(); ++i) set_value(inst, b.q[i], pf->q[i]);
  for (size_t i = 0; i < b.qd.size(); ++i) set_value(inst, b.qd[i], pf->u[i]);
  for (int r = 0; r < 3; ++r) {
    set_value(inst, b.com[r], o.com[r]);
    set_value(inst, b.com_v[r], o.com_vel[r]);
    set_value(inst, b.p_st[r], o.p_st[r]);
    set_value(inst, b.com_rel[r], o.com_rel[r]);
    set_value(inst, b.L[r], o.L_st[r]);
  }
  set_value(inst, b.stance, o.stance);
  set_value(inst, b.n_contacts, o.n_contacts);
  for (size_t i = 0; i < b.mode.size(); ++i) {
    set_value(inst, b.mode[i], o.mode[i]);
    set_value(inst, b.f_n[i], o.f_n[i]);
    set_value(inst, b.f_t[i], o.f_t1[i]);
    set_value(inst, b.f_t1[i], o.f_t1[i]);
    set_value(inst, b.f_t2[i], o.f_t2[i]);
  }
  set_value(inst, b.friction_ratio, o.friction_ratio);
  set_value(inst, b.impact_count, double(plant_impact_count(pf->plant)));
  set_value(inst, b.frictionless_fallbacks, double(plant_frictionless_fallback_count(pf->plant)));
  return fmi2OK;
}

fmi2Status model_do_step(ModelInstance* inst, double t, double h) {
  PlantFmu* pf = PF(inst);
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
