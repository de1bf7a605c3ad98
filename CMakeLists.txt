cmake_minimum_required(VERSION 3.18...3.31)
project(sprintblur VERSION 0.1.0 LANGUAGES CXX)

option(SPRINTBLUR_BUILD_PYTHON "Build the pybind11 extension module" ON)
option(SPRINTBLUR_BUILD_TESTS "Build the C++ unit tests (CTest)" OFF)
option(SPRINTBLUR_BUILD_BENCHMARKS "Build the C++ benchmark binary" OFF)
# PCL is needed only for the reference filter that the tests and the benchmark compare against;
# the core never uses it. OFF: the module's pcl_statistical_outlier_mask raises RuntimeError.
option(SPRINTBLUR_PCL_REFERENCE "Build PCL's StatisticalOutlierRemoval as the reference (needs PCL)" ON)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_POSITION_INDEPENDENT_CODE ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

find_package(Threads REQUIRED)
find_package(Eigen3 3.3 REQUIRED NO_MODULE)
find_package(nanoflann REQUIRED)
if(SPRINTBLUR_PCL_REFERENCE)
  # Only these PCL components: asking for `io` drags in VTK, whose CMake config is broken on Debian 12.
  find_package(PCL 1.10 REQUIRED COMPONENTS common filters kdtree search)
endif()

# The core: neighbour index, statistical outlier removal, constrained-centroid correction, grouping.
add_library(sprintblur_core STATIC
  cpp/src/neighbor_index.cpp
  cpp/src/uniform_grid.cpp
  cpp/src/outlier_removal.cpp
  cpp/src/sor_grid_knn.cpp
  cpp/src/correction.cpp
  cpp/src/frame_sequence.cpp
  cpp/src/clustering.cpp
  cpp/src/background.cpp
  cpp/src/mounting.cpp
  cpp/src/grouping.cpp
  cpp/src/deskew.cpp)
target_include_directories(sprintblur_core PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/cpp/include)
target_link_libraries(sprintblur_core PUBLIC Eigen3::Eigen nanoflann::nanoflann Threads::Threads)
# Bit-for-bit agreement with the reference implementations needs no fused multiply-adds.
target_compile_options(sprintblur_core PUBLIC -ffp-contract=off)

# PCL's own filter, kept apart so that only the cross-checks pay for PCL's headers. Whatever
# links it sees SPRINTBLUR_PCL_REFERENCE defined.
if(SPRINTBLUR_PCL_REFERENCE)
  add_library(sprintblur_pcl_reference STATIC cpp/src/pcl_reference.cpp)
  target_include_directories(sprintblur_pcl_reference PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/cpp/include)
  target_include_directories(sprintblur_pcl_reference SYSTEM PRIVATE ${PCL_INCLUDE_DIRS})
  target_compile_definitions(sprintblur_pcl_reference PRIVATE ${PCL_DEFINITIONS}
                             INTERFACE SPRINTBLUR_PCL_REFERENCE=1)
  target_link_libraries(sprintblur_pcl_reference PUBLIC ${PCL_LIBRARIES})
endif()

if(SPRINTBLUR_BUILD_PYTHON)
  find_package(Python 3.9 REQUIRED COMPONENTS Interpreter Development.Module)
  find_package(pybind11 CONFIG REQUIRED)
  pybind11_add_module(_core MODULE
    cpp/bindings/module.cpp
    cpp/bindings/bind_filters.cpp
    cpp/bindings/bind_grouping.cpp
    cpp/bindings/bind_clustering.cpp
    cpp/bindings/bind_deskew.cpp
    cpp/bindings/bind_background.cpp
    cpp/bindings/bind_mounting.cpp)
  target_link_libraries(_core PRIVATE sprintblur_core)
  if(TARGET sprintblur_pcl_reference)
    target_link_libraries(_core PRIVATE sprintblur_pcl_reference)
  endif()
  install(TARGETS _core LIBRARY DESTINATION sprintblur)
endif()

if(SPRINTBLUR_BUILD_BENCHMARKS)
  if(SPRINTBLUR_PCL_REFERENCE)
    add_subdirectory(benchmarks)
  else()
    message(STATUS "sprintblur: the benchmark times PCL's filter as a baseline; not built without SPRINTBLUR_PCL_REFERENCE")
  endif()
endif()

if(SPRINTBLUR_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests/cpp)
endif()
