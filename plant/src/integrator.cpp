// HybridPlant's side of the integrator (integrator.hpp): the choice of the integrator from the options
// (init_integrator), its restarts (reinit_integrator), the callbacks every integrator calls (rhs: xdot = [qdot(q,
// u); udot] of the constrained dynamics; integrator_message), eval_rhs (every evaluation a computed solve),
// input_jump_estimate (whether an input jump continues CVODE's history) and integrator_stats. The integrators
// themselves: cvode_glue.cpp (adams, bdf), erk_glue.cpp (erk); the root functions are in events.cpp, the
// dynamics in contact_forces.cpp.
#include "integrator.hpp"

#include <arkode/arkode.h>
#include <cvode/cvode.h>

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <string>

namespace plant {

SunState::SunState(int n_, const double* y0) : n(n_) {
#if SUNDIALS_VERSION_MAJOR >= 7
  if (SUNContext_Create(SUN_COMM_NULL, &ctx) != 0) throw std::runtime_error("SUNContext_Create failed");
#else
  if (SUNContext_Create(nullptr, &ctx) != 0) throw std::runtime_error("SUNContext_Create failed");
#endif
  y = N_VNew_Serial(n, ctx);
  load(y0);
}

SunState::~SunState() {
  if (y) N_VDestroy(y);
  if (ctx) SUNContext_Free(&ctx);
}

void SunState::load(const double* v) { std::copy(v, v + n, N_VGetArrayPointer(y)); }

void SunState::finish(int flag, double* out, StepEnd& end) const {
  static_assert(CV_TSTOP_RETURN == ARK_TSTOP_RETURN && CV_ROOT_RETURN == ARK_ROOT_RETURN, "flags differ");
  std::copy(N_VGetArrayPointer(y), N_VGetArrayPointer(y) + n, out);
  end = flag == CV_ROOT_RETURN ? StepEnd::Root : flag == CV_TSTOP_RETURN ? StepEnd::StopTime : StepEnd::Interior;
}

std::string flag_name(char* (*get_name)(long), int flag) {
  char* s = get_name(flag);
  const std::string out = s ? s : "unknown flag " + std::to_string(flag);
  free(s);
  return out;
}

void HybridPlant::init_integrator() {
  if (opt_.method != "adams" && opt_.method != "bdf" && opt_.method != "erk")
    throw std::invalid_argument("options: method '" + opt_.method + "' unknown; valid: adams, bdf, erk");
  if (!(opt_.init_step >= 0) || !std::isfinite(opt_.init_step))
    throw std::invalid_argument("options: init_step must be a finite number >= 0 (s; 0 = the integrator's estimate), "
                                "got " + std::to_string(opt_.init_step));
  if (!(opt_.continue_tol >= 0) || !std::isfinite(opt_.continue_tol))
    throw std::invalid_argument("options: continue_tol must be a finite number >= 0 (0 = restart at every advance), "
                                "got " + std::to_string(opt_.continue_tol));
  const int n = model_.nq() + model_.nu();
  const int nr = 2 * num_contacts();
  integ_ = opt_.method == "erk" ? make_erk(*this, opt_, n, t_, x_.data(), nr)
                                : make_cvode(*this, opt_, n, t_, x_.data(), nr);
}

IntegratorStats HybridPlant::integrator_stats() const {
  IntegratorStats s = integ_->counters();
  s.reinits = stats_.reinits;
  s.continuations = stats_.continuations;
  s.solves = stats_.solves;
  s.solve_reuses = stats_.solve_reuses;
  return s;
}

void HybridPlant::reinit_integrator() {
  ++stats_.reinits;
  integ_->restart(t_, x_.data());
}

// A continued step after a jump of the inputs integrates the new udot with the Adams weights of the old history:
// its error is about h |udot+ - udot-| (the old derivatives weigh 1 - beta_0). Measured like CVODE's error test
// (weights 1 / (rtol |y| + atol), RMS over all of y; q does not jump).
double HybridPlant::input_jump_estimate() {
  const double eps = 1e-12 * std::max(1.0, std::abs(t_));
  if (!(std::abs(guard_t_ - t_) <= eps) || guard_udot_.size() != model_.nu()) return HUGE_VAL;
  load(t_, x_.data());
  const Dynamics& d = solve(t_, modes());  // the settle pass has just solved this
  const double h = integ_->next_step();
  const int nq = model_.nq(), nu = model_.nu();
  double s = 0;
  for (int i = 0; i < nu; ++i) {
    const double e = h * (d.udot[i] - guard_udot_[i]) / (opt_.rtol * std::abs(x_[nq + i]) + opt_.atol);
    s += e * e;
  }
  return std::sqrt(s / (nq + nu));
}

int HybridPlant::rhs(double t, const double* x, double* xdot) {
  try {
    ++nrhs_;
    load(t, x);
    const Dynamics& d = solve(t, modes());  // no copy: nothing else is solved before d is used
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

void HybridPlant::integrator_message(int code, const char* function, const char* msg) {
  std::string m = std::string(function ? function : "integrator") + ": " + (msg ? msg : "");
  if (code < 0) {
    cb_error_ = cb_error_.empty() ? m : cb_error_ + "; " + m;
    return;
  }
  if (n_warnings_++ < 10) log(t_, "warning", -1, 0, m);
}

// Each of the n evaluations computes the solve (the memo would answer all but the first one at the same state).
VectorXd HybridPlant::eval_rhs(int n) {
  VectorXd xdot(x_.size());
  const int nq = model_.nq();
  for (int k = 0; k < n; ++k) {
    load(t_, x_.data());
    const Dynamics d = compute_dynamics(t_, modes());
    xdot.head(nq) = model_.qdot(model_.u());
    xdot.tail(model_.nu()) = d.udot;
    if (!d.udot.allFinite()) throw std::runtime_error("rhs failed: non-finite accelerations");
  }
  load(t_, x_.data());
  return xdot;
}

}  // namespace plant
