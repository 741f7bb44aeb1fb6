// One libFuzzer target: SHELL_FUZZ_HARNESS names the harness (tests/fuzz/CMakeLists.txt).
#include "harnesses.hpp"
#ifdef SHELL_FUZZ_MESH
#include "mesh_harness.hpp"
#endif

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
    shell::fuzz::SHELL_FUZZ_HARNESS({data, size});
    return 0;
}
