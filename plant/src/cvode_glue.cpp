// CVODE glue: the Integrator of the linear multistep methods (method adams: functional iteration, no Jacobian;
// bdf: dense Newton), its set-up from the options, the C trampolines to HybridPlant::rhs, roots and
// integrator_message, and CVODE's counters. CVODE keeps a history (order, Nordsieck array): it is not a one-step
// method, and HybridPlant continues it across an input jump only by the estimate of input_jump_estimate.
#include "integrator.hpp"

#include <cvode/cvode.h>
#include <sunlinsol/sunlinsol_dense.h>
#include <sunmatrix/sunmatrix_dense.h>
#include <sunnonlinsol/sunnonlinsol_fixedpoint.h>

#include <algorithm>
#include <vector>

namespace plant {

namespace {
int cv_rhs(sunrealtype t, N_Vector y, N_Vector ydot, void* ud) {
  return static_cast<HybridPlant*>(ud)->rhs(t, N_VGetArrayPointer(y), N_VGetArrayPointer(ydot));
}
int cv_roots(sunrealtype t, N_Vector y, sunrealtype* g, void* ud) {
  return static_cast<HybridPlant*>(ud)->roots(t, N_VGetArrayPointer(y), g);
}
#if SUNDIALS_VERSION_MAJOR < 7
void cv_err(int code, const char*, const char* function, char* msg, void* ud) {
  static_cast<HybridPlant*>(ud)->integrator_message(code, function, msg);
}
#endif

void cv_check(int flag, const char* what) {
  if (flag < 0)
    throw std::runtime_error(std::string("CVODE ") + what + " failed: " + flag_name(CVodeGetReturnFlagName, flag));
}

class Cvode : public Integrator {
 public:
  Cvode(HybridPlant& plant, const Options& opt, int n, double t, const double* y0, int n_roots) : s_(n, y0) {
    const bool bdf = opt.method == "bdf";
    mem_ = CVodeCreate(bdf ? CV_BDF : CV_ADAMS, s_.ctx);
    if (!mem_) throw std::runtime_error("CVodeCreate failed");
    cv_check(CVodeInit(mem_, cv_rhs, t, s_.y), "CVodeInit");
    cv_check(CVodeSetUserData(mem_, &plant), "CVodeSetUserData");
#if SUNDIALS_VERSION_MAJOR < 7
    // CVODE's messages go to the event log (warnings) or the exception text (errors), never to stderr.
    cv_check(CVodeSetErrHandlerFn(mem_, cv_err, &plant), "CVodeSetErrHandlerFn");
#endif
    cv_check(CVodeSStolerances(mem_, opt.rtol, opt.atol), "CVodeSStolerances");
    if (bdf) {
      A_ = SUNDenseMatrix(n, n, s_.ctx);
      LS_ = SUNLinSol_Dense(s_.y, A_, s_.ctx);
      cv_check(CVodeSetLinearSolver(mem_, LS_, A_), "CVodeSetLinearSolver");
    } else {
      NLS_ = SUNNonlinSol_FixedPoint(s_.y, 0, s_.ctx);  // Adams: functional iteration, no Jacobian
      cv_check(CVodeSetNonlinearSolver(mem_, NLS_), "CVodeSetNonlinearSolver");
    }
    cv_check(CVodeSetMaxNumSteps(mem_, opt.max_num_steps), "CVodeSetMaxNumSteps");
    if (opt.max_step > 0) cv_check(CVodeSetMaxStep(mem_, opt.max_step), "CVodeSetMaxStep");
    // A fixed first step depends on nothing but the options, so a restored snapshot continues bit-identically.
    cv_check(CVodeSetInitStep(mem_, opt.init_step), "CVodeSetInitStep");
    if (n_roots > 0) {
      cv_check(CVodeRootInit(mem_, n_roots, cv_roots), "CVodeRootInit");
      std::vector<int> dir(n_roots, -1);  // every guard: positive while valid, event when it becomes <= 0
      cv_check(CVodeSetRootDirection(mem_, dir.data()), "CVodeSetRootDirection");
    }
  }
  ~Cvode() override {
    if (mem_) CVodeFree(&mem_);
    if (NLS_) SUNNonlinSolFree(NLS_);
    if (LS_) SUNLinSolFree(LS_);
    if (A_) SUNMatDestroy(A_);
  }
  bool one_step() const override { return false; }
  void restart(double t, const double* y) override {
    bank_counters(true);
    s_.load(y);
    cv_check(CVodeReInit(mem_, t, s_.y), "CVodeReInit");
    bank_counters(false);
  }
  void resume(double, const double*) override {
    throw std::logic_error("CVODE keeps a history: it is restarted or continued, never resumed");
  }
  bool step(double t_stop, double* y, double& t, StepEnd& end, std::string& failure) override {
    cv_check(CVodeSetStopTime(mem_, t_stop), "CVodeSetStopTime");
    sunrealtype tret = t;
    const int flag = CVode(mem_, t_stop, s_.y, &tret, CV_ONE_STEP);
    t = tret;
    if (flag < 0) {
      failure = flag_name(CVodeGetReturnFlagName, flag);
      return false;
    }
    s_.finish(flag, y, end);
    return true;
  }
  void root_info(int* found) override { cv_check(CVodeGetRootInfo(mem_, found), "CVodeGetRootInfo"); }
  double next_step() override {
    sunrealtype h = 0;
    cv_check(CVodeGetCurrentStep(mem_, &h), "CVodeGetCurrentStep");
    return h;
  }

 protected:
  IntegratorStats run_counters() const override {
    IntegratorStats s;
    CVodeGetNumSteps(mem_, &s.steps);
    CVodeGetNumRhsEvals(mem_, &s.rhs_evals);
    CVodeGetNumErrTestFails(mem_, &s.err_test_fails);
    CVodeGetNumNonlinSolvIters(mem_, &s.nonlin_iters);
    CVodeGetNumNonlinSolvConvFails(mem_, &s.nonlin_conv_fails);
    CVodeGetNumGEvals(mem_, &s.root_evals);
    return s;
  }

 private:
  SunState s_;
  void* mem_ = nullptr;
  SUNMatrix A_ = nullptr;
  SUNLinearSolver LS_ = nullptr;
  SUNNonlinearSolver NLS_ = nullptr;
};
}  // namespace

std::unique_ptr<Integrator> make_cvode(HybridPlant& plant, const Options& opt, int n, double t, const double* y,
                                       int n_roots) {
  return std::unique_ptr<Integrator>(new Cvode(plant, opt, n, t, y, n_roots));
}

}  // namespace plant
