/// The 3D-DDA baseline: the exact voxel-by-voxel traversal medical users run today (Siddon,
/// Jacobs, plastimatch's exact DRR), over the raw grid of encoded attributes. A "region" is a
/// voxel; its handle is the voxel's linear index. Same walk queries as Shell.
#pragma once

#include "shell/attributes.hpp"
#include "shell/device/dda_step.h"
#include "shell/ray.hpp"
#include "shell/walker.hpp"

#include <cstdint>
#include <vector>

namespace shell {

template <attribute A = density>
struct dda_structure {
    using attribute_type = A;

    shell::grid grid;
    std::vector<std::uint32_t> values; ///< encoded attribute per voxel, x fastest

    std::size_t bytes() const { return values.size() * sizeof(std::uint32_t); }
    /// The voxel (linear index) a walk reports.
    std::uint32_t region_of_base(std::uint32_t base) const { return base; }
};

/// The grid of a volume, every voxel's value encoded with the attribute policy.
template <attribute A = density>
dda_structure<A> build_dda(const volume<float>& v) {
    require_finite(v);
    dda_structure<A> s{v.grid, std::vector<std::uint32_t>(v.values.size())};
    for (std::size_t i = 0; i < v.values.size(); ++i)
        s.values[i] = A::encode(typename A::value_type(v.values[i]));
    return s;
}

template <walk_query Q, attribute A>
walk_stats walk(const dda_structure<A>& s, const ray& r, Q& q) {
    const auto [ir, e] = start_walk(s.grid, r, q);
    walk_stats stats;
    if (e.status == SHELL_ENTRY_MISS) return stats;
    dda_state state = dda_start(ir, e.x, e.y, e.z);
    shell_real t = e.t;
    for (;;) {
        const std::uint32_t index = std::uint32_t(s.grid.linear_index(state.x, state.y, state.z));
        const std::uint32_t value = s.values[index];
        ++stats.reads;
        ++stats.regions;
        const shell_real t_exit = dda_exit_t(state);
        const shell_real t_out = fmin(fmax(t_exit, t), e.t_end);
        if (!q.visit(region_visit{index, t, t_out, value}) || t_exit >= e.t_end) break;
        dda_advance(ir, &state);
        if (!s.grid.contains({state.x, state.y, state.z})) break;
        t = t_out;
    }
    stats.bytes = std::uint64_t(stats.reads) * sizeof(std::uint32_t);
    return stats;
}

} // namespace shell
