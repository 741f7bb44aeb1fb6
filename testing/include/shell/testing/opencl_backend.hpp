/// The OpenCL backends as policies of the oracle checks and the conformance suite: opencl_backend
/// runs every check on the device $SHELL_OPENCL_DEVICE names (else the first GPU, else the first
/// device), pooled_backend on the devices $SHELL_OPENCL_DEVICES names (else that one device), each
/// opened once per process.
#pragma once

#include "shell/backends/multi_device.hpp"
#include "shell/backends/opencl.hpp"
#include "shell/testing/oracle_checks.hpp"

#include <cmath>
#include <iostream>
#include <span>
#include <vector>

namespace shell::testing {

/// What a device walks: float rays in index space, judged as such.
struct device_walks {
    /// Float walks: each boundary parameter carries a float rounding of the index-space ray.
    static constexpr double tolerance = 1e-4;
    static constexpr double t_tolerance = 1e-5;
    static constexpr double sliver = 1e-2;

    /// The oracle judges the ray as the device walks it, in float index space (see
    /// opencl::device_record): on a grid whose world coordinates are index coordinates, so that
    /// a ray the device sees exactly on a lattice plane is exactly on it for the oracle too.
    static oracle::raw_grid oracle_grid(const volume<float>& v) {
        return {{v.grid.dims[0], v.grid.dims[1], v.grid.dims[2]},
                {1.0, 1.0, 1.0},
                {0.5, 0.5, 0.5},
                v.values};
    }
    static judged_ray judged(const grid& g, const ray& r) {
        const shell_ray_record d = opencl::device_record(g, r);
        double index_length = 0.0, world_length = 0.0;
        for (int a = 0; a < 3; ++a) {
            index_length += double(d.direction[a]) * d.direction[a];
            world_length += double(d.direction[a]) * g.spacing[a] * d.direction[a] * g.spacing[a];
        }
        return {{{d.origin[0], d.origin[1], d.origin[2]},
                 {d.direction[0], d.direction[1], d.direction[2]},
                 d.t_min,
                 d.t_max},
                std::sqrt(world_length / index_length)};
    }

    /// A structure and rays as the device walks them, for the scalar backend to walk the same:
    /// the structure over a grid whose world is index space, the rays as the device's records,
    /// and each ray's factor from index lengths to world lengths.
    template <class Structure>
    struct walked {
        Structure structure;
        std::vector<ray> rays;
        std::vector<double> scale;
    };
    template <class Structure>
    static walked<Structure> as_walked(const Structure& s, std::span<const ray> rays) {
        walked<Structure> w{s, {}, {}};
        w.structure.grid.spacing = {1.0, 1.0, 1.0};
        w.structure.grid.origin = {0.5, 0.5, 0.5};
        for (const ray& r : rays) {
            const judged_ray j = judged(s.grid, r);
            ray index;
            for (int a = 0; a < 3; ++a) {
                index.origin[a] = float(j.ray.origin[a]);
                index.direction[a] = float(j.ray.direction[a]);
            }
            index.t_min = float(j.ray.t_min);
            index.t_max = float(j.ray.t_max);
            w.rays.push_back(index);
            w.scale.push_back(j.scale);
        }
        return w;
    }
};

struct opencl_backend : device_walks, through_backend<opencl_backend> {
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
struct pooled_backend : device_walks, through_backend<pooled_backend> {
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
