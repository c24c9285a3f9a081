// Robot and terrain descriptions passed to the plant core: flat, validated data (no parsing here).
// The Python loader (plant/robot.py) reads models/robots/*.toml and terrain files, checks every key and fills
// these structs; C++ only re-checks what would otherwise crash (indices, sizes, finiteness).
#pragma once
#include <array>
#include <string>
#include <vector>

namespace plant {

using Vec3d = std::array<double, 3>;

/// One rigid body and the joint to its parent.
struct BodySpec {
  std::string name;
  std::string parent;             ///< parent body name, "world" for the base body
  std::string joint;              ///< joint name (coordinate name for 1-DoF joints); empty for the base
  std::string joint_type = "revolute";  ///< "revolute" | "prismatic" | "ball" | "fixed" (base: RobotSpec::base_type)
  Vec3d joint_origin{0, 0, 0};    ///< child frame origin in the parent frame (m)
  std::array<double, 4> joint_quat{1, 0, 0, 0};  ///< child frame orientation in the parent frame at q = 0 (w, x, y, z)
  Vec3d joint_axis{0, 1, 0};      ///< joint axis in the CHILD frame (= parent frame when joint_quat is identity)
  bool has_range = false;         ///< joint_range given (1-DoF joints)
  double range_lo = 0, range_hi = 0;  ///< limits (rad or m): joint stops when RobotSpec::joint_stop_stiffness > 0
  double damping = 0;             ///< viscous joint damping tau = -c qdot (ball: -c omega), N m s/rad
  /// Ball joint of a two-ball rod only (no child bodies, no contacts, its far end closed by exactly one point
  /// loop): false = `damping` acts on the rod's swing only, not on its spin about the line from the ball centre
  /// to the loop point (a decoupled null mode; docs/plant.md, "Rod spin").
  bool rod_spin_damping = true;
  double frictionloss = 0;        ///< dry joint friction (N m); recorded, not modelled (docs/plant.md)
  double mass = 0;                ///< kg
  Vec3d com{0, 0, 0};             ///< centre of mass in the body frame (m)
  Vec3d inertia_diag{0, 0, 0};    ///< central inertia, diagonal, body axes (kg m^2)
  Vec3d inertia_offdiag{0, 0, 0}; ///< central inertia products (xy, xz, yz) (kg m^2)
};

/// A contact point fixed on a body.
struct ContactSpec {
  std::string name;
  std::string body;
  Vec3d pos{0, 0, 0};             ///< point in the body frame (m); the centre of the contact sphere
  double radius = 0;              ///< contact sphere radius (m): gap = distance of pos to the terrain - radius
  double restitution = 0.0;       ///< normal restitution coefficient e (0 = plastic, thesis (A.3))
  bool bilateral = false;         ///< true: never lifts off, never slips (a pin to the terrain)
  bool enabled = true;            ///< false: the point is ignored (no guard, no force)
  bool release_on_impact = false; ///< true: when another point impacts, this point is released without impulse
                                  ///< (assumption (iv) below (A.3)); false: unilateral LCP-style consistency
  bool ignore_scuffing = false;   ///< true: once released, the point ignores the terrain until it has passed the
                                  ///< stance point along the walking direction (the compass-gait convention)
};

/// Linear spring-damper on a 1-DoF joint coordinate: tau = -k (q - q0) - c qdot.
struct SpringSpec {
  std::string joint;
  double stiffness = 0;  ///< N m / rad (or N / m)
  double rest = 0;       ///< rad (or m)
  double damping = 0;    ///< N m s / rad
};

/// A closed kinematic chain: kind "point": point a on body_a coincides with point b on body_b (ball joint,
/// 3 equations); kind "distance": the two points stay `length` apart (a massless rod, 1 equation).
struct LoopSpec {
  std::string name;
  std::string body_a, body_b;
  Vec3d point_a{0, 0, 0}, point_b{0, 0, 0};
  std::string kind = "point";
  double length = 0;  ///< m, kind "distance" only
};

/// Actuator on a 1-DoF joint; rotor inertia is reflected through the gear ratio (I_r N^2 added to M).
struct ActuatorSpec {
  std::string joint;
  double gear_ratio = 1;
  double rotor_inertia = 0;  ///< kg m^2 (motor side)
  double torque_limit = 0;   ///< N m, joint side, symmetric saturation of the input (0 = none)
  double speed_limit = 0;    ///< rad/s, joint side (informational, 0 = none)
};

struct RobotSpec {
  std::string name;
  std::string source;             ///< file it came from (for messages)
  std::string base_type = "planar";  ///< "planar" (x, z, pitch about +y) | "fixed" | "free" (quaternion)
  double gravity = 9.81;          ///< m/s^2, along -z
  std::vector<BodySpec> bodies;   ///< parents before children; bodies[0] is the base
  std::vector<ContactSpec> contacts;
  std::vector<SpringSpec> springs;
  std::vector<LoopSpec> loops;
  std::vector<ActuatorSpec> actuators;
  bool reflected_inertia = false; ///< add I_r N^2 to the diagonal of M for each actuated joint
  /// Joint stops on every 1-DoF joint with a range: outside [lo, hi] a one-sided spring-damper
  /// -k (q - bound) - c qdot that never pulls the joint outward (0 = no stops; N m/rad or N/m, N m s/rad or N s/m)
  double joint_stop_stiffness = 0;
  double joint_stop_damping = 0;
};

/// Planar terrain patch z = z0 + k_x x + k_y y over [x_min, x_max) x [y_min, y_max).
struct PatchSpec {
  double x_min = -1e300, x_max = 1e300, y_min = -1e300, y_max = 1e300;
  double z0 = 0, k_x = 0, k_y = 0;
  double mu = 1.0;  ///< Coulomb friction coefficient
};

/// At `time` the friction coefficient of patch `patch` (-1: all patches) becomes `mu`.
struct FrictionChangeSpec {
  double time = 0;
  double mu = 1.0;
  int patch = -1;
};

struct TerrainSpec {
  std::vector<PatchSpec> patches;  ///< first containing patch wins; the list must cover the plane
  std::vector<FrictionChangeSpec> friction_changes;
};

/// Integrator and event options.
struct Options {
  /// "adams" | "bdf" (CVODE's linear multistep methods) | "erk" (ARKODE's explicit Runge-Kutta pair erk_table:
  /// a one-step method, every input and event continues at the step size reached; docs/plant.md)
  std::string method = "adams";
  std::string erk_table = "dp5";  ///< method erk: "bs3" | "dp5" | "verner6" | "fehlberg8" (erk_glue.cpp)
  double rtol = 1e-8;
  double atol = 1e-9;
  double max_step = 0.0;          ///< s, 0 = unlimited
  double init_step = 0.0;         ///< s: first step after every restart, 0 = the integrator's estimate
  /// An advance() after which only the inputs (torques, pushes) changed continues CVODE's history instead of
  /// restarting it when the jump's error estimate h |udot+ - udot-| (CVODE's weighted RMS norm) is at most this;
  /// 0: restart at every advance (see HybridPlant::advance).
  double continue_tol = 0.1;
  long max_num_steps = 500000;    ///< per advance() call
  double baumgarte_omega = 20.0;  ///< rad/s, constraint stabilisation a + 2 w v + w^2 p = 0 (0 = off)
  double zeno_speed = 1e-6;       ///< m/s: an impact slower than this is plastic (sustained contact)
  int zeno_count = 50;            ///< this many impacts of one point within zeno_window -> sustained contact
  double zeno_window = 1e-2;      ///< s
  double gap_tol = 1e-9;          ///< m: a point this close to the terrain counts as touching
  double vel_tol = 1e-9;          ///< m/s: normal/tangential speed below this counts as zero
};

}  // namespace plant
