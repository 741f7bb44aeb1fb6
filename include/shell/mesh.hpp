/// Graphics scenes: a triangle mesh over a voxel grid whose regions carry object lists (the
/// triangles overlapping them), and the first-hit queries that walk it (docs/design.md §4.7, §5.2).
///
/// A mesh scene holds the triangles in the grid's index space and one compact table of object
/// lists; a region's 32-bit attribute is the index of its list. The walk tests a region's list
/// as it enters it and stops as soon as the nearest hit found lies within the regions walked so
/// far. Voxelising a mesh (which triangles overlap which voxel) is the partitioners' job
/// (shell/partitioners/mesh_voxels.hpp); this header only needs the finished table.
#pragma once

#include "shell/attributes.hpp"
#include "shell/device/queries.h"
#include "shell/grid.hpp"
#include "shell/ray.hpp"
#include "shell/walker.hpp"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <limits>
#include <span>
#include <stdexcept>
#include <string>
#include <vector>

namespace shell {

/// An indexed triangle mesh in world units.
struct triangle_mesh {
    std::vector<vec3> points;
    std::vector<std::array<std::uint32_t, 3>> triangles;
};

/// The world box of the mesh's points: {lo, hi}. Throws std::invalid_argument for an empty mesh,
/// a triangle naming a missing point, or a point that is not finite.
inline std::array<vec3, 2> mesh_bounds(const triangle_mesh& m) {
    if (m.triangles.empty()) throw std::invalid_argument("the mesh has no triangles");
    for (const auto& t : m.triangles)
        for (std::uint32_t i : t)
            if (i >= m.points.size())
                throw std::invalid_argument("a triangle names point " + std::to_string(i) + " of " +
                                            std::to_string(m.points.size()));
    constexpr double inf = std::numeric_limits<double>::infinity();
    std::array<vec3, 2> b{vec3{inf, inf, inf}, vec3{-inf, -inf, -inf}};
    for (const vec3& p : m.points)
        for (int a = 0; a < 3; ++a) {
            if (!std::isfinite(p[a])) throw std::invalid_argument("a mesh point is not finite");
            b[0][a] = std::min(b[0][a], p[a]);
            b[1][a] = std::max(b[1][a], p[a]);
        }
    return b;
}

/// A grid of cubic voxels over the mesh's box, `resolution` voxels along its longest side and a
/// margin of one voxel on every side (so that no triangle lies on the grid's boundary).
inline grid mesh_grid(const triangle_mesh& m, int resolution) {
    if (resolution < 1 || resolution > 1000)
        throw std::invalid_argument("mesh resolution must be in [1, 1000], not " +
                                    std::to_string(resolution));
    const auto [lo, hi] = mesh_bounds(m);
    double longest = 0.0;
    for (int a = 0; a < 3; ++a) longest = std::max(longest, hi[a] - lo[a]);
    if (!(longest > 0.0)) throw std::invalid_argument("the mesh's points all coincide");
    const double size = longest / resolution;
    grid g;
    for (int a = 0; a < 3; ++a) {
        g.dims[a] = int(std::ceil((hi[a] - lo[a]) / size)) + 2;
        g.spacing[a] = size;
        const double start = 0.5 * (lo[a] + hi[a]) - 0.5 * g.dims[a] * size;
        g.origin[a] = start + 0.5 * size;
    }
    return g;
}

/// Object lists: list i holds items[offsets[i]] .. items[offsets[i + 1]]; list 0 is empty.
struct object_lists {
    std::vector<std::uint32_t> offsets{0, 0};
    std::vector<std::uint32_t> items;

    std::size_t count() const { return offsets.size() - 1; }
    std::span<const std::uint32_t> list(std::uint32_t i) const {
        return {items.data() + offsets[i], items.data() + offsets[i + 1]};
    }
};

/// The object-list attribute: a region's 32 bits index its list in the scene's table. A region
/// must be uniform in its voxels' list ids (label semantics).
struct object_list : label {};

/// The triangles of a mesh in a grid's index space, with the object-list table its regions
/// index.
struct mesh_scene {
    shell::grid grid;
    std::vector<shell_triangle> triangles;
    object_lists lists;
    std::vector<std::array<float, 3>> normals; ///< unit geometric normals, world space
    /// Triangles of zero area (exactly, in index space): the voxeliser lists them nowhere, so no
    /// walk hits them, and brute force leaves them out too.
    std::vector<bool> degenerate;
};

/// The mesh's triangles in g's index space (computed in double, rounded once) and their normals.
inline mesh_scene make_mesh_scene(const triangle_mesh& m, const grid& g, object_lists lists) {
    mesh_bounds(m);
    mesh_scene s{g, {}, std::move(lists), {}, {}};
    s.triangles.reserve(m.triangles.size());
    s.normals.reserve(m.triangles.size());
    for (const auto& t : m.triangles) {
        shell_triangle tri;
        for (int i = 0; i < 3; ++i) {
            const vec3 p = g.world_to_index(m.points[t[i]]);
            for (int a = 0; a < 3; ++a) tri.v[3 * i + a] = float(p[a]);
        }
        s.triangles.push_back(tri);
        const vec3 &a = m.points[t[0]], &b = m.points[t[1]], &c = m.points[t[2]];
        const vec3 n = detail::cross({b[0] - a[0], b[1] - a[1], b[2] - a[2]},
                                     {c[0] - a[0], c[1] - a[1], c[2] - a[2]});
        const double length = std::sqrt(n[0] * n[0] + n[1] * n[1] + n[2] * n[2]);
        const double scale = length > 0.0 ? 1.0 / length : 0.0;
        s.normals.push_back({float(n[0] * scale), float(n[1] * scale), float(n[2] * scale)});
    }
    for (std::uint32_t id : s.lists.items)
        if (id >= s.triangles.size())
            throw std::invalid_argument("an object list names triangle " + std::to_string(id) +
                                        " of " + std::to_string(s.triangles.size()));
    return s;
}

/// A first hit: the ray parameter, the triangle (no_triangle for a miss) and the barycentric
/// weights of the triangle's second and third vertices.
struct hit {
    static constexpr std::uint32_t no_triangle = SHELL_NO_TRIANGLE;
    float t = std::numeric_limits<float>::infinity();
    std::uint32_t triangle = no_triangle;
    float u = 0.0f, v = 0.0f;

    bool found() const { return triangle != no_triangle; }
};

/// The first-hit walk query over a mesh scene: the closest hit in [t_min, t_max] or, with
/// any = true (shadow rays), any hit there. Regions are walked in order; the walk stops once the
/// best hit lies within the regions walked so far (closest) or at the first hit (any).
template <bool Any>
struct first_hit_query {
    const mesh_scene* scene = nullptr;
    shell_hit_state state{{}, {SHELL_INFINITY, 0, 0, SHELL_NO_TRIANGLE}, 0, {}};

    explicit first_hit_query(const mesh_scene& s) : scene(&s) {}

    void begin(const shell_index_ray& ir, const shell::ray& r) {
        state = shell_hit_begin(ir, r.t_min, r.t_max);
    }
    bool visit(const region_visit& v) {
        return shell_hit_visit(&state, scene->triangles.data(), scene->lists.offsets.data(),
                               scene->lists.items.data(), Any, v);
    }
    hit result(const shell::ray&) const {
        const shell_hit& best = state.best;
        if (best.triangle == SHELL_NO_TRIANGLE) return {};
        return {float(best.t), best.triangle, float(best.u), float(best.v)};
    }
};

using closest_hit = first_hit_query<false>;
using any_hit = first_hit_query<true>;

/// The closest hit over every triangle, no structure: the brute-force reference.
inline hit brute_force_hit(const mesh_scene& s, const ray& r) {
    require_valid(r);
    first_hit_query<false> q(s);
    q.begin(to_index_space(s.grid, r), r);
    for (std::uint32_t id = 0; id < s.triangles.size(); ++id)
        if (id >= s.degenerate.size() || !s.degenerate[id])
            shell_hit_triangle(&q.state.ray, &s.triangles[id], id, q.state.t_min, &q.state.best);
    return q.result(r);
}

} // namespace shell
