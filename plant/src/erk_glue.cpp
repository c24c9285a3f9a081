// ARKODE glue: the Integrator of the explicit Runge-Kutta pairs (method erk, ARKODE's ERKStep; the pair named
// by the option erk_table), its set-up from the options, the C trampolines to HybridPlant::rhs, roots and
// integrator_message, and ERKStep's counters. A one-step method: nothing but the step size carries over from
// one step to the next, so an input jump needs no restart ramp (resume: ERKStepReset keeps the step size and
// evaluates the first stage anew at the new inputs; a first-same-as-last stage of the old inputs is never
// reused). After an event HybridPlant restarts it (ERKStepReInit: the first step estimated anew).
#include "integrator.hpp"

#include <arkode/arkode_erkstep.h>

#include <algorithm>
#include <vector>

namespace plant {

namespace {
/// ERKStep's user data. ARKODE 5.4 zeroes its root-evaluation counter at the first step after ERKStepReset, so
/// the trampoline counts them.
struct Callbacks {
  HybridPlant* plant;
  long root_evals = 0;
};
int erk_rhs(sunrealtype t, N_Vector y, N_Vector ydot, void* ud) {
  return static_cast<Callbacks*>(ud)->plant->rhs(t, N_VGetArrayPointer(y), N_VGetArrayPointer(ydot));
}
int erk_roots(sunrealtype t, N_Vector y, sunrealtype* g, void* ud) {
  Callbacks* c = static_cast<Callbacks*>(ud);
  ++c->root_evals;
  return c->plant->roots(t, N_VGetArrayPointer(y), g);
}
#if SUNDIALS_VERSION_MAJOR < 7
void erk_err(int code, const char*, const char* function, char* msg, void* ud) {
  static_cast<HybridPlant*>(ud)->integrator_message(code, function, msg);
}
#endif

void ark_check(int flag, const char* what) {
  if (flag < 0)
    throw std::runtime_error(std::string("ARKODE ") + what + " failed: " + flag_name(ERKStepGetReturnFlagName, flag));
}

/// The pairs offered (option erk_table): name, ARKODE table, orders.
struct Pair {
  const char* name;
  ARKODE_ERKTableID id;
};
constexpr Pair kPairs[] = {
    {"bs3", ARKODE_BOGACKI_SHAMPINE_4_2_3},  // Bogacki-Shampine 3(2), 4 stages (first same as last)
    {"dp5", ARKODE_DORMAND_PRINCE_7_4_5},    // Dormand-Prince 5(4), 7 stages (first same as last)
    {"verner6", ARKODE_VERNER_8_5_6},        // Verner 6(5), 8 stages
    {"fehlberg8", ARKODE_FEHLBERG_13_7_8},   // Fehlberg 8(7), 13 stages
};

ARKODE_ERKTableID table_of(const std::string& name) {
  std::string valid;
  for (const Pair& p : kPairs) {
    if (name == p.name) return p.id;
    valid += (valid.empty() ? "" : ", ") + std::string(p.name);
  }
  throw std::invalid_argument("options: erk_table '" + name + "' unknown; valid: " + valid);
}

class Erk : public Integrator {
 public:
  Erk(HybridPlant& plant, const Options& opt, int n, double t, const double* y0, int n_roots)
      : table_(table_of(opt.erk_table)), s_(n, y0), cb_{&plant} {
    mem_ = ERKStepCreate(erk_rhs, t, s_.y, s_.ctx);
    if (!mem_) throw std::runtime_error("ERKStepCreate failed");
    ark_check(ERKStepSetUserData(mem_, &cb_), "ERKStepSetUserData");
#if SUNDIALS_VERSION_MAJOR < 7
    // ARKODE's messages go to the event log (warnings) or the exception text (errors), never to stderr.
    ark_check(ERKStepSetErrHandlerFn(mem_, erk_err, &plant), "ERKStepSetErrHandlerFn");
#endif
    ark_check(ERKStepSetTableNum(mem_, table_), "ERKStepSetTableNum");
    ark_check(ERKStepSStolerances(mem_, opt.rtol, opt.atol), "ERKStepSStolerances");
    ark_check(ERKStepSetMaxNumSteps(mem_, opt.max_num_steps), "ERKStepSetMaxNumSteps");
    if (opt.max_step > 0) ark_check(ERKStepSetMaxStep(mem_, opt.max_step), "ERKStepSetMaxStep");
    ark_check(ERKStepSetInitStep(mem_, opt.init_step), "ERKStepSetInitStep");
    if (n_roots > 0) {
      ark_check(ERKStepRootInit(mem_, n_roots, erk_roots), "ERKStepRootInit");
      std::vector<int> dir(n_roots, -1);  // every guard: positive while valid, event when it becomes <= 0
      ark_check(ERKStepSetRootDirection(mem_, dir.data()), "ERKStepSetRootDirection");
    }
  }
  ~Erk() override {
    if (mem_) ERKStepFree(&mem_);
  }
  bool one_step() const override { return true; }
  void restart(double t, const double* y) override {
    bank_counters(true);
    s_.load(y);
    ark_check(ERKStepReInit(mem_, erk_rhs, t, s_.y), "ERKStepReInit");
    bank_counters(false);
  }
  void resume(double t, const double* y) override {
    bank_counters(true);
    s_.load(y);
    ark_check(ERKStepReset(mem_, t, s_.y), "ERKStepReset");
    bank_counters(false);
  }
  bool step(double t_stop, double* y, double& t, StepEnd& end, std::string& failure) override {
    ark_check(ERKStepSetStopTime(mem_, t_stop), "ERKStepSetStopTime");
    sunrealtype tret = t;
    const int flag = ERKStepEvolve(mem_, t_stop, s_.y, &tret, ARK_ONE_STEP);
    t = tret;
    if (flag < 0) {
      failure = flag_name(ERKStepGetReturnFlagName, flag);
      return false;
    }
    s_.finish(flag, y, end);
    return true;
  }
  void root_info(int* found) override { ark_check(ERKStepGetRootInfo(mem_, found), "ERKStepGetRootInfo"); }
  double next_step() override {
    sunrealtype h = 0;
    ark_check(ERKStepGetCurrentStep(mem_, &h), "ERKStepGetCurrentStep");
    return h;
  }

 protected:
  IntegratorStats run_counters() const override {
    IntegratorStats s;
    ERKStepGetNumSteps(mem_, &s.steps);
    ERKStepGetNumRhsEvals(mem_, &s.rhs_evals);
    ERKStepGetNumErrTestFails(mem_, &s.err_test_fails);
    s.root_evals = cb_.root_evals;
    return s;
  }

 private:
  ARKODE_ERKTableID table_;
  SunState s_;
  Callbacks cb_;
  void* mem_ = nullptr;
};
}  // namespace

std::unique_ptr<Integrator> make_erk(HybridPlant& plant, const Options& opt, int n, double t, const double* y,
                                     int n_roots) {
  return std::unique_ptr<Integrator>(new Erk(plant, opt, n, t, y, n_roots));
}

}  // namespace plant
