/// Custom decompositions for the tests: random guillotine cuts (long thin boxes, no alignment)
/// and a pinwheel (no guillotine cut exists, so no tree describes it).
#pragma once

#include "shell/box.hpp"
#include "shell/grid.hpp"

#include <random>
#include <vector>

namespace shell::test {

/// Recursively cuts the grid at random positions on random axes until boxes hold at most
/// `max_voxels` voxels.
inline std::vector<box> guillotine_boxes(const grid& g, std::size_t max_voxels,
                                         std::uint32_t seed) {
    std::mt19937 rng(seed);
    std::vector<box> todo{grid_box(g)}, done;
    while (!todo.empty()) {
        box b = todo.back();
        todo.pop_back();
        const index3 d = b.extent();
        if (b.voxel_count() <= max_voxels) {
            done.push_back(b);
            continue;
        }
        int axis = int(rng() % 3);
        while (d[axis] < 2) axis = (axis + 1) % 3;
        const int cut = b.lo[axis] + 1 + int(rng() % unsigned(d[axis] - 1));
        const auto [left, right] = split_box(b, axis, cut);
        todo.push_back(left);
        todo.push_back(right);
    }
    return done;
}

/// Four boxes turning around a central one on every z-slab: a partition no axis-aligned cut
/// separates. Needs dims >= 3 on x and y.
inline std::vector<box> pinwheel_boxes(const grid& g) {
    const int nx = g.dims[0], ny = g.dims[1], nz = g.dims[2];
    const int x1 = nx / 3, x2 = 2 * nx / 3, y1 = ny / 3, y2 = 2 * ny / 3;
    std::vector<box> boxes;
    for (int z = 0; z < nz; ++z) {
        boxes.push_back({{0, 0, z}, {x2 - 1, y1 - 1, z}});
        boxes.push_back({{x2, 0, z}, {nx - 1, y2 - 1, z}});
        boxes.push_back({{x1, y2, z}, {nx - 1, ny - 1, z}});
        boxes.push_back({{0, y1, z}, {x1 - 1, ny - 1, z}});
        boxes.push_back({{x1, y1, z}, {x2 - 1, y2 - 1, z}});
    }
    return boxes;
}

} // namespace shell::test
