/// The voxels partitioner: every voxel its own region (the finest partition, always lossless).
#pragma once

#include "shell/box.hpp"
#include "shell/grid.hpp"
#include "shell/split_tree.hpp"

#include <cstdint>
#include <string>
#include <vector>

namespace shell::partitioners {

struct voxels {
    std::string name() const { return "voxels"; }

    std::vector<box> partition(const volume<float>& v) const { return partition_tree(v).boxes; }

    /// The voxels as leaves of a balanced tree: every cell is halved on its longest axis.
    hierarchical_partition partition_tree(const volume<float>& v) const {
        hierarchical_partition out;
        out.boxes.reserve(v.grid.voxel_count());
        out.tree.nodes.reserve(2 * v.grid.voxel_count());
        struct item {
            std::uint32_t node;
            box cell;
        };
        out.tree.nodes.emplace_back();
        std::vector<item> todo{{0, grid_box(v.grid)}};
        while (!todo.empty()) {
            const item it = todo.back();
            todo.pop_back();
            if (it.cell.voxel_count() == 1) {
                out.tree.nodes[it.node].region = std::uint32_t(out.boxes.size());
                out.boxes.push_back(it.cell);
                continue;
            }
            const index3 d = it.cell.extent();
            const int axis = d[0] >= d[1] && d[0] >= d[2] ? 0 : (d[1] >= d[2] ? 1 : 2);
            const int cut = it.cell.lo[axis] + d[axis] / 2;
            const auto [left, right] = split_box(it.cell, axis, cut);
            const std::uint32_t first = std::uint32_t(out.tree.nodes.size());
            out.tree.nodes[it.node] = {axis, cut, first, first + 1, no_region};
            out.tree.nodes.emplace_back();
            out.tree.nodes.emplace_back();
            todo.push_back({first + 1, right});
            todo.push_back({first, left});
        }
        return out;
    }
};

} // namespace shell::partitioners
