/// The Shell walk (the paper's Algorithm 1), one template over compile-time queries.
///
/// Enter the grid with one read of the entry table (or locate the start voxel of a ray that
/// starts inside), then per region: compute the exit face and point from the box and the ray,
/// address the outside voxel's unit in the region's SR by a closed formula, read it — one 16-byte
/// load — and continue in the region it names until the ray leaves the grid, reaches t_max, or
/// the query stops it. The loop is shell/device/walks.h's, which the OpenCL kernels compile too;
/// this header validates the ray, takes it to index space in double and reports what the walk
/// counted.
#pragma once

#include "shell/device/walks.h"
#include "shell/parallel.hpp"
#include "shell/ray.hpp"
#include "shell/shell_structure.hpp"

#include <atomic>
#include <concepts>
#include <cstddef>
#include <cstdint>
#include <span>
#include <stdexcept>
#include <vector>

namespace shell {

/// One region on a ray: its handle during a walk (a Shell SR base, a Kd-rope leaf, a voxel),
/// where the ray is inside it, and its encoded attribute.
using region_visit = shell_region_visit;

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

    /// Counts one ray's walk in (rays are counted by the caller).
    void add(const walk_stats& w) {
        regions += w.regions;
        reads += w.reads + w.locate_reads;
        passes += w.passes;
        bytes += w.bytes;
    }

    double regions_per_ray() const { return rays ? double(regions) / double(rays) : 0.0; }
    double reads_per_ray() const { return rays ? double(reads) / double(rays) : 0.0; }
    double bytes_per_ray() const { return rays ? double(bytes) / double(rays) : 0.0; }
};

/// Longest possible walk: every step raises sum(sign(d) * voxel) by at least one.
inline std::uint32_t step_bound(const grid& g) {
    return shell_step_bound(g.dims[0], g.dims[1], g.dims[2]);
}

/// What every backend needs to know of a structure type, held once beside the structure
/// (specialised in shell/walker.hpp, shell/baselines/kdrope.hpp and shell/baselines/dda.hpp):
///   name     its walks' name ("shell", "kdrope", "dda"), which names their device kernels
///   layout   the Shell unit layout its device program is built for (paper where it has none)
///   buffers  its arrays as bytes, in the order a walk takes them (one or two)
///   stats    what one walk's counts (shell_walk_counts) come to: reads and the bytes they load
template <class Structure>
struct structure_traits;

/// What a run's walks came to, from each ray's counts: the totals every backend reports.
template <class Structure>
walk_totals totals_of(std::span<const shell_walk_counts> counts) {
    walk_totals out;
    out.rays = counts.size();
    for (const shell_walk_counts& c : counts) out.add(structure_traits<Structure>::stats(c));
    return out;
}

/// A Shell structure reads one unit per region crossed (a narrow layout's word and the record it
/// names) and one per region passed while locating a start inside the grid.
template <attribute A, class L>
struct structure_traits<shell_structure<A, L>> {
    static constexpr const char* name = "shell";
    static constexpr const char* layout = L::name;
    static std::vector<std::span<const std::byte>> buffers(const shell_structure<A, L>& s) {
        return {std::as_bytes(std::span(s.units))};
    }
    static walk_stats stats(const shell_walk_counts& c) {
        return {c.regions, c.reads, c.passes, c.extra_reads,
                std::uint64_t(c.reads + c.extra_reads) * L::read_bytes()};
    }
};

/// What every walk starts from: the validated ray in index space and how it meets the grid.
struct walk_start {
    shell_index_ray ray;
    shell_entry entry;
};

/// The start of a ray already found valid (for_each_valid_ray): a backend checks each ray once,
/// and a second check here was a twentieth of a mesh trace's time. A query that needs the ray's
/// geometry (a first-hit test) is handed it here, through `begin(index_ray, ray)`, and one that
/// needs to know how the ray meets the grid (a gradient) through `enter(entry)`, before any
/// region.
template <class Q, class T>
walk_start start_valid_walk(const grid& g, const basic_ray<T>& r, Q& q) {
    const shell_index_ray ir = to_index_space(g, r);
    if constexpr (requires { q.begin(ir, r); }) q.begin(ir, r);
    const shell_entry e =
        shell_enter_grid(ir, g.dims[0], g.dims[1], g.dims[2], shell_real(r.t_min), r.t_max);
    if constexpr (requires { q.enter(e); }) q.enter(e);
    return {ir, e};
}

/// Lowers `first` to i (an atomic minimum): which of several rays a parallel pass names.
inline void lower_to(std::atomic<std::size_t>& first, std::size_t i) {
    for (std::size_t seen = first.load(); i < seen && !first.compare_exchange_weak(seen, i);) {
    }
}

/// Runs f(i) for every valid ray on every core (parallel_for), then throws what
/// require_valid(rays) throws where a ray is invalid (an invalid ray is not handed to f). Each ray
/// is checked in the pass that walks it, where it is read anyway: a serial check of the whole set
/// before the walks cost a mesh trace some 5 % of its time on two cores.
template <class T, class F>
void for_each_valid_ray(std::span<const basic_ray<T>> rays, F&& f) {
    std::atomic<std::size_t> first_invalid{rays.size()};
    parallel_for(rays.size(), [&](std::size_t i) {
        if (ray_problem(rays[i]))
            lower_to(first_invalid, i);
        else
            f(i);
    });
    // The rays before the first invalid one are valid: this names it as require_valid does.
    if (first_invalid < rays.size()) require_valid_rays(rays.first(first_invalid + 1));
}

/// Throws invalid_ray for an invalid ray; see start_valid_walk.
template <class Q, class T>
walk_start start_walk(const grid& g, const basic_ray<T>& r, Q& q) {
    require_valid(r);
    return start_valid_walk(g, r, q);
}

/// Walks a ray from its start in index space through s, feeding q (which has begun), and returns
/// what the walk counted (as a device walk counts it).
template <walk_query Q, attribute A, class L>
shell_walk_counts count_walk(const shell_structure<A, L>& s, const walk_start& start, Q& q) {
    const auto& [ir, e] = start;
    const index3 n = s.grid.dims;
    shell_walk_counts c{};
    if (shell_walk<L>(s.units.data(), ir, e, n[0], n[1], n[2], &q, &c) & SHELL_FLAG_STEP_BOUND)
        throw std::logic_error("Shell walk exceeded its step bound");
    return c;
}

/// Walks a valid ray through s, feeding q, and returns what the walk counted (as a device walk
/// counts it). Throws invalid_ray for an invalid ray.
template <walk_query Q, attribute A, class L>
shell_walk_counts count_walk(const shell_structure<A, L>& s, const ray& r, Q& q) {
    return count_walk(s, start_walk(s.grid, r, q), q);
}

/// Walks a valid ray through s, feeding q. Throws invalid_ray for an invalid ray.
template <walk_query Q, attribute A, class L>
walk_stats walk(const shell_structure<A, L>& s, const ray& r, Q& q) {
    return structure_traits<shell_structure<A, L>>::stats(count_walk(s, r, q));
}

} // namespace shell
