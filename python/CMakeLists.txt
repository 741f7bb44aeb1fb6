# shellrt, the Python package (pip install . at the repository root; pyproject.toml): the
# extension shellrt._core over the same headers as the CLI, whose checks it reuses.
find_package(Python 3.9 REQUIRED COMPONENTS Interpreter Development.Module)
execute_process(COMMAND "${Python_EXECUTABLE}" -m nanobind --cmake_dir
                OUTPUT_VARIABLE nanobind_ROOT OUTPUT_STRIP_TRAILING_WHITESPACE COMMAND_ERROR_IS_FATAL ANY)
find_package(nanobind CONFIG REQUIRED)
# ITK (through shell::io) only reads volume files: with -DSHELL_REQUIRE_IO=OFF a machine without it
# (the GPU machine of scripts/gpu-bench's torch stage) gets the module without read_volume, which
# then says so in one line (src/module.cpp); everything else takes volumes as arrays.
if(NOT (TARGET shell_pipeline AND TARGET shell_images) OR (SHELL_REQUIRE_IO AND NOT TARGET shell_io))
    message(FATAL_ERROR "the Python package needs ITK, CGAL and OpenCL, as shellrt does (Debian: scripts/install-deps installs them; -DSHELL_REQUIRE_IO=OFF builds it without ITK, reading no volume files)")
endif()

nanobind_add_module(_core NB_STATIC src/module.cpp)
# render_command.hpp: shellrt render's tracing, which Python's render shares.
target_include_directories(_core PRIVATE ${PROJECT_SOURCE_DIR}/tools/shellrt)
target_link_libraries(_core PRIVATE $<TARGET_NAME_IF_EXISTS:shell::io> shell::images
                      shell::pipeline shell::simd_dispatch shell::mesh_io)
target_compile_definitions(_core PRIVATE SHELLRT_WITH_ITK=$<TARGET_EXISTS:shell_io>)
if(NOT TARGET shell_io)
    message(STATUS "ITK or CGAL's ImageIO not found: the Python module reads no volume files")
endif()
target_compile_options(_core PRIVATE ${shell_tool_warnings})
install(TARGETS _core LIBRARY DESTINATION shellrt COMPONENT python)
# The module's signatures and docstrings as a stub, from the module itself once installed.
nanobind_add_stub(shellrt_stub INSTALL_TIME MODULE _core OUTPUT shellrt/_core.pyi
                  PYTHON_PATH shellrt COMPONENT python)
