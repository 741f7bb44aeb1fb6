/// The voxels partitioner: every voxel its own region (the finest partition, always lossless).
#pragma once

#include "shell/box.hpp"
#include "shell/grid.hpp"

#include <string>
#include <vector>

namespace shell::partitioners {

struct voxels {
    std::string name() const { return "voxels"; }

    std::vector<box> partition(const volume<float>& v) const {
        std::vector<box> boxes;
        boxes.reserve(v.grid.voxel_count());
        for_each_voxel(box{{0, 0, 0}, {v.grid.dims[0] - 1, v.grid.dims[1] - 1, v.grid.dims[2] - 1}},
                       [&](const index3& p) {
                           boxes.push_back({p, p});
                       });
        return boxes;
    }
};

} // namespace shell::partitioners
