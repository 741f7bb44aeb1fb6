// The simd backend's packet walks for AVX-512 (compiled with -mavx512f -mavx512cd -mavx512dq
// -mavx512bw -mavx512vl).
#include "shell/pipeline/simd_dispatch.hpp"

shell::simd::packet_walks shell::pipeline::avx512_packet_walks() {
    return shell::simd::packet_walks::on<xsimd::avx512bw>();
}
