# A program that knows shell only through its installed package.
cmake_minimum_required(VERSION 3.25)
project(shell_consumer LANGUAGES CXX)
find_package(shell 0.1 CONFIG REQUIRED)
add_executable(shell_consumer main.cpp)
target_link_libraries(shell_consumer PRIVATE shell::scalar shell::cgal_partitioners)
