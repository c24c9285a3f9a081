// C API of the hybrid plant (plant_c.h) and the reader of the flat specification file.
//
// Flat specification: one record per line, fields separated by whitespace, '#' starts a comment.
// Every field of the spec.hpp structs is carried, so the C API builds exactly the model of the Python module.
//   robot    name base_type gravity reflected_inertia(0|1) joint_stop_stiffness joint_stop_damping
//   body     name parent joint|- joint_type ox oy oz qw qx qy qz ax ay az has_range(0|1) range_lo range_hi
//            damping frictionloss mass cx cy cz ixx iyy izz ixy ixz iyz rod_spin_damping(0|1)
//            (joint_origin, joint_quat (w x y z), joint_axis in the child frame, as BodySpec)
//   contact  name body px py pz radius restitution bilateral enabled release_on_impact ignore_scuffing
//   spring   joint stiffness rest damping
//   loop     name kind(point|distance) body_a ax ay az body_b bx by bz length
//   actuator joint gear_ratio rotor_inertia torque_limit speed_limit
//   patch    x_min x_max y_min y_max z0 k_x k_y mu
//   friction_change time mu patch
//   option   name value          (method, erk_table, rtol, atol, max_step, init_step, continue_tol, max_num_steps,
//                                 baumgarte_omega, zeno_speed, zeno_count, zeno_window, gap_tol, vel_tol)
#include "plant_c.h"

#include <cmath>
#include <fstream>
#include <sstream>
#include <string>

#include "hybrid.hpp"

using namespace plant;

struct PlantC {
  std::unique_ptr<HybridPlant> p;
  std::string error;
};

namespace {

thread_local std::string g_create_error;

struct Reader {
  std::string path;
  int line = 0;
  std::istringstream in;
  [[noreturn]] void fail(const std::string& what) const {
    throw std::invalid_argument(path + ":" + std::to_string(line) + ": " + what);
  }
  std::string word(const char* field) {
    std::string s;
    if (!(in >> s)) fail(std::string("missing field '") + field + "'");
    return s;
  }
  double num(const char* field) {
    const std::string s = word(field);
    char* end = nullptr;
    const double v = std::strtod(s.c_str(), &end);
    if (end == s.c_str() || *end != '\0' || !std::isfinite(v))
      fail(std::string("field '") + field + "': expected a finite number, got '" + s + "'");
    return v;
  }
  Vec3d vec(const char* field) { return Vec3d{num(field), num(field), num(field)}; }
  bool flag(const char* field) { return num(field) != 0.0; }
};

void read_spec(const std::string& path, RobotSpec& robot, TerrainSpec& terrain, Options& opt) {
  std::ifstream f(path);
  if (!f) throw std::invalid_argument(path + ": cannot open the specification file");
  Reader r;
  r.path = path;
  robot.source = path;
  std::string text;
  while (std::getline(f, text)) {
    ++r.line;
    const size_t hash = text.find('#');
    if (hash != std::string::npos) text.resize(hash);
    r.in.clear();
    r.in.str(text);
    std::string kind;
    if (!(r.in >> kind)) continue;
    if (kind == "robot") {
      robot.name = r.word("name");
      robot.base_type = r.word("base_type");
      robot.gravity = r.num("gravity");
      robot.reflected_inertia = r.flag("reflected_inertia");
      robot.joint_stop_stiffness = r.num("joint_stop_stiffness");
      robot.joint_stop_damping = r.num("joint_stop_damping");
    } else if (kind == "body") {
      BodySpec b;
      b.name = r.word("name");
      b.parent = r.word("parent");
      b.joint = r.word("joint");
      if (b.joint == "-") b.joint.clear();
      b.joint_type = r.word("joint_type");
      b.joint_origin = r.vec("joint_origin");
      b.joint_quat = {r.num("joint_quat"), r.num("joint_quat"), r.num("joint_quat"), r.num("joint_quat")};
      b.joint_axis = r.vec("joint_axis");
      b.has_range = r.flag("has_range");
      b.range_lo = r.num("range_lo");
      b.range_hi = r.num("range_hi");
      b.damping = r.num("damping");
      b.frictionloss = r.num("frictionloss");
      b.mass = r.num("mass");
      b.com = r.vec("com");
      b.inertia_diag = r.vec("inertia");
      b.inertia_offdiag = r.vec("inertia_products");
      b.rod_spin_damping = r.flag("rod_spin_damping");
      robot.bodies.push_back(b);
    } else if (kind == "contact") {
      ContactSpec c;
      c.name = r.word("name");
      c.body = r.word("body");
      c.pos = r.vec("pos");
      c.radius = r.num("radius");
      c.restitution = r.num("restitution");
      c.bilateral = r.flag("bilateral");
      c.enabled = r.flag("enabled");
      c.release_on_impact = r.flag("release_on_impact");
      c.ignore_scuffing = r.flag("ignore_scuffing");
      robot.contacts.push_back(c);
    } else if (kind == "spring") {
      SpringSpec s;
      s.joint = r.word("joint");
      s.stiffness = r.num("stiffness");
      s.rest = r.num("rest");
      s.damping = r.num("damping");
      robot.springs.push_back(s);
    } else if (kind == "loop") {
      LoopSpec l;
      l.name = r.word("name");
      l.kind = r.word("kind");
      l.body_a = r.word("body_a");
      l.point_a = r.vec("point_a");
      l.body_b = r.word("body_b");
      l.point_b = r.vec("point_b");
      l.length = r.num("length");
      robot.loops.push_back(l);
    } else if (kind == "actuator") {
      ActuatorSpec a;
      a.joint = r.word("joint");
      a.gear_ratio = r.num("gear_ratio");
      a.rotor_inertia = r.num("rotor_inertia");
      a.torque_limit = r.num("torque_limit");
      a.speed_limit = r.num("speed_limit");
      robot.actuators.push_back(a);
    } else if (kind == "patch") {
      PatchSpec p;
      p.x_min = r.num("x_min"); p.x_max = r.num("x_max");
      p.y_min = r.num("y_min"); p.y_max = r.num("y_max");
      p.z0 = r.num("z0"); p.k_x = r.num("k_x"); p.k_y = r.num("k_y"); p.mu = r.num("mu");
      terrain.patches.push_back(p);
    } else if (kind == "friction_change") {
      FrictionChangeSpec fc;
      fc.time = r.num("time");
      fc.mu = r.num("mu");
      fc.patch = int(r.num("patch"));
      terrain.friction_changes.push_back(fc);
    } else if (kind == "option") {
      const std::string name = r.word("name");
      if (name == "method") { opt.method = r.word("value"); continue; }
      if (name == "erk_table") { opt.erk_table = r.word("value"); continue; }
      const double v = r.num("value");
      if (name == "rtol") opt.rtol = v;
      else if (name == "atol") opt.atol = v;
      else if (name == "max_step") opt.max_step = v;
      else if (name == "init_step") opt.init_step = v;
      else if (name == "continue_tol") opt.continue_tol = v;
      else if (name == "max_num_steps") opt.max_num_steps = long(v);
      else if (name == "baumgarte_omega") opt.baumgarte_omega = v;
      else if (name == "zeno_speed") opt.zeno_speed = v;
      else if (name == "zeno_count") opt.zeno_count = int(v);
      else if (name == "zeno_window") opt.zeno_window = v;
      else if (name == "gap_tol") opt.gap_tol = v;
      else if (name == "vel_tol") opt.vel_tol = v;
      else r.fail("option '" + name + "' unknown");
    } else {
      r.fail("record '" + kind + "' unknown; valid: robot, body, contact, spring, loop, actuator, patch, "
             "friction_change, option");
    }
    std::string extra;
    if (r.in >> extra) r.fail("unexpected extra field '" + extra + "'");
  }
  if (robot.bodies.empty()) throw std::invalid_argument(path + ": no 'body' records");
  if (terrain.patches.empty()) terrain.patches.push_back(PatchSpec());
}

template <class F>
int guarded(PlantC* p, F&& f) {
  try {
    f();
    return 0;
  } catch (const std::exception& e) {
    p->error = e.what();
    return -1;
  }
}

}  // namespace

extern "C" {

PlantC* plant_create(const char* spec_path) {
  try {
    RobotSpec robot;
    TerrainSpec terrain;
    Options opt;
    read_spec(spec_path ? spec_path : "", robot, terrain, opt);
    PlantC* p = new PlantC;
    p->p.reset(new HybridPlant(robot, terrain, opt));
    return p;
  } catch (const std::exception& e) {
    g_create_error = e.what();
    return nullptr;
  }
}
const char* plant_create_error(void) { return g_create_error.c_str(); }
void plant_free(PlantC* p) { delete p; }
const char* plant_last_error(const PlantC* p) { return p ? p->error.c_str() : "null plant"; }
int plant_nq(const PlantC* p) { return p->p->model().nq(); }
int plant_nu(const PlantC* p) { return p->p->model().nu(); }
int plant_num_contacts(const PlantC* p) { return p->p->num_contacts(); }
int plant_num_actuators(const PlantC* p) { return int(p->p->torques().size()); }
int plant_set_configuration(PlantC* p, double t, const double* q, const double* u) {
  return guarded(p, [&] {
    p->p->set_state(t, Eigen::Map<const VectorXd>(q, plant_nq(p)), Eigen::Map<const VectorXd>(u, plant_nu(p)));
  });
}
int plant_set_torques(PlantC* p, const double* tau) {
  return guarded(p, [&] { p->p->set_torques(Eigen::Map<const VectorXd>(tau, plant_num_actuators(p))); });
}
int plant_advance(PlantC* p, double t_end) { return guarded(p, [&] { p->p->advance(t_end); }); }
double plant_time(const PlantC* p) { return p->p->time(); }
int plant_get_q(const PlantC* p, double* q) {
  const VectorXd v = p->p->q();
  std::copy(v.data(), v.data() + v.size(), q);
  return 0;
}
int plant_get_u(const PlantC* p, double* u) {
  const VectorXd v = p->p->u();
  std::copy(v.data(), v.data() + v.size(), u);
  return 0;
}
int plant_get_contact(PlantC* p, int i, int* mode, double* force3) {
  return guarded(p, [&] {
    if (i < 0 || i >= plant_num_contacts(p)) throw std::invalid_argument("contact index out of range");
    const Dynamics d = p->p->dynamics();
    *mode = int(p->p->contact_states()[i].mode);
    for (int r = 0; r < 3; ++r) force3[r] = d.force[i][r];
  });
}
const char* plant_coordinate_name(const PlantC* p, int i) {
  const auto& v = p->p->model().coordinate_names();
  return i >= 0 && i < int(v.size()) ? v[i].c_str() : nullptr;
}
const char* plant_speed_name(const PlantC* p, int i) {
  const auto& v = p->p->model().speed_names();
  return i >= 0 && i < int(v.size()) ? v[i].c_str() : nullptr;
}
const char* plant_actuator_joint(const PlantC* p, int i) {
  const auto& v = p->p->model().spec().actuators;
  return i >= 0 && i < int(v.size()) ? v[i].joint.c_str() : nullptr;
}
const char* plant_contact_name(const PlantC* p, int i) {
  const auto& v = p->p->model().spec().contacts;
  return i >= 0 && i < int(v.size()) ? v[i].name.c_str() : nullptr;
}
int plant_mass_matrix(PlantC* p, double* D) {
  return guarded(p, [&] {
    Model& m = p->p->model();
    m.set_state(p->p->q(), p->p->u());
    Eigen::Map<Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>>(D, m.nu(), m.nu()) =
        m.mass_matrix();
  });
}
int plant_get_udot(PlantC* p, double* udot) {
  return guarded(p, [&] {
    const VectorXd a = p->p->dynamics().udot;
    std::copy(a.data(), a.data() + a.size(), udot);
  });
}
long plant_impact_count(const PlantC* p) { return p->p->impact_count(); }
long plant_frictionless_fallback_count(const PlantC* p) { return p->p->frictionless_fallback_count(); }
int plant_state_size(const PlantC* p) { return int(p->p->serialize().size()); }
int plant_get_state(const PlantC* p, double* data) {
  const std::vector<double> s = p->p->serialize();
  std::copy(s.begin(), s.end(), data);
  return 0;
}
void plant_restart_integrator(PlantC* p) { p->p->restart_integrator(); }
int plant_set_state(PlantC* p, const double* data) {
  return guarded(p, [&] { p->p->deserialize(std::vector<double>(data, data + plant_state_size(p))); });
}

}  // extern "C"
