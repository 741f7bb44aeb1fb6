/// The Shell walk (the paper's Algorithm 1), one template over compile-time queries.
///
/// Enter the grid with one read of the entry table (or locate the start voxel of a ray that
/// starts inside), then per region: compute the exit face and point from the box and the ray,
/// address the outside voxel's unit in the region's SR by a closed formula, read it — one 16-byte
/// load — and continue in the region it names until the ray leaves the grid, reaches t_max, or
/// the query stops it. The per-step arithmetic lives in shell/device/shell_step.h.
#pragma once

#include "shell/ray.hpp"
#include "shell/shell_structure.hpp"

#include <concepts>
#include <cstdint>
#include <stdexcept>

namespace shell {

/// One region on a ray: its SR base (the region's handle during a walk), where the ray is inside
/// it, and its encoded attribute.
struct region_visit {
    std::uint32_t base;
    shell_real t_enter;
    shell_real t_exit;
    std::uint32_t attribute;
};

/// A walk query sees every region in order and may stop the walk by returning false; its
/// `result(ray)` is what a backend hands back per ray.
template <class Q>
concept walk_query = std::copy_constructible<Q> &&
    requires(Q& q, const region_visit& v, const ray& r) {
    { q.visit(v) } -> std::convertible_to<bool>;
    q.result(r);
};

/// What a walk did: regions visited, structure reads (for Shell the paper's count: one unit per
/// region, and one more where the last region's exit is the scene's edge only after rounding),
/// of those the zero-length passes through an edge or a corner (faces layouts), the reads spent
/// locating the start of a ray that begins inside the grid, and all bytes read.
struct walk_stats {
    std::uint32_t regions = 0;
    std::uint32_t reads = 0;
    std::uint32_t passes = 0;
    std::uint32_t locate_reads = 0;
    std::uint64_t bytes = 0;
};

/// Totals of an instrumented run over a ray set: what the paper counts.
struct walk_totals {
    std::size_t rays = 0;
    std::uint64_t regions = 0;
    std::uint64_t reads = 0;  ///< structure reads, point location included
    std::uint64_t passes = 0; ///< reads spent on zero-length passes (Shell's faces layouts)
    std::uint64_t bytes = 0;

    double regions_per_ray() const { return rays ? double(regions) / double(rays) : 0.0; }
    double reads_per_ray() const { return rays ? double(reads) / double(rays) : 0.0; }
    double bytes_per_ray() const { return rays ? double(bytes) / double(rays) : 0.0; }
};

/// Longest possible walk: every step raises sum(sign(d) * voxel) by at least one.
inline std::uint32_t step_bound(const grid& g) {
    return std::uint32_t(g.dims[0] + g.dims[1] + g.dims[2] + 3);
}

/// What every walk starts from: the validated ray in index space and how it meets the grid.
struct walk_start {
    shell_index_ray ray;
    shell_entry entry;
};

/// Throws invalid_ray for an invalid ray. A query that needs the ray's geometry (a first-hit
/// test) is handed it here, through `begin(index_ray, ray)`, before any region.
template <class Q>
walk_start start_walk(const grid& g, const ray& r, Q& q) {
    require_valid(r);
    const shell_index_ray ir = to_index_space(g, r);
    if constexpr (requires { q.begin(ir, r); }) q.begin(ir, r);
    return {ir, shell_enter_grid(ir, g.dims[0], g.dims[1], g.dims[2], r.t_min, r.t_max)};
}

/// Walks a valid ray through s, feeding q. Throws invalid_ray for an invalid ray.
template <walk_query Q, attribute A, class L>
walk_stats walk(const shell_structure<A, L>& s, const ray& r, Q& q) {
    const auto [ir, e] = start_walk(s.grid, r, q);
    const index3 n = s.grid.dims;
    const shell_unit* units = s.units.data();
    walk_stats stats;
    if (e.status == SHELL_ENTRY_MISS) return stats;
    shell_unit u;
    if (e.status == SHELL_ENTRY_FACE) {
        u = units[shell_entry_offset(e.face, e.x, e.y, e.z, n[0], n[1], n[2])];
        stats.reads = 1;
    } else {
        u = shell_locate(L::id, units, e.x, e.y, e.z, n[0], n[1], n[2], &stats.locate_reads);
    }

    const std::uint32_t bound = step_bound(s.grid);
    constexpr bool one_face = L::id != SHELL_LAYOUT_PAPER;
    shell_real t = e.t;
    shell_i32 vx = e.x, vy = e.y, vz = e.z;
    bool tied = false; // the last exit crossed one of several tied axes
    for (std::uint32_t steps = 1;; ++steps) {
        const shell_box b = shell_unit_box(L::id, u);
        const shell_exit x = shell_exit_through(ir, b, vx, vy, vz, one_face);
        const shell_real t_out = fmin(fmax(x.t, t), e.t_end);
        if (steps > bound) throw std::logic_error("Shell walk exceeded its step bound");
        if (tied && t_out == t) {
            ++stats.passes;
        } else {
            ++stats.regions;
            if (!q.visit(region_visit{u.base, t, t_out, u.attribute})) break;
        }
        if (x.t >= e.t_end) break;
        const shell_unit next = units[u.base + shell_next_offset(L::id, u, b, x)];
        ++stats.reads;
        if (next.base == SHELL_OUTSIDE) break;
        u = next;
        t = t_out;
        vx = x.x, vy = x.y, vz = x.z;
        tied = one_face && x.ties > 1;
    }
    stats.bytes = std::uint64_t(stats.reads + stats.locate_reads) * sizeof(shell_unit);
    return stats;
}

} // namespace shell
