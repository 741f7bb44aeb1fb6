/// Scenes and rays for testing a partition: the partition with its Shell, a region map painted
/// here rather than by the library, the piecewise-constant volume the partition stands for, and ray
/// sets — random, starting inside, and adversarial (axis-aligned on integer coordinates, through
/// edges and corners, grazing faces, missing, ending inside).
#pragma once

#include "shell/oracle.hpp"
#include "shell/shell.hpp"
#include "shell/split_tree.hpp"

#include <cmath>
#include <cstdint>
#include <optional>
#include <random>
#include <vector>

namespace shell::testing {

/// A partition, its structure, and what the oracle needs to judge it.
template <attribute A = density>
struct scene {
    volume<float> original;
    partition<A> parts;
    shell_structure<A> structure;
    std::vector<std::uint32_t> region_of_voxel; ///< painted here, not by the library
    volume<float> piecewise;                    ///< every voxel set to its region's value
    std::optional<split_tree> tree;             ///< for the Kd-rope, where the partition has one
};

/// A scene from boxes; without a tree, one is derived where the partition is a guillotine one.
template <attribute A = density>
scene<A> make_scene(const volume<float>& v, std::vector<box> boxes,
                    std::optional<split_tree> tree = std::nullopt) {
    scene<A> s{v, make_partition<A>(v, std::move(boxes)), {}, {}, v, std::move(tree)};
    if (!s.tree) {
        try {
            s.tree = derive_split_tree(v.grid, s.parts.boxes);
        } catch (const partition_error&) {
        }
    }
    s.structure = build_shell(s.parts);
    s.region_of_voxel.assign(v.grid.voxel_count(), 0);
    for (std::size_t id = 0; id < s.parts.boxes.size(); ++id)
        for_each_voxel(s.parts.boxes[id], [&](const index3& p) {
            s.region_of_voxel[v.grid.linear_index(p[0], p[1], p[2])] = std::uint32_t(id);
            s.piecewise.at(p) = float(s.parts.values[id]);
        });
    return s;
}

template <attribute A = density>
scene<A> make_tree_scene(const volume<float>& v, hierarchical_partition hp) {
    return make_scene<A>(v, std::move(hp.boxes), std::move(hp.tree));
}

inline oracle::raw_grid raw(const volume<float>& v) {
    return {
        {v.grid.dims[0], v.grid.dims[1], v.grid.dims[2]}, v.grid.spacing, v.grid.origin, v.values};
}

inline oracle::ray to_oracle(const ray& r) {
    return {{r.origin[0], r.origin[1], r.origin[2]},
            {r.direction[0], r.direction[1], r.direction[2]},
            r.t_min,
            r.t_max};
}

/// A ray given in index space (voxel (i,j,k) covers [i,i+1)), expressed in world space.
inline ray index_ray(const grid& g, const vec3& o, const vec3& d, float t_min = 0.0f,
                     float t_max = INFINITY) {
    const vec3 w = g.index_to_world(o);
    ray r;
    for (int a = 0; a < 3; ++a) {
        r.origin[a] = float(w[a]);
        r.direction[a] = float(d[a] * g.spacing[a]);
    }
    r.t_min = t_min;
    r.t_max = t_max;
    return r;
}

/// Rays from a sphere around the grid towards random points inside it.
inline std::vector<ray> random_rays(const grid& g, std::size_t count, std::uint32_t seed) {
    std::mt19937 rng(seed);
    std::uniform_real_distribution<double> unit(0.0, 1.0);
    std::normal_distribution<double> normal;
    const vec3 n{double(g.dims[0]), double(g.dims[1]), double(g.dims[2])};
    const double radius = std::sqrt(n[0] * n[0] + n[1] * n[1] + n[2] * n[2]);
    std::vector<ray> rays;
    for (std::size_t i = 0; i < count; ++i) {
        vec3 dir{normal(rng), normal(rng), normal(rng)};
        const double len = std::sqrt(dir[0] * dir[0] + dir[1] * dir[1] + dir[2] * dir[2]);
        vec3 target, origin, d;
        for (int a = 0; a < 3; ++a) {
            target[a] = unit(rng) * n[a];
            origin[a] = 0.5 * n[a] + radius * dir[a] / len;
            d[a] = target[a] - origin[a];
        }
        rays.push_back(index_ray(g, origin, d));
    }
    return rays;
}

/// Rays starting at random points inside the grid, in random directions, with random lengths.
inline std::vector<ray> inside_rays(const grid& g, std::size_t count, std::uint32_t seed) {
    std::mt19937 rng(seed);
    std::uniform_real_distribution<double> unit(0.0, 1.0);
    std::normal_distribution<double> normal;
    std::vector<ray> rays;
    for (std::size_t i = 0; i < count; ++i) {
        vec3 o{unit(rng) * g.dims[0], unit(rng) * g.dims[1], unit(rng) * g.dims[2]};
        vec3 d{normal(rng), normal(rng), normal(rng)};
        const float t_max = i % 3 == 0 ? float(unit(rng) * g.dims[0]) : INFINITY;
        rays.push_back(index_ray(g, o, d, 0.0f, t_max));
    }
    return rays;
}

/// Rays that exercise every tie the walker has to break.
inline std::vector<ray> adversarial_rays(const grid& g) {
    const vec3 n{double(g.dims[0]), double(g.dims[1]), double(g.dims[2])};
    std::vector<ray> rays;
    // Axis-aligned, both senses, on every integer line of a coarse lattice (including the faces
    // of the grid, where a ray grazes: on the lower face it is inside, on the upper one outside).
    for (int axis = 0; axis < 3; ++axis) {
        const int a1 = (axis + 1) % 3, a2 = (axis + 2) % 3;
        const int step1 = std::max(1, g.dims[a1] / 5), step2 = std::max(1, g.dims[a2] / 5);
        for (int i = 0; i <= g.dims[a1]; i += step1)
            for (int j = 0; j <= g.dims[a2]; j += step2)
                for (int sense : {1, -1}) {
                    vec3 o{}, d{};
                    o[axis] = sense > 0 ? -2.0 : n[axis] + 2.0;
                    o[a1] = i;
                    o[a2] = j;
                    d[axis] = sense;
                    rays.push_back(index_ray(g, o, d));
                    o[a1] = i + 0.5; // through voxel centres
                    rays.push_back(index_ray(g, o, d));
                }
    }
    // Diagonals through lattice points: they cross edges and corners exactly.
    const vec3 diagonals[] = {{1, 1, 0},    {1, 0, 1}, {0, 1, 1}, {1, 1, 1},  {1, -1, 1},
                              {-1, -1, -1}, {2, 1, 0}, {1, 2, 2}, {-1, 1, 0}, {3, -2, 1}};
    for (const vec3& d : diagonals)
        for (int k = -2; k <= int(n[2]); k += std::max(1, g.dims[2] / 4)) {
            const vec3 through{std::floor(n[0] / 2), std::floor(n[1] / 3), double(std::max(0, k))};
            vec3 o;
            for (int a = 0; a < 3; ++a) o[a] = through[a] - 3.0 * n[0] * d[a];
            rays.push_back(index_ray(g, o, d));
        }
    // Starting inside: at integer corners (region corners for aligned partitions), voxel centres,
    // on the grid's faces, with and without t_max inside the grid.
    for (const vec3& d : diagonals) {
        rays.push_back(
            index_ray(g, {std::floor(n[0] / 2), std::floor(n[1] / 2), std::floor(n[2] / 2)}, d));
        rays.push_back(index_ray(g, {0.0, 0.0, 0.0}, d));
        rays.push_back(index_ray(g, {n[0] / 2 + 0.5, 0.5, n[2] - 0.5}, d, 0.0f, 1.5f));
        rays.push_back(index_ray(g, {1.0, 1.0, 1.0}, d, 0.25f));
    }
    // Missing: beside the grid, pointing away, parallel outside, touching only an edge.
    rays.push_back(index_ray(g, {-1.0, -1.0, -1.0}, {-1.0, 0.0, 0.0}));
    rays.push_back(index_ray(g, {-1.0, n[1] / 2, n[2] / 2}, {0.0, 1.0, 0.0}));
    rays.push_back(index_ray(g, {-1.0, 1.0, n[2] / 2}, {1.0, -1.0, 0.0}));
    rays.push_back(index_ray(g, {n[0] + 3.0, 0.5, 0.5}, {1.0, 0.1, 0.1}));
    rays.push_back(index_ray(g, {-1.0, 0.0, -1.0}, {1.0, 0.0, 1.0}));
    // Ending before the grid, ending inside it, an empty interval inside it.
    rays.push_back(index_ray(g, {-5.0, 0.5, 0.5}, {1.0, 0.0, 0.0}, 0.0f, 4.0f));
    rays.push_back(index_ray(g, {-5.0, 0.5, 0.5}, {1.0, 0.0, 0.0}, 0.0f, 5.0f + float(n[0]) / 2));
    rays.push_back(index_ray(g, {0.5, 0.5, 0.5}, {1.0, 1.0, 1.0}, 0.2f, 0.2f));
    return rays;
}

} // namespace shell::testing
