# Top-level build driven by scikit-build-core (pip install). Each native part has its own folder.
cmake_minimum_required(VERSION 3.18)
project(terrain_cosim LANGUAGES C CXX)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_POSITION_INDEPENDENT_CODE ON)

if(EXISTS "${CMAKE_CURRENT_SOURCE_DIR}/plant/CMakeLists.txt")
  add_subdirectory(plant)
endif()
