find_package(Catch2 REQUIRED)
include(Catch)

# Every test_*.cpp here is part of one Catch2 executable; each TEST_CASE is its own CTest test.
file(GLOB SPRINTBLUR_TEST_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/test_*.cpp)
add_executable(sprintblur_tests main.cpp ${SPRINTBLUR_TEST_SOURCES})
target_link_libraries(sprintblur_tests PRIVATE sprintblur_core sprintblur_pcl_reference Catch2::Catch2)
catch_discover_tests(sprintblur_tests)

# The benchmark binary must at least run to completion on small clouds.
if(TARGET sprintblur_bench)
  add_test(NAME benchmark_binary_runs COMMAND sprintblur_bench --repeats 1 --sizes 1000,2000)
endif()
