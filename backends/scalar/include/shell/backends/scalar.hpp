/// The scalar backend: the reference traversal, one ray per task on every CPU core, in double.
///
///     auto cpu = shell::scalar::resident(structure);   // a copy (or a shared_ptr to share it)
///     std::vector<float> drr = cpu.path_integrals(rays);
///
/// The free functions below do the same for a structure the caller keeps.
#pragma once

#include "shell/backend.hpp"
#include "shell/baselines/dda.hpp"
#include "shell/gradients.hpp"
#include "shell/mesh.hpp"
#include "shell/parallel.hpp"
#include "shell/queries.hpp"
#include "shell/ray.hpp"
#include "shell/walker.hpp"

#include <algorithm>
#include <cstdint>
#include <memory>
#include <span>
#include <stdexcept>
#include <string>
#include <type_traits>
#include <vector>

namespace shell::scalar {

template <class Q>
using result_t =
    std::decay_t<decltype(std::declval<const Q&>().result(std::declval<const ray&>()))>;

/// Walks every ray with a fresh copy of `prototype` and returns each ray's result, in order.
/// Throws invalid_ray, as require_valid(rays) does, where a ray is invalid.
template <class Structure, walk_query Q, class T>
std::vector<result_t<Q>> trace(const Structure& s, std::span<const basic_ray<T>> rays,
                               const Q& prototype) {
    std::vector<result_t<Q>> results(rays.size());
    for_each_valid_ray(rays, [&](std::size_t i) {
        Q q = prototype;
        count_walk(s, start_valid_walk(s.grid, rays[i], q), q);
        results[i] = q.result(rays[i]);
    });
    return results;
}

/// The same for float rays, as every caller but the gradients' holds them (a vector converts).
template <class Structure, walk_query Q>
std::vector<result_t<Q>> trace(const Structure& s, std::span<const ray> rays, const Q& prototype) {
    return trace<Structure, Q, float>(s, rays, prototype);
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

/// Per ray, the path integral and its derivatives with respect to the ray, in double
/// (shell/gradients.hpp): rays in double (exact_ray) are taken as they are.
template <class Structure, class T>
std::vector<ray_gradient> path_gradients(const Structure& s, std::span<const basic_ray<T>> rays) {
    return trace(s, rays, path_gradient<typename Structure::attribute_type>{});
}

/// The matched adjoint of path_integrals over the voxels of s: per voxel (x fastest), the sum over
/// rays of weights[i] x ray i's length in the voxel, in world units. Rays run on every core and
/// add into one volume (no copy per core); the order of the adds varies, so results agree to
/// double rounding, not bit for bit.
template <attribute A, class T>
std::vector<double> back_project(const dda_structure<A>& s, std::span<const basic_ray<T>> rays,
                                 std::span<const double> weights) {
    if (weights.size() != rays.size())
        throw std::invalid_argument("back_project: " + std::to_string(weights.size()) +
                                    " weights for " + std::to_string(rays.size()) + " rays");
    std::vector<double> out(s.values.size(), 0.0);
    for_each_valid_ray(rays, [&](std::size_t i) {
        back_projection q{out.data(), weights[i] * world_length(rays[i])};
        count_walk(s, start_valid_walk(s.grid, rays[i], q), q);
    });
    return out;
}

/// Per ray, `channels` line integrals by label over a 3D-DDA (shell::voxel_label_integral; one
/// channel per voxel in `channel_of`), ray-major.
template <attribute A>
std::vector<float> label_integrals(const dda_structure<A>& s, std::span<const ray> rays,
                                   std::span<const std::uint32_t> channel_of,
                                   std::uint32_t channels) {
    require_voxel_channels(channel_of.size(), s.values.size());
    std::vector<float> out(rays.size() * channels);
    for_each_valid_ray(rays, [&](std::size_t i) {
        voxel_label_integral<A> q(channel_of.data(), channels);
        count_walk(s, start_valid_walk(s.grid, rays[i], q), q);
        const std::vector<float> sums = q.result(rays[i]);
        std::copy(sums.begin(), sums.end(), out.begin() + std::ptrdiff_t(i * channels));
    });
    return out;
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

/// Per ray, `channels` chord lengths and their derivatives with respect to the ray
/// (shell::label_gradient), ray-major, in double: rays in double (exact_ray) are taken as they are.
template <class Structure, class T>
std::vector<ray_gradient> label_gradients(const Structure& s, std::span<const basic_ray<T>> rays,
                                          std::uint32_t channels) {
    std::vector<ray_gradient> out(rays.size() * channels);
    for_each_valid_ray(rays, [&](std::size_t i) {
        label_gradient q(channels);
        count_walk(s, start_valid_walk(s.grid, rays[i], q), q);
        const std::vector<ray_gradient> g = q.result(rays[i]);
        std::copy(g.begin(), g.end(), out.begin() + std::ptrdiff_t(i * channels));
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
    return totals_of<Structure>(walk_counts(s, rays));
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
    /// Over a 3D-DDA: per ray, `channels` line integrals by label (scalar::label_integrals).
    std::vector<float> label_integrals(std::span<const ray> rays,
                                       std::span<const std::uint32_t> channel_of,
                                       std::uint32_t channels) const requires is_dda<Structure> {
        return scalar::label_integrals(*structure_, rays, channel_of, channels);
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
