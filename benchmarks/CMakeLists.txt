add_executable(sprintblur_bench bench_core.cpp)
target_include_directories(sprintblur_bench SYSTEM PRIVATE ${PCL_INCLUDE_DIRS})
target_compile_definitions(sprintblur_bench PRIVATE ${PCL_DEFINITIONS})
target_link_libraries(sprintblur_bench PRIVATE sprintblur_core ${PCL_LIBRARIES})
