// Simbody system build and the white-box dynamics queries of Model (see model.hpp).
#include "model.hpp"

#include <Simbody.h>

#include <algorithm>
#include <cmath>
#include <stdexcept>

namespace plant {

struct SimbodyParts {
  SimTK::MultibodySystem system;
  SimTK::SimbodyMatterSubsystem matter{system};
  SimTK::GeneralForceSubsystem forces{system};
  SimTK::State state;
  std::vector<SimTK::MobilizedBody> mobods;  ///< per spec body
};

namespace {

SimTK::Vec3 v3(const Vec3d& a) { return SimTK::Vec3(a[0], a[1], a[2]); }
Vector3d e3(const SimTK::Vec3& a) { return Vector3d(a[0], a[1], a[2]); }
SimTK::Vec3 s3(const Vector3d& a) { return SimTK::Vec3(a[0], a[1], a[2]); }

[[noreturn]] void fail(const RobotSpec& s, const std::string& msg) {
  throw std::invalid_argument(s.source + ": " + msg);
}

}  // namespace

Model::Model(const RobotSpec& spec) : spec_(spec), sb_(new SimbodyParts) {
  if (spec_.bodies.empty()) fail(spec_, "no bodies");
  if (!(spec_.gravity >= 0) || !std::isfinite(spec_.gravity)) fail(spec_, "gravity must be finite and >= 0");
  SimbodyParts& S = *sb_;
  S.mobods.resize(spec_.bodies.size());
  bparent_.assign(spec_.bodies.size(), -1);
  icentral_.resize(spec_.bodies.size());
  joint_coord_.assign(spec_.bodies.size(), -1);
  joint_speed_.assign(spec_.bodies.size(), -1);
  for (size_t i = 0; i < spec_.bodies.size(); ++i) {
    const BodySpec& b = spec_.bodies[i];
    if (!(b.mass >= 0) || !std::isfinite(b.mass)) fail(spec_, "body '" + b.name + "': mass must be >= 0");
    total_mass_ += b.mass;
    SimTK::Inertia central(v3(b.inertia_diag), v3(b.inertia_offdiag));
    const SimTK::Mat33 Ic = central.toMat33();
    for (int r = 0; r < 3; ++r)
      for (int c = 0; c < 3; ++c) icentral_[i](r, c) = Ic(r, c);
    SimTK::Inertia about_origin = central.shiftFromMassCenter(v3(b.com), b.mass);
    SimTK::Body::Rigid info(SimTK::MassProperties(b.mass, v3(b.com), about_origin));
    if (i == 0) {
      if (b.parent != "world") fail(spec_, "the first body '" + b.name + "' must have parent 'world'");
      SimTK::MobilizedBody& G = S.matter.updGround();
      if (spec_.base_type == "planar") {
        // Planar mobiliser: rotation about F.z, translation along F.x, F.y. Choose F.x = world z,
        // F.y = world x, F.z = world y (z x x = y, right-handed), so the angle is the pitch about +y.
        SimTK::Mat33 cols(0, 1, 0,   // row x
                          0, 0, 1,   // row y
                          1, 0, 0);  // row z
        SimTK::Rotation R_GF(cols);
        S.mobods[i] = SimTK::MobilizedBody::Planar(G, SimTK::Transform(R_GF), info, SimTK::Transform(R_GF));
      } else if (spec_.base_type == "fixed") {
        S.mobods[i] = SimTK::MobilizedBody::Weld(G, SimTK::Transform(), info, SimTK::Transform());
      } else if (spec_.base_type == "free") {
        S.mobods[i] = SimTK::MobilizedBody::Free(G, SimTK::Transform(), info, SimTK::Transform());
      } else {
        fail(spec_, "base type '" + spec_.base_type + "' unknown; valid: planar, fixed, free");
      }
      continue;
    }
    int p = -1;
    for (size_t k = 0; k < i; ++k)
      if (spec_.bodies[k].name == b.parent) p = int(k);
    if (p < 0) fail(spec_, "body '" + b.name + "': parent '" + b.parent + "' is not a body listed before it");
    bparent_[i] = p;
    SimTK::Vec3 axis = v3(b.joint_axis);
    if (!(axis.norm() > 0)) fail(spec_, "body '" + b.name + "': joint axis must be non-zero");
    SimTK::UnitVec3 a(axis);
    const auto& qj = b.joint_quat;
    const double qn = std::sqrt(qj[0] * qj[0] + qj[1] * qj[1] + qj[2] * qj[2] + qj[3] * qj[3]);
    if (!(qn > 0.5 && qn < 2.0)) fail(spec_, "body '" + b.name + "': joint_quat must be a unit quaternion");
    // Child frame orientation in the parent frame at q = 0 (v_parent = R0 v_child); Quaternion normalises.
    const SimTK::Rotation R0(SimTK::Quaternion(qj[0] / qn, qj[1] / qn, qj[2] / qn, qj[3] / qn));
    const SimTK::Vec3 o = v3(b.joint_origin);
    if (b.joint_type == "revolute") {
      // Pin rotates M about the common z axis of F and M. With M's z along the axis (child frame, R_BM = Ra)
      // and X_PF = (R0 Ra, origin):  R_PB(q) = R0 Ra Rz(q) Ra^T = R0 Rot(axis, q), the file's convention.
      SimTK::Rotation Ra(a, SimTK::ZAxis);
      S.mobods[i] = SimTK::MobilizedBody::Pin(S.mobods[p], SimTK::Transform(R0 * Ra, o), info,
                                              SimTK::Transform(Ra));
    } else if (b.joint_type == "prismatic") {
      SimTK::Rotation Ra(a, SimTK::XAxis);  // Slider translates along the common x axis
      S.mobods[i] = SimTK::MobilizedBody::Slider(S.mobods[p], SimTK::Transform(R0 * Ra, o), info,
                                                 SimTK::Transform(Ra));
    } else if (b.joint_type == "ball") {
      // Quaternion q (w, x, y, z) = orientation of the child relative to its q = 0 pose R0: R_PB = R0 R(q).
      S.mobods[i] = SimTK::MobilizedBody::Ball(S.mobods[p], SimTK::Transform(R0, o), info, SimTK::Transform());
    } else if (b.joint_type == "fixed") {
      S.mobods[i] = SimTK::MobilizedBody::Weld(S.mobods[p], SimTK::Transform(R0, o), info, SimTK::Transform());
    } else {
      fail(spec_, "body '" + b.name + "': joint type '" + b.joint_type +
                      "' unknown; valid: revolute, prismatic, ball, fixed");
    }
  }
  S.system.realizeTopology();
  S.state = S.system.getDefaultState();
  S.system.realizeModel(S.state);
  nq_ = S.state.getNQ();
  nu_ = S.state.getNU();

  // User ordering: base coordinates first, then joints in body order.
  for (size_t i = 0; i < spec_.bodies.size(); ++i) {
    const SimTK::MobilizedBody& mb = S.mobods[i];
    int q0 = int(mb.getFirstQIndex(S.state)), u0 = int(mb.getFirstUIndex(S.state));
    int nqi = mb.getNumQ(S.state), nui = mb.getNumU(S.state);
    if (i == 0 && spec_.base_type == "planar") {
      // Simbody q = (angle, t along world z, t along world x); ours = (x, z, pitch).
      for (int k : {2, 1, 0}) { qmap_.push_back(q0 + k); umap_.push_back(u0 + k); }
      for (const char* n : {"x", "z", "pitch"}) { qnames_.push_back(n); unames_.push_back(n); }
    } else if (i == 0 && spec_.base_type == "free") {
      for (int k = 0; k < nqi; ++k) qmap_.push_back(q0 + k);
      for (int k = 0; k < nui; ++k) umap_.push_back(u0 + k);
      for (const char* n : {"qw", "qx", "qy", "qz", "x", "y", "z"}) qnames_.push_back(n);
      for (const char* n : {"wx", "wy", "wz", "vx", "vy", "vz"}) unames_.push_back(n);
    } else {
      const std::string& j = spec_.bodies[i].joint;
      if (nqi == 1) {
        joint_coord_[i] = int(qmap_.size());
        joint_speed_[i] = int(umap_.size());
        qmap_.push_back(q0); umap_.push_back(u0);
        qnames_.push_back(j); unames_.push_back(j);
      } else if (nqi == 4 && nui == 3) {  // ball: quaternion (w, x, y, z), angular velocity (Simbody: in F)
        ball_u_.push_back(int(umap_.size()));
        ball_body_.push_back(int(i));
        for (int k = 0; k < 4; ++k) qmap_.push_back(q0 + k);
        for (int k = 0; k < 3; ++k) umap_.push_back(u0 + k);
        for (const char* n : {":qw", ":qx", ":qy", ":qz"}) qnames_.push_back(j + n);
        for (const char* n : {":wx", ":wy", ":wz"}) unames_.push_back(j + n);
      }
    }
  }
  // Tree over the user speeds: a body's speeds are contiguous and follow its ancestors' (bodies are listed
  // parent first), so the previous speed on the path to ground always has a smaller index.
  ubody_.assign(nu_, -1);
  ulocal_.assign(nu_, 0);
  uparent_.assign(nu_, -1);
  blast_.assign(spec_.bodies.size(), -1);
  for (size_t i = 0; i < spec_.bodies.size(); ++i) {
    const int u0 = int(S.mobods[i].getFirstUIndex(S.state)), nui = S.mobods[i].getNumU(S.state);
    int last = bparent_[i] >= 0 ? blast_[bparent_[i]] : -1;
    for (int j = 0; j < nu_; ++j)
      if (umap_[j] >= u0 && umap_[j] < u0 + nui) {
        if (j <= last) fail(spec_, "internal: speeds out of tree order");
        ubody_[j] = int(i);
        ulocal_[j] = umap_[j] - u0;
        uparent_[j] = last;
        last = j;
      }
    blast_[i] = last;
  }
  hinge_.resize(6, nu_);
  origin_.resize(spec_.bodies.size());
  L_.resize(nu_, nu_);
  rotor_diag_ = VectorXd::Zero(nu_);
  for (const ActuatorSpec& a : spec_.actuators) {
    int c = joint_speed(a.joint);
    if (c < 0) fail(spec_, "actuator on '" + a.joint + "': not a 1-DoF joint of the robot");
    if (spec_.reflected_inertia) rotor_diag_[c] += a.rotor_inertia * a.gear_ratio * a.gear_ratio;
    act_speed_.push_back(c);
  }
  for (const SpringSpec& s : spec_.springs) {
    if (joint_coordinate(s.joint) < 0) fail(spec_, "spring on '" + s.joint + "': not a 1-DoF joint of the robot");
    spring_q_.push_back(joint_coordinate(s.joint));
    spring_u_.push_back(joint_speed(s.joint));
  }
  for (const ContactSpec& c : spec_.contacts) body_index(c.body, "contact '" + c.name + "' body");
  for (const LoopSpec& l : spec_.loops) {
    body_index(l.body_a, "loop '" + l.name + "' body_a");
    body_index(l.body_b, "loop '" + l.name + "' body_b");
  }
  for (size_t i = 1; i < spec_.bodies.size(); ++i) {
    const BodySpec& b = spec_.bodies[i];
    if (!(b.damping >= 0) || !std::isfinite(b.damping)) fail(spec_, "body '" + b.name + "': damping must be >= 0");
    if (b.has_range && !(b.range_lo <= b.range_hi)) fail(spec_, "body '" + b.name + "': joint_range lower > upper");
    if (!b.rod_spin_damping && b.joint_type != "ball")
      fail(spec_, "body '" + b.name + "': rod_spin_damping = false on a " + b.joint_type + " joint (ball joints only)");
  }
  for (int k : ball_body_) ball_undamped_axis_.push_back(rod_axis(int(k)));
  for (const ActuatorSpec& a : spec_.actuators)
    if (!(a.torque_limit >= 0)) fail(spec_, "actuator on '" + a.joint + "': torque_limit must be >= 0");
  q_ = VectorXd::Zero(nq_);
  u_ = VectorXd::Zero(nu_);
  for (size_t i = 0; i < spec_.bodies.size(); ++i)  // identity quaternions (free base, ball joints)
    if (S.mobods[i].getNumQ(S.state) == 4 || (i == 0 && spec_.base_type == "free")) {
      const int q0 = int(S.mobods[i].getFirstQIndex(S.state));
      for (int k = 0; k < nq_; ++k)
        if (qmap_[k] == q0) q_[k] = 1.0;
    }
  set_state(q_, u_);
}

Model::~Model() = default;

// Rod spin (docs/plant.md, "Rod spin"). A body on a ball joint whose far end is closed by one point loop, with
// nothing else attached, is a two-ball rod: its rotation about the line through the two ball centres moves no
// other body and no point of any loop or contact (a null mode). With rod_spin_damping = false the ball joint's
// damping acts only on the other two components of the relative angular velocity; the unit axis from the ball
// centre (the body origin, X_BM = I) to the loop point, in the body frame, is returned (zero: damp all three).
Vector3d Model::rod_axis(int body) const {
  const BodySpec& b = spec_.bodies[body];
  if (b.rod_spin_damping) return Vector3d::Zero();
  const std::string what = "body '" + b.name + "': rod_spin_damping = false needs a two-ball rod (";
  for (const BodySpec& c : spec_.bodies)
    if (c.parent == b.name) fail(spec_, what + "no child bodies; '" + c.name + "' is attached)");
  for (const ContactSpec& c : spec_.contacts)
    if (c.body == b.name) fail(spec_, what + "no contacts; '" + c.name + "' is on it)");
  Vector3d axis = Vector3d::Zero();
  int loops = 0;
  for (const LoopSpec& l : spec_.loops) {
    if (l.body_a != b.name && l.body_b != b.name) continue;
    ++loops;
    if (l.kind != "point") fail(spec_, what + "a point loop at its far end; loop '" + l.name + "' is a " + l.kind);
    const Vec3d& p = l.body_a == b.name ? l.point_a : l.point_b;
    axis = Vector3d(p[0], p[1], p[2]);
  }
  if (loops != 1) fail(spec_, what + "exactly one loop on it, found " + std::to_string(loops) + ")");
  if (!(axis.norm() > 0)) fail(spec_, what + "its loop point away from the ball centre)");
  return axis.normalized();
}

int Model::body_index(const std::string& name, const std::string& what) const {
  for (size_t i = 0; i < spec_.bodies.size(); ++i)
    if (spec_.bodies[i].name == name) return int(i);
  std::string valid;
  for (const BodySpec& b : spec_.bodies) valid += (valid.empty() ? "" : ", ") + b.name;
  throw std::invalid_argument(spec_.source + ": " + what + " '" + name + "' is not a body; valid: [" + valid + "]");
}

int Model::joint_coordinate(const std::string& joint) const {
  for (size_t i = 0; i < spec_.bodies.size(); ++i)
    if (spec_.bodies[i].joint == joint && i > 0) return joint_coord_[i];
  return -1;
}

int Model::joint_speed(const std::string& joint) const {
  for (size_t i = 0; i < spec_.bodies.size(); ++i)
    if (spec_.bodies[i].joint == joint && i > 0) return joint_speed_[i];
  return -1;
}

void Model::set_state(const VectorXd& q, const VectorXd& u) {
  if (q.size() != nq_ || u.size() != nu_)
    throw std::invalid_argument("state size: expected q (" + std::to_string(nq_) + ") and u (" +
                                std::to_string(nu_) + "), got " + std::to_string(q.size()) + " and " +
                                std::to_string(u.size()));
  q_ = q;
  u_ = u;
  SimTK::State& s = sb_->state;
  for (int i = 0; i < nq_; ++i) s.updQ()[qmap_[i]] = q[i];
  for (int i = 0; i < nu_; ++i) s.updU()[umap_[i]] = u[i];
  sb_->system.realize(s, SimTK::Stage::Velocity);
  hinges_valid_ = false;
}

// ---------------------------------------------------------------------------------------------- tree-structured mass matrix
// Simbody's hinge column H_j (MobilizedBody::getHCol: the spatial velocity (w, v of the body origin) in G that the
// body of speed j gets from u_j = 1, its parent at rest) moves every descendant rigidly. Hence
// - a station p on body b: J(:, j) = v_j + w_j x (p - o_k) for the speeds j on b's path to ground (k: the body
//   of speed j), zero elsewhere;
// - the composite-rigid-body mass matrix: with S_j the hinge column about the ground origin (v_j - w_j x o_k) and
//   Ic_k the spatial inertia of the subtree of body k about the ground origin,
//   D(i, j) = S_i . (Ic_k S_j) for i on the path of j (Featherstone, Rigid Body Dynamics Algorithms, 6.2), and 0
//   for speeds on different branches, plus the reflected rotor inertia on the diagonal.
// That sparsity survives the factorisation D = L^T L taken from the leaves to the root (Featherstone's LTL,
// 6.5): L(k, i) != 0 only for i on the path of k, so the factorisation, L^-T x and L^-1 x cost O(n depth).
void Model::update_hinges() const {
  if (hinges_valid_) return;
  const SimbodyParts& S = *sb_;
  for (size_t i = 0; i < S.mobods.size(); ++i) origin_[i] = e3(S.mobods[i].getBodyOriginLocation(S.state));
  for (int j = 0; j < nu_; ++j) {
    const SimTK::SpatialVec H = S.mobods[ubody_[j]].getHCol(S.state, SimTK::MobilizerUIndex(ulocal_[j]));
    hinge_.col(j) << H[0][0], H[0][1], H[0][2], H[1][0], H[1][1], H[1][2];
  }
  hinges_valid_ = true;
}

void Model::factor_mass() {
  update_hinges();
  const SimbodyParts& S = *sb_;
  const size_t nb = spec_.bodies.size();
  using Mat6 = Eigen::Matrix<double, 6, 6>;
  using Vec6 = Eigen::Matrix<double, 6, 1>;
  std::vector<Mat6> Ic(nb);
  for (size_t i = 0; i < nb; ++i) {  // spatial inertia about the ground origin, in G (order w, v)
    const BodySpec& b = spec_.bodies[i];
    const SimTK::Mat33& RS = S.mobods[i].getBodyRotation(S.state).asMat33();
    Eigen::Matrix3d R;
    for (int r = 0; r < 3; ++r)
      for (int c = 0; c < 3; ++c) R(r, c) = RS(r, c);
    const Vector3d c = origin_[i] + R * Vector3d(b.com[0], b.com[1], b.com[2]);
    Eigen::Matrix3d cx;
    cx << 0, -c[2], c[1], c[2], 0, -c[0], -c[1], c[0], 0;
    Ic[i].topLeftCorner<3, 3>() = R * icentral_[i] * R.transpose() - b.mass * cx * cx;
    Ic[i].topRightCorner<3, 3>() = b.mass * cx;
    Ic[i].bottomLeftCorner<3, 3>() = -b.mass * cx;
    Ic[i].bottomRightCorner<3, 3>() = b.mass * Eigen::Matrix3d::Identity();
  }
  for (size_t i = nb; i-- > 1;)
    if (bparent_[i] >= 0) Ic[bparent_[i]] += Ic[i];
  Eigen::Matrix<double, 6, Eigen::Dynamic> S0(6, nu_);  // hinge columns about the ground origin
  for (int j = 0; j < nu_; ++j) {
    const Vector3d w = hinge_.col(j).head<3>();
    S0.col(j) << w, hinge_.col(j).tail<3>() - w.cross(origin_[ubody_[j]]);
  }
  MatrixXd& L = L_;
  for (int j = 0; j < nu_; ++j) {
    const Vec6 F = Ic[ubody_[j]] * S0.col(j);
    for (int i = j; i >= 0; i = uparent_[i]) L(j, i) = S0.col(i).dot(F);
    L(j, j) += rotor_diag_[j];
  }
  // D = L^T L, from the leaves to the root (Featherstone 6.5, "LTL"): lower triangle, path entries only.
  for (int k = nu_ - 1; k >= 0; --k) {
    if (!(L(k, k) > 0)) throw std::runtime_error("mass matrix is not positive definite");
    L(k, k) = std::sqrt(L(k, k));
    for (int i = uparent_[k]; i >= 0; i = uparent_[i]) L(k, i) /= L(k, k);
    for (int i = uparent_[k]; i >= 0; i = uparent_[i])
      for (int j = i; j >= 0; j = uparent_[j]) L(i, j) -= L(k, i) * L(k, j);
  }
}

void Model::solve_lt(double* x) const {  // L^T y = x: from the leaves to the root
  for (int i = nu_ - 1; i >= 0; --i) {
    // A zero stays zero and adds nothing to its ancestors: a station row (non-zero only on its body's path to
    // ground) skips every other branch.
    if (x[i] == 0.0) continue;
    x[i] /= L_(i, i);
    for (int j = uparent_[i]; j >= 0; j = uparent_[j]) x[j] -= L_(i, j) * x[i];
  }
}

void Model::solve_l(double* x) const {  // L y = x: from the root to the leaves
  for (int i = 0; i < nu_; ++i) {
    double v = x[i];
    for (int j = uparent_[i]; j >= 0; j = uparent_[j]) v -= L_(i, j) * x[j];
    x[i] = v / L_(i, i);
  }
}

MatrixXd Model::factored_mass_matrix() const {
  MatrixXd L = MatrixXd::Zero(nu_, nu_);
  for (int k = 0; k < nu_; ++k)
    for (int i = k; i >= 0; i = uparent_[i]) L(k, i) = L_(k, i);
  return L.transpose() * L;
}

MatrixXd Model::mass_matrix() const {
  SimTK::Matrix M;
  sb_->matter.calcM(sb_->state, M);
  MatrixXd D(nu_, nu_);
  for (int i = 0; i < nu_; ++i)
    for (int j = 0; j < nu_; ++j) D(i, j) = M(umap_[i], umap_[j]);
  D.diagonal() += rotor_diag_;
  return D;
}

MatrixXd Model::solve_mass(const MatrixXd& B) const {
  MatrixXd X(nu_, B.cols());
  if (rotor_diag_.isZero(0.0)) {
    SimTK::Vector v(nu_), out;
    for (int c = 0; c < B.cols(); ++c) {
      for (int i = 0; i < nu_; ++i) v[umap_[i]] = B(i, c);
      sb_->matter.multiplyByMInv(sb_->state, v, out);
      for (int i = 0; i < nu_; ++i) X(i, c) = out[umap_[i]];
    }
    return X;
  }
  Eigen::LLT<MatrixXd> llt(mass_matrix());
  if (llt.info() != Eigen::Success) throw std::runtime_error("mass matrix is not positive definite");
  return llt.solve(B);
}

VectorXd Model::bias() const {
  const SimbodyParts& S = *sb_;
  SimTK::Vector_<SimTK::SpatialVec> F(S.matter.getNumBodies());
  F.setToZero();
  const SimTK::Vec3 g(0, 0, -spec_.gravity);
  for (size_t i = 0; i < S.mobods.size(); ++i) {
    const BodySpec& b = spec_.bodies[i];
    SimTK::Vec3 comG = S.mobods[i].getBodyRotation(S.state) * v3(b.com);
    SimTK::Vec3 Fg = b.mass * g;
    F[S.mobods[i].getMobilizedBodyIndex()] = SimTK::SpatialVec(comG % Fg, Fg);  // at body origin, in G
  }
  SimTK::Vector zero(nu_, 0.0), udot(nu_, 0.0), res;
  // residual = M*0 + C(q,u) - (J^T F_gravity) = C u + G   (the left side of (A.1) at qdd = 0)
  S.matter.calcResidualForceIgnoringConstraints(S.state, zero, F, udot, res);
  VectorXd h(nu_);
  for (int i = 0; i < nu_; ++i) h[i] = res[umap_[i]];
  return h;
}

VectorXd Model::spring_force() const {
  VectorXd f = VectorXd::Zero(nu_);
  for (size_t k = 0; k < spec_.springs.size(); ++k) {
    const SpringSpec& s = spec_.springs[k];
    const int c = spring_q_[k], v = spring_u_[k];
    f[v] += -s.stiffness * (q_[c] - s.rest) - s.damping * u_[v];
  }
  // Viscous joint damping: -c qdot on a 1-DoF joint, -c omega on a ball joint (its speeds are the relative
  // angular velocity, so -c u is the damping torque in the same frame).
  for (size_t i = 1; i < spec_.bodies.size(); ++i) {
    const double c = spec_.bodies[i].damping;
    if (c == 0) continue;
    if (joint_speed_[i] >= 0) f[joint_speed_[i]] -= c * u_[joint_speed_[i]];
  }
  for (size_t k = 0; k < ball_u_.size(); ++k) {
    const double c = spec_.bodies[ball_body_[k]].damping;
    Vector3d w = u_.segment<3>(ball_u_[k]);
    if (!ball_undamped_axis_[k].isZero()) {  // a rod's spin about its own axis is not damped (rod_axis)
      const SimTK::Rotation& R_FM = sb_->mobods[ball_body_[k]].getMobilizerTransform(sb_->state).R();
      const Vector3d e = e3(R_FM * s3(ball_undamped_axis_[k]));  // the rod axis in F, the frame of the speeds
      w -= e * e.dot(w);
    }
    f.segment<3>(ball_u_[k]) -= c * w;
  }
  // Joint stops: outside the range a spring-damper pushes the joint back, -k (q - bound) - c qdot, and never
  // pulls it outward (the damping term cannot make the stop sticky when the joint leaves it).
  const double ks = spec_.joint_stop_stiffness, cs = spec_.joint_stop_damping;
  if (ks > 0) {
    for (size_t i = 1; i < spec_.bodies.size(); ++i) {
      const BodySpec& b = spec_.bodies[i];
      if (!b.has_range || joint_speed_[i] < 0) continue;
      const int c = joint_coord_[i], v = joint_speed_[i];
      if (q_[c] > b.range_hi) f[v] += std::min(0.0, -ks * (q_[c] - b.range_hi) - cs * u_[v]);
      else if (q_[c] < b.range_lo) f[v] += std::max(0.0, -ks * (q_[c] - b.range_lo) - cs * u_[v]);
    }
  }
  return f;
}

VectorXd Model::qdot(const VectorXd& u) const {
  if (nq_ == nu_) return u;  // planar/fixed base and 1-DoF joints only: qdot = u
  SimTK::Vector us(nu_), qd;
  for (int i = 0; i < nu_; ++i) us[umap_[i]] = u[i];
  sb_->matter.multiplyByN(sb_->state, false, us, qd);
  VectorXd out(nq_);
  for (int i = 0; i < nq_; ++i) out[i] = qd[qmap_[i]];
  return out;
}

VectorXd Model::actuation(const VectorXd& tau) const {
  if (tau.size() != int(spec_.actuators.size()))
    throw std::invalid_argument("torques: expected " + std::to_string(spec_.actuators.size()) + " values, got " +
                                std::to_string(tau.size()));
  VectorXd f = VectorXd::Zero(nu_);
  for (size_t k = 0; k < spec_.actuators.size(); ++k) {
    const double lim = spec_.actuators[k].torque_limit;  // joint-side saturation (0 = none)
    const double t = lim > 0 ? std::clamp(tau[k], -lim, lim) : tau[k];
    f[act_speed_[k]] += t;
  }
  return f;
}

Vector3d Model::station_position(int b, const Vector3d& p) const {
  return e3(sb_->mobods[b].findStationLocationInGround(sb_->state, s3(p)));
}
Vector3d Model::station_velocity(int b, const Vector3d& p) const {
  return e3(sb_->mobods[b].findStationVelocityInGround(sb_->state, s3(p)));
}
Matrix3Xd Model::station_jacobian(int b, const Vector3d& p) const {
  SimTK::Matrix JS;
  sb_->matter.calcStationJacobian(sb_->state, sb_->mobods[b].getMobilizedBodyIndex(), s3(p), JS);
  Matrix3Xd J(3, nu_);
  for (int r = 0; r < 3; ++r)
    for (int i = 0; i < nu_; ++i) J(r, i) = JS(r, umap_[i]);
  return J;
}
Vector3d Model::station_bias(int b, const Vector3d& p) const {
  return e3(sb_->matter.calcBiasForStationJacobian(sb_->state, sb_->mobods[b].getMobilizedBodyIndex(), s3(p)));
}

void Model::stations(const std::vector<int>& b, const std::vector<Vector3d>& p, MatrixXd& J, VectorXd& Jdotu,
                     VectorXd& pos, VectorXd& vel) const {
  const size_t n = b.size();
  J.resize(3 * n, nu_);
  Jdotu.resize(3 * n);
  pos.resize(3 * n);
  vel.resize(3 * n);
  if (n == 0) return;
  SimTK::Array_<SimTK::MobilizedBodyIndex> bodies(static_cast<unsigned>(n));
  SimTK::Array_<SimTK::Vec3> st(static_cast<unsigned>(n));
  for (size_t k = 0; k < n; ++k) {
    bodies[unsigned(k)] = sb_->mobods[b[k]].getMobilizedBodyIndex();
    st[unsigned(k)] = s3(p[k]);
  }
  SimTK::Vector_<SimTK::Vec3> bias;
  sb_->matter.calcBiasForStationJacobian(sb_->state, bodies, st, bias);
  update_hinges();
  J.setZero();
  for (size_t k = 0; k < n; ++k) {
    const Vector3d pk = station_position(b[k], p[k]);
    for (int j = blast_[b[k]]; j >= 0; j = uparent_[j])  // the speeds on the body's path to ground
      J.block<3, 1>(3 * k, j) = hinge_.col(j).tail<3>() + hinge_.col(j).head<3>().cross(pk - origin_[ubody_[j]]);
    Jdotu.segment<3>(3 * k) = e3(bias[int(k)]);
    pos.segment<3>(3 * k) = pk;
    vel.segment<3>(3 * k) = station_velocity(b[k], p[k]);
  }
}

double Model::kinetic_energy() const { return 0.5 * u_.dot(mass_matrix() * u_); }

double Model::potential_energy() const {
  double V = 0;
  for (size_t i = 0; i < spec_.bodies.size(); ++i) {
    const BodySpec& b = spec_.bodies[i];
    V += b.mass * spec_.gravity * station_position(int(i), Vector3d(b.com[0], b.com[1], b.com[2]))[2];
  }
  for (const SpringSpec& s : spec_.springs) {
    double d = q_[joint_coordinate(s.joint)] - s.rest;
    V += 0.5 * s.stiffness * d * d;
  }
  return V;
}

Vector3d Model::com() const {
  Vector3d c = Vector3d::Zero();
  if (total_mass_ <= 0) return c;
  for (size_t i = 0; i < spec_.bodies.size(); ++i) {
    const BodySpec& b = spec_.bodies[i];
    c += b.mass * station_position(int(i), Vector3d(b.com[0], b.com[1], b.com[2]));
  }
  return c / total_mass_;
}

Vector3d Model::com_velocity() const {
  Vector3d c = Vector3d::Zero();
  if (total_mass_ <= 0) return c;
  for (size_t i = 0; i < spec_.bodies.size(); ++i) {
    const BodySpec& b = spec_.bodies[i];
    c += b.mass * station_velocity(int(i), Vector3d(b.com[0], b.com[1], b.com[2]));
  }
  return c / total_mass_;
}

Vector3d Model::angular_momentum(const Vector3d& about) const {
  Vector3d L = Vector3d::Zero();
  const SimbodyParts& S = *sb_;
  for (size_t i = 0; i < spec_.bodies.size(); ++i) {
    const BodySpec& b = spec_.bodies[i];
    const SimTK::Rotation& R = S.mobods[i].getBodyRotation(S.state);
    const SimTK::SpatialVec& V = S.mobods[i].getBodyVelocity(S.state);  // (w, v of origin), in G
    SimTK::Vec3 r = R * v3(b.com);
    SimTK::Vec3 c = S.mobods[i].getBodyOriginLocation(S.state) + r;
    SimTK::Vec3 vc = V[1] + V[0] % r;
    SimTK::Inertia Ic(v3(b.inertia_diag), v3(b.inertia_offdiag));
    SimTK::Vec3 spin = R * (Ic.toMat33() * (~R * V[0]));
    L += e3((c - s3(about)) % (b.mass * vc) + spin);
  }
  return L;
}

Eigen::Matrix3d Model::body_rotation(int b) const {
  const SimTK::Mat33& R = sb_->mobods[b].getBodyRotation(sb_->state).asMat33();
  Eigen::Matrix3d out;
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) out(r, c) = R(r, c);
  return out;
}

Eigen::Matrix<double, 6, 1> Model::body_velocity(int b) const {
  const SimTK::SpatialVec& V = sb_->mobods[b].getBodyVelocity(sb_->state);
  Eigen::Matrix<double, 6, 1> out;
  out << e3(V[0]), e3(V[1]);
  return out;
}

MatrixXd Model::body_accelerations(const VectorXd& udot) const {
  if (udot.size() != nu_) throw std::invalid_argument("udot: expected " + std::to_string(nu_) + " values");
  SimTK::Vector ud(nu_);
  for (int i = 0; i < nu_; ++i) ud[umap_[i]] = udot[i];
  SimTK::Vector_<SimTK::SpatialVec> A;
  sb_->matter.calcBodyAccelerationFromUDot(sb_->state, ud, A);
  MatrixXd out(spec_.bodies.size(), 6);
  for (size_t i = 0; i < spec_.bodies.size(); ++i) {
    const SimTK::SpatialVec& a = A[sb_->mobods[i].getMobilizedBodyIndex()];
    out.row(i) << a[0][0], a[0][1], a[0][2], a[1][0], a[1][1], a[1][2];
  }
  return out;
}

Vector3d Model::body_origin(int b) const { return e3(sb_->mobods[b].getBodyOriginLocation(sb_->state)); }

double Model::body_pitch(int b) const {
  const SimTK::Mat33& R = sb_->mobods[b].getBodyRotation(sb_->state).asMat33();
  return std::atan2(R(0, 2), R(2, 2));  // body +z mapped to (sin a, ., cos a)
}

}  // namespace plant
