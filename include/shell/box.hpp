/// A region: an inclusive, axis-aligned box of voxels [lo, hi].
#pragma once

#include "shell/grid.hpp"

#include <cstddef>
#include <string>
#include <utility>

namespace shell {

struct box {
    index3 lo{0, 0, 0};
    index3 hi{0, 0, 0}; ///< inclusive

    /// D = hi - lo + 1 on each axis.
    index3 extent() const { return {hi[0] - lo[0] + 1, hi[1] - lo[1] + 1, hi[2] - lo[2] + 1}; }
    std::size_t voxel_count() const {
        const index3 d = extent();
        return std::size_t(d[0]) * std::size_t(d[1]) * std::size_t(d[2]);
    }
    bool contains(const index3& v) const {
        return v[0] >= lo[0] && v[0] <= hi[0] && v[1] >= lo[1] && v[1] <= hi[1] && v[2] >= lo[2] &&
               v[2] <= hi[2];
    }
    bool empty() const { return hi[0] < lo[0] || hi[1] < lo[1] || hi[2] < lo[2]; }
    friend bool operator==(const box&, const box&) = default;
};

inline std::string to_string(const box& b) {
    return "[" + std::to_string(b.lo[0]) + "," + std::to_string(b.lo[1]) + "," +
           std::to_string(b.lo[2]) + "]..[" + std::to_string(b.hi[0]) + "," +
           std::to_string(b.hi[1]) + "," + std::to_string(b.hi[2]) + "]";
}

/// Every voxel of the grid, as one box.
inline box grid_box(const grid& g) {
    return {{0, 0, 0}, {g.dims[0] - 1, g.dims[1] - 1, g.dims[2] - 1}};
}

/// The axis on which b is longest (the first of equals).
inline int longest_axis(const box& b) {
    const index3 d = b.extent();
    return d[0] >= d[1] && d[0] >= d[2] ? 0 : (d[1] >= d[2] ? 1 : 2);
}

/// The two parts of b cut on `axis` at `position`: the first holds coordinates < position.
inline std::pair<box, box> split_box(const box& b, int axis, int position) {
    std::pair<box, box> parts{b, b};
    parts.first.hi[axis] = position - 1;
    parts.second.lo[axis] = position;
    return parts;
}

/// Visits every voxel of b, x fastest.
template <class F>
void for_each_voxel(const box& b, F&& f) {
    for (int z = b.lo[2]; z <= b.hi[2]; ++z)
        for (int y = b.lo[1]; y <= b.hi[1]; ++y)
            for (int x = b.lo[0]; x <= b.hi[0]; ++x) f(index3{x, y, z});
}

} // namespace shell
