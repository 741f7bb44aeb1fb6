/// The scalar backend: the reference traversal, one ray per task on every CPU core, in double.
///
///     auto cpu = shell::scalar::resident(structure);   // a copy (or a shared_ptr to share it)
///     std::vector<float> drr = cpu.path_integrals(rays);
///
/// The free functions below do the same for a structure the caller keeps.
#pragma once

#include "shell/backend.hpp"
#include "shell/mesh.hpp"
#include "shell/parallel.hpp"
#include "shell/queries.hpp"
#include "shell/ray.hpp"
#include "shell/walker.hpp"

#include <algorithm>
#include <cstdint>
#include <memory>
#include <span>
#include <type_traits>
#include <vector>

namespace shell::scalar {

template <class Q>
using result_t =
    std::decay_t<decltype(std::declval<const Q&>().result(std::declval<const ray&>()))>;

/// Walks every ray with a fresh copy of `prototype` and returns each ray's result, in order.
/// Throws invalid_ray, as require_valid(rays) does, where a ray is invalid.
template <class Structure, walk_query Q>
std::vector<result_t<Q>> trace(const Structure& s, std::span<const ray> rays, const Q& prototype) {
    std::vector<result_t<Q>> results(rays.size());
    for_each_valid_ray(rays, [&](std::size_t i) {
        Q q = prototype;
        count_walk(s, start_valid_walk(s.grid, rays[i], q), q);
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

/// Per ray, `channels` chord lengths (shell::backend's label_lengths), ray-major.
template <class Structure>
std::vector<float> label_lengths(const Structure& s, std::span<const ray> rays,
                                 std::uint32_t channels) {
    std::vector<float> out(rays.size() * channels);
    for_each_valid_ray(rays, [&](std::size_t i) {
        label_length q(channels);
        count_walk(s, start_valid_walk(s.grid, rays[i], q), q);
        const std::vector<float> lengths = q.result(rays[i]);
        std::copy(lengths.begin(), lengths.end(), out.begin() + std::ptrdiff_t(i * channels));
    });
    return out;
}

/// The closest hit (any = false) or some hit (any = true) of every ray on a mesh scene.
template <class Structure>
std::vector<hit> first_hits(const Structure& s, std::span<const ray> rays, const mesh_scene& scene,
                            bool any) {
    return any ? trace(s, rays, any_hit(scene)) : trace(s, rays, closest_hit(scene));
}

/// Per ray: what its walk counted, as a device walk counts it.
template <class Structure>
std::vector<shell_walk_counts> walk_counts(const Structure& s, std::span<const ray> rays) {
    require_valid(rays);
    std::vector<shell_walk_counts> counts(rays.size());
    parallel_for(rays.size(), [&](std::size_t i) {
        path_integral<typename Structure::attribute_type> q;
        counts[i] = count_walk(s, rays[i], q);
    });
    return counts;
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
    for (const walk_stats& w : stats) totals.add(w);
    return totals;
}

/// A structure held for the scalar backend: a model of shell::backend.
template <class Structure>
class resident {
  public:
    explicit resident(std::shared_ptr<const Structure> s) : structure_(std::move(s)) {}
    /// Holds a copy of `s`.
    explicit resident(const Structure& s) : structure_(std::make_shared<const Structure>(s)) {}

    const Structure& structure() const { return *structure_; }

    std::vector<float> path_integrals(std::span<const ray> rays) const {
        return scalar::path_integrals(*structure_, rays);
    }
    std::vector<std::vector<region_segment>> region_lists(std::span<const ray> rays) const {
        return scalar::region_lists(*structure_, rays);
    }
    std::vector<float> label_lengths(std::span<const ray> rays, std::uint32_t channels) const {
        return scalar::label_lengths(*structure_, rays, channels);
    }
    std::vector<hit> first_hits(std::span<const ray> rays, const mesh_scene& scene,
                                bool any) const {
        return scalar::first_hits(*structure_, rays, scene, any);
    }
    std::vector<shell_walk_counts> walk_counts(std::span<const ray> rays) const {
        return scalar::walk_counts(*structure_, rays);
    }
    walk_totals count_walks(std::span<const ray> rays) const {
        return scalar::count_walks(*structure_, rays);
    }

  private:
    std::shared_ptr<const Structure> structure_;
};

template <class Structure>
resident(std::shared_ptr<Structure>) -> resident<std::remove_const_t<Structure>>;

static_assert(backend<resident<shell_structure<density>>>);

} // namespace shell::scalar
