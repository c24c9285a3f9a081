// HybridPlant: modes, guards, resets and the CVODE loop (see hybrid.hpp).
#include "hybrid.hpp"

#include <cvode/cvode.h>
#include <nvector/nvector_serial.h>
#include <sundials/sundials_config.h>
#include <sunlinsol/sunlinsol_dense.h>
#include <sunmatrix/sunmatrix_dense.h>
#include <sunnonlinsol/sunnonlinsol_fixedpoint.h>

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

// ---------------------------------------------------------------------------------------------- terrain
Terrain::Terrain(const TerrainSpec& spec) : spec_(spec) {
  if (spec_.patches.empty()) throw std::invalid_argument("terrain: at least one patch is required");
  for (const PatchSpec& p : spec_.patches)
    if (!(p.mu >= 0) || !std::isfinite(p.z0) || !std::isfinite(p.k_x) || !std::isfinite(p.k_y))
      throw std::invalid_argument("terrain: patch with non-finite plane or negative mu");
}

int Terrain::patch_at(double x, double y) const {
  for (size_t i = 0; i < spec_.patches.size(); ++i) {
    const PatchSpec& p = spec_.patches[i];
    if (x >= p.x_min && x < p.x_max && y >= p.y_min && y < p.y_max) return int(i);
  }
  return int(spec_.patches.size()) - 1;  // outside every patch: the last one extends
}

void Terrain::frame(int i, bool planar, Vector3d& n, Vector3d& t1, Vector3d& t2) const {
  const PatchSpec& p = spec_.patches[i];
  const double ky = planar ? 0.0 : p.k_y;  // a planar robot sees the section y = 0 of the plane
  n = Vector3d(-p.k_x, -ky, 1.0).normalized();
  t1 = Vector3d(1.0, 0.0, p.k_x).normalized();
  t2 = n.cross(t1);
}

double Terrain::gap(int i, bool planar, const Vector3d& x) const {
  const PatchSpec& p = spec_.patches[i];
  const double ky = planar ? 0.0 : p.k_y;
  return (x[2] - p.z0 - p.k_x * x[0] - ky * x[1]) / std::sqrt(1.0 + p.k_x * p.k_x + ky * ky);
}

// ---------------------------------------------------------------------------------------------- CVODE
struct HybridPlant::Cvode {
  SUNContext ctx = nullptr;
  void* mem = nullptr;
  N_Vector y = nullptr;
  SUNMatrix A = nullptr;
  SUNLinearSolver LS = nullptr;
  SUNNonlinearSolver NLS = nullptr;
  ~Cvode() {
    if (mem) CVodeFree(&mem);
    if (NLS) SUNNonlinSolFree(NLS);
    if (LS) SUNLinSolFree(LS);
    if (A) SUNMatDestroy(A);
    if (y) N_VDestroy(y);
    if (ctx) SUNContext_Free(&ctx);
  }
};

namespace {
constexpr double kHysteresis = 1e-13;  ///< m, touchdown guard offset (see roots())
int cv_rhs(sunrealtype t, N_Vector y, N_Vector ydot, void* ud) {
  return static_cast<HybridPlant*>(ud)->rhs(t, N_VGetArrayPointer(y), N_VGetArrayPointer(ydot));
}
int cv_roots(sunrealtype t, N_Vector y, sunrealtype* g, void* ud) {
  return static_cast<HybridPlant*>(ud)->roots(t, N_VGetArrayPointer(y), g);
}
#if SUNDIALS_VERSION_MAJOR < 7
void cv_err(int code, const char*, const char* function, char* msg, void* ud) {
  static_cast<HybridPlant*>(ud)->cvode_message(code, function, msg);
}
#endif
void cv_check(int flag, const char* what) {
  if (flag < 0) throw std::runtime_error(std::string("CVODE ") + what + " failed: " + CVodeGetReturnFlagName(flag));
}
}  // namespace

void HybridPlant::init_cvode() {
  cv_.reset(new Cvode);
  const int n = model_.nq() + model_.nu();
#if SUNDIALS_VERSION_MAJOR >= 7
  if (SUNContext_Create(SUN_COMM_NULL, &cv_->ctx) != 0) throw std::runtime_error("SUNContext_Create failed");
#else
  if (SUNContext_Create(nullptr, &cv_->ctx) != 0) throw std::runtime_error("SUNContext_Create failed");
#endif
  cv_->y = N_VNew_Serial(n, cv_->ctx);
  std::copy(x_.data(), x_.data() + n, N_VGetArrayPointer(cv_->y));
  const bool bdf = opt_.method == "bdf";
  if (!bdf && opt_.method != "adams")
    throw std::invalid_argument("options: method '" + opt_.method + "' unknown; valid: adams, bdf");
  cv_->mem = CVodeCreate(bdf ? CV_BDF : CV_ADAMS, cv_->ctx);
  if (!cv_->mem) throw std::runtime_error("CVodeCreate failed");
  cv_check(CVodeInit(cv_->mem, cv_rhs, t_, cv_->y), "CVodeInit");
  cv_check(CVodeSetUserData(cv_->mem, this), "CVodeSetUserData");
#if SUNDIALS_VERSION_MAJOR < 7
  // CVODE's messages go to the event log (warnings) or the exception text (errors), never to stderr.
  cv_check(CVodeSetErrHandlerFn(cv_->mem, cv_err, this), "CVodeSetErrHandlerFn");
#endif
  cv_check(CVodeSStolerances(cv_->mem, opt_.rtol, opt_.atol), "CVodeSStolerances");
  if (bdf) {
    cv_->A = SUNDenseMatrix(n, n, cv_->ctx);
    cv_->LS = SUNLinSol_Dense(cv_->y, cv_->A, cv_->ctx);
    cv_check(CVodeSetLinearSolver(cv_->mem, cv_->LS, cv_->A), "CVodeSetLinearSolver");
  } else {
    cv_->NLS = SUNNonlinSol_FixedPoint(cv_->y, 0, cv_->ctx);  // Adams: functional iteration, no Jacobian
    cv_check(CVodeSetNonlinearSolver(cv_->mem, cv_->NLS), "CVodeSetNonlinearSolver");
  }
  cv_check(CVodeSetMaxNumSteps(cv_->mem, opt_.max_num_steps), "CVodeSetMaxNumSteps");
  if (opt_.max_step > 0) cv_check(CVodeSetMaxStep(cv_->mem, opt_.max_step), "CVodeSetMaxStep");
  const int nr = 2 * num_contacts();
  if (nr > 0) {
    cv_check(CVodeRootInit(cv_->mem, nr, cv_roots), "CVodeRootInit");
    std::vector<int> dir(nr, -1);  // every guard: positive while valid, event when it becomes <= 0
    cv_check(CVodeSetRootDirection(cv_->mem, dir.data()), "CVodeSetRootDirection");
  }
}

void HybridPlant::reinit_cvode() {
  const int n = model_.nq() + model_.nu();
  std::copy(x_.data(), x_.data() + n, N_VGetArrayPointer(cv_->y));
  cv_check(CVodeReInit(cv_->mem, t_, cv_->y), "CVodeReInit");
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
  init_cvode();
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

void HybridPlant::stick_at(int i, const Dynamics&) {
  ContactState& c = cs_[i];
  const Vector3d p = model_.station_position(cbody_[i], cpos_[i]);
  c.patch = terrain_.patch_at(p[0], p[1]);
  Vector3d n, t1, t2;
  terrain_.frame(c.patch, model_.planar(), n, t1, t2);
  c.anchor = p - n * (terrain_.gap(c.patch, model_.planar(), p) - crad_[i]);  // foot of the point on the surface
  c.mode = Mode::Stick;
  c.armed = true;
  c.rising = false;
  c.gap_ref = 0;
  c.jammed = false;
}

// ---------------------------------------------------------------------------------------------- indeterminate sets
namespace {
// Several sticking points on one rigid body (a flat sole's corners) make the contact problem statically
// indeterminate: only the body's resultant wrench is determined by the dynamics, and the minimum-norm multipliers
// of the complete orthogonal decomposition may pull at one corner while a non-pulling distribution of the same
// wrench exists (the centre of pressure inside the support polygon). Such a corner was released, touched down
// again, was released ... (chattering). Here the forces (or impulses) of one group are redistributed without
// changing the body wrench (so neither udot nor u^+ changes):
// - normal forces N_k: the wrench of a normal distribution is (sum N_k, sum N_k rho_k) with rho_k the in-plane
//   offsets; its null space (one direction for 4 corners of a quadrilateral) is searched for the max-min
//   distribution max_s min_k (N_k + s v_k). It is positive while the centre of pressure is inside the support
//   polygon, reaches zero at the corners of an edge when it arrives at that edge and is negative past it, so the
//   lift-off guard lambda_n of every corner is the physical "the foot starts to roll about an edge" condition.
// - tangential forces (coplanar points only, so that the in-plane moment of the tangential forces is set by
//   their sum): the distribution of least sum |f_k|^2 / N_k with the same resultant and torsion, f_k = N_k (a +
//   b n x rho_k), rho_k about the centre of pressure: equal friction ratios |F_t| / sum N without torsion.
// Points on different bodies are coupled through the joints (no indeterminacy); other groups are left as solved.
void redistribute(const std::vector<int>& idx, const std::vector<Vector3d>& p, const Vector3d& n, const Vector3d& t1,
                  const Vector3d& t2, std::vector<double>& N, std::vector<Eigen::Vector2d>& T) {
  const int m = int(idx.size());
  if (m < 2) return;
  Vector3d c = Vector3d::Zero();
  for (int k = 0; k < m; ++k) c += p[idx[k]] / m;
  MatrixXd E(3, m);
  double hmin = 1e300, hmax = -1e300, scale = 0;
  for (int k = 0; k < m; ++k) {
    const Vector3d r = p[idx[k]] - c;
    E(0, k) = 1.0; E(1, k) = r.dot(t1); E(2, k) = r.dot(t2);
    hmin = std::min(hmin, r.dot(n)); hmax = std::max(hmax, r.dot(n));
    scale = std::max(scale, r.norm());
  }
  if (!(scale > 0)) return;
  if (m == 4) {  // one redundant normal direction (non-collinear quadrilateral)
    Eigen::JacobiSVD<MatrixXd> svd(E, Eigen::ComputeFullV);
    const auto& sv = svd.singularValues();
    if (sv[2] > 1e-6 * sv[0]) {
      const VectorXd v = svd.matrixV().col(3);
      // max over s of min_k (N_k + s v_k): at an intersection of two of the lines
      double best = -1e300, sbest = 0;
      for (int a = 0; a < m; ++a)
        for (int b = a + 1; b < m; ++b) {
          if (std::abs(v[a] - v[b]) < 1e-12) continue;
          const double s = (N[idx[b]] - N[idx[a]]) / (v[a] - v[b]);
          double f = 1e300;
          for (int k = 0; k < m; ++k) f = std::min(f, N[idx[k]] + s * v[k]);
          if (f > best) { best = f; sbest = s; }
        }
      for (int k = 0; k < m; ++k) N[idx[k]] += sbest * v[k];
    }
  }
  if (hmax - hmin > 1e-6 * std::max(scale, 1.0)) return;  // not coplanar: tangential forces left as solved
  double Ns = 0;
  Vector3d cop = Vector3d::Zero();
  for (int k = 0; k < m; ++k) {
    if (N[idx[k]] < 0) return;  // a pulling point: the group is being released, leave it to the mode logic
    Ns += N[idx[k]];
    cop += N[idx[k]] * p[idx[k]];
  }
  if (!(Ns > 0)) return;
  cop /= Ns;
  Vector3d F = Vector3d::Zero();
  double tors = 0, J2 = 0;
  std::vector<Vector3d> rho(m);
  for (int k = 0; k < m; ++k) {
    const Vector3d r = p[idx[k]] - cop;
    rho[k] = r - n * n.dot(r);
    const Vector3d f = T[idx[k]][0] * t1 + T[idx[k]][1] * t2;
    F += f;
    tors += n.dot(rho[k].cross(f));
    J2 += N[idx[k]] * rho[k].squaredNorm();
  }
  if (!(J2 > 1e-12 * Ns * scale * scale)) return;  // the load sits at one point: no torsion arm
  const Vector3d a = F / Ns;
  const double b = tors / J2;
  for (int k = 0; k < m; ++k) {
    const Vector3d f = N[idx[k]] * (a + b * n.cross(rho[k]));
    T[idx[k]] = Eigen::Vector2d(f.dot(t1), f.dot(t2));
  }
}
}  // namespace

std::vector<char> HybridPlant::sticking_groups(const std::vector<Mode>& modes) const {
  const int nc = num_contacts();
  std::vector<char> out(nc, 0);
  for (int i = 0; i < nc; ++i) {
    if (modes[i] != Mode::Stick || !enabled_[i] || model_.spec().contacts[i].bilateral) continue;
    bool mixed = false;  // a slipping point on the same body couples its normal force to a tangential one
    for (int j = 0; j < nc; ++j) mixed = mixed || (cbody_[j] == cbody_[i] && enabled_[j] && modes[j] == Mode::Slip);
    out[i] = !mixed;
  }
  return out;
}

void HybridPlant::redistribute_groups(const std::vector<Vector3d>& p, const std::vector<Vector3d>& n,
                                      const std::vector<Vector3d>& t1, const std::vector<Vector3d>& t2,
                                      const std::vector<char>& sticking, std::vector<double>& N,
                                      std::vector<Eigen::Vector2d>& T) const {
  const int nc = num_contacts();
  std::vector<char> done(nc, 0);
  for (int i = 0; i < nc; ++i) {
    if (done[i] || !sticking[i]) continue;
    std::vector<int> idx;
    bool ok = true;
    for (int j = i; j < nc; ++j)
      if (cbody_[j] == cbody_[i] && !done[j] && sticking[j]) {
        done[j] = 1;
        idx.push_back(j);
        ok = ok && (n[j] - n[i]).norm() < 1e-12 && crad_[j] == crad_[i];
      }
    if (ok) redistribute(idx, p, n[i], t1[i], t2[i], N, T);
  }
}

// ---------------------------------------------------------------------------------------------- dynamics
// Constrained dynamics for the given modes (A.1)-(A.2), generalised:
//   D qdd + h = B tau + Q_ext + F^T lambda,     A qdd + Adot u = -2 w (A u) - w^2 phi   (Baumgarte)
// with one row per constrained direction: stick rows n, t1 (, t2); slip row n whose force direction is
// n - mu s (Coulomb friction opposing the sliding direction s); loop rows e_k (p_a - p_b).
Dynamics HybridPlant::solve(double t, const std::vector<Mode>& modes) {
  const int nu = model_.nu(), nc = num_contacts();
  const bool planar = model_.planar();
  Dynamics d;
  VectorXd rhs = model_.actuation(tau_) + model_.spring_force() - model_.bias();
  for (const ExternalForce& e : ext_) {
    const Vector3d F = e.force + e.rate * (t - e.t0);
    rhs += model_.station_jacobian(e.body, e.point).transpose() * F;
  }
  VectorXd Jdotu;
  model_.stations(cbody_, cpos_, d.J, Jdotu, d.pos, d.vel);
  d.lambda_n.assign(nc, 0.0);
  d.lambda_t.assign(nc, Eigen::Vector2d::Zero());
  d.force.assign(nc, Vector3d::Zero());
  d.gap.assign(nc, 0.0); d.v_n.assign(nc, 0.0); d.a_n.assign(nc, 0.0); d.delassus_n.assign(nc, 1.0);
  d.v_t.assign(nc, Vector3d::Zero());
  d.n.resize(nc); d.t1.resize(nc); d.t2.resize(nc); d.patch.assign(nc, 0);
  const int ntan = planar ? 1 : 2;
  const double w = opt_.baumgarte_omega;

  // Rows.
  std::vector<Eigen::RowVectorXd> Arows, Frows;
  std::vector<double> b;
  std::vector<std::pair<int, int>> owner;  // (contact, 0 normal / 1,2 tangents); contact -1 for loops
  for (int i = 0; i < nc; ++i) {
    const Vector3d p = d.pos.segment<3>(3 * i), v = d.vel.segment<3>(3 * i);
    const Mode m = modes[i];
    int patch = (m == Mode::Stick) ? cs_[i].patch : terrain_.patch_at(p[0], p[1]);
    d.patch[i] = patch;
    terrain_.frame(patch, planar, d.n[i], d.t1[i], d.t2[i]);
    d.gap[i] = (terrain_.gap(patch, planar, p) - crad_[i]);
    d.v_n[i] = d.n[i].dot(v);
    d.v_t[i] = v - d.n[i] * d.v_n[i];
    if (!enabled_[i] || m == Mode::Free) continue;
    const auto Ji = d.J.middleRows(3 * i, 3);
    const auto ai = Jdotu.segment<3>(3 * i);
    const double mu = terrain_.mu(patch);
    if (m == Mode::Stick) {
      const Vector3d dirs[3] = {d.n[i], d.t1[i], d.t2[i]};
      for (int k = 0; k <= ntan; ++k) {
        const Vector3d& e = dirs[k];
        Eigen::RowVectorXd r = e.transpose() * Ji;
        Arows.push_back(r); Frows.push_back(r);
        b.push_back(-e.dot(ai) - 2 * w * e.dot(v) - w * w * e.dot(p - cs_[i].anchor));
        owner.emplace_back(i, k);
      }
    } else {  // slip
      const Vector3d& e = d.n[i];
      Arows.push_back(e.transpose() * Ji);
      Frows.push_back((e - mu * cs_[i].slip_dir).transpose() * Ji);
      b.push_back(-e.dot(ai) - 2 * w * e.dot(v) - w * w * d.gap[i]);
      owner.emplace_back(i, 0);
    }
  }
  if (!lbody_.empty()) {
    MatrixXd JL; VectorXd bL, pL, vL;
    model_.stations(lbody_, lpos_, JL, bL, pL, vL);
    for (size_t l = 0; l < lbody_.size() / 2; ++l) {
      const int a0 = int(6 * l), b0 = a0 + 3;
      if (llen_[l] > 0) {
        // Distance loop (massless rod): phi = |d| - L, d = p_a - p_b, e = d / |d|. Row e^T (J_a - J_b);
        // phi_dd = e . (a_a - a_b) + (|v|^2 - (e . v)^2) / |d| with v = v_a - v_b.
        const Vector3d dv = pL.segment<3>(a0) - pL.segment<3>(b0), vv = vL.segment<3>(a0) - vL.segment<3>(b0);
        const double dn = dv.norm();
        if (!(dn > 0)) throw std::runtime_error("distance loop: the two points coincide");
        const Vector3d e = dv / dn;
        const double ev = e.dot(vv);
        Eigen::RowVectorXd r = e.transpose() * (JL.middleRows(a0, 3) - JL.middleRows(b0, 3));
        Arows.push_back(r); Frows.push_back(r);
        b.push_back(-e.dot(bL.segment<3>(a0) - bL.segment<3>(b0)) - (vv.squaredNorm() - ev * ev) / dn -
                    2 * w * ev - w * w * (dn - llen_[l]));
        owner.emplace_back(-1, 0);
        continue;
      }
      for (int k = 0; k < 3; ++k) {
        if (planar && k == 1) continue;  // y rows vanish identically for planar models
        const int ra = a0 + k, rb = b0 + k;
        Eigen::RowVectorXd r = JL.row(ra) - JL.row(rb);
        Arows.push_back(r); Frows.push_back(r);
        b.push_back(-(bL[ra] - bL[rb]) - 2 * w * (vL[ra] - vL[rb]) - w * w * (pL[ra] - pL[rb]));
        owner.emplace_back(-1, k);
      }
    }
  }
  const int m = int(Arows.size());
  MatrixXd Bm(nu, 1 + m);  // [rhs, F^T]: one pass of D^-1 for the free accelerations and the force columns
  Bm.col(0) = rhs;
  for (int r = 0; r < m; ++r) Bm.col(1 + r) = Frows[r].transpose();
  const MatrixXd X = model_.solve_mass(Bm);
  VectorXd u0 = X.col(0);
  if (m == 0) {
    d.udot = u0;
  } else {
    MatrixXd A(m, nu);
    VectorXd bb(m);
    for (int r = 0; r < m; ++r) { A.row(r) = Arows[r]; bb[r] = b[r]; }
    MatrixXd MinvFt = X.rightCols(m);
    MatrixXd Del = A * MinvFt;
    // Complete orthogonal decomposition: minimum-norm multipliers when rows are redundant.
    VectorXd lam = Del.completeOrthogonalDecomposition().solve(bb - A * u0);
    d.udot = u0 + MinvFt * lam;
    for (int r = 0; r < m; ++r) {
      const int i = owner[r].first, k = owner[r].second;
      if (i < 0) continue;
      if (k == 0 && modes[i] == Mode::Slip) d.delassus_n[i] = Del(r, r);
      if (k == 0) d.lambda_n[i] = lam[r];
      else d.lambda_t[i][k - 1] = lam[r];
    }
    std::vector<Vector3d> pc(nc);
    for (int i = 0; i < nc; ++i) pc[i] = d.pos.segment<3>(3 * i);
    redistribute_groups(pc, d.n, d.t1, d.t2, sticking_groups(modes), d.lambda_n, d.lambda_t);
    for (int i = 0; i < nc; ++i) {
      if (modes[i] == Mode::Stick)
        d.force[i] = d.lambda_n[i] * d.n[i] + d.lambda_t[i][0] * d.t1[i] + d.lambda_t[i][1] * d.t2[i];
      else if (modes[i] == Mode::Slip) {
        const double mu = terrain_.mu(d.patch[i]);
        d.force[i] = d.lambda_n[i] * (d.n[i] - mu * cs_[i].slip_dir);
        d.lambda_t[i][0] = d.force[i].dot(d.t1[i]);
        d.lambda_t[i][1] = d.force[i].dot(d.t2[i]);
      }
    }
  }
  d.a_t.assign(nc, Vector3d::Zero());
  for (int i = 0; i < nc; ++i) {
    const Vector3d a = d.J.middleRows(3 * i, 3) * d.udot + Jdotu.segment<3>(3 * i);
    d.a_n[i] = d.n[i].dot(a);
    d.a_t[i] = a - d.n[i] * d.a_n[i];
  }
  return d;
}

Dynamics HybridPlant::dynamics() {
  load(t_, x_.data());
  return solve(t_, modes());
}

int HybridPlant::rhs(double t, const double* x, double* xdot) {
  try {
    ++nrhs_;
    load(t, x);
    Dynamics d = solve(t, modes());
    const int nq = model_.nq(), nu = model_.nu();
    Eigen::Map<VectorXd>(xdot, nq) = model_.qdot(model_.u());
    Eigen::Map<VectorXd>(xdot + nq, nu) = d.udot;
    if (!d.udot.allFinite()) { cb_error_ = "non-finite accelerations"; return 1; }
    return 0;
  } catch (const std::exception& e) {
    cb_error_ = e.what();
    return -1;
  }
}

void HybridPlant::cvode_message(int code, const char* function, const char* msg) {
  std::string m = std::string(function ? function : "CVODE") + ": " + (msg ? msg : "");
  if (code < 0) {
    cb_error_ = cb_error_.empty() ? m : cb_error_ + "; " + m;
    return;
  }
  if (n_warnings_++ < 10) log(t_, "warning", -1, 0, m);
}

VectorXd HybridPlant::eval_rhs(int n) {
  VectorXd xdot(x_.size());
  for (int k = 0; k < n; ++k)
    if (rhs(t_, x_.data(), xdot.data()) != 0) throw std::runtime_error("rhs failed: " + cb_error_);
  load(t_, x_.data());
  return xdot;
}

int HybridPlant::roots(double t, const double* x, double* g) {
  try {
    load(t, x);
    Dynamics d = solve(t, modes());
    for (int i = 0; i < num_contacts(); ++i) {
      double ga = 1.0, gb = 1.0;
      const ContactState& c = cs_[i];
      const bool bil = model_.spec().contacts[i].bilateral;
      if (enabled_[i] && !bil) {
        const double mu = terrain_.mu(d.patch[i]);
        switch (c.mode) {
          case Mode::Free:
            // touchdown: gap below the level it left at, with a hysteresis kHysteresis so that the guard never
            // starts at exactly zero (CVODE would take the sign of its first move as reference and miss a
            // point that sinks at once); apex (while rising): v_n; disarmed: -gap (re-arm when it comes out)
            ga = !c.armed ? -d.gap[i] : d.gap[i] - c.gap_ref + kHysteresis;
            gb = (c.armed && c.rising) ? d.v_n[i] : 1.0;
            if (!c.armed && model_.spec().contacts[i].ignore_scuffing) {
              // re-arm when it passes the stance point along the walking direction t1
              for (int j = 0; j < num_contacts(); ++j)
                if (cs_[j].mode == Mode::Stick) {
                  ga = -d.t1[j].dot(d.pos.segment<3>(3 * i) - d.pos.segment<3>(3 * j));
                  break;
                }
            }
            break;
          case Mode::Stick:
            ga = d.lambda_n[i] / weight_;                                  // lift-off
            gb = (mu * d.lambda_n[i] - d.lambda_t[i].norm()) / weight_;    // friction ratio reaches mu
            if (c.jammed) gb = -gb;                                        // jammed: back inside the cone
            break;
          case Mode::Slip:
            // lift-off, or the slipping contact losing consistency (Painleve: the normal Delassus term -> 0)
            // or the normal force running away (dynamic jam: lambda_n reaching 10 m g)
            ga = std::min({d.lambda_n[i] / weight_, d.delassus_n[i] * model_.total_mass() - 1e-3,
                           1.0 - d.lambda_n[i] / (10.0 * weight_)});
            gb = d.v_t[i].dot(c.slip_dir);                                 // sliding speed reaches zero
            break;
        }
      }
      g[2 * i] = ga;
      g[2 * i + 1] = gb;
    }
    return 0;
  } catch (const std::exception& e) {
    cb_error_ = e.what();
    return -1;
  }
}

// ---------------------------------------------------------------------------------------------- modes
// Unilateral consistency of the continuous phase: no pulling normal force, tangential force inside the
// cone, and a touching free point that is pressed into the terrain becomes a contact.
void HybridPlant::settle(double t, const std::vector<int>& not_resting) {
  const int nc = num_contacts();
  for (int it = 0; it < 4 * nc + 8; ++it) {
    load(t, x_.data());
    Dynamics d = solve(t, modes());
    const double ftol = 1e-9 * weight_;
    int worst = -1; double wv = 0;
    for (int i = 0; i < nc; ++i)  // 1. pulling contacts are released, most negative first
      if (cs_[i].mode != Mode::Free && !model_.spec().contacts[i].bilateral && d.lambda_n[i] < -ftol && d.lambda_n[i] < wv) {
        worst = i; wv = d.lambda_n[i];
      }
    if (worst >= 0) {
      cs_[worst].mode = Mode::Free;
      cs_[worst].armed = true;
      cs_[worst].rising = true;
      cs_[worst].gap_ref = d.gap[worst];
      log(t, "liftoff", worst, wv, "pulling contact force released");
      continue;
    }
    wv = 0;
    for (int i = 0; i < nc; ++i) {  // 2. sticking outside the cone -> slip
      if (cs_[i].mode != Mode::Stick || model_.spec().contacts[i].bilateral || cs_[i].jammed) continue;
      const double ex = d.lambda_t[i].norm() - terrain_.mu(d.patch[i]) * d.lambda_n[i];
      if (ex > ftol && ex > wv) { worst = i; wv = ex; }
    }
    if (worst >= 0) {
      if (start_slip(t, worst, d, "sticking force outside the friction cone")) continue;
      return;  // held in stick (no consistent slip direction): logged
    }
    for (int i = 0; i < nc; ++i) {  // 3. touching, at rest along n and pressed in -> contact
      if (cs_[i].mode != Mode::Free || !enabled_[i] || !cs_[i].armed || cs_[i].rising) continue;
      if (std::find(not_resting.begin(), not_resting.end(), i) != not_resting.end()) continue;  // at its apex
      if (std::abs(d.gap[i]) <= opt_.gap_tol && std::abs(d.v_n[i]) <= opt_.vel_tol && d.a_n[i] < -1e-9) {
        worst = i;
        break;
      }
    }
    if (worst >= 0) {
      const int i = worst;
      if (d.v_t[i].norm() <= opt_.vel_tol) {
        stick_at(i, d);
      } else {
        cs_[i].mode = Mode::Slip;
        cs_[i].slip_dir = d.v_t[i].normalized();
      }
      log(t, "contact", i, d.a_n[i], std::string("resting contact starts as ") + mode_name(cs_[i].mode));
      continue;
    }
    return;
  }
  log(t, "warning", -1, 0, "mode consistency did not converge; modes kept as they are");
}

bool HybridPlant::start_slip(double t, int i, const Dynamics& d, const char* why) {
  const Vector3d ft = d.lambda_t[i][0] * d.t1[i] + d.lambda_t[i][1] * d.t2[i];
  const Vector3d s0 = ft.norm() > 0 ? Vector3d(-ft.normalized()) : d.t1[i];
  const double ratio = d.lambda_t[i].norm() / std::max(d.lambda_n[i], 1e-300);
  for (double sign : {1.0, -1.0}) {
    cs_[i].mode = Mode::Slip;
    cs_[i].slip_dir = sign * s0;
    load(t, x_.data());
    Dynamics ds = solve(t, modes());
    // consistent: the point accelerates along s (or already slides along it) and is still pressed
    // and the slipping normal problem is well posed (positive Delassus term: no Painleve paradox)
    if (ds.lambda_n[i] >= 0 && ds.delassus_n[i] * model_.total_mass() > 2e-3 &&
        (ds.a_t[i].dot(cs_[i].slip_dir) >= 0 || ds.v_t[i].dot(cs_[i].slip_dir) > 0)) {
      log(t, "stick_to_slip", i, ratio, sign > 0 ? why : std::string(why) + "; slips against -lambda_t");
      return true;
    }
  }
  stick_at(i, d);
  cs_[i].jammed = true;
  log(t, "jam", i, ratio, "no consistent slip direction at the friction limit (Painleve); held in stick until "
                          "the friction ratio is inside the cone again");
  return false;
}

// ---------------------------------------------------------------------------------------------- impacts
// (A.3) generalised: with D = D(q^-) and the rows A of the constrained directions of the set S,
//   [ D  -F^T ] [ u^+ ]   [ D u^-  ]
//   [ A   0   ] [ P   ] = [ v^+_S  ]       v^+ = -e v^-_n on normal rows, 0 on tangential rows,
// solved as (A D^-1 F^T) P = v^+ - A u^-,  u^+ = u^- + D^-1 F^T P.  S starts with the impacting points and the
// points in contact (unless they are released by assumption (iv)); then, one change at a time:
//   pulling impulse P_n < 0 -> release the point; sticking impulse outside the cone |P_t| > mu P_n -> slipping
//   impact (P_t = -mu P_n s, s = -P_t/|P_t|); a touching point left out that would penetrate -> add it.
ImpactResult HybridPlant::impact_map(const VectorXd& q, const VectorXd& u, const std::vector<int>& impacting,
                                     const std::vector<Mode>& pre, const std::vector<double>& e_eff) {
  const int nc = num_contacts(), nu = model_.nu();
  const bool planar = model_.planar();
  const int ntan = planar ? 1 : 2;
  model_.set_state(q, u);
  const MatrixXd M = model_.mass_matrix();
  Eigen::LLT<MatrixXd> llt(M);
  MatrixXd J; VectorXd Jdotu, pos, vel;
  model_.stations(cbody_, cpos_, J, Jdotu, pos, vel);
  std::vector<Vector3d> n(nc), t1(nc), t2(nc);
  std::vector<double> gap(nc), mu(nc), vn(nc);
  for (int i = 0; i < nc; ++i) {
    const Vector3d p = pos.segment<3>(3 * i);
    int patch = (pre[i] == Mode::Stick) ? cs_[i].patch : terrain_.patch_at(p[0], p[1]);
    terrain_.frame(patch, planar, n[i], t1[i], t2[i]);
    gap[i] = (terrain_.gap(patch, planar, p) - crad_[i]);
    mu[i] = terrain_.mu(patch);
    vn[i] = n[i].dot(vel.segment<3>(3 * i));
  }
  std::vector<char> inS(nc, 0), isImp(nc, 0);
  std::vector<Mode> im(nc, Mode::Free);
  std::vector<Vector3d> sdir(nc, Vector3d::Zero());
  std::vector<int> readded(nc, 0);
  for (int i : impacting) { inS[i] = 1; isImp[i] = 1; im[i] = Mode::Stick; }
  for (int i = 0; i < nc; ++i) {
    if (!enabled_[i] || isImp[i]) continue;
    const ContactSpec& c = model_.spec().contacts[i];
    if (c.bilateral || (pre[i] != Mode::Free && !c.release_on_impact)) { inS[i] = 1; im[i] = Mode::Stick; }
  }
  ImpactResult R;
  R.impulse.assign(nc, Vector3d::Zero());
  VectorXd up = u;
  MatrixXd JL; VectorXd bL, pL, vL;
  if (!lbody_.empty()) model_.stations(lbody_, lpos_, JL, bL, pL, vL);
  for (int it = 0; it < 4 * nc + 8; ++it) {
    R.iterations = it + 1;
    std::vector<Eigen::RowVectorXd> Ar, Fr;
    std::vector<double> tgt;
    std::vector<std::pair<int, int>> owner;
    for (int i = 0; i < nc; ++i) {
      if (!inS[i]) continue;
      const auto Ji = J.middleRows(3 * i, 3);
      const double target_n = isImp[i] ? -std::max(e_eff[i], 0.0) * vn[i] : 0.0;
      if (im[i] == Mode::Stick) {
        const Vector3d dirs[3] = {n[i], t1[i], t2[i]};
        for (int k = 0; k <= ntan; ++k) {
          Eigen::RowVectorXd r = dirs[k].transpose() * Ji;
          Ar.push_back(r); Fr.push_back(r);
          tgt.push_back(k == 0 ? target_n : 0.0);
          owner.emplace_back(i, k);
        }
      } else {
        Ar.push_back(n[i].transpose() * Ji);
        Fr.push_back((n[i] - mu[i] * sdir[i]).transpose() * Ji);
        tgt.push_back(target_n);
        owner.emplace_back(i, 0);
      }
    }
    for (size_t l = 0; l < lbody_.size() / 2; ++l)
      for (int k = 0; k < 3; ++k) {
        if (planar && k == 1) continue;
        Eigen::RowVectorXd r = JL.row(int(6 * l) + k) - JL.row(int(6 * l) + 3 + k);
        Ar.push_back(r); Fr.push_back(r); tgt.push_back(0.0); owner.emplace_back(-1, k);
      }
    const int m = int(Ar.size());
    std::vector<double> Pn(nc, 0.0);
    std::vector<Eigen::Vector2d> Pt(nc, Eigen::Vector2d::Zero());
    up = u;
    if (m > 0) {
      MatrixXd A(m, nu), F(m, nu);
      VectorXd bb(m);
      for (int r = 0; r < m; ++r) { A.row(r) = Ar[r]; F.row(r) = Fr[r]; bb[r] = tgt[r]; }
      MatrixXd MinvFt = llt.solve(F.transpose());
      VectorXd P = (A * MinvFt).completeOrthogonalDecomposition().solve(bb - A * u);
      up = u + MinvFt * P;
      for (int r = 0; r < m; ++r) {
        const int i = owner[r].first, k = owner[r].second;
        if (i < 0) continue;
        if (k == 0) Pn[i] = P[r]; else Pt[i][k - 1] = P[r];
      }
      std::vector<Vector3d> pc(nc);
      std::vector<Mode> gm(nc, Mode::Free);
      for (int i = 0; i < nc; ++i) {
        pc[i] = pos.segment<3>(3 * i);
        if (inS[i]) gm[i] = im[i];
      }
      redistribute_groups(pc, n, t1, t2, sticking_groups(gm), Pn, Pt);
    }
    double scale = 1e-300;
    for (int i = 0; i < nc; ++i) scale = std::max(scale, std::abs(Pn[i]));
    const double tol = 1e-10 * scale;
    // Pulling impulses: release the most negative point that is not impacting; an impacting (approaching)
    // point is never released (it would sink): it tries a slipping impact, then a frictionless one.
    int worst = -1; double wv = 0;
    for (int i = 0; i < nc; ++i)
      if (inS[i] && !isImp[i] && !model_.spec().contacts[i].bilateral && !(e_eff[i] < 0) && Pn[i] < -tol &&
          Pn[i] < wv) {
        worst = i; wv = Pn[i];
      }
    if (worst < 0)
      for (int i = 0; i < nc; ++i)
        if (inS[i] && isImp[i] && !(e_eff[i] < 0) && Pn[i] < -tol && Pn[i] < wv) {  // (Zeno points are kept)
          worst = i; wv = Pn[i];
        }
    if (worst >= 0 && isImp[worst] && im[worst] == Mode::Slip && sdir[worst].norm() > 0) {
      sdir[worst].setZero();  // frictionless impact: the impulse is along n only, P_n > 0
      continue;
    }
    if (worst >= 0 && isImp[worst] && im[worst] == Mode::Slip) worst = -1;  // frictionless and still pulling:
                                                                            // keep this solution (not expected)
    if (worst >= 0 && isImp[worst] && e_eff[worst] > -2 && im[worst] == Mode::Stick && Pt[worst].norm() > 0) {
      // an approaching point whose sticking impulse would pull: try the slipping impact first
      const Vector3d ft = Pt[worst][0] * t1[worst] + Pt[worst][1] * t2[worst];
      im[worst] = Mode::Slip;
      sdir[worst] = -ft.normalized();
      continue;
    }
    if (worst >= 0) {  // pulling impulse: release and solve again
      inS[worst] = 0; im[worst] = Mode::Free;
      R.released.push_back(worst);
      continue;
    }
    wv = 0;
    for (int i = 0; i < nc; ++i) {
      if (!inS[i] || im[i] != Mode::Stick || model_.spec().contacts[i].bilateral) continue;
      if (isImp[i] && e_eff[i] <= -2) continue;  // Painleve resolution: sticking impact forced
      const double ex = Pt[i].norm() - mu[i] * Pn[i];
      if (ex > tol && ex > wv) { worst = i; wv = ex; }
    }
    if (worst >= 0) {  // impulse outside the cone: slipping impact on the cone boundary
      const Vector3d ft = Pt[worst][0] * t1[worst] + Pt[worst][1] * t2[worst];
      im[worst] = Mode::Slip;
      sdir[worst] = -ft.normalized();
      continue;
    }
    for (int i = 0; i < nc; ++i) {  // a touching point left out must not penetrate
      if (inS[i] || !enabled_[i] || !cs_[i].armed || model_.spec().contacts[i].release_on_impact) continue;
      // A point released for a pulling impulse may be driven into the terrain by the releases that followed
      // (several points on one body: a sole's corners); it is taken back, at most twice (no cycling).
      const auto rel = std::find(R.released.begin(), R.released.end(), i);
      if (rel != R.released.end() && readded[i] >= 2) continue;
      const double vnp = n[i].dot(J.middleRows(3 * i, 3) * up);
      if (std::abs(gap[i]) <= opt_.gap_tol && vnp < -opt_.vel_tol) {
        worst = i;
        if (rel != R.released.end()) { R.released.erase(rel); ++readded[i]; }
        break;
      }
    }
    if (worst >= 0) { inS[worst] = 1; im[worst] = Mode::Stick; continue; }
    // Converged: impulses and post-impact modes.
    R.u_plus = up;
    R.impact_mode = im;
    R.post_mode.assign(nc, Mode::Free);
    for (int i = 0; i < nc; ++i) {
      if (!inS[i]) continue;
      R.impulse[i] = (im[i] == Mode::Stick) ? Vector3d(Pn[i] * n[i] + Pt[i][0] * t1[i] + Pt[i][1] * t2[i])
                                            : Vector3d(Pn[i] * (n[i] - mu[i] * sdir[i]));
      const Vector3d vp = J.middleRows(3 * i, 3) * up;
      const double vnp = n[i].dot(vp);
      if (isImp[i] && e_eff[i] > 0 && vnp > opt_.vel_tol) { R.post_mode[i] = Mode::Free; continue; }  // rebound
      const Vector3d vt = vp - n[i] * vnp;
      R.post_mode[i] = (im[i] == Mode::Slip && vt.norm() > opt_.vel_tol) ? Mode::Slip : Mode::Stick;
    }
    return R;
  }
  throw std::runtime_error("impact map: the contact set did not converge");
}

void HybridPlant::apply_impact(double t, const std::vector<int>& touching, const std::vector<int>& forced) {
  const int nc = num_contacts();
  load(t, x_.data());
  const VectorXd q = model_.q(), u = model_.u();
  std::vector<double> e(nc, 0.0);
  bool zeno = false;
  MatrixXd J; VectorXd Jdotu, pos, vel;
  model_.stations(cbody_, cpos_, J, Jdotu, pos, vel);
  for (int i : touching) {
    ContactState& c = cs_[i];
    const Vector3d p = pos.segment<3>(3 * i);
    c.patch = terrain_.patch_at(p[0], p[1]);
    Vector3d n, t1, t2;
    terrain_.frame(c.patch, model_.planar(), n, t1, t2);
    const double vn = n.dot(vel.segment<3>(3 * i));
    log(t, "touchdown", i, -vn);
    // Zeno: an impact slower than zeno_speed, or too many impacts of this point in zeno_window, is made
    // plastic, so the chattering sequence ends in sustained contact instead of an infinite series.
    c.impact_times.push_back(t);
    while (!c.impact_times.empty() && c.impact_times.front() < t - opt_.zeno_window) c.impact_times.pop_front();
    e[i] = model_.spec().contacts[i].restitution;
    const bool slow = -vn < opt_.zeno_speed && e[i] > 0;
    if (slow || int(c.impact_times.size()) >= opt_.zeno_count) {
      std::ostringstream s;
      s << "chattering contact: impact speed " << -vn << " m/s, " << c.impact_times.size()
        << " impacts in the window; sustained contact from here";
      log(t, "zeno", i, -vn, s.str());
      e[i] = -1;  // plastic, and kept in contact by the impact map
      zeno = true;
    }
  }
  // A chattering sequence (possibly rocking between several points): the points already in contact are
  // kept too, so the sequence ends in sustained multi-point contact instead of alternating releases.
  if (zeno)
    for (int i = 0; i < nc; ++i)
      if (cs_[i].mode != Mode::Free) e[i] = -1;
  for (int i : forced) e[i] = -2;  // sticking impact without the cone check (Painleve resolution)
  const double T_minus = model_.kinetic_energy();
  ImpactResult R = impact_map(q, u, touching, modes(), e);
  ++impacts_;
  x_.tail(model_.nu()) = R.u_plus;
  load(t, x_.data());
  impact_energy_.push_back({t, T_minus, model_.kinetic_energy()});
  model_.stations(cbody_, cpos_, J, Jdotu, pos, vel);
  for (int i = 0; i < nc; ++i) {
    const bool was = cs_[i].mode != Mode::Free;
    if (R.impact_mode[i] != Mode::Free) log(t, "impact", i, R.impulse[i].norm(), std::string("impulse mode ") + mode_name(R.impact_mode[i]));
    if (std::find(R.released.begin(), R.released.end(), i) != R.released.end())
      log(t, "release", i, 0, "pulling impulse: released");
    const Mode pm = R.post_mode[i];
    if (pm == Mode::Stick) {
      stick_at(i, Dynamics());
    } else if (pm == Mode::Slip) {
      Vector3d n, t1, t2;
      terrain_.frame(cs_[i].patch, model_.planar(), n, t1, t2);
      const Vector3d v = vel.segment<3>(3 * i);
      cs_[i].mode = Mode::Slip;
      cs_[i].slip_dir = (v - n * n.dot(v)).normalized();
    } else {
      if (was && !model_.spec().contacts[i].bilateral) {
        Vector3d n, t1, t2;
        terrain_.frame(cs_[i].patch, model_.planar(), n, t1, t2);
        const double vnp = n.dot(vel.segment<3>(3 * i));
        cs_[i].mode = Mode::Free;
        // Released while moving into the terrain (assumption (iv)): disarm until it comes out again.
        cs_[i].armed = vnp >= -opt_.vel_tol && !model_.spec().contacts[i].ignore_scuffing;
        cs_[i].rising = cs_[i].armed;
        cs_[i].gap_ref = (terrain_.gap(cs_[i].patch, model_.planar(), pos.segment<3>(3 * i)) - crad_[i]);
        if (!cs_[i].armed)
          log(t, "disarm", i, vnp, model_.spec().contacts[i].ignore_scuffing
                                       ? "released; terrain ignored until it passes the stance point"
                                       : "released point moves into the terrain; ignored until it leaves");
        else log(t, "liftoff", i, vnp, "released by the impact");
      }
      if (std::find(touching.begin(), touching.end(), i) != touching.end()) {  // rebound
        cs_[i].mode = Mode::Free;
        cs_[i].armed = true;
        cs_[i].rising = true;
        cs_[i].gap_ref = (terrain_.gap(cs_[i].patch, model_.planar(), pos.segment<3>(3 * i)) - crad_[i]);
      }
    }
  }
}

bool HybridPlant::handle_roots(double t, const int* found, bool defer_settle) {
  load(t, x_.data());
  Dynamics d = solve(t, modes());
  std::vector<int> touching, apex, forced;
  for (int i = 0; i < num_contacts(); ++i) {
    const bool ra = found[2 * i] != 0, rb = found[2 * i + 1] != 0;
    if (!ra && !rb) continue;
    ContactState& c = cs_[i];
    switch (c.mode) {
      case Mode::Free:
        if (!c.armed) {
          c.armed = true;
          c.rising = !model_.spec().contacts[i].ignore_scuffing;
          c.gap_ref = model_.spec().contacts[i].ignore_scuffing ? std::min(0.0, d.gap[i]) : 0.0;
          log(t, "rearm", i, d.gap[i]);
          break;
        }
        if (rb && !ra && c.rising) {  // apex
          c.rising = false;
          apex.push_back(i);
          if (d.gap[i] - c.gap_ref <= kHysteresis) {
            // The flight is below the integrator's resolution (the apex is not above the surface): the end of a
            // chattering sequence. Sustained contact from here.
            stick_at(i, d);
            log(t, "zeno", i, d.gap[i], "apex not above the terrain; sustained contact from here");
          }
          break;
        }
        if (d.gap[i] < -1e3 * opt_.gap_tol - 1e-6) {  // jumped inside (patch edge crossed from the side)
          c.armed = false;
          log(t, "disarm", i, d.gap[i], "entered the terrain through a patch edge");
          break;
        }
        if (d.v_n[i] >= 0) break;  // not approaching: a spurious crossing right after a rebound, no impact
        touching.push_back(i);
        break;
      case Mode::Stick:
        if (ra) {
          c.mode = Mode::Free; c.armed = true; c.rising = true; c.gap_ref = d.gap[i];
          log(t, "liftoff", i, d.lambda_n[i]);
        }
        else if (c.jammed) {
          c.jammed = false;
          log(t, "unjam", i, d.lambda_t[i].norm() / std::max(d.lambda_n[i], 1e-300), "back inside the friction cone");
        } else {
          start_slip(t, i, d, "friction ratio reached mu");
        }
        break;
      case Mode::Slip:
        if (ra && (d.delassus_n[i] * model_.total_mass() <= 2e-3 || d.lambda_n[i] < -1e3 * weight_ ||
                   d.lambda_n[i] > 5.0 * weight_)) {
          // lambda_n went through a pole, not a zero: the slipping contact has become inconsistent (Painleve
          // paradox, n.J D^-1 J^T (n - mu s) -> 0). Resolved by an impact (tangential impulse) at this point.
          log(t, "painleve", i, d.lambda_n[i], "inconsistent slipping contact resolved by a sticking impact");
          c.mode = Mode::Free;
          touching.push_back(i);
          forced.push_back(i);
          break;
        }
        if (ra) {
          c.mode = Mode::Free; c.armed = true; c.rising = true; c.gap_ref = d.gap[i];
          log(t, "liftoff", i, d.lambda_n[i]);
        }
        else { stick_at(i, d); log(t, "slip_to_stick", i, d.v_t[i].norm()); }
        break;
    }
  }
  if (!touching.empty()) {
    // Simultaneous impacts: every other armed free point touching and approaching joins the impact.
    for (int i = 0; i < num_contacts(); ++i)
      if (cs_[i].mode == Mode::Free && cs_[i].armed && enabled_[i] &&
          std::find(touching.begin(), touching.end(), i) == touching.end() &&
          std::abs(d.gap[i]) <= opt_.gap_tol && d.v_n[i] < 0)
        touching.push_back(i);
    apply_impact(t, touching, forced);
    if (defer_settle) {
      pending_apex_ = apex;
      return true;
    }
  }
  settle(t, apex);
  return !touching.empty();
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

// ---------------------------------------------------------------------------------------------- snapshot
namespace {
constexpr double kSnapshotVersion = 1.0;
constexpr int kMaxPushes = 8;
}  // namespace

std::vector<double> HybridPlant::serialize() const {
  std::vector<double> d;
  d.push_back(kSnapshotVersion);
  d.push_back(double(x_.size()));
  d.push_back(double(num_contacts()));
  d.push_back(t_);
  d.insert(d.end(), x_.data(), x_.data() + x_.size());
  d.insert(d.end(), tau_.data(), tau_.data() + tau_.size());
  if (ext_.size() > size_t(kMaxPushes)) throw std::runtime_error("serialize: more than 8 external forces");
  d.push_back(double(ext_.size()));
  for (int k = 0; k < kMaxPushes; ++k) {
    const ExternalForce e = k < int(ext_.size()) ? ext_[k] : ExternalForce();
    d.push_back(e.body);
    for (int r = 0; r < 3; ++r) d.push_back(e.point[r]);
    for (int r = 0; r < 3; ++r) d.push_back(e.force[r]);
    for (int r = 0; r < 3; ++r) d.push_back(e.rate[r]);
    d.push_back(e.t0);
  }
  for (int i = 0; i < num_contacts(); ++i) {
    const ContactState& c = cs_[i];
    d.push_back(double(int(c.mode)));
    d.push_back(c.armed ? 1.0 : 0.0);
    d.push_back(c.rising ? 1.0 : 0.0);
    d.push_back(enabled_[i] ? 1.0 : 0.0);
    for (int r = 0; r < 3; ++r) d.push_back(c.anchor[r]);
    for (int r = 0; r < 3; ++r) d.push_back(c.slip_dir[r]);
    d.push_back(c.patch);
    d.push_back(c.gap_ref);
    d.push_back(c.jammed ? 1.0 : 0.0);
  }
  for (const PatchSpec& p : terrain_.spec().patches) d.push_back(p.mu);
  d.push_back(double(next_fc_));
  d.push_back(double(impacts_));
  d.push_back(max_drift_);
  return d;
}

void HybridPlant::deserialize(const std::vector<double>& d) {
  const size_t n = serialize().size();
  if (d.size() != n || d[0] != kSnapshotVersion || d[1] != double(x_.size()) || d[2] != double(num_contacts()))
    throw std::invalid_argument("deserialize: not a snapshot of this model (expected " + std::to_string(n) +
                                " values, version 1)");
  pending_apex_.clear();  // a snapshot carries no deferred post-impact settle
  size_t k = 3;
  t_ = d[k++];
  for (int i = 0; i < x_.size(); ++i) x_[i] = d[k++];
  for (int i = 0; i < tau_.size(); ++i) tau_[i] = d[k++];
  const int ne = int(d[k++]);
  ext_.clear();
  for (int e = 0; e < kMaxPushes; ++e) {
    ExternalForce f;
    f.body = int(d[k++]);
    for (int r = 0; r < 3; ++r) f.point[r] = d[k++];
    for (int r = 0; r < 3; ++r) f.force[r] = d[k++];
    for (int r = 0; r < 3; ++r) f.rate[r] = d[k++];
    f.t0 = d[k++];
    if (e < ne) ext_.push_back(f);
  }
  for (int i = 0; i < num_contacts(); ++i) {
    ContactState& c = cs_[i];
    c.mode = Mode(int(d[k++]));
    c.armed = d[k++] != 0;
    c.rising = d[k++] != 0;
    enabled_[i] = d[k++] != 0;
    for (int r = 0; r < 3; ++r) c.anchor[r] = d[k++];
    for (int r = 0; r < 3; ++r) c.slip_dir[r] = d[k++];
    c.patch = int(d[k++]);
    c.gap_ref = d[k++];
    c.jammed = d[k++] != 0;
    c.impact_times.clear();
  }
  for (PatchSpec& p : terrain_.spec().patches) p.mu = d[k++];
  next_fc_ = size_t(d[k++]);
  impacts_ = long(d[k++]);
  max_drift_ = d[k++];
  load(t_, x_.data());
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
  reinit_cvode();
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
      cv_check(CVodeSetStopTime(cv_->mem, t_stop), "CVodeSetStopTime");
      sunrealtype tret = t_;
      cb_error_.clear();
      const int flag = CVode(cv_->mem, t_stop, cv_->y, &tret, CV_ONE_STEP);
      if (flag < 0) {
        x_ = last_x;
        t_ = last_t;
        load(t_, x_.data());
        std::ostringstream s;
        s.precision(17);
        s << "integrator failure at t = " << tret << " s (" << CVodeGetReturnFlagName(flag) << ")";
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
      std::copy(N_VGetArrayPointer(cv_->y), N_VGetArrayPointer(cv_->y) + x_.size(), x_.data());
      load(t_, x_.data());
      measure_drift();
      last_t = t_;
      last_x = x_;
      if (flag == CV_ROOT_RETURN) {
        cv_check(CVodeGetRootInfo(cv_->mem, found.data()), "CVodeGetRootInfo");
        const size_t n_before = out.size();
        if (handle_roots(t_, found.data(), defer_settle) && defer_settle) {
          load(t_, x_.data());
          return out;  // right after the impact map: the caller's new inputs decide the post-impact modes
        }
        reinit_cvode();
        last_x = x_;
        for (size_t k = n_before; k < out.size(); ++k)
          if (std::find(stop_on.begin(), stop_on.end(), out[k].kind) != stop_on.end()) {
            load(t_, x_.data());
            return out;
          }
        continue;
      }
      if (flag != CV_TSTOP_RETURN) continue;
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
      reinit_cvode();
      last_x = x_;
    }
  }
  t_ = std::max(t_, t_end);
  load(t_, x_.data());
  return out;
}

}  // namespace plant
