// pybind11 bindings: plant._plant. The Python layer (plant/__init__.py, plant/robot.py) loads the TOML files
// and wraps this module; names here follow the C++ core.
#include <pybind11/eigen.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <map>

#include "hybrid.hpp"

namespace py = pybind11;
using namespace plant;

namespace {

py::dict dynamics_dict(const Dynamics& d, HybridPlant& p) {
  py::dict out;
  out["udot"] = d.udot;
  py::list forces, ln, gaps, vn, an;
  for (int i = 0; i < p.num_contacts(); ++i) {
    forces.append(Eigen::Vector3d(d.force[i]));
    ln.append(d.lambda_n[i]);
    gaps.append(d.gap[i]);
    vn.append(d.v_n[i]);
    an.append(d.a_n[i]);
  }
  out["force"] = forces;
  out["lambda_n"] = ln;
  out["gap"] = gaps;
  out["v_n"] = vn;
  out["a_n"] = an;  // normal acceleration of each point (m/s^2)
  return out;
}

}  // namespace

PYBIND11_MODULE(_plant, m) {
  m.doc() = "Hybrid multibody plant core (Simbody dynamics, SUNDIALS CVODE or ARKODE with events).";
  static py::exception<IntegratorError> integrator_error(m, "IntegratorError", PyExc_RuntimeError);
  py::register_exception_translator([](std::exception_ptr p) {
    try {
      if (p) std::rethrow_exception(p);
    } catch (const IntegratorError& e) {
      PyErr_SetString(integrator_error.ptr(), e.what());
    }
  });

  py::class_<BodySpec>(m, "BodySpec")
      .def(py::init<>())
      .def_readwrite("name", &BodySpec::name).def_readwrite("parent", &BodySpec::parent)
      .def_readwrite("joint", &BodySpec::joint).def_readwrite("joint_type", &BodySpec::joint_type)
      .def_readwrite("joint_origin", &BodySpec::joint_origin).def_readwrite("joint_axis", &BodySpec::joint_axis)
      .def_readwrite("mass", &BodySpec::mass).def_readwrite("com", &BodySpec::com)
      .def_readwrite("inertia_diag", &BodySpec::inertia_diag)
      .def_readwrite("inertia_offdiag", &BodySpec::inertia_offdiag)
      .def_readwrite("joint_quat", &BodySpec::joint_quat).def_readwrite("has_range", &BodySpec::has_range)
      .def_readwrite("range_lo", &BodySpec::range_lo).def_readwrite("range_hi", &BodySpec::range_hi)
      .def_readwrite("damping", &BodySpec::damping).def_readwrite("frictionloss", &BodySpec::frictionloss)
      .def_readwrite("rod_spin_damping", &BodySpec::rod_spin_damping);
  py::class_<ContactSpec>(m, "ContactSpec")
      .def(py::init<>())
      .def_readwrite("name", &ContactSpec::name).def_readwrite("body", &ContactSpec::body)
      .def_readwrite("pos", &ContactSpec::pos).def_readwrite("restitution", &ContactSpec::restitution)
      .def_readwrite("bilateral", &ContactSpec::bilateral).def_readwrite("enabled", &ContactSpec::enabled)
      .def_readwrite("release_on_impact", &ContactSpec::release_on_impact)
      .def_readwrite("ignore_scuffing", &ContactSpec::ignore_scuffing)
      .def_readwrite("radius", &ContactSpec::radius);
  py::class_<SpringSpec>(m, "SpringSpec")
      .def(py::init<>())
      .def_readwrite("joint", &SpringSpec::joint).def_readwrite("stiffness", &SpringSpec::stiffness)
      .def_readwrite("rest", &SpringSpec::rest).def_readwrite("damping", &SpringSpec::damping);
  py::class_<LoopSpec>(m, "LoopSpec")
      .def(py::init<>())
      .def_readwrite("name", &LoopSpec::name).def_readwrite("body_a", &LoopSpec::body_a)
      .def_readwrite("body_b", &LoopSpec::body_b).def_readwrite("point_a", &LoopSpec::point_a)
      .def_readwrite("point_b", &LoopSpec::point_b).def_readwrite("kind", &LoopSpec::kind)
      .def_readwrite("length", &LoopSpec::length);
  py::class_<ActuatorSpec>(m, "ActuatorSpec")
      .def(py::init<>())
      .def_readwrite("joint", &ActuatorSpec::joint).def_readwrite("gear_ratio", &ActuatorSpec::gear_ratio)
      .def_readwrite("rotor_inertia", &ActuatorSpec::rotor_inertia)
      .def_readwrite("torque_limit", &ActuatorSpec::torque_limit)
      .def_readwrite("speed_limit", &ActuatorSpec::speed_limit);
  py::class_<RobotSpec>(m, "RobotSpec")
      .def(py::init<>())
      .def_readwrite("name", &RobotSpec::name).def_readwrite("source", &RobotSpec::source)
      .def_readwrite("base_type", &RobotSpec::base_type).def_readwrite("gravity", &RobotSpec::gravity)
      .def_readwrite("bodies", &RobotSpec::bodies).def_readwrite("contacts", &RobotSpec::contacts)
      .def_readwrite("springs", &RobotSpec::springs).def_readwrite("loops", &RobotSpec::loops)
      .def_readwrite("actuators", &RobotSpec::actuators)
      .def_readwrite("reflected_inertia", &RobotSpec::reflected_inertia)
      .def_readwrite("joint_stop_stiffness", &RobotSpec::joint_stop_stiffness)
      .def_readwrite("joint_stop_damping", &RobotSpec::joint_stop_damping);
  py::class_<PatchSpec>(m, "PatchSpec")
      .def(py::init<>())
      .def_readwrite("x_min", &PatchSpec::x_min).def_readwrite("x_max", &PatchSpec::x_max)
      .def_readwrite("y_min", &PatchSpec::y_min).def_readwrite("y_max", &PatchSpec::y_max)
      .def_readwrite("z0", &PatchSpec::z0).def_readwrite("k_x", &PatchSpec::k_x)
      .def_readwrite("k_y", &PatchSpec::k_y).def_readwrite("mu", &PatchSpec::mu);
  py::class_<FrictionChangeSpec>(m, "FrictionChangeSpec")
      .def(py::init<>())
      .def_readwrite("time", &FrictionChangeSpec::time).def_readwrite("mu", &FrictionChangeSpec::mu)
      .def_readwrite("patch", &FrictionChangeSpec::patch);
  py::class_<TerrainSpec>(m, "TerrainSpec")
      .def(py::init<>())
      .def_readwrite("patches", &TerrainSpec::patches)
      .def_readwrite("friction_changes", &TerrainSpec::friction_changes);
  py::class_<Options>(m, "Options")
      .def(py::init<>())
      .def_readwrite("method", &Options::method).def_readwrite("erk_table", &Options::erk_table)
      .def_readwrite("rtol", &Options::rtol)
      .def_readwrite("atol", &Options::atol).def_readwrite("max_step", &Options::max_step)
      .def_readwrite("init_step", &Options::init_step)
      .def_readwrite("continue_tol", &Options::continue_tol)
      .def_readwrite("max_num_steps", &Options::max_num_steps)
      .def_readwrite("baumgarte_omega", &Options::baumgarte_omega)
      .def_readwrite("zeno_speed", &Options::zeno_speed).def_readwrite("zeno_count", &Options::zeno_count)
      .def_readwrite("zeno_window", &Options::zeno_window).def_readwrite("gap_tol", &Options::gap_tol)
      .def_readwrite("vel_tol", &Options::vel_tol);

  py::class_<Event>(m, "Event")
      .def_readonly("t", &Event::t).def_readonly("kind", &Event::kind).def_readonly("contact", &Event::contact)
      .def_readonly("value", &Event::value).def_readonly("detail", &Event::detail)
      .def("__repr__", [](const Event& e) {
        return "Event(t=" + std::to_string(e.t) + ", kind='" + e.kind + "', contact=" + std::to_string(e.contact) +
               ", value=" + std::to_string(e.value) + (e.detail.empty() ? "" : ", detail='" + e.detail + "'") + ")";
      });

  py::class_<HybridPlant>(m, "HybridPlant")
      .def(py::init<const RobotSpec&, const TerrainSpec&, const Options&>(), py::arg("robot"), py::arg("terrain"),
           py::arg("options"))
      .def_property_readonly("nq", [](HybridPlant& p) { return p.model().nq(); })
      .def_property_readonly("nu", [](HybridPlant& p) { return p.model().nu(); })
      .def_property_readonly("coordinate_names", [](HybridPlant& p) { return p.model().coordinate_names(); })
      .def_property_readonly("speed_names", [](HybridPlant& p) { return p.model().speed_names(); })
      .def_property_readonly("total_mass", [](HybridPlant& p) { return p.model().total_mass(); })
      .def_property_readonly("num_contacts", &HybridPlant::num_contacts)
      .def("contact_index", &HybridPlant::contact_index)
      .def("body_index", [](HybridPlant& p, const std::string& n) { return p.model().body_index(n, "body"); })
      .def("set_state", &HybridPlant::set_state, py::arg("t"), py::arg("q"), py::arg("u"))
      .def_property_readonly("t", &HybridPlant::time)
      .def_property_readonly("q", &HybridPlant::q)
      .def_property_readonly("u", &HybridPlant::u)
      .def("set_mode", [](HybridPlant& p, int i, const std::string& m) {
        if (m == "free") p.set_mode(i, Mode::Free);
        else if (m == "stick") p.set_mode(i, Mode::Stick);
        else if (m == "slip") p.set_mode(i, Mode::Slip);
        else throw std::invalid_argument("mode '" + m + "' unknown; valid: free, stick, slip");
      })
      .def("set_modes", [](HybridPlant& p, const std::vector<std::string>& ms) {
        std::vector<Mode> out;
        for (const std::string& m : ms) {
          if (m == "free") out.push_back(Mode::Free);
          else if (m == "stick") out.push_back(Mode::Stick);
          else if (m == "slip") out.push_back(Mode::Slip);
          else throw std::invalid_argument("mode '" + m + "' unknown; valid: free, stick, slip");
        }
        p.set_modes(out);
      })
      .def("modes", [](HybridPlant& p) {
        std::vector<std::string> out;
        for (const ContactState& c : p.contact_states()) out.push_back(mode_name(c.mode));
        return out;
      })
      .def("armed", [](HybridPlant& p) {
        std::vector<bool> out;
        for (const ContactState& c : p.contact_states()) out.push_back(c.armed);
        return out;
      })
      .def("anchor", [](HybridPlant& p, int i) { return Eigen::Vector3d(p.contact_states().at(i).anchor); })
      .def("set_contact_enabled", &HybridPlant::set_contact_enabled)
      .def("set_armed", &HybridPlant::set_armed)
      .def("set_torques", &HybridPlant::set_torques)
      .def_property_readonly("torques", &HybridPlant::torques)
      .def("set_external_force", &HybridPlant::set_external_force, py::arg("body"), py::arg("point"), py::arg("force"),
           py::arg("rate"))
      .def("clear_external_forces", &HybridPlant::clear_external_forces)
      .def("advance", &HybridPlant::advance, py::arg("t_end"), py::arg("stop_on") = std::vector<std::string>{},
           py::arg("defer_settle") = false, py::call_guard<py::gil_scoped_release>())
      .def_property_readonly("event_log", &HybridPlant::event_log)
      .def("clear_event_log", &HybridPlant::clear_event_log)
      .def_property_readonly("impact_count", &HybridPlant::impact_count)
      .def_property_readonly("frictionless_fallback_count", &HybridPlant::frictionless_fallback_count)
      .def_property_readonly("impact_energies", &HybridPlant::impact_energies)  // [(t, T-, T+)] per impact reset
      .def_property_readonly("max_constraint_drift", &HybridPlant::max_constraint_drift)
      .def("reset_constraint_drift", &HybridPlant::reset_constraint_drift)
      .def_property_readonly("num_rhs_evals", &HybridPlant::num_rhs_evals)
      .def("integrator_stats", [](const HybridPlant& p) {  // cumulative counters (IntegratorStats)
        const IntegratorStats s = p.integrator_stats();
        return std::map<std::string, long>{{"steps", s.steps}, {"rhs_evals", s.rhs_evals},
                                           {"err_test_fails", s.err_test_fails}, {"nonlin_iters", s.nonlin_iters},
                                           {"nonlin_conv_fails", s.nonlin_conv_fails}, {"root_evals", s.root_evals},
                                           {"reinits", s.reinits}, {"solves", s.solves},
                                           {"solve_reuses", s.solve_reuses}, {"continuations", s.continuations}};
      })
      .def("restart_integrator", &HybridPlant::restart_integrator)
      .def("eval_rhs", &HybridPlant::eval_rhs, py::arg("n") = 1, py::call_guard<py::gil_scoped_release>())
      .def("guards", [](HybridPlant& p) {  // the CVODE root functions at the current state (2 per contact)
        std::vector<double> g(2 * p.num_contacts());
        Eigen::VectorXd x(p.model().nq() + p.model().nu());
        x << p.q(), p.u();
        if (!g.empty() && p.roots(p.time(), x.data(), g.data()) != 0) throw std::runtime_error("guard evaluation failed");
        return g;
      })
      .def("serialize", &HybridPlant::serialize)
      .def("deserialize", &HybridPlant::deserialize)
      .def("dynamics", [](HybridPlant& p) { return dynamics_dict(p.dynamics(), p); })
      // White-box queries at a given (q, u): they change the model's kinematic state only, not the plant's.
      .def("mass_matrix", [](HybridPlant& p, const Eigen::VectorXd& q) {
        p.model().set_state(q, Eigen::VectorXd::Zero(p.model().nu()));
        return p.model().mass_matrix();
      })
      .def("factored_mass_matrix", [](HybridPlant& p, const Eigen::VectorXd& q) {  // L^T L of the solve's path
        p.model().set_state(q, Eigen::VectorXd::Zero(p.model().nu()));
        p.model().factor_mass();
        return p.model().factored_mass_matrix();
      })
      .def("stations_jacobian", [](HybridPlant& p, const Eigen::VectorXd& q, const std::vector<int>& bodies,
                                   const std::vector<Eigen::Vector3d>& points) {  // the solve's stacked J
        p.model().set_state(q, Eigen::VectorXd::Zero(p.model().nu()));
        Eigen::MatrixXd J;
        Eigen::VectorXd Jdotu, pos, vel;
        p.model().stations(bodies, points, J, Jdotu, pos, vel);
        return J;
      })
      .def("bias", [](HybridPlant& p, const Eigen::VectorXd& q, const Eigen::VectorXd& u) {
        p.model().set_state(q, u);
        return p.model().bias();
      })
      .def("spring_force", [](HybridPlant& p, const Eigen::VectorXd& q, const Eigen::VectorXd& u) {
        p.model().set_state(q, u);  // springs, joint damping and joint stops as a generalised force (nu)
        return p.model().spring_force();
      })
      .def("station_jacobian", [](HybridPlant& p, const Eigen::VectorXd& q, int body, const Eigen::Vector3d& pt) {
        p.model().set_state(q, Eigen::VectorXd::Zero(p.model().nu()));
        return Eigen::MatrixXd(p.model().station_jacobian(body, pt));
      })
      .def("station_bias", [](HybridPlant& p, const Eigen::VectorXd& q, const Eigen::VectorXd& u, int body,
                              const Eigen::Vector3d& pt) {
        p.model().set_state(q, u);
        return Eigen::Vector3d(p.model().station_bias(body, pt));
      })
      .def("station_position", [](HybridPlant& p, const Eigen::VectorXd& q, int body, const Eigen::Vector3d& pt) {
        p.model().set_state(q, Eigen::VectorXd::Zero(p.model().nu()));
        return Eigen::Vector3d(p.model().station_position(body, pt));
      })
      .def("kinematics", [](HybridPlant& p, const Eigen::VectorXd& q, const Eigen::VectorXd& u) {
        Model& md = p.model();
        md.set_state(q, u);
        py::dict d;
        d["kinetic_energy"] = md.kinetic_energy();
        d["potential_energy"] = md.potential_energy();
        d["com"] = Eigen::Vector3d(md.com());
        d["com_velocity"] = Eigen::Vector3d(md.com_velocity());
        return d;
      })
      .def("body_frames", [](HybridPlant& p, const Eigen::VectorXd& q, const Eigen::VectorXd& u) {
        // Per body: (R_GB, origin, omega, origin velocity), world frame.
        Model& md = p.model();
        md.set_state(q, u);
        py::list out;
        for (int b = 0; b < int(md.spec().bodies.size()); ++b) {
          const Eigen::Matrix<double, 6, 1> V = md.body_velocity(b);
          out.append(py::make_tuple(Eigen::Matrix3d(md.body_rotation(b)), Eigen::Vector3d(md.body_origin(b)),
                                    Eigen::Vector3d(V.head<3>()), Eigen::Vector3d(V.tail<3>())));
        }
        return out;
      })
      .def("body_accelerations", [](HybridPlant& p, const Eigen::VectorXd& q, const Eigen::VectorXd& u,
                                    const Eigen::VectorXd& udot) {
        // (alpha, acceleration of the origin) per body, world frame (rows), for udot at (q, u).
        p.model().set_state(q, u);
        return p.model().body_accelerations(udot);
      })
      .def("angular_momentum", [](HybridPlant& p, const Eigen::VectorXd& q, const Eigen::VectorXd& u,
                                  const Eigen::Vector3d& about) {
        p.model().set_state(q, u);
        return Eigen::Vector3d(p.model().angular_momentum(about));
      })
      .def("impact_map", [](HybridPlant& p, const Eigen::VectorXd& q, const Eigen::VectorXd& u,
                            const std::vector<int>& impacting, const std::vector<std::string>& modes,
                            const std::vector<double>& restitution) {
        std::vector<Mode> ms;
        for (const std::string& s : modes) ms.push_back(s == "stick" ? Mode::Stick : s == "slip" ? Mode::Slip : Mode::Free);
        if (int(ms.size()) != p.num_contacts() || int(restitution.size()) != p.num_contacts())
          throw std::invalid_argument("impact_map: modes and restitution need one entry per contact");
        ImpactResult r = p.impact_map(q, u, impacting, ms, restitution);
        py::dict d;
        d["u_plus"] = r.u_plus;
        std::vector<Eigen::Vector3d> imp(r.impulse.begin(), r.impulse.end());
        d["impulse"] = imp;
        std::vector<std::string> im, pm;
        for (Mode x : r.impact_mode) im.push_back(mode_name(x));
        for (int i : r.frictionless) im[i] = "frictionless";  // the active set's fallback, not a slip on the cone
        for (Mode x : r.post_mode) pm.push_back(mode_name(x));
        d["impact_mode"] = im;
        d["post_mode"] = pm;
        d["released"] = r.released;
        d["captured"] = r.captured;
        d["frictionless"] = r.frictionless;
        d["iterations"] = r.iterations;
        return d;
      });
}
