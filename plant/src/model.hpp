// Model: Simbody as a dynamics server. Builds the multibody tree from a RobotSpec and evaluates, in the
// project's coordinate order (RobotSpec order: base coordinates, then one per 1-DoF joint), the terms of
//   D(q) qdd + C(q, qd) qd + G(q) = B u + J_c^T lambda                                   (A.1)
// plus station Jacobians J, their bias Jdot*u, energies, CoM and angular momentum.
// Every file that includes this header must be compiled with -UNDEBUG (Debian's Simbody 3.7 layout).
#pragma once
#include <Eigen/Dense>
#include <memory>
#include <string>
#include <vector>

#include "spec.hpp"

namespace plant {

using Eigen::Matrix3Xd;
using Eigen::MatrixXd;
using Eigen::Vector3d;
using Eigen::VectorXd;

struct SimbodyParts;  // pimpl: keeps Simbody headers out of the bindings

class Model {
 public:
  explicit Model(const RobotSpec& spec);
  ~Model();
  Model(const Model&) = delete;
  Model& operator=(const Model&) = delete;

  const RobotSpec& spec() const { return spec_; }
  int nq() const { return nq_; }  ///< number of generalised coordinates
  int nu() const { return nu_; }  ///< number of generalised speeds
  bool planar() const { return spec_.base_type == "planar"; }
  const std::vector<std::string>& coordinate_names() const { return qnames_; }
  const std::vector<std::string>& speed_names() const { return unames_; }
  int body_index(const std::string& name, const std::string& what) const;  ///< throws naming `what`
  int joint_coordinate(const std::string& joint) const;  ///< index in q of a 1-DoF joint, or -1
  int joint_speed(const std::string& joint) const;       ///< index in u of a 1-DoF joint, or -1
  double total_mass() const { return total_mass_; }

  /// Sets (q, u) and realises Simbody through the Velocity stage. Sizes nq, nu.
  void set_state(const VectorXd& q, const VectorXd& u);
  const VectorXd& q() const { return q_; }
  const VectorXd& u() const { return u_; }

  MatrixXd mass_matrix() const;  ///< D(q) (nu x nu), including reflected rotor inertia when enabled
  /// D(q)^-1 B for a block B (nu x k): Simbody's O(n) articulated-body operator per column when there is no
  /// reflected rotor inertia, else a Cholesky factorisation of D.
  MatrixXd solve_mass(const MatrixXd& B) const;
  /// The fast path of the constrained solve (model.cpp, "tree-structured mass matrix"): D(q) from the composite
  /// rigid bodies along Simbody's hinge columns, factorised D = L^T L along the tree (no fill-in). Call after
  /// set_state; then D^-1 x = L^-1 (L^-T x).
  void factor_mass();
  void solve_lt(double* x) const;  ///< x <- L^-T x (nu values, in place)
  void solve_l(double* x) const;   ///< x <- L^-1 x (nu values, in place)
  MatrixXd factored_mass_matrix() const;  ///< L^T L of the last factor_mass (tests: equals mass_matrix())
  VectorXd bias() const;         ///< C(q,u) u + G(q) (nu), without springs
  VectorXd spring_force() const; ///< joint spring-damper generalised force (nu)
  VectorXd qdot(const VectorXd& u) const;  ///< qdot = N(q) u
  VectorXd actuation(const VectorXd& tau) const;  ///< B tau (nu) for actuator torques in actuator order

  // Station kinematics for point p (body frame) on body b (index into spec().bodies), world frame.
  Vector3d station_position(int b, const Vector3d& p) const;
  Vector3d station_velocity(int b, const Vector3d& p) const;
  Matrix3Xd station_jacobian(int b, const Vector3d& p) const;   ///< 3 x nu, v = J u
  Vector3d station_bias(int b, const Vector3d& p) const;        ///< Jdot u
  /// Several stations in one sweep (J stacked 3*n x nu; J from Simbody's hinge columns, see model.cpp).
  void stations(const std::vector<int>& b, const std::vector<Vector3d>& p, MatrixXd& J, VectorXd& Jdotu,
                VectorXd& pos, VectorXd& vel) const;

  double kinetic_energy() const;   ///< 1/2 u^T D u (J)
  double potential_energy() const; ///< gravity (zero at z = 0) + springs (J)
  Vector3d com() const;
  Vector3d com_velocity() const;
  Vector3d angular_momentum(const Vector3d& about) const;  ///< sum over bodies, about a world point
  Vector3d body_origin(int b) const;
  Eigen::Matrix3d body_rotation(int b) const;           ///< R_GB (v_world = R v_body)
  Eigen::Matrix<double, 6, 1> body_velocity(int b) const;  ///< (omega, velocity of the origin), world frame
  /// Spatial accelerations (alpha, acceleration of the origin) of every body, world frame, for a given udot
  /// at the current (q, u); one row per spec body.
  MatrixXd body_accelerations(const VectorXd& udot) const;
  double body_pitch(int b) const;  ///< rotation of body b about +y (planar models)

 private:
  RobotSpec spec_;
  std::unique_ptr<SimbodyParts> sb_;
  int nq_ = 0, nu_ = 0;
  std::vector<int> qmap_, umap_;  ///< user index -> Simbody index
  std::vector<std::string> qnames_, unames_;
  std::vector<int> joint_coord_;  ///< per body: user coordinate index of its 1-DoF joint, or -1
  std::vector<int> joint_speed_;  ///< per body: user speed index of its 1-DoF joint, or -1
  std::vector<int> ball_u_, ball_body_;  ///< per ball joint: first user speed index, spec body index
  std::vector<Vector3d> ball_undamped_axis_;  ///< per ball joint: rod axis (body frame, unit) its damping skips, or 0
  VectorXd rotor_diag_;           ///< reflected inertia per speed (nu)
  std::vector<int> act_speed_;    ///< per actuator: its joint's speed index
  std::vector<int> spring_q_, spring_u_;  ///< per spring: its joint's coordinate and speed index
  // Tree structure over the user speeds (model.cpp, "tree-structured mass matrix").
  std::vector<int> bparent_;      ///< per spec body: parent body index (-1: ground)
  std::vector<int> ubody_;        ///< per user speed: the spec body its mobiliser moves
  std::vector<int> ulocal_;       ///< per user speed: its index among the mobiliser's speeds (MobilizerUIndex)
  std::vector<int> uparent_;      ///< per user speed: the previous speed on the path to ground (-1: none)
  std::vector<int> blast_;        ///< per spec body: the last speed on its path to ground (-1: none)
  std::vector<Eigen::Matrix3d> icentral_;  ///< per spec body: central inertia, body frame
  Vector3d rod_axis(int body) const;  ///< the undamped spin axis of a rod's ball joint (model.cpp), or 0
  void update_hinges() const;     ///< hinge columns and body origins at the current state (cached)
  mutable Eigen::Matrix<double, 6, Eigen::Dynamic> hinge_;  ///< per user speed: (w, v of the body origin), G
  mutable std::vector<Vector3d> origin_;  ///< per spec body: origin in G
  mutable bool hinges_valid_ = false;
  MatrixXd L_;                    ///< D = L^T L (lower triangle, tree sparsity)
  VectorXd q_, u_;
  double total_mass_ = 0;
};

}  // namespace plant
