/// The SIMD backend as a policy of the oracle checks and the conformance suite: float walks, so
/// judged as the OpenCL ones are (float_walks), on the instruction set the test program targets.
#pragma once

#include "shell/backends/simd.hpp"
#include "shell/testing/oracle_checks.hpp"

namespace shell::testing {

struct simd_backend : float_walks, through_backend<simd_backend> {
    static constexpr const char* name = "simd";
    template <class Structure>
    static simd::resident<Structure> place(const Structure& s) {
        return simd::resident<Structure>(s);
    }
};

} // namespace shell::testing
