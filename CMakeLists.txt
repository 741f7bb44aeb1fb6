cmake_minimum_required(VERSION 3.25)
project(shell VERSION 0.1.0 LANGUAGES CXX
        DESCRIPTION "Shell: one 16-byte read per region for rays through region-decomposed voxel scenes")

option(SHELL_BUILD_TESTS "Build the test suite" ${PROJECT_IS_TOP_LEVEL})
option(SHELL_BUILD_EXAMPLES "Build the examples" ${PROJECT_IS_TOP_LEVEL})

include(GNUInstallDirs)
include(CMakePackageConfigHelpers)

find_package(Threads REQUIRED)
find_package(CGAL QUIET)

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

# The partitioners: octree through CGAL's Orthtree, single voxels, user box lists.
add_library(shell_partitioners INTERFACE)
add_library(shell::partitioners ALIAS shell_partitioners)
set_target_properties(shell_partitioners PROPERTIES EXPORT_NAME partitioners)
target_include_directories(shell_partitioners INTERFACE
    $<BUILD_INTERFACE:${PROJECT_SOURCE_DIR}/partitioners/include>
    $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
target_link_libraries(shell_partitioners INTERFACE shell CGAL::CGAL)

# The conformance suite and its oracle checks, for users testing their own partitioners
# (doctest-based: the consumer brings doctest).
add_library(shell_testing INTERFACE)
add_library(shell::testing ALIAS shell_testing)
set_target_properties(shell_testing PROPERTIES EXPORT_NAME testing)
target_link_libraries(shell_testing INTERFACE shell_scalar)

install(DIRECTORY include/ partitioners/include/ backends/scalar/include/
        DESTINATION ${CMAKE_INSTALL_INCLUDEDIR})
install(TARGETS shell shell_scalar shell_partitioners shell_testing EXPORT shellTargets)
set(SHELL_CMAKE_DIR ${CMAKE_INSTALL_LIBDIR}/cmake/shell)
install(EXPORT shellTargets NAMESPACE shell:: DESTINATION ${SHELL_CMAKE_DIR})
configure_package_config_file(cmake/shellConfig.cmake.in
    ${PROJECT_BINARY_DIR}/shellConfig.cmake INSTALL_DESTINATION ${SHELL_CMAKE_DIR})
write_basic_package_version_file(${PROJECT_BINARY_DIR}/shellConfigVersion.cmake
    COMPATIBILITY SameMinorVersion ARCH_INDEPENDENT)
install(FILES ${PROJECT_BINARY_DIR}/shellConfig.cmake ${PROJECT_BINARY_DIR}/shellConfigVersion.cmake
        DESTINATION ${SHELL_CMAKE_DIR})

if(SHELL_BUILD_TESTS OR SHELL_BUILD_EXAMPLES)
    if(NOT CGAL_FOUND)
        message(FATAL_ERROR "CGAL not found: the tests and examples need it (Debian: libcgal-dev; scripts/install-deps installs it)")
    endif()
endif()

if(SHELL_BUILD_EXAMPLES)
    add_subdirectory(examples)
endif()

if(SHELL_BUILD_TESTS)
    enable_testing()
    add_subdirectory(tests)
endif()
