// Private header of the plant core (not installed, not part of the API): the one integrator interface that
// HybridPlant::advance drives, whichever family the option `method` picks: CVODE's linear multistep methods
// (adams, bdf; cvode_glue.cpp) or ARKODE's explicit Runge-Kutta pairs (erk; erk_glue.cpp). Both integrate
// xdot = HybridPlant::rhs and locate the zeros of HybridPlant::roots (2 per contact, direction -1 each); the
// events, modes and snapshots are HybridPlant's and the same for every method.
#pragma once
#include "hybrid.hpp"

#include <nvector/nvector_serial.h>
#include <sundials/sundials_config.h>

#include <memory>
#include <stdexcept>
#include <string>

namespace plant {

/// How one step ended.
enum class StepEnd { Interior, StopTime, Root };

class Integrator {
 public:
  virtual ~Integrator() = default;
  /// A one-step method carries nothing from one step to the next but its step size: after an input jump it
  /// resumes at the step size reached (resume), with no restart ramp and no estimate of the jump.
  virtual bool one_step() const = 0;
  /// Forgets every history (CVODE: order 1; both: the first step as the option init_step says) and starts
  /// from (t, y).
  virtual void restart(double t, const double* y) = 0;
  /// One-step methods only: starts from (t, y) with the step size kept; the first stage is evaluated anew,
  /// at the current inputs.
  virtual void resume(double t, const double* y) = 0;
  /// One step towards t_stop, never past it; y (n values) and t are the step's end or the located root.
  /// Returns false on failure (`failure` then names the integrator's flag).
  virtual bool step(double t_stop, double* y, double& t, StepEnd& end, std::string& failure) = 0;
  /// After StepEnd::Root: found[i] != 0 for the root functions that crossed zero.
  virtual void root_info(int* found) = 0;
  /// The step size the next step will attempt (s).
  virtual double next_step() = 0;
  /// Steps, right-hand sides, error-test failures, nonlinear iterations and failures, root evaluations since
  /// construction (summed over restarts).
  IntegratorStats counters() const {
    IntegratorStats s = done_;
    add(s, run_counters(), 1);
    add(s, base_, -1);
    return s;
  }

 protected:
  /// The integrator's own counters (they may restart at a re-initialisation).
  virtual IntegratorStats run_counters() const = 0;
  /// Call before a re-initialisation (`before` true) and after it (false): keeps counters() cumulative.
  void bank_counters(bool before) {
    if (before) {
      add(done_, run_counters(), 1);
      add(done_, base_, -1);
    } else {
      base_ = run_counters();
    }
  }

 private:
  static void add(IntegratorStats& a, const IntegratorStats& b, long sign) {
    a.steps += sign * b.steps;
    a.rhs_evals += sign * b.rhs_evals;
    a.err_test_fails += sign * b.err_test_fails;
    a.nonlin_iters += sign * b.nonlin_iters;
    a.nonlin_conv_fails += sign * b.nonlin_conv_fails;
    a.root_evals += sign * b.root_evals;
  }
  IntegratorStats done_;  ///< finished runs
  IntegratorStats base_;  ///< run_counters() right after the last re-initialisation
};

/// The SUNDIALS context and state vector of one integrator (either family), and what a step's return flag means.
struct SunState {
  SunState(int n, const double* y0);
  ~SunState();
  SunState(const SunState&) = delete;
  SunState& operator=(const SunState&) = delete;
  void load(const double* y);  ///< y (n values) into the vector
  /// After a step that returned `flag` >= 0 (CVODE's and ARKODE's flags agree: 1 stop time, 2 root): the vector
  /// into y and how the step ended.
  void finish(int flag, double* y, StepEnd& end) const;
  int n;
  SUNContext ctx = nullptr;
  N_Vector y = nullptr;
};

/// The name of a SUNDIALS return flag from `get_name` (CVodeGetReturnFlagName, ERKStepGetReturnFlagName: they
/// return a string the caller frees).
std::string flag_name(char* (*get_name)(long), int flag);

/// CVODE, method adams (functional iteration) or bdf (dense Newton); cvode_glue.cpp.
std::unique_ptr<Integrator> make_cvode(HybridPlant& plant, const Options& opt, int n, double t, const double* y,
                                       int n_roots);
/// ARKODE ERKStep with the explicit Runge-Kutta pair named by opt.erk_table; erk_glue.cpp.
std::unique_ptr<Integrator> make_erk(HybridPlant& plant, const Options& opt, int n, double t, const double* y,
                                     int n_roots);

}  // namespace plant
