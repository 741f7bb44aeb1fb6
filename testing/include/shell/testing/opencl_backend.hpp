/// The OpenCL backends as policies of the oracle checks and the conformance suite: opencl_backend
/// runs every check on the device $SHELL_OPENCL_DEVICE names (else the first GPU, else the first
/// device), pooled_backend on the devices $SHELL_OPENCL_DEVICES names (else that one device), each
/// opened once per process.
#pragma once

#include "shell/backends/multi_device.hpp"
#include "shell/backends/opencl.hpp"
#include "shell/testing/oracle_checks.hpp"

#include <iostream>

namespace shell::testing {

struct opencl_backend : float_walks, through_backend<opencl_backend> {
    static constexpr const char* name = "opencl";
    static opencl::context& device() {
        static opencl::context c({}, &std::cout);
        return c;
    }
    template <class Structure>
    static opencl::resident<Structure> place(const Structure& s) {
        return device().upload(s);
    }
};

/// The batch spread over a pool of devices (shell/backends/multi_device.hpp).
struct pooled_backend : float_walks, through_backend<pooled_backend> {
    static constexpr const char* name = "opencl (pooled)";
    static opencl::device_pool& devices() {
        static opencl::device_pool pool({}, &std::cout);
        return pool;
    }
    template <class Structure>
    static opencl::pooled<Structure> place(const Structure& s) {
        return devices().upload(s);
    }
};

} // namespace shell::testing
