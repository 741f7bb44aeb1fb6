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
        struct none {};
        return refine_top_down(
            v.grid, none{}, [](const box& cell) { return cell.voxel_count() == 1; },
            [](const box& cell, none) {
                const int axis = longest_axis(cell);
                return cell_cut<none>{axis, cell.lo[axis] + cell.extent()[axis] / 2, {}, {}};
            });
    }
};

} // namespace shell::partitioners
