// CVODE glue of HybridPlant: the integrator's set-up (init_cvode, reinit_cvode), the C trampolines and the
// callbacks it calls (rhs: xdot = [qdot(q, u); udot] of the constrained dynamics; cvode_message), eval_rhs.
// The root functions are in events.cpp, the dynamics in contact_forces.cpp.
#include "cvode_glue.hpp"

#include <algorithm>
#include <cmath>
#include <string>

namespace plant {

// ---------------------------------------------------------------------------------------------- CVODE
namespace {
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
  if (!(opt_.init_step >= 0) || !std::isfinite(opt_.init_step))
    throw std::invalid_argument("options: init_step must be a finite number >= 0 (s; 0 = CVODE's estimate), got " +
                                std::to_string(opt_.init_step));
  if (!(opt_.continue_tol >= 0) || !std::isfinite(opt_.continue_tol))
    throw std::invalid_argument("options: continue_tol must be a finite number >= 0 (0 = restart at every advance), "
                                "got " +
                                std::to_string(opt_.continue_tol));
  // A fixed first step depends on nothing but the options, so a restored snapshot continues bit-identically.
  cv_check(CVodeSetInitStep(cv_->mem, opt_.init_step), "CVodeSetInitStep");
  const int nr = 2 * num_contacts();
  if (nr > 0) {
    cv_check(CVodeRootInit(cv_->mem, nr, cv_roots), "CVodeRootInit");
    std::vector<int> dir(nr, -1);  // every guard: positive while valid, event when it becomes <= 0
    cv_check(CVodeSetRootDirection(cv_->mem, dir.data()), "CVodeSetRootDirection");
  }
}

namespace {
// CVODE's own counters of the current run (they restart at every CVodeReInit).
IntegratorStats cvode_counters(void* mem) {
  IntegratorStats s;
  CVodeGetNumSteps(mem, &s.steps);
  CVodeGetNumRhsEvals(mem, &s.rhs_evals);
  CVodeGetNumErrTestFails(mem, &s.err_test_fails);
  CVodeGetNumNonlinSolvIters(mem, &s.nonlin_iters);
  CVodeGetNumNonlinSolvConvFails(mem, &s.nonlin_conv_fails);
  CVodeGetNumGEvals(mem, &s.root_evals);
  return s;
}
void add_counters(IntegratorStats& a, const IntegratorStats& b) {
  a.steps += b.steps;
  a.rhs_evals += b.rhs_evals;
  a.err_test_fails += b.err_test_fails;
  a.nonlin_iters += b.nonlin_iters;
  a.nonlin_conv_fails += b.nonlin_conv_fails;
  a.root_evals += b.root_evals;
}
}  // namespace

IntegratorStats HybridPlant::integrator_stats() const {
  IntegratorStats s = stats_;
  add_counters(s, cvode_counters(cv_->mem));
  return s;
}

void HybridPlant::reinit_cvode() {
  const int n = model_.nq() + model_.nu();
  add_counters(stats_, cvode_counters(cv_->mem));
  ++stats_.reinits;
  std::copy(x_.data(), x_.data() + n, N_VGetArrayPointer(cv_->y));
  cv_check(CVodeReInit(cv_->mem, t_, cv_->y), "CVodeReInit");
}

// A continued step after a jump of the inputs integrates the new udot with the Adams weights of the old history:
// its error is about h |udot+ - udot-| (the old derivatives weigh 1 - beta_0). Measured like CVODE's error test
// (weights 1 / (rtol |y| + atol), RMS over all of y; q does not jump).
double HybridPlant::input_jump_estimate() {
  const double eps = 1e-12 * std::max(1.0, std::abs(t_));
  if (!(std::abs(guard_t_ - t_) <= eps) || guard_udot_.size() != model_.nu()) return HUGE_VAL;
  load(t_, x_.data());
  const Dynamics& d = solve(t_, modes());  // the settle pass has just solved this
  double h = 0;
  cv_check(CVodeGetCurrentStep(cv_->mem, &h), "CVodeGetCurrentStep");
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

void HybridPlant::cvode_message(int code, const char* function, const char* msg) {
  std::string m = std::string(function ? function : "CVODE") + ": " + (msg ? msg : "");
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
