cmake_minimum_required(VERSION 3.25)
project(shell VERSION 0.1.0 LANGUAGES C CXX
        DESCRIPTION "Shell: one 16-byte read per region for rays through region-decomposed voxel scenes")

option(SHELL_BUILD_TESTS "Build the test suite" ${PROJECT_IS_TOP_LEVEL})
option(SHELL_BUILD_EXAMPLES "Build the examples" ${PROJECT_IS_TOP_LEVEL})
option(SHELL_WARNINGS_AS_ERRORS "Treat warnings in the tests and examples as errors" ON)
option(SHELL_BUILD_FUZZERS "Build the libFuzzer targets (clang only; scripts/test-fuzz)" OFF)
option(SHELL_REQUIRE_IO "Fail unless shell::io (ITK, CGAL ImageIO) and shellrt can be built" ON)
option(SHELL_BUILD_PYTHON "Build the Python extension (python/; pip install . turns it on)" OFF)

include(GNUInstallDirs)
include(CMakePackageConfigHelpers)
set(SHELL_CMAKE_DIR ${CMAKE_INSTALL_LIBDIR}/cmake/shell)

find_package(Threads REQUIRED)
find_package(CGAL QUIET COMPONENTS ImageIO)
find_package(OpenCL QUIET)
# xsimd, the SIMD backend's only dependency: its headers alone (Debian's package target would
# link xtl, which it does not ship).
find_path(SHELL_XSIMD_INCLUDE_DIR xsimd/xsimd.hpp)
include(cmake/shellFindITK.cmake)
find_path(SHELL_OPENCL_CPP_INCLUDE_DIR CL/opencl.hpp HINTS ${OpenCL_INCLUDE_DIRS})
# Embree 3, the CPU peer of the mesh benchmark (examples/mesh_bench.cpp); optional.
find_path(SHELL_EMBREE_INCLUDE_DIR embree3/rtcore.h)
find_library(SHELL_EMBREE_LIBRARY embree3)

# The core: grid, partitions, the Shell layout and builder, the walker and its queries.
# No CGAL, no OpenCL.
add_library(shell INTERFACE)
add_library(shell::shell ALIAS shell)
target_include_directories(shell INTERFACE
    $<BUILD_INTERFACE:${PROJECT_SOURCE_DIR}/include>
    $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
target_compile_features(shell INTERFACE cxx_std_20)

# The scalar backend: the reference traversal on every CPU core.
add_library(shell_scalar INTERFACE)
add_library(shell::scalar ALIAS shell_scalar)
set_target_properties(shell_scalar PROPERTIES EXPORT_NAME scalar)
target_include_directories(shell_scalar INTERFACE
    $<BUILD_INTERFACE:${PROJECT_SOURCE_DIR}/backends/scalar/include>
    $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
target_link_libraries(shell_scalar INTERFACE shell Threads::Threads)

# The SIMD backend: float walks over packets of rays through xsimd (header-only), on every CPU core.
if(SHELL_XSIMD_INCLUDE_DIR)
    add_library(shell_simd INTERFACE)
    add_library(shell::simd ALIAS shell_simd)
    set_target_properties(shell_simd PROPERTIES EXPORT_NAME simd)
    target_include_directories(shell_simd INTERFACE
        $<BUILD_INTERFACE:${PROJECT_SOURCE_DIR}/backends/simd/include>
        $<BUILD_INTERFACE:${SHELL_XSIMD_INCLUDE_DIR}>
        $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
    target_link_libraries(shell_simd INTERFACE shell_scalar)
    install(DIRECTORY backends/simd/include/ DESTINATION ${CMAKE_INSTALL_INCLUDEDIR})
    install(TARGETS shell_simd EXPORT shellTargets)
endif()

# The partitioners without CGAL: BSP, single voxels, user box lists, the homogeneity criteria.
add_library(shell_partitioners INTERFACE)
add_library(shell::partitioners ALIAS shell_partitioners)
set_target_properties(shell_partitioners PROPERTIES EXPORT_NAME partitioners)
target_include_directories(shell_partitioners INTERFACE
    $<BUILD_INTERFACE:${PROJECT_SOURCE_DIR}/partitioners/include>
    $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
target_link_libraries(shell_partitioners INTERFACE shell)

# The partitioners through CGAL (same folder): octree (Orthtree), Kd-tree (Kd_tree) and mesh
# voxelisation (the exact triangle-box test).
add_library(shell_cgal_partitioners INTERFACE)
add_library(shell::cgal_partitioners ALIAS shell_cgal_partitioners)
set_target_properties(shell_cgal_partitioners PROPERTIES EXPORT_NAME cgal_partitioners)
target_link_libraries(shell_cgal_partitioners INTERFACE shell_partitioners CGAL::CGAL)

# The planner: a tolerance to the fastest structure that keeps it, verified on exact rays (BSP
# partitions, the scalar backend; no CGAL).
add_library(shell_planner INTERFACE)
add_library(shell::planner ALIAS shell_planner)
set_target_properties(shell_planner PROPERTIES EXPORT_NAME planner)
target_include_directories(shell_planner INTERFACE
    $<BUILD_INTERFACE:${PROJECT_SOURCE_DIR}/planner/include>
    $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
target_link_libraries(shell_planner INTERFACE shell_partitioners shell_scalar)

# The OpenCL backend: the same walks on any OpenCL 1.2 device. Its kernels are backends/opencl/
# kernels/*.cl, embedded with their includes into a generated header.
# Its backend choice (shell/backends/choice.hpp) offers the CPU backends too.
if(OpenCL_FOUND AND SHELL_OPENCL_CPP_INCLUDE_DIR AND TARGET shell_simd)
    include(cmake/EmbedOpenCL.cmake)
    set(shell_generated ${PROJECT_BINARY_DIR}/generated)
    shell_embed_opencl(SOURCE ${PROJECT_SOURCE_DIR}/backends/opencl/kernels/walks.cl
        HEADER ${shell_generated}/shell/backends/opencl/walks_source.hpp
        NAME walks INCLUDE_DIR ${PROJECT_SOURCE_DIR}/include)
    add_library(shell_opencl INTERFACE)
    add_library(shell::opencl ALIAS shell_opencl)
    set_target_properties(shell_opencl PROPERTIES EXPORT_NAME opencl)
    target_include_directories(shell_opencl INTERFACE
        $<BUILD_INTERFACE:${PROJECT_SOURCE_DIR}/backends/opencl/include>
        $<BUILD_INTERFACE:${shell_generated}>
        $<BUILD_INTERFACE:${SHELL_OPENCL_CPP_INCLUDE_DIR}>
        $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
    target_compile_definitions(shell_opencl INTERFACE
        CL_HPP_TARGET_OPENCL_VERSION=120 CL_HPP_MINIMUM_OPENCL_VERSION=120 CL_HPP_ENABLE_EXCEPTIONS)
    target_link_libraries(shell_opencl INTERFACE shell shell_simd OpenCL::OpenCL)
    install(DIRECTORY backends/opencl/include/ ${shell_generated}/
            DESTINATION ${CMAKE_INSTALL_INCLUDEDIR})
    install(TARGETS shell_opencl EXPORT shellTargets)
endif()

# The paper's evaluation on an OpenCL device, shared by shell_gpu_bench and `shellrt bench`.
if(TARGET shell_opencl AND CGAL_FOUND)
    add_library(shell_evaluation INTERFACE)
    add_library(shell::evaluation ALIAS shell_evaluation)
    target_include_directories(shell_evaluation INTERFACE ${PROJECT_SOURCE_DIR}/bench/include)
    target_link_libraries(shell_evaluation INTERFACE shell_opencl shell_scalar shell_planner
                          shell_cgal_partitioners)
endif()

# 2-D image output (raw float32, MetaImage, 8-bit PNG) and 3-D label maps (MetaImage), atomic.
find_package(PNG QUIET)
if(PNG_FOUND)
    add_library(shell_images INTERFACE)
    add_library(shell::images ALIAS shell_images)
    set_target_properties(shell_images PROPERTIES EXPORT_NAME images)
    target_include_directories(shell_images INTERFACE
        $<BUILD_INTERFACE:${PROJECT_SOURCE_DIR}/io/include>
        $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
    target_link_libraries(shell_images INTERFACE shell PNG::PNG)
    install(TARGETS shell_images EXPORT shellTargets)
endif()

# Volume input in the formats medical users have: ITK (MetaImage, NRRD, NIfTI, DICOM series) and
# CGAL's ImageIO (INR); saved scenes and ray files. Optional, so that the core stays header-only
# and light. ITK's include folders and libraries are attached here for the build tree only: the
# installed package finds ITK on the consumer's machine and attaches them there, for a consumer
# that asks for the component io (hence an export set of its own).
find_package(ZLIB QUIET)
if(ITK_FOUND AND TARGET CGAL::CGAL_ImageIO AND ZLIB_FOUND AND TARGET shell_images)
    add_library(shell_io INTERFACE)
    add_library(shell::io ALIAS shell_io)
    set_target_properties(shell_io PROPERTIES EXPORT_NAME io)
    target_include_directories(shell_io INTERFACE
        $<BUILD_INTERFACE:${PROJECT_SOURCE_DIR}/io/include>
        "$<BUILD_INTERFACE:${ITK_INCLUDE_DIRS}>"
        $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
    target_link_libraries(shell_io INTERFACE shell shell_images
                          "$<BUILD_INTERFACE:${ITK_LIBRARIES}>" CGAL::CGAL_ImageIO ZLIB::ZLIB)
    install(TARGETS shell_io EXPORT shellIOTargets)
    install(EXPORT shellIOTargets NAMESPACE shell:: DESTINATION ${SHELL_CMAKE_DIR})
endif()

# The pipeline (pipeline/): the one path from a typed request to traced rays (sample, plan,
# partition, build, place, trace, verify) that shellrt, the Python module and the benchmarks call;
# header-only. Beside it, the simd backend's packet walks compiled once per instruction set
# (shell_simd_dispatch, pipeline/src): the library's walks are templates over the instruction
# set, and these instantiate them under their flags so that one binary uses AVX-512 where the CPU
# has it. A static library, linked after its user's own objects, so that the linker keeps those
# objects' baseline copies of the inline functions every instruction set uses. GCC 12's AVX-512
# intrinsics headers raise a false -Wmaybe-uninitialized in xsimd's gathers, and a false
# -Wuninitialized (their undefined source registers) once a walk inlines many of them.
if(TARGET shell_opencl AND CGAL_FOUND AND ZLIB_FOUND)
    add_library(shell_pipeline INTERFACE)
    add_library(shell::pipeline ALIAS shell_pipeline)
    target_include_directories(shell_pipeline INTERFACE
        $<BUILD_INTERFACE:${PROJECT_SOURCE_DIR}/pipeline/include>
        $<BUILD_INTERFACE:${PROJECT_SOURCE_DIR}/io/include>)
    target_link_libraries(shell_pipeline INTERFACE shell_planner shell_opencl
                          shell_cgal_partitioners ZLIB::ZLIB)
    target_include_directories(shell_pipeline INTERFACE
        $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
    set_target_properties(shell_pipeline PROPERTIES EXPORT_NAME pipeline)
    # simd_dispatch.hpp declares what shell_simd_dispatch compiles, which is not installed.
    install(DIRECTORY pipeline/include/ DESTINATION ${CMAKE_INSTALL_INCLUDEDIR}
            PATTERN simd_dispatch.hpp EXCLUDE)
    install(TARGETS shell_pipeline EXPORT shellTargets)
endif()
if(TARGET shell_simd)
    add_library(shell_simd_dispatch STATIC pipeline/src/simd_avx2.cpp pipeline/src/simd_avx512.cpp)
    add_library(shell::simd_dispatch ALIAS shell_simd_dispatch)
    target_include_directories(shell_simd_dispatch PUBLIC ${PROJECT_SOURCE_DIR}/pipeline/include)
    target_link_libraries(shell_simd_dispatch PUBLIC shell_simd)
    set_target_properties(shell_simd_dispatch PROPERTIES POSITION_INDEPENDENT_CODE ON)
    set_source_files_properties(pipeline/src/simd_avx2.cpp PROPERTIES COMPILE_OPTIONS "-mavx2;-mfma")
    set_source_files_properties(pipeline/src/simd_avx512.cpp PROPERTIES COMPILE_OPTIONS
        "-mavx512f;-mavx512cd;-mavx512dq;-mavx512bw;-mavx512vl;-mfma;-Wno-maybe-uninitialized;-Wno-uninitialized")
endif()

# Mesh files (OFF, OBJ, PLY, STL) through CGAL's IO, for graphics scenes; no ITK.
add_library(shell_mesh_io INTERFACE)
add_library(shell::mesh_io ALIAS shell_mesh_io)
set_target_properties(shell_mesh_io PROPERTIES EXPORT_NAME mesh_io)
target_include_directories(shell_mesh_io INTERFACE
    $<BUILD_INTERFACE:${PROJECT_SOURCE_DIR}/io/include>
    $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
target_link_libraries(shell_mesh_io INTERFACE shell CGAL::CGAL)

# The conformance suite and its oracle checks, for users testing their own partitioners, outside
# the core: it runs the scalar backend (and OpenCL's, testing/opencl_backend.hpp, with
# shell::opencl) and needs doctest and Boost.Hana, which the consumer brings.
add_library(shell_testing INTERFACE)
add_library(shell::testing ALIAS shell_testing)
set_target_properties(shell_testing PROPERTIES EXPORT_NAME testing)
target_include_directories(shell_testing INTERFACE
    $<BUILD_INTERFACE:${PROJECT_SOURCE_DIR}/testing/include>
    $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
target_link_libraries(shell_testing INTERFACE shell_scalar)

install(DIRECTORY include/ partitioners/include/ backends/scalar/include/ testing/include/
        planner/include/
        io/include/ DESTINATION ${CMAKE_INSTALL_INCLUDEDIR})
install(TARGETS shell shell_scalar shell_partitioners shell_cgal_partitioners shell_planner
        shell_mesh_io
        shell_testing EXPORT shellTargets)
install(EXPORT shellTargets NAMESPACE shell:: DESTINATION ${SHELL_CMAKE_DIR})
configure_package_config_file(cmake/shellConfig.cmake.in
    ${PROJECT_BINARY_DIR}/shellConfig.cmake INSTALL_DESTINATION ${SHELL_CMAKE_DIR})
write_basic_package_version_file(${PROJECT_BINARY_DIR}/shellConfigVersion.cmake
    COMPATIBILITY SameMinorVersion ARCH_INDEPENDENT)
install(FILES ${PROJECT_BINARY_DIR}/shellConfig.cmake ${PROJECT_BINARY_DIR}/shellConfigVersion.cmake
        cmake/shellFindITK.cmake DESTINATION ${SHELL_CMAKE_DIR})

if(SHELL_BUILD_TESTS OR SHELL_BUILD_EXAMPLES)
    if(NOT CGAL_FOUND)
        message(FATAL_ERROR "CGAL not found: the tests and examples need it (Debian: libcgal-dev; scripts/install-deps installs it)")
    endif()
    if(SHELL_REQUIRE_IO AND NOT TARGET shell_io)
        message(FATAL_ERROR "ITK or CGAL's ImageIO not found: the tests and tools read volumes through them (Debian: libinsighttoolkit5-dev libcgal-dev; scripts/install-deps installs them)")
    endif()
    if(NOT TARGET shell_opencl)
        message(FATAL_ERROR "OpenCL or its C++ header CL/opencl.hpp not found: the tests and examples need them (Debian: ocl-icd-opencl-dev opencl-clhpp-headers, and pocl-opencl-icd for a CPU device; scripts/install-deps installs them)")
    endif()
endif()

# CGAL's real meshes (Debian libcgal-demo ships them in a tarball): the graphics test scenes.
set(SHELL_MESH_DIR ${PROJECT_BINARY_DIR}/meshes)
set(cgal_data_archive /usr/share/doc/libcgal-dev/data.tar.gz)
set(shell_meshes bunny00.off armadillo.off refined_elephant.off)
if(EXISTS ${cgal_data_archive} AND NOT EXISTS ${SHELL_MESH_DIR}/bunny00.off)
    list(TRANSFORM shell_meshes PREPEND data/meshes/ OUTPUT_VARIABLE mesh_members)
    file(ARCHIVE_EXTRACT INPUT ${cgal_data_archive} DESTINATION ${PROJECT_BINARY_DIR}/cgal-data
         PATTERNS ${mesh_members})
    file(COPY ${PROJECT_BINARY_DIR}/cgal-data/data/meshes/ DESTINATION ${SHELL_MESH_DIR})
    file(REMOVE_RECURSE ${PROJECT_BINARY_DIR}/cgal-data)
endif()
if(SHELL_BUILD_TESTS AND SHELL_REQUIRE_IO AND NOT EXISTS ${SHELL_MESH_DIR}/bunny00.off)
    message(FATAL_ERROR "CGAL's meshes not found (${cgal_data_archive}): the graphics tests render them (Debian: libcgal-demo; scripts/install-deps installs it)")
endif()

set(shell_tool_warnings -Wall -Wextra -Wpedantic $<$<BOOL:${SHELL_WARNINGS_AS_ERRORS}>:-Werror>)
if(CMAKE_CXX_COMPILER_ID STREQUAL "GNU" AND CMAKE_CXX_COMPILER_VERSION VERSION_LESS 13)
    list(APPEND shell_tool_warnings -Wno-restrict) # GCC bug 105651, see tests/CMakeLists.txt
endif()
if(TARGET shell_io AND TARGET shell_images AND TARGET shell_pipeline)
    add_subdirectory(tools)
endif()

if(SHELL_BUILD_PYTHON)
    add_subdirectory(python)
endif()

if(SHELL_BUILD_EXAMPLES)
    add_subdirectory(examples)
endif()

if(SHELL_BUILD_TESTS)
    enable_testing()
    add_subdirectory(tests)
endif()

if(SHELL_BUILD_FUZZERS)
    add_subdirectory(tests/fuzz)
endif()
