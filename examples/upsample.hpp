// A CT made larger for the benchmarks: every voxel repeated k times in x and y, spacing divided
// by k (512x512x128 from the 256x256x128 lung CT, the in-plane size of a clinical CT).
#pragma once

#include "shell/grid.hpp"

namespace shell::examples {

inline volume<float> upsampled_xy(const volume<float>& v, int k) {
    grid g = v.grid;
    g.dims[0] *= k;
    g.dims[1] *= k;
    g.spacing[0] /= k;
    g.spacing[1] /= k;
    g.origin[0] = v.grid.origin[0] - 0.5 * v.grid.spacing[0] + 0.5 * g.spacing[0];
    g.origin[1] = v.grid.origin[1] - 0.5 * v.grid.spacing[1] + 0.5 * g.spacing[1];
    volume<float> out(g);
    for (int z = 0; z < g.dims[2]; ++z)
        for (int y = 0; y < g.dims[1]; ++y)
            for (int x = 0; x < g.dims[0]; ++x) out.at(x, y, z) = v.at(x / k, y / k, z);
    return out;
}

} // namespace shell::examples
