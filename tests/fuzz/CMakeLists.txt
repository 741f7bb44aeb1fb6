# libFuzzer targets, one per harness of harnesses.hpp, under ASan + UBSan (scripts/test-fuzz).
# The ITK-backed readers (volume_harness.hpp) are not among them: Debian's ITK 5.2 headers refuse
# every compiler but GCC, so the GCC test suites run that harness on mutated seeds instead.
if(NOT CMAKE_CXX_COMPILER_ID STREQUAL "Clang")
    message(FATAL_ERROR "SHELL_BUILD_FUZZERS needs clang (libFuzzer): configure with CXX=clang++")
endif()
set(shell_fuzz_flags -fsanitize=fuzzer,address,undefined -fno-sanitize-recover=all
    -fno-omit-frame-pointer)
foreach(harness hostile_rays ray_file partition scene_file metaimage_file)
    add_executable(fuzz_${harness} target.cpp)
    target_compile_definitions(fuzz_${harness} PRIVATE SHELL_FUZZ_HARNESS=${harness})
    target_compile_options(fuzz_${harness} PRIVATE ${shell_fuzz_flags})
    target_link_options(fuzz_${harness} PRIVATE ${shell_fuzz_flags})
    target_link_libraries(fuzz_${harness} PRIVATE shell::testing shell::images ZLIB::ZLIB)
endforeach()
# The mesh reader's harness needs CGAL (mesh_harness.hpp).
add_executable(fuzz_mesh_file target.cpp)
target_compile_definitions(fuzz_mesh_file PRIVATE SHELL_FUZZ_HARNESS=mesh_file SHELL_FUZZ_MESH)
target_compile_options(fuzz_mesh_file PRIVATE ${shell_fuzz_flags})
target_link_options(fuzz_mesh_file PRIVATE ${shell_fuzz_flags})
target_link_libraries(fuzz_mesh_file PRIVATE shell::testing shell::images
                      shell::cgal_partitioners shell::mesh_io ZLIB::ZLIB)
add_executable(fuzz_make_seeds make_seeds.cpp)
target_link_libraries(fuzz_make_seeds PRIVATE shell::testing shell::images ZLIB::ZLIB)
