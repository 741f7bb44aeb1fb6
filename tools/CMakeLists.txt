# shellrt: the command line (CLI11, nlohmann-json from Debian).
find_package(CLI11 REQUIRED)
find_package(nlohmann_json REQUIRED)
add_executable(shellrt shellrt/main.cpp)
target_include_directories(shellrt PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/shellrt)
target_link_libraries(shellrt PRIVATE shell::io shell::images shell::evaluation shell::pipeline
                      shell::simd_dispatch CLI11::CLI11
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
