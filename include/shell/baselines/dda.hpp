/// The 3D-DDA baseline: the exact voxel-by-voxel traversal medical users run today (Siddon,
/// Jacobs, plastimatch's exact DRR), over the raw grid of encoded attributes. A "region" is a
/// voxel; its handle is the voxel's linear index. Same walk queries as Shell.
#pragma once

#include "shell/attributes.hpp"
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
shell_walk_counts count_walk(const dda_structure<A>& s, const walk_start& start, Q& q) {
    const auto& [ir, e] = start;
    const index3 n = s.grid.dims;
    shell_walk_counts c{};
    dda_walk(s.values.data(), ir, e, n[0], n[1], n[2], &q, &c);
    return c;
}

template <walk_query Q, attribute A>
shell_walk_counts count_walk(const dda_structure<A>& s, const ray& r, Q& q) {
    return count_walk(s, start_walk(s.grid, r, q), q);
}

template <walk_query Q, attribute A>
walk_stats walk(const dda_structure<A>& s, const ray& r, Q& q) {
    return stats_of(count_walk(s, r, q), sizeof(std::uint32_t), 0);
}

} // namespace shell
