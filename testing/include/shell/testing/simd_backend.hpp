/// The SIMD backend as a policy of the oracle checks and the conformance suite: float walks, so
/// judged as the OpenCL ones are (float_walks). simd_backend runs the packets on the instruction
/// set the test program is compiled for; simd_backend_on<W> on W::walks(), e.g. the widest one a
/// program chooses at run time.
#pragma once

#include "shell/backends/simd.hpp"
#include "shell/testing/oracle_checks.hpp"

namespace shell::testing {

template <class Walks>
struct simd_backend_on : float_walks, through_backend<simd_backend_on<Walks>> {
    static constexpr const char* name = "simd";
    template <class Structure>
    static simd::resident<Structure> place(const Structure& s) {
        return simd::resident<Structure>(s, Walks::walks().template of<Structure>());
    }
};

/// The packet walks of the translation unit's own instruction set.
struct compiled_walks {
    static simd::packet_walks walks() { return {}; }
};

using simd_backend = simd_backend_on<compiled_walks>;

} // namespace shell::testing
