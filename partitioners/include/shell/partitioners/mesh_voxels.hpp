/// Voxelising a mesh scene: which triangles overlap which voxel, through CGAL's exact
/// triangle-box predicate, and the object lists that result.
///
/// Each voxel gets the sorted list of triangles overlapping its box, grown by `margin` voxels on
/// every side: the walk's float crossing parameters may place a ray a rounding step inside a
/// neighbouring voxel, and a triangle that touches only that neighbour must still be tested
/// there. Identical lists are stored once; list 0 is the empty one. The result is a label volume
/// (each voxel's list id) for a lossless partitioner: regions are then boxes of identical lists,
/// and empty space becomes a few large regions.
#pragma once

#include "shell/grid.hpp"
#include "shell/mesh.hpp"
#include "shell/partition.hpp"
#include "shell/partitioners/criteria.hpp"
#include "shell/partitioners/kdtree.hpp"
#include "shell/split_tree.hpp"

#include <CGAL/Exact_predicates_inexact_constructions_kernel.h>
#include <CGAL/intersections.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <map>
#include <stdexcept>
#include <string>
#include <utility>
#include <vector>

namespace shell::partitioners {

/// Fills s.lists with the voxels' distinct triangle lists and returns each voxel's list id.
/// Throws std::invalid_argument if there would be 2^24 lists or more (a label's range).
inline volume<float> voxelize(mesh_scene& s, double margin = 1.0 / 1024.0) {
    using kernel = CGAL::Exact_predicates_inexact_constructions_kernel;
    const grid& g = s.grid;
    std::vector<std::pair<std::uint64_t, std::uint32_t>> overlaps; // (voxel, triangle)
    s.degenerate.assign(s.triangles.size(), false);
    for (std::uint32_t id = 0; id < s.triangles.size(); ++id) {
        const float* v = s.triangles[id].v;
        const kernel::Triangle_3 tri({v[0], v[1], v[2]}, {v[3], v[4], v[5]}, {v[6], v[7], v[8]});
        if (tri.is_degenerate()) { // zero area: listed nowhere, never hit
            s.degenerate[id] = true;
            continue;
        }
        index3 lo, hi;
        for (int a = 0; a < 3; ++a) {
            const double low = std::min({v[a], v[3 + a], v[6 + a]});
            const double high = std::max({v[a], v[3 + a], v[6 + a]});
            lo[a] = std::max(0, int(std::floor(low - margin)));
            hi[a] = std::min(g.dims[a] - 1, int(std::floor(high + margin)));
        }
        for (int z = lo[2]; z <= hi[2]; ++z)
            for (int y = lo[1]; y <= hi[1]; ++y)
                for (int x = lo[0]; x <= hi[0]; ++x) {
                    const CGAL::Bbox_3 cell(x - margin, y - margin, z - margin, x + 1 + margin,
                                            y + 1 + margin, z + 1 + margin);
                    if (CGAL::do_intersect(tri, cell))
                        overlaps.emplace_back(g.linear_index(x, y, z), id);
                }
    }
    std::sort(overlaps.begin(), overlaps.end());

    volume<float> labels(g);
    object_lists lists;
    std::map<std::vector<std::uint32_t>, std::uint32_t> ids;
    std::vector<std::uint32_t> list;
    for (std::size_t i = 0; i < overlaps.size();) {
        const std::uint64_t voxel = overlaps[i].first;
        list.clear();
        for (; i < overlaps.size() && overlaps[i].first == voxel; ++i)
            list.push_back(overlaps[i].second);
        auto [at, added] = ids.try_emplace(list, std::uint32_t(lists.count()));
        if (added) {
            if (lists.count() >= (1u << 24))
                throw std::invalid_argument("the mesh needs more than 2^24 distinct object "
                                            "lists at this resolution");
            lists.items.insert(lists.items.end(), list.begin(), list.end());
            lists.offsets.push_back(std::uint32_t(lists.items.size()));
        }
        labels.values[voxel] = float(at->second);
    }
    s.lists = std::move(lists);
    return labels;
}

/// A mesh ready to trace: its scene (triangles in index space, object lists), the regions of
/// identical lists with their list ids, and their split tree (for the Kd-rope).
struct voxelized_mesh {
    mesh_scene scene;
    partition<object_list> parts;
    split_tree tree;
};

/// Voxelises the mesh on mesh_grid(m, resolution) and partitions the list ids losslessly with
/// the kd-tree partitioner.
inline voxelized_mesh voxelize_mesh(const triangle_mesh& m, int resolution) {
    mesh_scene scene = make_mesh_scene(m, mesh_grid(m, resolution), {});
    const volume<float> labels = voxelize(scene);
    hierarchical_partition hp = kdtree(std_dev_threshold(0.0)).partition_tree(labels);
    partition<object_list> parts = make_partition<object_list>(labels, std::move(hp.boxes));
    return {std::move(scene), std::move(parts), std::move(hp.tree)};
}

} // namespace shell::partitioners
