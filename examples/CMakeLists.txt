find_package(PNG REQUIRED)
find_package(doctest REQUIRED)
find_package(CLI11 REQUIRED)

set(example_warnings -Wall -Wextra -Wpedantic $<$<BOOL:${SHELL_WARNINGS_AS_ERRORS}>:-Werror>)
if(CMAKE_CXX_COMPILER_ID STREQUAL "GNU" AND CMAKE_CXX_COMPILER_VERSION VERSION_LESS 13)
    list(APPEND example_warnings -Wno-restrict) # GCC bug 105651, see tests/CMakeLists.txt
endif()

# shell_example(NAME SOURCE LIBRARY...): one example program, warnings as errors.
function(shell_example name source)
    add_executable(${name} ${source})
    target_link_libraries(${name} PRIVATE ${ARGN})
    target_compile_options(${name} PRIVATE ${example_warnings})
endfunction()

# The main job on the embedded default: a cone-beam DRR of the thorax phantom (scripts/demo).
shell_example(drr_phantom drr_phantom.cpp shell::scalar shell::cgal_partitioners shell::images)
# The structure table of docs/structure.md: regions, units and bytes of a CT at several thresholds.
shell_example(structure_report structure_report.cpp shell::shell shell::cgal_partitioners)
# Partition, build, save and load seconds per layout (docs/benchmarks.md).
if(TARGET shell_io)
    shell_example(build_bench build_bench.cpp shell::partitioners shell::io)
endif()
# Regions, time and peak memory per partitioner (docs/structure.md).
shell_example(partitioner_report partitioner_report.cpp shell::shell shell::cgal_partitioners)
# The paper's evaluation on the CPU: Shell vs Kd-rope vs 3D-DDA, the four ray sets (docs/benchmarks.md).
shell_example(shell_bench bench.cpp shell::scalar shell::cgal_partitioners)
# The SIMD backend against the scalar one per structure on DRR rays (docs/benchmarks.md), once per
# instruction set: the library is a template over it, so each build's packets are as wide as its
# flags allow; scripts/cpu-drr-bench runs the widest the CPU has. GCC 12's AVX-512 intrinsics
# headers raise a false -Wmaybe-uninitialized in xsimd's gathers.
if(TARGET shell_simd)
    shell_example(simd_bench simd_bench.cpp shell::simd shell::cgal_partitioners)
    shell_example(simd_bench_avx2 simd_bench.cpp shell::simd shell::cgal_partitioners)
    target_compile_options(simd_bench_avx2 PRIVATE -mavx2 -mfma)
    shell_example(simd_bench_avx512 simd_bench.cpp shell::simd shell::cgal_partitioners)
    target_compile_options(simd_bench_avx512 PRIVATE -mavx512f -mavx512cd -mavx512dq -mavx512bw
                           -mavx512vl -mfma -Wno-maybe-uninitialized -Wno-uninitialized)
endif()
# The planner's costs and the tolerance frontier on a CT (docs/results/planner-calibration.md).
shell_example(planner_calibration planner_calibration.cpp shell::planner CLI11::CLI11)
# A user's own decomposition run through the conformance suite (also run by ctest).
shell_example(custom_partitioner custom_partitioner.cpp shell::testing doctest::doctest)
# The paper's evaluation on an OpenCL device: Shell vs Kd-rope vs 3D-DDA (scripts/gpu-bench).
shell_example(shell_gpu_bench gpu_bench.cpp shell::evaluation)
# First hits on meshes: Shell vs Kd-rope (scalar, simd, OpenCL) vs Embree 3 where found (docs/benchmarks.md).
shell_example(shell_mesh_bench mesh_bench.cpp shell::scalar shell::cgal_partitioners shell::mesh_io
              shell::opencl CLI11::CLI11)
if(SHELL_EMBREE_INCLUDE_DIR AND SHELL_EMBREE_LIBRARY)
    target_include_directories(shell_mesh_bench PRIVATE ${PROJECT_SOURCE_DIR}/bench/include
                               ${SHELL_EMBREE_INCLUDE_DIR})
    target_link_libraries(shell_mesh_bench PRIVATE ${SHELL_EMBREE_LIBRARY})
    target_compile_definitions(shell_mesh_bench PRIVATE SHELL_HAVE_EMBREE)
endif()
# One batch over 1..D OpenCL devices: rays/s, speed-up, efficiency (docs/benchmarks.md).
shell_example(shell_scaling_bench scaling_bench.cpp shell::evaluation CLI11::CLI11)
