find_package(PNG REQUIRED)

set(example_warnings -Wall -Wextra -Wpedantic -Werror)
if(CMAKE_CXX_COMPILER_ID STREQUAL "GNU" AND CMAKE_CXX_COMPILER_VERSION VERSION_LESS 13)
    list(APPEND example_warnings -Wno-restrict) # GCC bug 105651, see tests/CMakeLists.txt
endif()

# The main job on the embedded default: a cone-beam DRR of the thorax phantom (scripts/demo).
add_executable(drr_phantom drr_phantom.cpp)
target_link_libraries(drr_phantom PRIVATE shell::scalar shell::partitioners PNG::PNG)
target_compile_options(drr_phantom PRIVATE ${example_warnings})

# The structure table of docs/structure.md: regions, units and bytes of a CT at several thresholds.
add_executable(structure_report structure_report.cpp)
target_link_libraries(structure_report PRIVATE shell::shell shell::partitioners)
target_compile_options(structure_report PRIVATE ${example_warnings})

# The paper's evaluation on the CPU: Shell vs Kd-rope vs 3D-DDA, the four ray sets (docs/benchmarks.md).
add_executable(shell_bench bench.cpp)
target_link_libraries(shell_bench PRIVATE shell::scalar shell::partitioners)
target_compile_options(shell_bench PRIVATE ${example_warnings})

# A user's own decomposition run through the conformance suite (also run by ctest).
find_package(doctest REQUIRED)
add_executable(custom_partitioner custom_partitioner.cpp)
target_link_libraries(custom_partitioner PRIVATE shell::testing doctest::doctest)
target_compile_options(custom_partitioner PRIVATE ${example_warnings})

# Regions, time and peak memory per partitioner (docs/structure.md).
add_executable(partitioner_report partitioner_report.cpp)
target_link_libraries(partitioner_report PRIVATE shell::shell shell::partitioners)
target_compile_options(partitioner_report PRIVATE ${example_warnings})
