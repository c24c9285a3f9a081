// HybridPlant: set-up (construction, state, modes and inputs set from outside) and advance, the integrator loop
// with its events and friction changes (see hybrid.hpp), the same for every integrator (integrator.hpp). The
// other parts: terrain.cpp, integrator.cpp, cvode_glue.cpp, erk_glue.cpp, contact_forces.cpp, modes.cpp,
// events.cpp, impact_map.cpp, snapshot.cpp.
#include "integrator.hpp"

#include <algorithm>
#include <cmath>
#include <sstream>

namespace plant {

const char* mode_name(Mode m) {
  switch (m) {
    case Mode::Free: return "free";
    case Mode::Stick: return "stick";
    case Mode::Slip: return "slip";
  }
  return "?";
}

// ---------------------------------------------------------------------------------------------- set-up
HybridPlant::HybridPlant(const RobotSpec& robot, const TerrainSpec& terrain, const Options& options)
    : model_(robot), terrain_(terrain), opt_(options) {
  const RobotSpec& s = model_.spec();
  for (const ContactSpec& c : s.contacts) {
    cbody_.push_back(model_.body_index(c.body, "contact '" + c.name + "' body"));
    cpos_.emplace_back(c.pos[0], c.pos[1], c.pos[2]);
    if (!(c.radius >= 0) || !std::isfinite(c.radius))
      throw std::invalid_argument(s.source + ": contact '" + c.name + "': radius must be >= 0");
    crad_.push_back(c.radius);
    enabled_.push_back(c.enabled);
    if (!(c.restitution >= 0 && c.restitution <= 1))
      throw std::invalid_argument(s.source + ": contact '" + c.name + "': restitution must be in [0, 1]");
  }
  for (const LoopSpec& l : s.loops) {
    lbody_.push_back(model_.body_index(l.body_a, "loop body_a"));
    lpos_.emplace_back(l.point_a[0], l.point_a[1], l.point_a[2]);
    lbody_.push_back(model_.body_index(l.body_b, "loop body_b"));
    lpos_.emplace_back(l.point_b[0], l.point_b[1], l.point_b[2]);
    if (l.kind == "point") {
      llen_.push_back(-1.0);
    } else if (l.kind == "distance") {
      if (!(l.length > 0) || !std::isfinite(l.length))
        throw std::invalid_argument(s.source + ": loop '" + l.name + "': a distance loop needs a length > 0");
      llen_.push_back(l.length);
    } else {
      throw std::invalid_argument(s.source + ": loop '" + l.name + "': kind '" + l.kind +
                                  "' unknown; valid: point, distance");
    }
  }
  cs_.resize(s.contacts.size());
  weight_ = std::max(model_.total_mass() * s.gravity, 1e-12);
  tau_ = VectorXd::Zero(int(s.actuators.size()));
  x_ = VectorXd::Zero(model_.nq() + model_.nu());
  x_.head(model_.nq()) = model_.q();
  auto& fc = terrain_.spec().friction_changes;
  std::sort(fc.begin(), fc.end(), [](const FrictionChangeSpec& a, const FrictionChangeSpec& b) { return a.time < b.time; });
  for (const auto& f : fc)
    if (f.patch >= int(terrain_.spec().patches.size()))
      throw std::invalid_argument("terrain: friction change refers to patch " + std::to_string(f.patch) +
                                  " but there are " + std::to_string(terrain_.spec().patches.size()));
  init_integrator();
  set_state(0.0, model_.q(), model_.u());
}

HybridPlant::~HybridPlant() = default;

int HybridPlant::contact_index(const std::string& name) const {
  const auto& cs = model_.spec().contacts;
  std::string valid;
  for (size_t i = 0; i < cs.size(); ++i) {
    if (cs[i].name == name) return int(i);
    valid += (valid.empty() ? "" : ", ") + cs[i].name;
  }
  throw std::invalid_argument("contact '" + name + "' unknown; valid: [" + valid + "]");
}

std::vector<Mode> HybridPlant::modes() const {
  std::vector<Mode> m;
  for (const ContactState& c : cs_) m.push_back(c.mode);
  return m;
}

void HybridPlant::set_state(double t, const VectorXd& q, const VectorXd& u) {
  pending_apex_.clear();
  if (q.size() != model_.nq() || u.size() != model_.nu())
    throw std::invalid_argument("set_state: expected q of size " + std::to_string(model_.nq()) + " and u of size " +
                                std::to_string(model_.nu()) + ", got " + std::to_string(q.size()) + " and " +
                                std::to_string(u.size()));
  if (!q.allFinite() || !u.allFinite() || !std::isfinite(t))
    throw std::invalid_argument("set_state: time, q and u must be finite");
  t_ = t;
  x_ << q, u;
  next_fc_ = 0;
  const auto& fc = terrain_.spec().friction_changes;
  while (next_fc_ < fc.size() && fc[next_fc_].time <= t_) ++next_fc_;
  load(t_, x_.data());
  for (size_t i = 0; i < cs_.size(); ++i) {
    ContactState& c = cs_[i];
    c.impact_times.clear();
    const Vector3d p = model_.station_position(cbody_[i], cpos_[i]);
    c.patch = terrain_.patch_at(p[0], p[1]);
    const double g = (terrain_.gap(c.patch, model_.planar(), p) - crad_[i]);
    c.mode = Mode::Free;
    c.rising = false;
    c.gap_ref = 0;
    c.armed = g >= -opt_.gap_tol;  // a point starting inside the terrain is ignored until it comes out
    if (model_.spec().contacts[i].bilateral && enabled_[i]) stick_at(int(i), Dynamics());
  }
  settle(t_);
  load(t_, x_.data());
}

void HybridPlant::assign_mode(int i, Mode m) {
  if (i < 0 || i >= num_contacts()) throw std::invalid_argument("set_mode: contact index out of range");
  if (m == Mode::Stick) {
    stick_at(i, Dynamics());
  } else if (m == Mode::Slip) {
    const Vector3d v = model_.station_velocity(cbody_[i], cpos_[i]);
    Vector3d n, t1, t2;
    terrain_.frame(cs_[i].patch, model_.planar(), n, t1, t2);
    Vector3d vt = v - n * n.dot(v);
    cs_[i].mode = Mode::Slip;
    cs_[i].slip_dir = vt.norm() > 0 ? Vector3d(vt.normalized()) : t1;
  } else {
    cs_[i].mode = Mode::Free;
  }
}

void HybridPlant::set_mode(int i, Mode m) {
  load(t_, x_.data());
  assign_mode(i, m);
  settle(t_);
}

void HybridPlant::set_modes(const std::vector<Mode>& m) {
  if (int(m.size()) != num_contacts())
    throw std::invalid_argument("set_modes: expected " + std::to_string(num_contacts()) + " modes (one per contact), got " +
                                std::to_string(m.size()));
  load(t_, x_.data());
  for (int i = 0; i < num_contacts(); ++i) assign_mode(i, m[i]);
  settle(t_);  // once, for the whole set (a sole's corners are judged together, not one at a time)
}

void HybridPlant::set_contact_enabled(int i, bool e) {
  if (i < 0 || i >= num_contacts()) throw std::invalid_argument("set_contact_enabled: contact index out of range");
  enabled_[i] = e;
  if (!e) cs_[i].mode = Mode::Free;
  settle(t_);
}

void HybridPlant::set_armed(int i, bool a) {
  if (i < 0 || i >= num_contacts()) throw std::invalid_argument("set_armed: contact index out of range");
  cs_[i].armed = a;
  cs_[i].rising = false;
  cs_[i].gap_ref = 0;
}

void HybridPlant::set_torques(const VectorXd& tau) {
  if (tau.size() != tau_.size())
    throw std::invalid_argument("set_torques: expected " + std::to_string(tau_.size()) + " torques (one per actuator), got " +
                                std::to_string(tau.size()));
  for (int k = 0; k < tau.size(); ++k)
    if (!std::isfinite(tau[k]))
      throw std::invalid_argument("set_torques: torque " + std::to_string(k) + " ('" + model_.spec().actuators[k].joint +
                                  "') is not finite");
  tau_ = tau;
}

void HybridPlant::set_external_force(int body, const Vector3d& point, const Vector3d& force, const Vector3d& rate) {
  if (body < 0 || body >= int(model_.spec().bodies.size())) throw std::invalid_argument("external force: bad body index");
  if (!point.allFinite() || !force.allFinite() || !rate.allFinite())
    throw std::invalid_argument("external force: point, force and rate must be finite");
  ExternalForce f{body, point, force, rate, t_};
  for (ExternalForce& e : ext_)
    if (e.body == body) { e = f; return; }
  ext_.push_back(f);
}

void HybridPlant::log(double t, const std::string& kind, int c, double v, const std::string& detail) {
  Event e{t, kind, c, v, detail};
  log_.push_back(e);
  if (sink_) sink_->push_back(e);
}

void HybridPlant::load(double, const double* x) {
  const int nq = model_.nq(), nu = model_.nu();
  model_.set_state(Eigen::Map<const VectorXd>(x, nq), Eigen::Map<const VectorXd>(x + nq, nu));
}

void HybridPlant::measure_drift() {
  for (int i = 0; i < num_contacts(); ++i) {
    if (!enabled_[i] || cs_[i].mode == Mode::Free) continue;
    const Vector3d p = model_.station_position(cbody_[i], cpos_[i]);
    double dr = 0;
    if (cs_[i].mode == Mode::Stick) dr = (p - cs_[i].anchor).norm();
    else dr = std::abs((terrain_.gap(terrain_.patch_at(p[0], p[1]), model_.planar(), p) - crad_[i]));
    max_drift_ = std::max(max_drift_, dr);
  }
  for (size_t l = 0; l < lbody_.size() / 2; ++l) {
    const Vector3d pa = model_.station_position(lbody_[2 * l], lpos_[2 * l]);
    const Vector3d pb = model_.station_position(lbody_[2 * l + 1], lpos_[2 * l + 1]);
    max_drift_ = std::max(max_drift_, llen_[l] > 0 ? std::abs((pa - pb).norm() - llen_[l]) : (pa - pb).norm());
  }
}

// ---------------------------------------------------------------------------------------------- advance
std::vector<Event> HybridPlant::advance(double t_end, const std::vector<std::string>& stop_on, bool defer_settle) {
  std::vector<Event> out;
  if (!std::isfinite(t_end)) throw std::invalid_argument("advance: t_end must be finite");
  if (t_end < t_) throw std::invalid_argument("advance: t_end must be >= the current time");
  sink_ = &out;
  struct Unsink { std::vector<Event>*& s; ~Unsink() { s = nullptr; } } unsink{sink_};
  const auto& fc = terrain_.spec().friction_changes;
  const int nr = 2 * num_contacts();
  std::vector<int> found(std::max(nr, 1));
  // The inputs (torques, pushes) may have changed since the last call: the contact forces jump with them, and a
  // guard that jumped below zero would never be seen crossing by CVODE (e.g. a stick point whose normal force
  // turned negative with the new torques stayed stuck, pulling). Make the modes consistent first.
  settle(t_, pending_apex_);
  pending_apex_.clear();
  // Only the inputs changed since the last advance ended (no event, mode change, new state or snapshot): the state
  // is continuous and only the right-hand side jumps with the inputs. A one-step method resumes at its step size;
  // CVODE keeps its history (step size and order) when the jump is small (input_jump_estimate). A large jump, or
  // anything else, restarts the integrator (CVODE at order 1).
  const bool same_state = opt_.continue_tol > 0 && !history_key_.empty() && continuation_key() == history_key_;
  if (same_state && integ_->one_step()) {
    ++stats_.continuations;
    integ_->resume(t_, x_.data());
  } else if (same_state && input_jump_estimate() <= opt_.continue_tol) {
    ++stats_.continuations;
  } else {
    reinit_integrator();
  }
  history_key_.clear();  // until this advance completes
  n_warnings_ = 0;
  defer_settle = defer_settle && std::find(stop_on.begin(), stop_on.end(), "impact") != stop_on.end();
  double last_t = t_;
  VectorXd last_x = x_;
  long steps = 0;
  const double eps = 4 * 2.220446049250313e-16 * std::max(1.0, std::abs(t_end));
  while (t_end - t_ > eps) {
    double t_stop = t_end;
    if (next_fc_ < fc.size() && fc[next_fc_].time < t_stop) t_stop = fc[next_fc_].time;
    if (t_stop - t_ > eps) {
      double tret = t_;
      StepEnd end = StepEnd::Interior;
      std::string failure;
      cb_error_.clear();
      if (!integ_->step(t_stop, x_.data(), tret, end, failure)) {
        x_ = last_x;
        t_ = last_t;
        load(t_, x_.data());
        std::ostringstream s;
        s.precision(17);
        s << "integrator failure at t = " << tret << " s (" << failure << ")";
        if (!cb_error_.empty()) s << ": " << cb_error_;
        s << "; the last good state (t = " << last_t << " s) is kept";
        throw IntegratorError(last_t, s.str());
      }
      if (++steps > opt_.max_num_steps) {
        load(t_, x_.data());
        throw IntegratorError(t_, "integrator failure: more than max_num_steps steps in one advance; the last good "
                                  "state (t = " + std::to_string(t_) + " s) is kept");
      }
      t_ = tret;
      load(t_, x_.data());
      measure_drift();
      last_t = t_;
      last_x = x_;
      if (end == StepEnd::Root) {
        integ_->root_info(found.data());
        const size_t n_before = out.size();
        if (handle_roots(t_, found.data(), defer_settle) && defer_settle) {
          load(t_, x_.data());
          return out;  // right after the impact map: the caller's new inputs decide the post-impact modes
        }
        reinit_integrator();
        last_x = x_;
        for (size_t k = n_before; k < out.size(); ++k)
          if (std::find(stop_on.begin(), stop_on.end(), out[k].kind) != stop_on.end()) {
            load(t_, x_.data());
            return out;
          }
        continue;
      }
      if (end != StepEnd::StopTime) continue;
      t_ = t_stop;
    } else {
      t_ = t_stop;
    }
    if (next_fc_ < fc.size() && std::abs(fc[next_fc_].time - t_) <= eps) {
      while (next_fc_ < fc.size() && std::abs(fc[next_fc_].time - t_) <= eps) {
        const FrictionChangeSpec& f = fc[next_fc_++];
        for (size_t p = 0; p < terrain_.spec().patches.size(); ++p)
          if (f.patch < 0 || f.patch == int(p)) terrain_.spec().patches[p].mu = f.mu;
        log(t_, "friction_change", -1, f.mu, f.patch < 0 ? "all patches" : "patch " + std::to_string(f.patch));
      }
      settle(t_);
      reinit_integrator();
      last_x = x_;
    }
  }
  t_ = std::max(t_, t_end);
  load(t_, x_.data());
  history_key_ = continuation_key();
  return out;
}

}  // namespace plant
