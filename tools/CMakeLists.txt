# shellrt: the command line (CLI11, nlohmann-json from Debian).
find_package(CLI11 REQUIRED)
find_package(nlohmann_json REQUIRED)
add_executable(shellrt shellrt/main.cpp)
target_include_directories(shellrt PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/shellrt)
target_link_libraries(shellrt PRIVATE shell::io shell::images shell::evaluation CLI11::CLI11
                      nlohmann_json::nlohmann_json)
target_compile_options(shellrt PRIVATE ${shell_tool_warnings})
install(TARGETS shellrt)
