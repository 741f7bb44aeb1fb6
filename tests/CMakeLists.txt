find_package(doctest REQUIRED)
include(doctest)

# doctest_discover_tests splits a test case's name at ';' (a CMake list), and each half then
# matches no test case and passes having run nothing: refuse such names here.
file(GLOB_RECURSE shell_test_sources ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
foreach(source ${shell_test_sources})
    file(STRINGS ${source} split_names REGEX "TEST_CASE\\(\"[^\"]*;")
    if(split_names)
        message(FATAL_ERROR "${source}: a test case's name holds ';', which ctest would split: ${split_names}")
    endif()
endforeach()

# Warnings are errors in tests. GCC 12 reports a false -Wrestrict inside std::string's operator+
# at -O3 (GCC bug 105651), so that warning is off there.
set(shell_warnings -Wall -Wextra -Wpedantic $<$<BOOL:${SHELL_WARNINGS_AS_ERRORS}>:-Werror>)
if(CMAKE_CXX_COMPILER_ID STREQUAL "GNU" AND CMAKE_CXX_COMPILER_VERSION VERSION_LESS 13)
    list(APPEND shell_warnings -Wno-restrict)
endif()

add_executable(shell_tests
    main.cpp
    layout_tests.cpp
    partition_tests.cpp
    walker_tests.cpp
    gradient_tests.cpp
    lung_tests.cpp
    conformance_tests.cpp
    opencl_tests.cpp
    multi_device_tests.cpp
    planner_tests.cpp
    fifth_layout_tests.cpp
    label_drr_tests.cpp)
target_include_directories(shell_tests PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
# The conformance suite runs the simd backend on the widest instruction set this CPU has.
target_link_libraries(shell_tests PRIVATE shell::testing shell::pipeline shell::simd_dispatch
                      doctest::doctest)
target_compile_definitions(shell_tests PRIVATE SHELL_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
                           SHELL_SCRATCH_DIR="${CMAKE_CURRENT_BINARY_DIR}/scratch")
target_compile_options(shell_tests PRIVATE ${shell_warnings})
doctest_discover_tests(shell_tests)
# One batch on three PoCL devices of unequal speed (two pthread devices, one single-core basic).
add_test(NAME opencl.several_pocl_devices COMMAND shell_tests -tc=several*)
set_tests_properties(opencl.several_pocl_devices PROPERTIES ENVIRONMENT
    "POCL_DEVICES=pthread pthread basic;SHELL_OPENCL_DEVICES=all;SHELL_TEST_MIN_DEVICES=3")

# Volume input through ITK and CGAL (shell::io) and the shellrt commands, in their own program:
# ITK's headers are heavy.
if(EXISTS ${SHELL_MESH_DIR}/bunny00.off)
    add_executable(shell_mesh_tests main.cpp mesh_tests.cpp)
    target_compile_definitions(shell_mesh_tests PRIVATE SHELL_MESH_DIR="${SHELL_MESH_DIR}"
                               SHELL_SCRATCH_DIR="${CMAKE_CURRENT_BINARY_DIR}/scratch")
    target_include_directories(shell_mesh_tests PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
    target_link_libraries(shell_mesh_tests PRIVATE shell::testing shell::cgal_partitioners
                          shell::mesh_io shell::opencl doctest::doctest)
    target_compile_options(shell_mesh_tests PRIVATE ${shell_warnings})
    doctest_discover_tests(shell_mesh_tests)
endif()

if(TARGET shellrt)
    add_executable(shell_io_tests main.cpp io_tests.cpp shellrt_tests.cpp fuzz_tests.cpp)
    target_include_directories(shell_io_tests PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}
                               ${PROJECT_SOURCE_DIR}/tools/shellrt)
    target_compile_definitions(shell_io_tests PRIVATE SHELL_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
                               SHELL_SCRATCH_DIR="${CMAKE_CURRENT_BINARY_DIR}/scratch")
    target_link_libraries(shell_io_tests PRIVATE shell::io shell::images shell::evaluation
                          shell::pipeline shell::simd_dispatch shell::testing doctest::doctest)
    target_compile_options(shell_io_tests PRIVATE ${shell_warnings})
    doctest_discover_tests(shell_io_tests)
endif()

# Every public header compiles on its own.
file(GLOB_RECURSE shell_public_headers RELATIVE ${PROJECT_SOURCE_DIR}
    ${PROJECT_SOURCE_DIR}/include/shell/*.hpp ${PROJECT_SOURCE_DIR}/include/shell/*.h
    ${PROJECT_SOURCE_DIR}/partitioners/include/shell/*.hpp
    ${PROJECT_SOURCE_DIR}/backends/scalar/include/shell/*.hpp
    ${PROJECT_SOURCE_DIR}/backends/simd/include/shell/*.hpp
    ${PROJECT_SOURCE_DIR}/testing/include/shell/*.hpp
    ${PROJECT_SOURCE_DIR}/backends/opencl/include/shell/*.hpp
    ${PROJECT_SOURCE_DIR}/io/include/shell/*.hpp
    ${PROJECT_SOURCE_DIR}/bench/include/shell/*.hpp
    ${PROJECT_SOURCE_DIR}/planner/include/shell/*.hpp
    ${PROJECT_SOURCE_DIR}/pipeline/include/shell/*.hpp)
set(header_sources)
foreach(header ${shell_public_headers})
    string(REGEX REPLACE "^(.*/)?include/" "" include_name ${header})
    string(MAKE_C_IDENTIFIER ${include_name} stem)
    set(source ${CMAKE_CURRENT_BINARY_DIR}/headers/${stem}.cpp)
    file(WRITE ${source}.in "#include \"${include_name}\"\n")
    configure_file(${source}.in ${source} COPYONLY)
    list(APPEND header_sources ${source})
endforeach()
if(NOT TARGET shell_io)
    list(FILTER header_sources EXCLUDE REGEX "/shell_io_")
endif()
if(NOT SHELL_EMBREE_INCLUDE_DIR)
    list(FILTER header_sources EXCLUDE REGEX "embree_peer")
endif()
add_library(shell_header_check OBJECT ${header_sources})
target_link_libraries(shell_header_check PRIVATE shell::testing shell::cgal_partitioners
                      shell::opencl shell::evaluation shell::pipeline doctest::doctest)
if(TARGET shell_io)
    target_link_libraries(shell_header_check PRIVATE shell::io shell::images)
endif()
target_compile_options(shell_header_check PRIVATE ${shell_warnings})
add_test(NAME headers.compile_alone
         COMMAND ${CMAKE_COMMAND} --build ${PROJECT_BINARY_DIR} --target shell_header_check)

# The core, the scalar backend and shell::partitioners (all but the CGAL partitioners) compile
# without CGAL: each header alone, not one of CGAL's headers opened on the way.
set(headers_without_cgal ${shell_public_headers})
list(FILTER headers_without_cgal INCLUDE REGEX
     "^(include|backends/scalar/include|partitioners/include)/")
list(FILTER headers_without_cgal EXCLUDE REGEX "/partitioners/(octree|kdtree|mesh_voxels|mesh_labels)\\.hpp$")
string(JOIN "," headers_without_cgal ${headers_without_cgal})
add_test(NAME headers.compile_without_cgal
         COMMAND ${CMAKE_COMMAND} -DCOMPILER=${CMAKE_CXX_COMPILER} -DROOT=${PROJECT_SOURCE_DIR}
                 -DINCLUDES=include,backends/scalar/include,partitioners/include
                 -DHEADERS=${headers_without_cgal} -DSCRATCH=${CMAKE_CURRENT_BINARY_DIR}
                 -P ${CMAKE_CURRENT_SOURCE_DIR}/support/check_without_cgal.cmake)

# The per-step header compiles as OpenCL C 1.2, in float and in double (clang's OpenCL front end;
# scripts/install-deps installs clang).
find_program(SHELL_CLANG clang REQUIRED)
foreach(precision float double)
    set(defines)
    if(precision STREQUAL "double")
        set(defines -DSHELL_REAL_DOUBLE)
    endif()
    add_test(NAME device_header.compiles_as_opencl_c_${precision}
             COMMAND ${SHELL_CLANG} -x cl -cl-std=CL1.2 -Xclang -finclude-default-header
                     -Werror -fsyntax-only ${defines} -I${PROJECT_SOURCE_DIR}/include
                     ${CMAKE_CURRENT_SOURCE_DIR}/device/step_probe.cl)
endforeach()

# The example of a user's own partitioner passes the conformance suite.
if(TARGET custom_partitioner)
    add_test(NAME example.custom_partitioner COMMAND custom_partitioner)
endif()

# A policy that does not meet its concept fails to compile with the requirement spelled out.
get_target_property(doctest_includes doctest::doctest INTERFACE_INCLUDE_DIRECTORIES)
function(shell_compile_fail name message)
    add_test(NAME compile_fail.${name}
             COMMAND ${CMAKE_CXX_COMPILER} -std=c++20 -fsyntax-only
                     -I${PROJECT_SOURCE_DIR}/include -I${PROJECT_SOURCE_DIR}/partitioners/include
                     -I${PROJECT_SOURCE_DIR}/backends/scalar/include
                     -I${PROJECT_SOURCE_DIR}/testing/include -I${doctest_includes}
                     ${CMAKE_CURRENT_SOURCE_DIR}/compile_fail/${name}.cpp)
    set_tests_properties(compile_fail.${name} PROPERTIES PASS_REGULAR_EXPRESSION "${message}")
endfunction()
shell_compile_fail(not_a_partitioner "P must model shell::partitioner")
shell_compile_fail(not_an_attribute "A must model shell::attribute")
shell_compile_fail(not_a_conformance_policy "a partitioner policy needs static name, epsilon")

# The installed package works for a consumer: install into the build tree, then configure,
# build and run tests/consumer against it alone, the README's example among it (on a small
# MetaImage in HU, two slabs of 65 and 122).
set(consumer_prefix ${CMAKE_CURRENT_BINARY_DIR}/consumer-install)
set(consumer_build ${CMAKE_CURRENT_BINARY_DIR}/consumer-build)
set(consumer_ct ${CMAKE_CURRENT_BINARY_DIR}/consumer-ct.mha)
string(REPEAT "A" 2048 low_slab)
string(REPEAT "z" 2048 high_slab)
file(WRITE ${consumer_ct} "ObjectType = Image\nNDims = 3\nDimSize = 16 16 16\n"
     "ElementSpacing = 2 2 2\nElementType = MET_UCHAR\nElementDataFile = LOCAL\n"
     "${low_slab}${high_slab}")
add_test(NAME package.install
         COMMAND ${CMAKE_COMMAND} --install ${PROJECT_BINARY_DIR} --prefix ${consumer_prefix})
add_test(NAME package.consumer_configure
         COMMAND ${CMAKE_COMMAND} -S ${CMAKE_CURRENT_SOURCE_DIR}/consumer -B ${consumer_build}
                 -DCMAKE_PREFIX_PATH=${consumer_prefix} -DCMAKE_BUILD_TYPE=Release
                 -DSHELL_CONSUMER_IO=$<TARGET_EXISTS:shell_io>)
add_test(NAME package.consumer_build COMMAND ${CMAKE_COMMAND} --build ${consumer_build})
add_test(NAME package.consumer_run COMMAND ${consumer_build}/shell_consumer)
add_test(NAME package.readme_example_run
         COMMAND ${consumer_build}/readme_drr ${consumer_ct} ${consumer_build}/readme-drr.png)
set_tests_properties(package.install PROPERTIES FIXTURES_SETUP shell_installed)
set_tests_properties(package.consumer_configure PROPERTIES
    FIXTURES_REQUIRED shell_installed FIXTURES_SETUP consumer_configured)
set_tests_properties(package.consumer_build PROPERTIES
    FIXTURES_REQUIRED consumer_configured FIXTURES_SETUP consumer_built)
set_tests_properties(package.consumer_run PROPERTIES
    FIXTURES_REQUIRED consumer_built PASS_REGULAR_EXPRESSION "consumer: ok")
set_tests_properties(package.readme_example_run PROPERTIES FIXTURES_REQUIRED consumer_built
    PASS_REGULAR_EXPRESSION "(dda|shell) \\([^)]+\\): [1-9][0-9]* (voxels|regions); wrote ")
if(TARGET shell_io)
    add_test(NAME package.consumer_io_run COMMAND ${consumer_build}/shell_consumer_io ${consumer_ct})
    set_tests_properties(package.consumer_io_run PROPERTIES
        FIXTURES_REQUIRED consumer_built PASS_REGULAR_EXPRESSION "consumer io: ok")
endif()
# The README's C++ example is the file the consumer builds, character for character.
add_test(NAME readme.example_in_sync
         COMMAND ${CMAKE_COMMAND} -DREADME=${PROJECT_SOURCE_DIR}/README.md
                 -DEXAMPLE=${CMAKE_CURRENT_SOURCE_DIR}/consumer/readme_drr.cpp
                 -P ${CMAKE_CURRENT_SOURCE_DIR}/support/check_readme_example.cmake)

# shellrt refuses bad input with one line and a non-zero exit (run as the user runs it).
if(TARGET shellrt)
    set(shellrt_scratch ${CMAKE_CURRENT_BINARY_DIR}/shellrt-scratch)
    file(MAKE_DIRECTORY ${shellrt_scratch})
    file(WRITE ${shellrt_scratch}/garbage.mha "ObjectType = Image\nNDims = 3\nDimSize = 4 4\n")
    file(WRITE ${shellrt_scratch}/existing0000.mha "keep me")
    # A valid 4x4x4 uint8 volume written as text: 64 bytes of 'A'.
    string(REPEAT "A" 64 tiny_voxels)
    file(WRITE ${shellrt_scratch}/tiny.mha "ObjectType = Image\nNDims = 3\nDimSize = 4 4 4\n"
         "ElementType = MET_UCHAR\nElementDataFile = LOCAL\n${tiny_voxels}")
    # The same as 4x4x4 floats (each 0x41414141, about 12.08): not a label map.
    string(REPEAT "A" 256 tiny_float_voxels)
    file(WRITE ${shellrt_scratch}/tiny-float.mha "ObjectType = Image\nNDims = 3\nDimSize = 4 4 4\n"
         "ElementType = MET_FLOAT\nElementDataFile = LOCAL\n${tiny_float_voxels}")
    # The 4x4x4 uint8 volume again with voxels 2 mm wide in x: another grid.
    file(WRITE ${shellrt_scratch}/tiny-wide.mha "ObjectType = Image\nNDims = 3\nDimSize = 4 4 4\n"
         "ElementSpacing = 2 1 1\nElementType = MET_UCHAR\nElementDataFile = LOCAL\n${tiny_voxels}")
    file(MAKE_DIRECTORY ${shellrt_scratch}/no-opencl-vendors)
    # shellrt_refuses(NAME MESSAGE ARGS...): exit status non-zero and MESSAGE on stderr.
    function(shellrt_refuses name message)
        add_test(NAME shellrt.refuses.${name} COMMAND shellrt ${ARGN})
        set_tests_properties(shellrt.refuses.${name} PROPERTIES
            PASS_REGULAR_EXPRESSION "${message}" FAIL_REGULAR_EXPRESSION "Segmentation|terminate")
        add_test(NAME shellrt.exit_status.${name} COMMAND shellrt ${ARGN})
        set_tests_properties(shellrt.exit_status.${name} PROPERTIES WILL_FAIL TRUE)
    endfunction()
    shellrt_refuses(missing_volume "no such file" info ${shellrt_scratch}/absent.mha)
    shellrt_refuses(corrupt_volume "garbage.mha: " info ${shellrt_scratch}/garbage.mha)
    shellrt_refuses(unknown_format "main.cpp: not a volume shellrt reads"
                    info ${CMAKE_CURRENT_SOURCE_DIR}/main.cpp)
    shellrt_refuses(unmakeable_output_folder "the output folder cannot be made"
                    drr ${shellrt_scratch}/tiny.mha -O ${shellrt_scratch}/existing0000.mha/x/y-)
    shellrt_refuses(unknown_option "The following argument was not expected|not expected"
                    drr x -O y --no-such-option)
    shellrt_refuses(bad_resolution "-r needs 2 numbers"
                    drr ${shellrt_scratch}/tiny.mha -O y -r "512")
    # Nonsense that would give an image of zeros, or be ignored, is refused with one line.
    set(tiny ${shellrt_scratch}/tiny.mha)
    file(WRITE ${shellrt_scratch}/two-rays.csv "0,0,-5,0,0,1\n1,1,-5,0,0,1\n")
    file(WRITE ${shellrt_scratch}/one-weight.csv "weight\n2\n")
    shellrt_refuses(backproject_weights_short "holds 1 weight for the 2 rays"
                    backproject ${tiny} --rays ${shellrt_scratch}/two-rays.csv
                    --weights ${shellrt_scratch}/one-weight.csv -o ${shellrt_scratch}/bp.mha)
    shellrt_refuses(backproject_not_metaimage "written as MetaImage"
                    backproject ${tiny} --rays ${shellrt_scratch}/two-rays.csv
                    --weights ${shellrt_scratch}/one-weight.csv -o ${shellrt_scratch}/bp.nii)
    shellrt_refuses(detector_before_isocenter "--sid must exceed --sad"
                    drr ${tiny} -O ${shellrt_scratch}/n- --sad 1500 --sid 1000)
    shellrt_refuses(sad_not_a_number "--sad and --sid must be positive distances in mm \\(--sad nan"
                    drr ${tiny} -O ${shellrt_scratch}/n- --sad nan)
    shellrt_refuses(rays_miss_volume "no pixel's ray crosses the volume"
                    drr ${tiny} -O ${shellrt_scratch}/n- -c "10000 10000")
    shellrt_refuses(negative_mu_water "--mu-water must be a positive"
                    drr ${tiny} -O ${shellrt_scratch}/n- --mu-water -1)
    shellrt_refuses(tolerance_out_of_range "--tolerance must be at least 0 and below 1"
                    drr ${tiny} -O ${shellrt_scratch}/n- --tolerance 2)
    shellrt_refuses(tolerance_with_criterion "--tolerance chooses the partition itself"
                    drr ${tiny} -O ${shellrt_scratch}/n- --tolerance 0.01 --threshold 5)
    # plastimatch's options in its meanings, and where shellrt offers no equivalent, why.
    shellrt_refuses(plastimatch_uniform "uniform is plastimatch's sampled algorithm"
                    drr ${tiny} -O ${shellrt_scratch}/n- -i uniform)
    shellrt_refuses(plastimatch_cuda "shellrt has no CUDA backend"
                    drr ${tiny} -O ${shellrt_scratch}/n- -A cuda)
    shellrt_refuses(no_input "drr needs an input"
                    drr -O ${shellrt_scratch}/n-)
    shellrt_refuses(labels_missing "nope-labels.mha: no such file"
                    drr --labels ${shellrt_scratch}/nope-labels.mha -O ${shellrt_scratch}/n-)
    shellrt_refuses(label_values_alone "--label-values chooses labels of --labels LABELS"
                    drr ${tiny} -O ${shellrt_scratch}/n- --label-values 1,2)
    shellrt_refuses(labels_on_another_grid "the label map's grid \\(4x4x4 voxels of 1x1x1 mm from \\(0, 0, 0\\)\\) is not the volume's \\(4x4x4 voxels of 2x1x1 mm"
                    drr ${shellrt_scratch}/tiny-wide.mha --labels ${tiny} -O ${shellrt_scratch}/n-)
    shellrt_refuses(labels_of_floats "a label map holds integers"
                    drr --labels ${shellrt_scratch}/tiny-float.mha -O ${shellrt_scratch}/n-)
    shellrt_refuses(label_not_in_map "label 7 is not in the label map \\(its labels: 65\\)"
                    drr --labels ${tiny} --label-values 7 -O ${shellrt_scratch}/n-)
    add_test(NAME shellrt.per_label_drrs COMMAND shellrt drr ${tiny} --labels ${tiny}
             -O ${shellrt_scratch}/perlab- -t raw -r "8 8" -z "40 40" --force)
    set_tests_properties(shellrt.per_label_drrs PROPERTIES
        PASS_REGULAR_EXPRESSION "1 view -> [^ ]*perlab-0000-label65.raw; .*line integral through its label's voxels")
    add_test(NAME shellrt.labels COMMAND shellrt drr --labels ${tiny} -O ${shellrt_scratch}/lab-
             -t raw -r "8 8" -z "40 40" --force)
    set_tests_properties(shellrt.labels PROPERTIES
        PASS_REGULAR_EXPRESSION "1 view -> [^ ]*lab-0000-label65.raw; ")
    shellrt_refuses(matrices_of_explicit_view "an explicit view has none"
                    drr ${tiny} -O ${shellrt_scratch}/n- --projection-matrices --source "0 -500 0"
                    --detector-center "0 500 0" --u-step "1 0 0" --v-step "0 0 -1")
    shellrt_refuses(geometry_of_labels "-G writes the views' geometry of a CT"
                    drr --labels ${tiny} -O ${shellrt_scratch}/n- -G)
    shellrt_refuses(autoscale_png "--autoscale rescales raw, mha, pfm and pgm images"
                    drr ${tiny} -O ${shellrt_scratch}/n- -t png --autoscale)
    add_test(NAME shellrt.plastimatch_options
             COMMAND shellrt drr -I ${tiny} -O ${shellrt_scratch}/made/by/drr- -P none -y 30
                     -N 90 -a 2 -i exact -A cpu -s 0.1 --autoscale -t raw -r "8 8" -z "40 40"
                     --force)
    set_tests_properties(shellrt.plastimatch_options PROPERTIES
        PASS_REGULAR_EXPRESSION "2 views -> .*made/by/drr-0000.raw .* on simd")
    shellrt_refuses(missing_input_first "nope.mha: no such file"
                    drr ${shellrt_scratch}/nope.mha -O ${shellrt_scratch}/existing)
    shellrt_refuses(render_not_png "render writes PNG"
                    render ${CMAKE_CURRENT_SOURCE_DIR}/support/quad.obj -o ${shellrt_scratch}/m.jpg)
    shellrt_refuses(trace_output_name "integrals are written as .csv or as float32"
                    trace ${tiny} --rays ${shellrt_scratch}/rays.csv -o ${shellrt_scratch}/p.json)
    file(WRITE ${shellrt_scratch}/rays.csv "ox,oy,oz,dx,dy,dz\n-1,1.5,1.5,1,0,0\n")
    file(WRITE ${shellrt_scratch}/trailing-comma.csv "-1,1.5,1.5,1,0,0,\n")
    file(WRITE ${shellrt_scratch}/blank-line.csv "-1,1.5,1.5,1,0,0\n\n-1,1.5,1.5,1,0,0\n")
    file(WRITE ${shellrt_scratch}/empty-field.csv "-1,,1.5,1,0,0\n")
    foreach(bad trailing-comma blank-line empty-field)
        shellrt_refuses(ray_file_${bad} "${bad}.csv: line [12] (has an empty field|is blank)"
                        trace ${tiny} --rays ${shellrt_scratch}/${bad}.csv
                        -o ${shellrt_scratch}/p.csv --force)
    endforeach()
    # Whole numbers are range-checked, not wrapped or saturated, on every subcommand.
    shellrt_refuses(resolution_out_of_range "-r: 4294967297 is out of range \\(1 to 2147483647 pixels\\)"
                    drr ${tiny} -O ${shellrt_scratch}/n- -r "4294967297 1")
    shellrt_refuses(angles_out_of_range "--angles: 4294967297 is out of range"
                    drr ${tiny} -O ${shellrt_scratch}/n- -a 4294967297)
    shellrt_refuses(negative_max_memory "--max-memory: -1G is out of range"
                    drr ${tiny} -O ${shellrt_scratch}/n- --max-memory -1G)
    shellrt_refuses(max_memory_past_64_bits "--max-memory: 99999999999999999999 is out of range"
                    build ${tiny} -o ${shellrt_scratch}/n.shell --max-memory 99999999999999999999)
    shellrt_refuses(negative_ray_count "--rays: -1 is out of range" bench ${tiny} --rays -1)
    shellrt_refuses(render_size_out_of_range "--size: 4294967297 is out of range"
                    render ${CMAKE_CURRENT_SOURCE_DIR}/support/quad.obj -o ${shellrt_scratch}/r.png --size "4294967297 1")
    # -a 010 is ten views, not octal's eight.
    add_test(NAME shellrt.drr.angles_in_decimal
             COMMAND shellrt drr ${tiny} -O ${shellrt_scratch}/decimal- -r "8 8" -z "8 8" -a 010
                     --force)
    set_tests_properties(shellrt.drr.angles_in_decimal PROPERTIES
        PASS_REGULAR_EXPRESSION "^10 views -> ")
    # A request larger than the memory is refused before the volume is read (garbage.mha would
    # be refused as corrupt), with the bytes it needs and the limit.
    shellrt_refuses(drr_beyond_the_machine "1 view of 1000000 x 1000000 pixels would need 68000.0 GB \\([0-9]+ bytes\\), more than this machine's memory of "
                    drr ${shellrt_scratch}/garbage.mha -O ${shellrt_scratch}/n- -r "1000000 1000000")
    shellrt_refuses(drr_beyond_max_memory "1 view of 512 x 512 pixels would need 18.5 MB \\([0-9]+ bytes\\), more than --max-memory 1.0 MB \\(1048576 bytes\\)"
                    drr ${shellrt_scratch}/garbage.mha -O ${shellrt_scratch}/n- --max-memory 1M)
    string(REPEAT "A" 3200 hundred_rays) # 100 float32 records of 8 values, read only once sized
    file(WRITE ${shellrt_scratch}/hundred-rays.bin "${hundred_rays}")
    shellrt_refuses(trace_beyond_max_memory "100 rays would need 6800 bytes, more than --max-memory 1024 bytes"
                    trace ${shellrt_scratch}/garbage.mha --rays ${shellrt_scratch}/hundred-rays.bin
                    -o ${shellrt_scratch}/p.raw --force --max-memory 1K)
    # A CSV file's lines bound its rays: counted before any row is parsed (the rows are garbage).
    string(REPEAT "x\n" 100 hundred_lines)
    file(WRITE ${shellrt_scratch}/hundred-rays.csv "${hundred_lines}")
    shellrt_refuses(trace_csv_beyond_max_memory "up to 100 rays would need 6800 bytes, more than --max-memory 1024 bytes"
                    trace ${shellrt_scratch}/garbage.mha --rays ${shellrt_scratch}/hundred-rays.csv
                    -o ${shellrt_scratch}/p.raw --force --max-memory 1K)
    shellrt_refuses(render_beyond_max_memory "an image of 4096 x 4096 pixels would need [0-9.]+ GB \\([0-9]+ bytes\\), more than --max-memory 1.1 GB"
                    render ${shellrt_scratch}/no-such-mesh.obj -o ${shellrt_scratch}/r.png
                    --size "4096 4096" --max-memory 1G)
    # -O "" through sh: CMake drops an empty argument.
    foreach(kind refuses exit_status)
        add_test(NAME shellrt.${kind}.empty_prefix
                 COMMAND sh -c "exec \"$0\" drr \"$1\" -O '' -r '8 8'" $<TARGET_FILE:shellrt>
                         ${tiny})
    endforeach()
    set_tests_properties(shellrt.refuses.empty_prefix PROPERTIES
        PASS_REGULAR_EXPRESSION "-O: the output prefix is empty")
    set_tests_properties(shellrt.exit_status.empty_prefix PROPERTIES WILL_FAIL TRUE)
    shellrt_refuses(window_without_png "--window sets a PNG's grey levels: add -t png"
                    drr ${tiny} -O ${shellrt_scratch}/n- --window 0 5)
    shellrt_refuses(window_reversed "--window needs LO below HI"
                    drr ${tiny} -O ${shellrt_scratch}/n- -t png --window "5 0")
    add_test(NAME shellrt.version COMMAND shellrt --version)
    set_tests_properties(shellrt.version PROPERTIES
        PASS_REGULAR_EXPRESSION "^shellrt ${PROJECT_VERSION}\n$")
    shellrt_refuses(malformed_command_line_is_one_line "^shellrt: [^\n]*--bogus[^\n]*\n$"
                    drr ${tiny} -O ${shellrt_scratch}/n- --bogus)
    add_test(NAME shellrt.exit_status.malformed_command_line_is_2
             COMMAND ${CMAKE_COMMAND} -DCOMMAND=$<TARGET_FILE:shellrt> -DEXPECTED=2
                     -P ${CMAKE_CURRENT_SOURCE_DIR}/support/exit_status.cmake)
    # A saved scene: its partition is its own, and it holds no CT to verify a tolerance against.
    add_test(NAME shellrt.build.tiny_scene
             COMMAND shellrt build ${tiny} -o ${shellrt_scratch}/tiny.shell --force)
    shellrt_refuses(scene_with_threshold "a saved scene has its own"
                    drr ${shellrt_scratch}/tiny.shell -O ${shellrt_scratch}/n- --threshold 5)
    shellrt_refuses(scene_with_tolerance "holds no CT to verify --tolerance"
                    drr ${shellrt_scratch}/tiny.shell -O ${shellrt_scratch}/n- --tolerance 0.01)
    set_tests_properties(shellrt.refuses.scene_with_threshold shellrt.refuses.scene_with_tolerance
                         shellrt.exit_status.scene_with_threshold
                         shellrt.exit_status.scene_with_tolerance PROPERTIES
                         DEPENDS shellrt.build.tiny_scene)
    # A label scene: built from a label map, projected as masks, named by info.
    add_test(NAME shellrt.build.label_scene
             COMMAND shellrt build --labels ${tiny} -o ${shellrt_scratch}/tiny-labels.shell --force)
    set_tests_properties(shellrt.build.label_scene PROPERTIES
        PASS_REGULAR_EXPRESSION "1 regions?, .* 1 label channel \\(65\\)")
    add_test(NAME shellrt.drr.label_scene COMMAND shellrt drr ${shellrt_scratch}/tiny-labels.shell
             -O ${shellrt_scratch}/lab-scene- -t raw -r "8 8" -z "40 40" --force)
    set_tests_properties(shellrt.drr.label_scene PROPERTIES
        PASS_REGULAR_EXPRESSION "1 view -> [^ ]*lab-scene-0000-label65.raw; .*chord lengths in mm")
    add_test(NAME shellrt.info.label_scene COMMAND shellrt info ${shellrt_scratch}/tiny-labels.shell)
    set_tests_properties(shellrt.info.label_scene PROPERTIES
        PASS_REGULAR_EXPRESSION "shell label scene, 4 x 4 x 4 voxels, .* 1 label channel \\(65\\)")
    shellrt_refuses(label_scene_transmission "a label scene writes chord lengths"
                    drr ${shellrt_scratch}/tiny-labels.shell -O ${shellrt_scratch}/n- -e)
    shellrt_refuses(label_scene_trace "a label scene projects masks"
                    trace ${shellrt_scratch}/tiny-labels.shell --rays ${tiny} -o ${shellrt_scratch}/n.csv)
    set_tests_properties(shellrt.drr.label_scene shellrt.info.label_scene
                         shellrt.refuses.label_scene_transmission
                         shellrt.exit_status.label_scene_transmission
                         shellrt.refuses.label_scene_trace shellrt.exit_status.label_scene_trace
                         PROPERTIES DEPENDS shellrt.build.label_scene)
    # Summaries count in words ("1 view", "64 rays"); progress stays off a non-terminal.
    add_test(NAME shellrt.drr.one_view_summary
             COMMAND shellrt drr ${tiny} -O ${shellrt_scratch}/one-view- -r "8 8" -z "8 8" --force)
    set_tests_properties(shellrt.drr.one_view_summary PROPERTIES
        PASS_REGULAR_EXPRESSION "^1 view -> [^\n]*, 64 rays in ")
    add_test(NAME shellrt.bench.quiet_off_a_terminal
             COMMAND shellrt bench ${tiny} --rays 100 --views 1 --drr-size 8 --repeat 1 --sample 8)
    set_tests_properties(shellrt.bench.quiet_off_a_terminal PROPERTIES
        FAIL_REGULAR_EXPRESSION "done:")
    add_test(NAME shellrt.info.scene COMMAND shellrt info ${shellrt_scratch}/tiny.shell)
    set_tests_properties(shellrt.info.scene PROPERTIES DEPENDS shellrt.build.tiny_scene
        PASS_REGULAR_EXPRESSION "shell scene, 4 x 4 x 4 voxels, .* 1 regions? ")
    # OpenCL failures: one line, exit 1, and no image left behind (checked by the next test).
    function(shellrt_opencl_refuses name message environment)
        shellrt_refuses(${name} "${message}" drr ${shellrt_scratch}/tiny.mha
                        -O ${shellrt_scratch}/${name}- -r "8 8" -z "8 8" --backend opencl ${ARGN})
        set_tests_properties(shellrt.refuses.${name} shellrt.exit_status.${name} PROPERTIES
                             ENVIRONMENT "${environment}")
        add_test(NAME shellrt.no_output.${name}
                 COMMAND ${CMAKE_COMMAND} -DPATTERN=${shellrt_scratch}/${name}-*
                         -P ${CMAKE_CURRENT_SOURCE_DIR}/support/check_absent.cmake)
        set_tests_properties(shellrt.no_output.${name} PROPERTIES
                             DEPENDS "shellrt.refuses.${name};shellrt.exit_status.${name}")
    endfunction()
    shellrt_opencl_refuses(opencl_no_platform "OpenCL: no platform found"
                           "OCL_ICD_VENDORS=${shellrt_scratch}/no-opencl-vendors")
    shellrt_opencl_refuses(opencl_no_such_device "OpenCL: no device matches \"quantum\""
                           "" --device quantum)
    shellrt_opencl_refuses(opencl_build_failure "OpenCL: kernel build failed"
                           "SHELL_OPENCL_OPTIONS=-cl-no-such-option")
    # drr on two identical PoCL devices at once gives one device's image, bit for bit.
    foreach(devices one:0 two:all)
        string(REPLACE ":" ";" pair ${devices})
        list(GET pair 0 label)
        list(GET pair 1 request)
        add_test(NAME shellrt.drr.${label}_device
                 COMMAND shellrt drr ${shellrt_scratch}/tiny.mha -O ${shellrt_scratch}/${label}-
                         -t raw -r "512 512" --force --backend opencl --device ${request})
        set_tests_properties(shellrt.drr.${label}_device PROPERTIES
                             ENVIRONMENT "POCL_DEVICES=pthread pthread")
    endforeach()
    add_test(NAME shellrt.drr.devices_agree
             COMMAND ${CMAKE_COMMAND} -E compare_files ${shellrt_scratch}/one-0000.raw
                     ${shellrt_scratch}/two-0000.raw)
    set_tests_properties(shellrt.drr.devices_agree PROPERTIES
                         DEPENDS "shellrt.drr.one_device;shellrt.drr.two_device")
    # render: a shaded bunny on both backends and structures; bad requests refused.
    file(WRITE ${shellrt_scratch}/existing.png "keep me")
    file(WRITE ${shellrt_scratch}/mesh.xyz "0 0 0")
    set(bunny ${SHELL_MESH_DIR}/bunny00.off)
    # A closed mesh as a label map, projected as a mask (the bunny is 1 mm across: a detector of
    # 2 mm at 10 mm from the source).
    add_test(NAME shellrt.voxelize.bunny
             COMMAND shellrt voxelize ${bunny} -o ${shellrt_scratch}/bunny-labels.mha
                     --resolution 40 --force)
    set_tests_properties(shellrt.voxelize.bunny PROPERTIES
        PASS_REGULAR_EXPRESSION "bunny-labels.mha: [0-9]+ x [0-9]+ x [0-9]+ voxels of .*label 1: [1-9][0-9]*\\)")
    add_test(NAME shellrt.voxelize.mask
             COMMAND shellrt drr --labels ${shellrt_scratch}/bunny-labels.mha --label-values 1
                     -O ${shellrt_scratch}/bunny-mask- -r "16 16" -z "2 2" --sad 5 --sid 10
                     -t raw --force)
    set_tests_properties(shellrt.voxelize.mask PROPERTIES DEPENDS shellrt.voxelize.bunny
        PASS_REGULAR_EXPRESSION "1 view -> [^ ]*bunny-mask-0000-label1.raw; ")
    shellrt_refuses(voxelize_not_mha "label maps are written as MetaImage \\(.mha\\)"
                    voxelize ${bunny} -o ${shellrt_scratch}/bunny.nii)
    foreach(backend scalar opencl)
        foreach(structure shell kdrope)
            add_test(NAME shellrt.render.${backend}_${structure}
                     COMMAND shellrt render ${bunny} -o ${shellrt_scratch}/bunny-${backend}.png
                             --size "96 64" --resolution 48 --force --backend ${backend}
                             --structure ${structure})
            set_tests_properties(shellrt.render.${backend}_${structure} PROPERTIES
                PASS_REGULAR_EXPRESSION "75408 triangles.* Mrays/s primary \\(6144 rays\\)")
        endforeach()
    endforeach()
    add_test(NAME shellrt.render.two_devices
             COMMAND shellrt render ${bunny} -o ${shellrt_scratch}/bunny-two.png --size "300 300"
                     --resolution 48 --force --backend opencl --device all)
    set_tests_properties(shellrt.render.two_devices PROPERTIES
        ENVIRONMENT "POCL_DEVICES=pthread pthread"
        PASS_REGULAR_EXPRESSION "pthread.*; .*pthread.* Mrays/s primary \\(90000 rays\\)")
    shellrt_refuses(render_missing_mesh "absent.off: no such file"
                    render ${shellrt_scratch}/absent.off -o ${shellrt_scratch}/a.png)
    shellrt_refuses(render_not_a_mesh "mesh.xyz: not a mesh"
                    render ${shellrt_scratch}/mesh.xyz -o ${shellrt_scratch}/a.png)
    shellrt_refuses(render_existing_output "exists \\(use --force"
                    render ${bunny} -o ${shellrt_scratch}/existing.png)
    shellrt_refuses(render_bad_size "--size needs 2 numbers" render ${bunny} -o x.png --size 64)
    shellrt_refuses(render_bad_resolution "mesh resolution must be in"
                    render ${bunny} -o ${shellrt_scratch}/r.png --resolution 0)
    shellrt_refuses(render_zero_light "a direction is zero"
                    render ${bunny} -o ${shellrt_scratch}/l.png --light "0 0 0" --size "8 8")
    # A real CT in HU: the lung CT where it is found, else the head CT that scripts/fetch-data
    # writes (CMake looks when it configures). Only --max-memory's numbers are the CT's own (on
    # the HU as they are).
    set(lung ${PROJECT_SOURCE_DIR}/../shared/data/lung-t0.mha)
    set(head_ct ${PROJECT_SOURCE_DIR}/data/head-ct.mha)
    if(EXISTS ${lung})
        set(real_ct ${lung})
        set(real_ct_shell "949575 regions would take 119.5 MB \\(119468320 bytes\\)")
    elseif(EXISTS ${head_ct})
        set(real_ct ${head_ct})
        set(real_ct_shell "1123523 regions would take 132.4 MB \\(132370512 bytes\\)")
    else()
        message(STATUS "tests: no real CT (scripts/fetch-data writes data/head-ct.mha): "
                       "the shellrt tests on one are left out")
    endif()
    # plastimatch (Debian; scripts/install-deps installs it) on the head CT, with its options.
    find_program(SHELL_PLASTIMATCH plastimatch)
    if(SHELL_PLASTIMATCH AND EXISTS ${head_ct})
        add_test(NAME shellrt.same_drr_as_plastimatch
                 COMMAND python3 ${CMAKE_CURRENT_SOURCE_DIR}/support/compare_plastimatch.py
                         ${SHELL_PLASTIMATCH} $<TARGET_FILE:shellrt> ${head_ct}
                         ${shellrt_scratch}/plastimatch)
        set_tests_properties(shellrt.same_drr_as_plastimatch PROPERTIES
            PASS_REGULAR_EXPRESSION "plastimatch: same DRR")
        # Its projection-matrix files (-G), view sweeps and PFM/PGM images, on the same options.
        add_test(NAME shellrt.same_geometry_as_plastimatch
                 COMMAND python3 ${CMAKE_CURRENT_SOURCE_DIR}/support/compare_plastimatch_geometry.py
                         ${SHELL_PLASTIMATCH} $<TARGET_FILE:shellrt> ${head_ct}
                         ${shellrt_scratch}/plastimatch-geometry)
        set_tests_properties(shellrt.same_geometry_as_plastimatch PROPERTIES
            PASS_REGULAR_EXPRESSION "plastimatch: same geometry files and images")
    endif()
    if(DEFINED real_ct)
        shellrt_refuses(existing_output "exists \\(use --force"
                        drr ${real_ct} -O ${shellrt_scratch}/existing -r "8 8")
        shellrt_refuses(source_inside "source lies inside"
                        drr ${real_ct} -O ${shellrt_scratch}/s --sad 10)
        shellrt_refuses(zero_detector "detector size must be positive"
                        drr ${real_ct} -O ${shellrt_scratch}/z -z "0 0")
        shellrt_refuses(unknown_structure "--structure: unknown structure octopus \\(auto, shell, kdrope or dda\\)"
                        drr ${real_ct} -O ${shellrt_scratch}/u --structure octopus)
        shellrt_refuses(max_memory "compressed-layout Shell of ${real_ct_shell}, more than --max-memory 104857600 bytes"
                        build ${real_ct} -o ${shellrt_scratch}/big.shell --threshold 60
                        --layout compressed --max-memory 100M --hu-conversion none)
        shellrt_refuses(unknown_layout "zigzag not in"
                        build ${real_ct} -o ${shellrt_scratch}/l.shell --layout zigzag)
        # A tolerance, each check: what it proved and measured, in the printed line and --json.
        add_test(NAME shellrt.tolerance.certified
                 COMMAND shellrt drr ${real_ct} -O ${shellrt_scratch}/certified- -r "64 64"
                         --structure shell --tolerance 0.01 --force)
        set_tests_properties(shellrt.tolerance.certified PROPERTIES PASS_REGULAR_EXPRESSION
            "tolerance 1%: certified on every body pixel \\(largest certified bound of a pixel kept [0-9.e-]+%\\); [0-9]+ of [0-9]+ possible body pixels \\([0-9.e-]+%\\) retraced exactly.*measured on [0-9]+ random body rays \\(seed 1,")
        add_test(NAME shellrt.tolerance.certified_json
                 COMMAND shellrt drr ${real_ct} -O ${shellrt_scratch}/certified- -r "64 64"
                         --structure shell --tolerance 0.01 --force --json)
        set_tests_properties(shellrt.tolerance.certified_json PROPERTIES PASS_REGULAR_EXPRESSION
            "\"certificate\": {[^}]*\"retraced\": [0-9]+,[^}]*\"worst_bound\": [0-9.e-]+.*\"tolerance_check\": \"certified\"")
        add_test(NAME shellrt.tolerance.sampled
                 COMMAND shellrt drr ${real_ct} -O ${shellrt_scratch}/sampled- -r "64 64"
                         --structure shell --tolerance 0.01 --tolerance-check sampled --seed 7
                         --force)
        set_tests_properties(shellrt.tolerance.sampled PROPERTIES PASS_REGULAR_EXPRESSION
            "seed 7,.*tolerance 1%, sampled check: worst of [0-9]+ independent random body rays [0-9.e-]+%; with 95% confidence at most [0-9.e-]+% of body pixels exceed 1%")
        set_tests_properties(shellrt.tolerance.sampled PROPERTIES FAIL_REGULAR_EXPRESSION
            "certified on every body pixel")
        shellrt_refuses(unknown_tolerance_check "--tolerance-check: unknown tolerance check hopeful"
                        drr ${real_ct} -O ${shellrt_scratch}/u --tolerance 0.01
                        --tolerance-check hopeful)
        add_test(NAME shellrt.info_json COMMAND shellrt info ${real_ct} --json)
        set_tests_properties(shellrt.info_json PROPERTIES PASS_REGULAR_EXPRESSION "\"voxel_type\": \"int16\"")
    endif()
endif()

# Hostile rays against the oracle on every structure and backend (scalar, OpenCL on PoCL here);
# docs/reliability.md holds the long runs.
# The simd backend as shellrt runs it: on the widest instruction set this CPU has.
add_executable(shell_hostile_rays hostile_rays.cpp)
target_include_directories(shell_hostile_rays PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(shell_hostile_rays PRIVATE shell::testing shell::cgal_partitioners
                      shell::opencl shell::simd_dispatch)
target_compile_options(shell_hostile_rays PRIVATE ${shell_warnings})
add_test(NAME hostile_rays.every_backend COMMAND shell_hostile_rays --rays 200000 --backend all)
