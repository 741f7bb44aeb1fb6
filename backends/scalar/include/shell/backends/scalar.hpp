/// The scalar backend: the reference traversal, one ray per task on every CPU core.
#pragma once

#include "shell/parallel.hpp"
#include "shell/queries.hpp"
#include "shell/ray.hpp"
#include "shell/walker.hpp"

#include <span>
#include <string>
#include <type_traits>
#include <vector>

namespace shell::scalar {

template <class Q>
using result_t =
    std::decay_t<decltype(std::declval<const Q&>().result(std::declval<const ray&>()))>;

/// Throws invalid_ray naming the first ray no walk can serve.
inline void require_valid(std::span<const ray> rays) {
    for (std::size_t i = 0; i < rays.size(); ++i)
        if (const char* problem = ray_problem(rays[i]))
            throw invalid_ray("ray " + std::to_string(i) + " is invalid: " + problem);
}

/// Walks every ray with a fresh copy of `prototype` and returns each ray's result, in order.
template <class Structure, walk_query Q>
std::vector<result_t<Q>> trace(const Structure& s, std::span<const ray> rays, const Q& prototype) {
    require_valid(rays);
    std::vector<result_t<Q>> results(rays.size());
    parallel_for(rays.size(), [&](std::size_t i) {
        Q q = prototype;
        walk(s, rays[i], q);
        results[i] = q.result(rays[i]);
    });
    return results;
}

template <class Structure>
std::vector<float> path_integrals(const Structure& s, std::span<const ray> rays) {
    return trace(s, rays, path_integral<typename Structure::attribute_type>{});
}

template <class Structure>
std::vector<std::vector<region_segment>> region_lists(const Structure& s,
                                                      std::span<const ray> rays) {
    return trace(s, rays, region_list<Structure>{s});
}

/// Totals of an instrumented run: what the paper counts, per ray set.
struct walk_totals {
    std::size_t rays = 0;
    std::uint64_t regions = 0;
    std::uint64_t reads = 0; ///< structure reads, point location included
    std::uint64_t bytes = 0;

    double regions_per_ray() const { return rays ? double(regions) / double(rays) : 0.0; }
    double reads_per_ray() const { return rays ? double(reads) / double(rays) : 0.0; }
    double bytes_per_ray() const { return rays ? double(bytes) / double(rays) : 0.0; }
};

/// Walks every ray once, counting regions visited, reads and bytes read.
template <class Structure>
walk_totals count_walks(const Structure& s, std::span<const ray> rays) {
    require_valid(rays);
    std::vector<walk_stats> stats(rays.size());
    parallel_for(rays.size(), [&](std::size_t i) {
        path_integral<typename Structure::attribute_type> q;
        stats[i] = walk(s, rays[i], q);
    });
    walk_totals totals;
    totals.rays = rays.size();
    for (const walk_stats& w : stats) {
        totals.regions += w.regions;
        totals.reads += w.reads + w.locate_reads;
        totals.bytes += w.bytes;
    }
    return totals;
}

} // namespace shell::scalar
