// Simbody system build and the white-box dynamics queries of Model (see model.hpp).
#include "model.hpp"

#include <Simbody.h>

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
  joint_coord_.assign(spec_.bodies.size(), -1);
  for (size_t i = 0; i < spec_.bodies.size(); ++i) {
    const BodySpec& b = spec_.bodies[i];
    if (!(b.mass >= 0) || !std::isfinite(b.mass)) fail(spec_, "body '" + b.name + "': mass must be >= 0");
    total_mass_ += b.mass;
    SimTK::Inertia central(v3(b.inertia_diag), v3(b.inertia_offdiag));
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
    SimTK::Vec3 axis = v3(b.joint_axis);
    if (!(axis.norm() > 0)) fail(spec_, "body '" + b.name + "': joint axis must be non-zero");
    SimTK::UnitVec3 a(axis);
    if (b.joint_type == "revolute") {
      // Pin rotates about the common z axis of F and M: align z with the joint axis in both frames so
      // the child frame equals the parent frame (shifted to joint_origin) at q = 0.
      SimTK::Rotation R(a, SimTK::ZAxis);
      S.mobods[i] = SimTK::MobilizedBody::Pin(S.mobods[p], SimTK::Transform(R, v3(b.joint_origin)), info,
                                              SimTK::Transform(R));
    } else if (b.joint_type == "prismatic") {
      SimTK::Rotation R(a, SimTK::XAxis);  // Slider translates along the common x axis
      S.mobods[i] = SimTK::MobilizedBody::Slider(S.mobods[p], SimTK::Transform(R, v3(b.joint_origin)), info,
                                                 SimTK::Transform(R));
    } else if (b.joint_type == "fixed") {
      S.mobods[i] = SimTK::MobilizedBody::Weld(S.mobods[p], SimTK::Transform(v3(b.joint_origin)), info,
                                               SimTK::Transform());
    } else {
      fail(spec_, "body '" + b.name + "': joint type '" + b.joint_type + "' unknown; valid: revolute, prismatic, fixed");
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
      if (nqi == 1) {
        joint_coord_[i] = int(qmap_.size());
        qmap_.push_back(q0); umap_.push_back(u0);
        qnames_.push_back(spec_.bodies[i].joint); unames_.push_back(spec_.bodies[i].joint);
      }
    }
  }
  rotor_diag_ = VectorXd::Zero(nu_);
  for (const ActuatorSpec& a : spec_.actuators) {
    int c = joint_coordinate(a.joint);
    if (c < 0) fail(spec_, "actuator on '" + a.joint + "': not a 1-DoF joint of the robot");
    if (spec_.reflected_inertia) rotor_diag_[c] += a.rotor_inertia * a.gear_ratio * a.gear_ratio;
  }
  for (const SpringSpec& s : spec_.springs)
    if (joint_coordinate(s.joint) < 0) fail(spec_, "spring on '" + s.joint + "': not a 1-DoF joint of the robot");
  for (const ContactSpec& c : spec_.contacts) body_index(c.body, "contact '" + c.name + "' body");
  for (const LoopSpec& l : spec_.loops) {
    body_index(l.body_a, "loop '" + l.name + "' body_a");
    body_index(l.body_b, "loop '" + l.name + "' body_b");
  }
  q_ = VectorXd::Zero(nq_);
  u_ = VectorXd::Zero(nu_);
  if (spec_.base_type == "free") q_[0] = 1.0;
  set_state(q_, u_);
}

Model::~Model() = default;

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
  for (const SpringSpec& s : spec_.springs) {
    int c = joint_coordinate(s.joint);
    f[c] += -s.stiffness * (q_[c] - s.rest) - s.damping * u_[c];
  }
  return f;
}

VectorXd Model::qdot(const VectorXd& u) const {
  if (spec_.base_type != "free") return u;  // planar base and 1-DoF joints: qdot = u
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
  for (size_t k = 0; k < spec_.actuators.size(); ++k) f[joint_coordinate(spec_.actuators[k].joint)] += tau[k];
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
  SimTK::Matrix JS;
  sb_->matter.calcStationJacobian(sb_->state, bodies, st, JS);
  SimTK::Vector_<SimTK::Vec3> bias;
  sb_->matter.calcBiasForStationJacobian(sb_->state, bodies, st, bias);
  for (size_t k = 0; k < n; ++k) {
    for (int r = 0; r < 3; ++r)
      for (int i = 0; i < nu_; ++i) J(3 * k + r, i) = JS(3 * k + r, umap_[i]);
    Jdotu.segment<3>(3 * k) = e3(bias[int(k)]);
    pos.segment<3>(3 * k) = station_position(b[k], p[k]);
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

Vector3d Model::body_origin(int b) const { return e3(sb_->mobods[b].getBodyOriginLocation(sb_->state)); }

double Model::body_pitch(int b) const {
  const SimTK::Mat33& R = sb_->mobods[b].getBodyRotation(sb_->state).asMat33();
  return std::atan2(R(0, 2), R(2, 2));  // body +z mapped to (sin a, ., cos a)
}

}  // namespace plant
