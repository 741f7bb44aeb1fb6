/// The scalar backend: the reference traversal, one ray per task on every CPU core.
#pragma once

#include "shell/parallel.hpp"
#include "shell/queries.hpp"
#include "shell/ray.hpp"
#include "shell/walker.hpp"

#include <span>
#include <type_traits>
#include <vector>

namespace shell::scalar {

template <class Q>
using result_t =
    std::decay_t<decltype(std::declval<const Q&>().result(std::declval<const ray&>()))>;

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
        totals.passes += w.passes;
        totals.bytes += w.bytes;
    }
    return totals;
}

} // namespace shell::scalar
