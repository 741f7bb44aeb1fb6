/// Closed meshes as labels: the voxels whose centres lie inside a closed triangle mesh, so that a
/// mesh (an organ model, a graphics solid) becomes a label map whose projected masks and
/// per-label DRRs the label machinery gives exactly.
///
/// Inside is decided where it can change: a voxel that no triangle touches lies on the same side
/// as its face neighbours that no triangle touches (the segment between their centres stays in
/// the two voxels, so it crosses no triangle), so each connected set of untouched voxels is
/// classified by one exact point-in-mesh test (CGAL's Side_of_triangle_mesh, exact predicates)
/// and each voxel a triangle touches by a test of its own centre. The mesh is taken in the
/// grid's index space in float, as the mesh scene holds it, so every test sees one geometry.
#pragma once

#include "shell/grid.hpp"
#include "shell/mesh.hpp"
#include "shell/partitioners/mesh_voxels.hpp"

#include <CGAL/Exact_predicates_inexact_constructions_kernel.h>
#include <CGAL/Polygon_mesh_processing/orient_polygon_soup.h>
#include <CGAL/Polygon_mesh_processing/polygon_soup_to_polygon_mesh.h>
#include <CGAL/Side_of_triangle_mesh.h>
#include <CGAL/Surface_mesh.h>
#include <CGAL/boost/graph/helpers.h>

#include <array>
#include <cstdint>
#include <stdexcept>
#include <string>
#include <vector>

namespace shell::partitioners {

/// Per voxel of `g` (x fastest), 1 where its centre lies inside the closed mesh `m` (world
/// units), 0 outside; a centre on the surface counts as inside. Throws std::invalid_argument for
/// a mesh that is not closed and manifold (its inside is undefined) or has no triangle of area.
inline std::vector<std::uint8_t> inside_voxels(const triangle_mesh& m, const grid& g) {
    using kernel = CGAL::Exact_predicates_inexact_constructions_kernel;
    using point = kernel::Point_3;
    using surface = CGAL::Surface_mesh<point>;
    namespace pmp = CGAL::Polygon_mesh_processing;

    mesh_scene scene = make_mesh_scene(m, g, {});
    const volume<float> touched = voxelize(scene); // a voxel's list id: 0 where no triangle is

    // The mesh in index space, each point rounded to float as the scene's triangles are.
    std::vector<point> points;
    points.reserve(m.points.size());
    for (const vec3& p : m.points) {
        const vec3 q = g.world_to_index(p);
        points.emplace_back(double(float(q[0])), double(float(q[1])), double(float(q[2])));
    }
    std::vector<std::array<std::size_t, 3>> faces;
    for (std::size_t i = 0; i < m.triangles.size(); ++i)
        if (!scene.degenerate[i])
            faces.push_back({m.triangles[i][0], m.triangles[i][1], m.triangles[i][2]});
    if (faces.empty()) throw std::invalid_argument("the mesh has no triangle of any area");
    if (!pmp::is_polygon_soup_a_polygon_mesh(faces) && !pmp::orient_polygon_soup(points, faces))
        throw std::invalid_argument("the mesh is not manifold (an edge shared by more than two "
                                    "triangles, or a vertex joining separate sheets): its inside "
                                    "is undefined");
    surface solid;
    pmp::polygon_soup_to_polygon_mesh(points, faces, solid);
    std::size_t border = 0;
    for (auto h : solid.halfedges()) border += solid.is_border(h);
    if (border > 0)
        throw std::invalid_argument("the mesh is not closed (" + std::to_string(border) +
                                    " border edges): its inside is undefined");
    const CGAL::Side_of_triangle_mesh<surface, kernel> side(solid);
    auto inside = [&](int x, int y, int z) {
        return side(point(x + 0.5, y + 0.5, z + 0.5)) != CGAL::ON_UNBOUNDED_SIDE;
    };

    const index3 n = g.dims;
    std::vector<std::uint8_t> out(g.voxel_count(), 0);
    std::vector<std::uint8_t> done(g.voxel_count(), 0);
    std::vector<std::size_t> queue;
    for (int z = 0; z < n[2]; ++z)
        for (int y = 0; y < n[1]; ++y)
            for (int x = 0; x < n[0]; ++x) {
                const std::size_t i = g.linear_index(x, y, z);
                if (done[i]) continue;
                done[i] = 1;
                const bool in = inside(x, y, z);
                out[i] = in;
                if (touched.values[i] != 0.0f) continue;
                // Every untouched voxel this one reaches through untouched faces shares its side.
                queue.assign(1, i);
                while (!queue.empty()) {
                    const std::size_t at = queue.back();
                    queue.pop_back();
                    const int ax = int(at % std::size_t(n[0]));
                    const int ay = int(at / std::size_t(n[0]) % std::size_t(n[1]));
                    const int az = int(at / (std::size_t(n[0]) * std::size_t(n[1])));
                    const std::array<index3, 6> next{index3{ax - 1, ay, az}, {ax + 1, ay, az},
                                                     {ax, ay - 1, az},       {ax, ay + 1, az},
                                                     {ax, ay, az - 1},       {ax, ay, az + 1}};
                    for (const index3& v : next) {
                        if (v[0] < 0 || v[1] < 0 || v[2] < 0 || v[0] >= n[0] || v[1] >= n[1] ||
                            v[2] >= n[2])
                            continue;
                        const std::size_t j = g.linear_index(v[0], v[1], v[2]);
                        if (done[j] || touched.values[j] != 0.0f) continue;
                        done[j] = 1;
                        out[j] = in;
                        queue.push_back(j);
                    }
                }
            }
    return out;
}

} // namespace shell::partitioners
