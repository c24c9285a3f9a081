# The hybrid plant core (C++17: Simbody + SUNDIALS CVODE and ARKODE + Eigen) and its pybind11 module plant._plant.
cmake_minimum_required(VERSION 3.18)

find_package(Simbody REQUIRED)
find_package(Eigen3 REQUIRED NO_MODULE)
find_package(Python COMPONENTS Interpreter Development.Module REQUIRED)
# Prefer the pybind11 of the Python environment (Debian's 2.10 predates numpy 2's C API).
execute_process(COMMAND ${Python_EXECUTABLE} -m pybind11 --cmakedir OUTPUT_VARIABLE _pybind11_dir
                OUTPUT_STRIP_TRAILING_WHITESPACE ERROR_QUIET RESULT_VARIABLE _pybind11_rc)
if(_pybind11_rc EQUAL 0 AND EXISTS "${_pybind11_dir}")
  set(pybind11_DIR "${_pybind11_dir}")
endif()
find_package(pybind11 CONFIG REQUIRED)
message(STATUS "plant: pybind11 ${pybind11_VERSION} from ${pybind11_DIR}")

# SUNDIALS is linked statically with its symbols hidden: Debian's libSimTKmath exports SUNDIALS-named C
# symbols of its own, and fmpy ships another CVODE; neither may bind to ours (nor ours to theirs).
find_path(SUNDIALS_INCLUDE_DIR cvode/cvode.h REQUIRED)
foreach(lib cvode arkode nvecserial sunlinsoldense sunmatrixdense sunnonlinsolfixedpoint sunnonlinsolnewton generic)
  find_library(SUNDIALS_${lib}_A NAMES libsundials_${lib}.a)
  if(SUNDIALS_${lib}_A)
    list(APPEND SUNDIALS_STATIC ${SUNDIALS_${lib}_A})
  endif()
endforeach()
if(NOT SUNDIALS_cvode_A OR NOT SUNDIALS_arkode_A)
  message(FATAL_ERROR "plant: static SUNDIALS libraries (libsundials_cvode.a, libsundials_arkode.a, ...) not found; "
                      "install libsundials-dev")
endif()

# The hybrid core, one file per job (docs/plant.md "Source layout").
add_library(plant_core STATIC src/model.cpp src/hybrid.cpp src/terrain.cpp src/integrator.cpp src/cvode_glue.cpp
                              src/erk_glue.cpp src/contact_forces.cpp
                              src/modes.cpp src/events.cpp src/impact_map.cpp src/snapshot.cpp)
target_include_directories(plant_core PUBLIC src ${SUNDIALS_INCLUDE_DIR})
target_include_directories(plant_core SYSTEM PUBLIC ${Simbody_INCLUDE_DIR})
target_link_libraries(plant_core PUBLIC ${Simbody_LIBRARIES} Eigen3::Eigen)
# Debian's Simbody 3.7 is built without NDEBUG and its class layouts depend on it: every translation unit
# that includes Simbody headers must be compiled with -UNDEBUG, or realizeTopology crashes.
target_compile_options(plant_core PUBLIC -UNDEBUG)
set_target_properties(plant_core PROPERTIES CXX_VISIBILITY_PRESET hidden VISIBILITY_INLINES_HIDDEN ON
                                            POSITION_INDEPENDENT_CODE ON)

pybind11_add_module(_plant MODULE python/module.cpp)
target_link_libraries(_plant PRIVATE plant_core ${SUNDIALS_STATIC} m)
target_link_options(_plant PRIVATE -Wl,--exclude-libs,ALL)
set_target_properties(_plant PROPERTIES CXX_VISIBILITY_PRESET hidden)
install(TARGETS _plant LIBRARY DESTINATION plant)
# editable.mode = "inplace" runs no install step: put the module next to plant/__init__.py.
set_target_properties(_plant PROPERTIES LIBRARY_OUTPUT_DIRECTORY ${CMAKE_CURRENT_SOURCE_DIR}
                                        LIBRARY_OUTPUT_DIRECTORY_RELEASE ${CMAKE_CURRENT_SOURCE_DIR})

# C API (plant_c.h) as a shared library for C importers (FMU wrappers): only plant_* symbols are exported.
add_library(plant_c SHARED src/plant_c.cpp)
target_link_libraries(plant_c PRIVATE plant_core ${SUNDIALS_STATIC} m)
target_link_options(plant_c PRIVATE -Wl,--exclude-libs,ALL)
set_target_properties(plant_c PROPERTIES CXX_VISIBILITY_PRESET hidden LIBRARY_OUTPUT_DIRECTORY ${CMAKE_CURRENT_SOURCE_DIR}
                                         LIBRARY_OUTPUT_DIRECTORY_RELEASE ${CMAKE_CURRENT_SOURCE_DIR})
install(TARGETS plant_c LIBRARY DESTINATION plant)
