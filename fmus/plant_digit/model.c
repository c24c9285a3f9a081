/* plant_digit.fmu: the hybrid Digit plant. Every model function is the plant FMUs' shared model file
 * (fmus/plant_common/plant_model.cpp), which binds the declared variables by name; this file names the robot. */
#include "fmu_instance.h"

FMU_HIDDEN const char plant_fmu_spec_file[] = "digit.spec";
