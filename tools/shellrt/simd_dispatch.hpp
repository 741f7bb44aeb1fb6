// The simd backend's packet walks on the widest instruction set this CPU runs, of those shellrt is
// compiled for: the library's packet walks are templates over the instruction set, and each of
// simd_avx2.cpp and simd_avx512.cpp instantiates them under its own flags (tools/CMakeLists.txt),
// so that one shellrt binary runs on any x86-64 and uses AVX-512 where there is one.
#pragma once

#include "shell/backends/simd.hpp"

namespace shellrt {

shell::simd::packet_walks avx2_packet_walks();
shell::simd::packet_walks avx512_packet_walks();

inline shell::simd::packet_walks widest_packet_walks() {
    const auto cpu = xsimd::available_architectures();
    if (cpu.avx512bw) return avx512_packet_walks();
    if (cpu.fma3_avx2) return avx2_packet_walks();
    return {};
}

} // namespace shellrt
