# Programs that know shell only through its installed package: an octree Shell against the oracle
# (main.cpp), the README's C++ example (readme_drr.cpp, a DRR through the pipeline, which the test
# readme.example_in_sync keeps equal to README.md's) and, where shell was built with shell::io, a
# volume read through it (io.cpp).
cmake_minimum_required(VERSION 3.25)
# C as well: ITK's package, which shell::io finds, compiles a C check.
project(shell_consumer LANGUAGES C CXX)
option(SHELL_CONSUMER_IO "Read a volume through shell::io too" ON)
set(components cgal_partitioners images pipeline)
if(SHELL_CONSUMER_IO)
    list(APPEND components io)
endif()
find_package(shell 0.1 CONFIG REQUIRED COMPONENTS ${components})
set(warnings -Wall -Wextra -Wpedantic -Werror)
if(CMAKE_CXX_COMPILER_ID STREQUAL "GNU" AND CMAKE_CXX_COMPILER_VERSION VERSION_LESS 13)
    list(APPEND warnings -Wno-restrict) # GCC bug 105651, see ../CMakeLists.txt
endif()
add_executable(shell_consumer main.cpp)
target_link_libraries(shell_consumer PRIVATE shell::scalar shell::cgal_partitioners)
target_compile_options(shell_consumer PRIVATE ${warnings})
add_executable(readme_drr readme_drr.cpp)
target_link_libraries(readme_drr PRIVATE shell::pipeline shell::images)
target_compile_options(readme_drr PRIVATE ${warnings})
if(SHELL_CONSUMER_IO)
    add_executable(shell_consumer_io io.cpp)
    target_link_libraries(shell_consumer_io PRIVATE shell::io)
    target_compile_options(shell_consumer_io PRIVATE ${warnings})
endif()
