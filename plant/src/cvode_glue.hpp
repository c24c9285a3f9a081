// Private header of the plant core (not installed, not part of the API): the CVODE handles HybridPlant owns
// (HybridPlant::Cvode) and cv_check, shared by cvode_glue.cpp (set-up, callbacks) and hybrid.cpp (advance).
#pragma once
#include "hybrid.hpp"

#include <cvode/cvode.h>
#include <nvector/nvector_serial.h>
#include <sundials/sundials_config.h>
#include <sunlinsol/sunlinsol_dense.h>
#include <sunmatrix/sunmatrix_dense.h>
#include <sunnonlinsol/sunnonlinsol_fixedpoint.h>

#include <stdexcept>
#include <string>

namespace plant {

struct HybridPlant::Cvode {
  SUNContext ctx = nullptr;
  void* mem = nullptr;
  N_Vector y = nullptr;
  SUNMatrix A = nullptr;
  SUNLinearSolver LS = nullptr;
  SUNNonlinearSolver NLS = nullptr;
  ~Cvode() {
    if (mem) CVodeFree(&mem);
    if (NLS) SUNNonlinSolFree(NLS);
    if (LS) SUNLinSolFree(LS);
    if (A) SUNMatDestroy(A);
    if (y) N_VDestroy(y);
    if (ctx) SUNContext_Free(&ctx);
  }
};

inline void cv_check(int flag, const char* what) {
  if (flag < 0) throw std::runtime_error(std::string("CVODE ") + what + " failed: " + CVodeGetReturnFlagName(flag));
}

}  // namespace plant
