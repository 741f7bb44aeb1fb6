// The simd backend's packet walks for AVX2 with FMA (compiled with -mavx2 -mfma).
#include "simd_dispatch.hpp"

shell::simd::packet_walks shellrt::avx2_packet_walks() {
    return shell::simd::packet_walks::on<xsimd::fma3<xsimd::avx2>>();
}
