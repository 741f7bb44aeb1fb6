/// The simd backend's packet walks on the widest instruction set this CPU runs, of those
/// shell::simd_dispatch is compiled for: the library's packet walks are templates over the
/// instruction set, and each of pipeline/src/simd_avx2.cpp and simd_avx512.cpp instantiates them
/// under its own flags (the top CMakeLists.txt), so that one binary (shellrt, the Python module)
/// runs on any x86-64 and uses AVX-512 where there is one.
#pragma once

#include "shell/backends/simd.hpp"

#include <cstdlib>
#include <stdexcept>
#include <string>

namespace shell::pipeline {

simd::packet_walks avx2_packet_walks();
simd::packet_walks avx512_packet_walks();

/// $SHELL_SIMD_ISA (avx512, avx2 or sse2) caps the choice, so that a test run takes each narrower
/// path on a CPU that has the wider ones (scripts/test runs the simd tests under each cap).
inline simd::packet_walks widest_packet_walks() {
    const auto cpu = xsimd::available_architectures();
    const char* env = std::getenv("SHELL_SIMD_ISA");
    const std::string cap = env ? env : "";
    if (!cap.empty() && cap != "avx512" && cap != "avx2" && cap != "sse2")
        throw std::invalid_argument("SHELL_SIMD_ISA must be avx512, avx2 or sse2, not \"" + cap +
                                    "\"");
    if (cpu.avx512bw && (cap.empty() || cap == "avx512")) return avx512_packet_walks();
    if (cpu.fma3_avx2 && cap != "sse2") return avx2_packet_walks();
    return {};
}

} // namespace shell::pipeline
