# shellrt: the command line (CLI11, nlohmann-json from Debian).
find_package(CLI11 REQUIRED)
find_package(nlohmann_json REQUIRED)
# The simd backend's packet walks once per instruction set, picked at run time
# (shellrt/simd_dispatch.hpp); listed after main.cpp, so that the linker keeps main.cpp's baseline
# copies of the inline functions all of them use. GCC 12's AVX-512 intrinsics headers raise a false
# -Wmaybe-uninitialized in xsimd's gathers, and a false -Wuninitialized (their undefined source
# registers) once a walk inlines many of them, as Shell's packet step does.
set(shellrt_avx2_flags -mavx2 -mfma)
set(shellrt_avx512_flags -mavx512f -mavx512cd -mavx512dq -mavx512bw -mavx512vl -mfma
    -Wno-maybe-uninitialized -Wno-uninitialized)
set_source_files_properties(shellrt/simd_avx2.cpp PROPERTIES COMPILE_OPTIONS "${shellrt_avx2_flags}")
set_source_files_properties(shellrt/simd_avx512.cpp PROPERTIES COMPILE_OPTIONS
                            "${shellrt_avx512_flags}")
# For the tests of the shellrt commands (tests/CMakeLists.txt).
set(shellrt_simd_avx2 ${CMAKE_CURRENT_SOURCE_DIR}/shellrt/simd_avx2.cpp PARENT_SCOPE)
set(shellrt_simd_avx512 ${CMAKE_CURRENT_SOURCE_DIR}/shellrt/simd_avx512.cpp PARENT_SCOPE)
set(shellrt_avx2_flags ${shellrt_avx2_flags} PARENT_SCOPE)
set(shellrt_avx512_flags ${shellrt_avx512_flags} PARENT_SCOPE)
add_executable(shellrt shellrt/main.cpp shellrt/simd_avx2.cpp shellrt/simd_avx512.cpp)
target_include_directories(shellrt PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/shellrt)
target_link_libraries(shellrt PRIVATE shell::io shell::images shell::evaluation shell::planner CLI11::CLI11
                      nlohmann_json::nlohmann_json)
target_compile_options(shellrt PRIVATE ${shell_tool_warnings})
# shellrt --version: the project's version, defined once in the top CMakeLists.txt (the Python
# package reads it from there too).
target_compile_definitions(shellrt PRIVATE SHELLRT_VERSION="${PROJECT_VERSION}")
# Installed only once built: scripts/demo builds the demo alone, and `cmake --install` after it
# must still install the header-only library, which needs nothing built; it says how to add shellrt.
install(TARGETS shellrt OPTIONAL)
install(CODE "if(NOT EXISTS \"$<TARGET_FILE:shellrt>\")
    message(STATUS \"Not installing shellrt, which is not built: \"
                   \"cmake --build ${PROJECT_BINARY_DIR} --target shellrt\")
endif()")
