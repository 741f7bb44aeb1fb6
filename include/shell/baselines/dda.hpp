/// The 3D-DDA baseline: the exact voxel-by-voxel traversal medical users run today (Siddon,
/// Jacobs, plastimatch's exact DRR), over the raw grid of encoded attributes. A "region" is a
/// voxel; its handle is the voxel's linear index. Same walk queries as Shell.
#pragma once

#include "shell/attributes.hpp"
#include "shell/ray.hpp"
#include "shell/walker.hpp"

#include <cstddef>
#include <cstdint>
#include <span>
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
/// Whether S is a 3D-DDA grid (whose walks visit voxels: a visit's handle is the voxel's index).
template <class S>
inline constexpr bool is_dda = false;
template <attribute A>
inline constexpr bool is_dda<dda_structure<A>> = true;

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

/// A 3D-DDA walk reads one 4-byte voxel per region.
template <attribute A>
struct structure_traits<dda_structure<A>> {
    static constexpr const char* name = "dda";
    static constexpr const char* layout = paper_layout::name;
    static std::vector<std::span<const std::byte>> buffers(const dda_structure<A>& s) {
        return {std::as_bytes(std::span(s.values))};
    }
    static walk_stats stats(const shell_walk_counts& c) {
        return {c.regions, c.reads, c.passes, c.extra_reads,
                std::uint64_t(c.reads) * sizeof(std::uint32_t)};
    }
};

template <walk_query Q, attribute A>
walk_stats walk(const dda_structure<A>& s, const ray& r, Q& q) {
    return structure_traits<dda_structure<A>>::stats(count_walk(s, r, q));
}

} // namespace shell
