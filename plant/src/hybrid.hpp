// HybridPlant: the hybrid simulator. CVODE owns time; each contact point is free, stick or slip; guards are
// CVODE root functions; the reset is the inelastic impact (A.3) generalised to any set of contacts.
//
// Guards (every root function is positive while its mode is valid and is located when it crosses to <= 0,
// direction -1, like a "positive then non-positive" witness):
//   free  : gap(q) = n . (p - p_surface)                 touchdown        -> impact reset
//   stick : lambda_n / (m g)                              lift-off         -> free
//           (mu lambda_n - |lambda_t|) / (m g)            leaves the cone  -> slip, direction -lambda_t/|lambda_t|
//   slip  : lambda_n / (m g)                              lift-off         -> free
//           v_t . s                                       sliding stops    -> stick (or slip the other way)
// A point that enters the terrain without a touchdown (released by an impact while moving down, assumption
// (iv) below (A.3), or crossing a patch edge from the side) is "disarmed"; its guard is -gap and it re-arms
// when it comes out (hysteresis against re-triggering). A point that leaves the terrain (rebound, lift-off) first
// watches its normal speed v_n and arms the gap guard at the apex v_n = 0, so that the gap guard always starts
// strictly positive.
#pragma once
#include <Eigen/Dense>
#include <array>
#include <deque>
#include <memory>
#include <stdexcept>
#include <string>
#include <vector>

#include "model.hpp"
#include "spec.hpp"

namespace plant {

enum class Mode { Free = 0, Stick = 1, Slip = 2 };
const char* mode_name(Mode m);

/// One entry of the event log.
struct Event {
  double t = 0;          ///< s
  std::string kind;      ///< touchdown | impact | release | liftoff | stick_to_slip | slip_to_stick | zeno |
                         ///< rearm | disarm | friction_change | painleve | jam | unjam | contact | warning
  int contact = -1;      ///< contact index (-1: none)
  double value = 0;      ///< kind-dependent: impact: normal impulse (N s); touchdown: approach speed (m/s);
                         ///< friction_change: new mu
  std::string detail;
};

/// Integrator failure: time and message; the plant keeps the last good state.
class IntegratorError : public std::runtime_error {
 public:
  IntegratorError(double t, const std::string& msg) : std::runtime_error(msg), time(t) {}
  double time;
};

/// Terrain: piecewise-planar patches z = z0 + k_x x + k_y y with a friction coefficient each.
class Terrain {
 public:
  explicit Terrain(const TerrainSpec& spec);
  int patch_at(double x, double y) const;
  /// Unit normal n and tangents t1 (in the x-z plane when planar), t2 = n x t1.
  void frame(int patch, bool planar, Vector3d& n, Vector3d& t1, Vector3d& t2) const;
  double gap(int patch, bool planar, const Vector3d& p) const;  ///< signed distance along n (m)
  double mu(int patch) const { return spec_.patches[patch].mu; }
  TerrainSpec& spec() { return spec_; }
  const TerrainSpec& spec() const { return spec_; }

 private:
  TerrainSpec spec_;
};

/// Per-point hybrid state.
struct ContactState {
  Mode mode = Mode::Free;
  bool armed = true;        ///< gap guard armed (see header comment)
  bool rising = false;      ///< just left the terrain: the guard is v_n until the apex, then the gap
                            ///< (a flight shorter than one integrator step is not missed)
  Vector3d anchor{0, 0, 0}; ///< stick: the point on the surface it is held at
  Vector3d slip_dir{1, 0, 0};  ///< slip: unit sliding direction (world, tangent)
  int patch = 0;            ///< terrain patch it touches
  double gap_ref = 0;       ///< m: the gap it left the terrain at; the touchdown guard is gap - gap_ref
                            ///< (hysteresis: the integrator's position error at the event does not hide the
                            ///< next touchdown)
  bool jammed = false;      ///< stick held outside the cone: no consistent slip (Painleve); guard: back inside
  std::deque<double> impact_times;  ///< for Zeno detection
};

/// Result of the generalised impact map (A.3).
struct ImpactResult {
  VectorXd u_plus;                  ///< post-impact speeds (nu)
  std::vector<Vector3d> impulse;    ///< per contact, world frame (N s)
  std::vector<Mode> impact_mode;    ///< per contact: Free (no impulse), Stick, Slip (impulse on the cone)
  std::vector<Mode> post_mode;      ///< per contact mode after the impact
  std::vector<int> released;        ///< contacts released for a pulling impulse
  std::vector<int> captured;        ///< contacts held by the capture rule (a separation below the capture speed)
  /// Contacts of S whose impulse is frictionless although they push (P_n > 0) and slide: the fallback of the
  /// active set when no slipping impulse on the cone was found for them (entered slipping more than 4 times, or
  /// the slipping impulse pulled). Their impulse is off the Coulomb cone by mu; impact_mode says Slip.
  std::vector<int> frictionless;
  int iterations = 0;
};

/// Constrained dynamics at the current model state.
struct Dynamics {
  VectorXd udot;
  std::vector<double> lambda_n;       ///< per contact normal force (N), 0 when free
  std::vector<Eigen::Vector2d> lambda_t;  ///< per contact tangential force in (t1, t2) (N)
  std::vector<Vector3d> force;        ///< per contact world force (N)
  std::vector<double> gap, v_n, a_n;  ///< per contact
  std::vector<double> delassus_n;     ///< per slipping contact: n.J D^-1 J^T (n - mu s) (1/kg); <= 0: Painleve
  std::vector<Vector3d> v_t;          ///< per contact tangential velocity (world)
  std::vector<Vector3d> a_t;          ///< per contact tangential acceleration (world)
  std::vector<Vector3d> n, t1, t2;
  std::vector<int> patch;
  VectorXd pos, vel;                  ///< stacked contact positions/velocities (3 nc)
  MatrixXd J;                         ///< stacked contact Jacobians (3 nc x nu)
};

/// Integrator work since construction (diagnostic): CVODE's counters summed over its restarts, and the number of
/// constrained-dynamics solves (right-hand sides, root functions, mode consistency passes).
struct IntegratorStats {
  long steps = 0;             ///< integrator steps (accepted)
  long rhs_evals = 0;         ///< right-hand side evaluations requested by the integrator
  long err_test_fails = 0;    ///< local error test failures
  long nonlin_iters = 0;      ///< nonlinear (functional or Newton) iterations
  long nonlin_conv_fails = 0; ///< nonlinear solver convergence failures
  long root_evals = 0;        ///< root function (guard) evaluations
  long reinits = 0;           ///< integrator restarts (events, mode or state changes, snapshots, large input jumps)
  long continuations = 0;     ///< advance() calls that continued the integrator (only the inputs had changed)
  long solves = 0;            ///< constrained-dynamics solves computed, any caller
  long solve_reuses = 0;      ///< solves answered by the previous one (identical inputs: see solve_key)
};

struct ExternalForce {
  int body = -1;
  Vector3d point{0, 0, 0};   ///< body frame (m)
  Vector3d force{0, 0, 0};   ///< world frame (N) at t0
  Vector3d rate{0, 0, 0};    ///< N/s (first-order hold)
  double t0 = 0;
};

class HybridPlant {
 public:
  HybridPlant(const RobotSpec& robot, const TerrainSpec& terrain, const Options& options);
  ~HybridPlant();
  HybridPlant(const HybridPlant&) = delete;
  HybridPlant& operator=(const HybridPlant&) = delete;

  Model& model() { return model_; }
  const Options& options() const { return opt_; }
  Terrain& terrain() { return terrain_; }
  int num_contacts() const { return int(cs_.size()); }
  int contact_index(const std::string& name) const;
  const std::vector<ContactState>& contact_states() const { return cs_; }

  /// Sets time and state; modes are re-derived (points touching and pressed become stick).
  void set_state(double t, const VectorXd& q, const VectorXd& u);
  /// Forces a mode (Stick anchors the point where it is), then re-checks consistency.
  void set_mode(int contact, Mode m);
  /// Forces every contact's mode at once (one per contact), then re-checks consistency of the whole set.
  void set_modes(const std::vector<Mode>& modes);
  void set_contact_enabled(int contact, bool enabled);
  /// Disarm a free point's touchdown guard until it has come out of the terrain (or re-arm it).
  void set_armed(int contact, bool armed);
  double time() const { return t_; }
  VectorXd q() const { return x_.head(model_.nq()); }
  VectorXd u() const { return x_.tail(model_.nu()); }

  void set_torques(const VectorXd& tau);  ///< actuator order, held until changed; non-finite -> invalid_argument
  const VectorXd& torques() const { return tau_; }
  void set_external_force(int body, const Vector3d& point, const Vector3d& force, const Vector3d& rate);
  void clear_external_forces() { ext_.clear(); }

  /// Integrates to t_end with every event inside; returns the events of this call (also appended to the log).
  /// With `stop_on` non-empty, returns right after the first event whose kind is listed (time = event time).
  /// With `defer_settle` and "impact" in `stop_on`, a stop at an impact returns right after the impact map,
  /// before the post-impact contact modes are judged under the inputs: an event-triggered controller sets its
  /// post-impact torques (u = k(x+), as a continuous feedback law would), and the next advance() settles the
  /// modes with them.
  std::vector<Event> advance(double t_end, const std::vector<std::string>& stop_on = {}, bool defer_settle = false);
  const std::vector<Event>& event_log() const { return log_; }
  void clear_event_log() { log_.clear(); impact_energy_.clear(); }
  long impact_count() const { return impacts_; }
  /// Impacts whose impulse needed the active set's frictionless fallback (ImpactResult::frictionless) at a point.
  long frictionless_fallback_count() const { return fallback_impacts_; }
  /// Every impact reset since construction (or the last clear_event_log): time, kinetic energy before and after
  /// (J); positions do not jump, so this is the mechanical energy change across the impact.
  const std::vector<std::array<double, 3>>& impact_energies() const { return impact_energy_; }

  /// Constrained dynamics at the current state and modes.
  Dynamics dynamics();
  /// The generalised impact map (A.3) at (q, u^-) with `impacting` touching down; does not change the plant.
  ImpactResult impact_map(const VectorXd& q, const VectorXd& u, const std::vector<int>& impacting,
                          const std::vector<Mode>& modes, const std::vector<double>& restitution);

  /// The complete hybrid state as plain doubles (time, q, u, held torques and pushes, per-contact mode,
  /// arming, anchor, slip direction, patch, gap_ref, terrain friction, counters): restore() of it continues
  /// bit-identically. Layout: see serialize() in snapshot.cpp; the size depends only on the model.
  /// A snapshot carries no integrator history: a restored plant restarts CVODE at its next advance(). Whoever
  /// takes a snapshot to continue from it later calls restart_integrator() too, so that the saving plant and a
  /// restored one continue bit-identically (plant.Plant.save, the plant FMUs' fmi2GetFMUstate).
  std::vector<double> serialize() const;
  void restart_integrator() { history_key_.clear(); }  ///< the next advance() restarts CVODE
  void deserialize(const std::vector<double>& data);

  double max_constraint_drift() const { return max_drift_; }  ///< m, since last reset
  void reset_constraint_drift() { max_drift_ = 0; }
  long num_rhs_evals() const { return nrhs_; }
  IntegratorStats integrator_stats() const;  ///< cumulative counters (see IntegratorStats)
  /// Evaluates the right-hand side n times at the current state, each a computed solve (benchmarking the
  /// dynamics; no memo); returns xdot.
  VectorXd eval_rhs(int n);

  // Integrator callbacks (public for the C trampolines of cvode_glue.cpp and erk_glue.cpp).
  void integrator_message(int code, const char* function, const char* msg);
  int rhs(double t, const double* x, double* xdot);
  int roots(double t, const double* x, double* g);

 private:
  void load(double t, const double* x);  ///< set model state from a CVODE vector
  /// The constrained dynamics at the model's current (q, u) for the given modes; returns one of the last few
  /// results when every input is bitwise the same (solve_key), e.g. CVODE's first right-hand side and guards
  /// after a restart at the state the mode consistency pass has just solved.
  const Dynamics& solve(double t, const std::vector<Mode>& modes);  ///< valid until kMemo further solves
  Dynamics compute_dynamics(double t, const std::vector<Mode>& modes);
  /// Every input of compute_dynamics as doubles: t, q, u, torques, pushes, and per contact the mode, enabled flag,
  /// anchor, slip direction, patch, and the friction of every patch.
  void solve_key(double t, const std::vector<Mode>& modes, std::vector<double>& key) const;
  void settle(double t, const std::vector<int>& not_resting = {});
  /// Returns true if it applied an impact map; with `defer_settle` the post-event settle is then left to the next
  /// advance() (pending_apex_ keeps the points at their apex for it).
  bool handle_roots(double t, const int* found, bool defer_settle = false);
  void apply_impact(double t, const std::vector<int>& touching, const std::vector<int>& forced = {});
  void stick_at(int i, const Dynamics& d);
  void assign_mode(int i, Mode m);  ///< set_mode without the consistency pass
  /// Points in stick that may share the load of their body with other sticking points (no slipping point on it).
  std::vector<char> sticking_groups(const std::vector<Mode>& modes) const;
  /// Redistributes the normal and tangential multipliers (forces or impulses) of sticking points on one body
  /// within the null space of the body wrench (see contact_forces.cpp, "indeterminate sets").
  void redistribute_groups(const std::vector<Vector3d>& p, const std::vector<Vector3d>& n,
                           const std::vector<Vector3d>& t1, const std::vector<Vector3d>& t2,
                           const std::vector<char>& sticking, std::vector<double>& N,
                           std::vector<Eigen::Vector2d>& T) const;
  /// Stick -> slip at point i: the slip direction s = -lambda_t/|lambda_t| if the resulting motion slides along
  /// it (a_t . s >= 0), else -s if that is consistent, else the point stays stuck (logged). Returns true if
  /// the point slips.
  bool start_slip(double t, int i, const Dynamics& d, const char* why);
  void log(double t, const std::string& kind, int c, double v, const std::string& detail = "");
  /// h |udot(new inputs) - udot(old inputs)| at the current state in CVODE's weighted RMS norm (h: CVODE's next
  /// step; the old udot from the guards at the last step's end); infinite when those are not at this state.
  double input_jump_estimate();
  /// The hybrid state that CVODE's history belongs to: serialize() without the inputs (torques, pushes) and the
  /// counters (impacts, drift).
  std::vector<double> continuation_key() const;
  void init_integrator();  ///< the integrator the option method names (integrator.hpp)
  /// Restarts the integrator at (t_, x_), every history and the step size forgotten (CVODE at order 1): after an
  /// event, a friction change, a new state, a snapshot, or an input jump too large for CVODE to continue. (A
  /// one-step method resumes at its step size after an input jump alone, see advance; after an event it restarts
  /// too: a step of the size reached before the event can step over a guard that changes sign twice within it,
  /// e.g. a slip that stops right after it started.)
  void reinit_integrator();
  void measure_drift();
  std::vector<Mode> modes() const;

  Model model_;
  Terrain terrain_;
  Options opt_;
  std::vector<ContactState> cs_;
  std::vector<int> cbody_;
  std::vector<Vector3d> cpos_;
  std::vector<int> lbody_;         ///< loop stations: 2 per loop (a, b)
  std::vector<double> crad_;       ///< per contact: sphere radius (gap of the centre minus the radius)
  std::vector<double> llen_;       ///< per loop: rod length (kind "distance"), or -1 (kind "point")
  std::vector<Vector3d> lpos_;
  std::vector<bool> enabled_;
  double t_ = 0;
  VectorXd x_;                     ///< [q; u]
  VectorXd tau_;
  std::vector<ExternalForce> ext_;
  std::vector<Event> log_;
  std::vector<std::array<double, 3>> impact_energy_;
  std::vector<Event>* sink_ = nullptr;
  long impacts_ = 0;
  long fallback_impacts_ = 0;
  double max_drift_ = 0;
  long nrhs_ = 0;
  static constexpr int kMemo = 4;  ///< solves remembered
  std::array<std::vector<double>, kMemo> memo_key_;  ///< their inputs (solve_key)
  std::array<Dynamics, kMemo> memo_;                 ///< their results
  int memo_next_ = 0;              ///< the slot the next solve overwrites
  std::vector<double> key_;        ///< scratch
  IntegratorStats stats_;          ///< restarts, continuations and solves (the integrator keeps its own counters)
  size_t next_fc_ = 0;             ///< next friction change
  std::vector<int> pending_apex_;  ///< points at their apex when a post-impact settle was deferred
  /// continuation_key() at the end of the last completed advance(); empty when CVODE must restart (a snapshot
  /// was taken, an advance stopped early or failed)
  std::vector<double> history_key_;
  double guard_t_ = -1e300;        ///< time of the last root function evaluation
  VectorXd guard_udot_;            ///< its udot
  std::string cb_error_;
  int n_warnings_ = 0;             ///< CVODE warnings logged in this advance() (capped)
  std::unique_ptr<class Integrator> integ_;
  double weight_ = 1;              ///< m g (N), scale of force guards
};

}  // namespace plant
