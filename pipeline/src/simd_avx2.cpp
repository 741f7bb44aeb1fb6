// The simd backend's packet walks for AVX2 with FMA (compiled with -mavx2 -mfma).
#include "shell/pipeline/simd_dispatch.hpp"

shell::simd::packet_walks shell::pipeline::avx2_packet_walks() {
    return shell::simd::packet_walks::on<xsimd::fma3<xsimd::avx2>>();
}
