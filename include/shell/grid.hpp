/// The uniform voxel grid a scene lives on, and a volume of values over it.
///
/// Index space: voxel (i,j,k) covers [i,i+1) x [j,j+1) x [k,k+1). World space follows the
/// MetaImage / ITK / plastimatch convention: the centre of voxel (i,j,k) sits at
/// origin + spacing * (i,j,k), so the voxel's world box is its centre +- spacing / 2.
#pragma once

#include <array>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <cstring>
#include <stdexcept>
#include <string>
#include <vector>

namespace shell {

using index3 = std::array<int, 3>;
using vec3 = std::array<double, 3>;

struct grid {
    index3 dims{1, 1, 1};
    vec3 spacing{1.0, 1.0, 1.0};
    vec3 origin{0.0, 0.0, 0.0}; ///< world position of the centre of voxel (0,0,0)

    std::size_t voxel_count() const {
        return std::size_t(dims[0]) * std::size_t(dims[1]) * std::size_t(dims[2]);
    }
    /// Linear index with x fastest, then y, then z.
    std::size_t linear_index(int x, int y, int z) const {
        return std::size_t(x) + std::size_t(dims[0]) * (std::size_t(y) + std::size_t(dims[1]) * z);
    }
    bool contains(const index3& v) const {
        return v[0] >= 0 && v[0] < dims[0] && v[1] >= 0 && v[1] < dims[1] && v[2] >= 0 &&
               v[2] < dims[2];
    }
    /// Continuous index-space coordinate of a world point.
    vec3 world_to_index(const vec3& w) const {
        return {(w[0] - origin[0]) / spacing[0] + 0.5, (w[1] - origin[1]) / spacing[1] + 0.5,
                (w[2] - origin[2]) / spacing[2] + 0.5};
    }
    vec3 index_to_world(const vec3& u) const {
        return {origin[0] + spacing[0] * (u[0] - 0.5), origin[1] + spacing[1] * (u[1] - 0.5),
                origin[2] + spacing[2] * (u[2] - 0.5)};
    }
    vec3 voxel_center(const index3& v) const {
        return {origin[0] + spacing[0] * v[0], origin[1] + spacing[1] * v[1],
                origin[2] + spacing[2] * v[2]};
    }
};

namespace detail {
inline vec3 cross(const vec3& a, const vec3& b) {
    return {a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]};
}
/// a / |a|; throws std::invalid_argument(what) for a zero or non-finite a.
inline vec3 unit(const vec3& a, const char* what) {
    const double n = std::sqrt(a[0] * a[0] + a[1] * a[1] + a[2] * a[2]);
    if (!(n > 0.0) || !std::isfinite(n)) throw std::invalid_argument(what);
    return {a[0] / n, a[1] / n, a[2] / n};
}
} // namespace detail

inline std::string to_string(const index3& v) {
    return std::to_string(v[0]) + "x" + std::to_string(v[1]) + "x" + std::to_string(v[2]);
}

/// Throws std::invalid_argument unless dims >= 1 and spacing and origin are finite, spacing > 0.
inline void validate(const grid& g) {
    for (int a = 0; a < 3; ++a) {
        if (g.dims[a] < 1)
            throw std::invalid_argument("grid dimensions " + to_string(g.dims) +
                                        " must all be at least 1");
        if (!(std::isfinite(g.spacing[a]) && g.spacing[a] > 0.0))
            throw std::invalid_argument("grid spacing must be finite and positive");
        if (!std::isfinite(g.origin[a])) throw std::invalid_argument("grid origin must be finite");
    }
}

/// Values on a grid, x fastest.
template <class T>
struct volume {
    shell::grid grid;
    std::vector<T> values;

    volume() = default;
    explicit volume(const shell::grid& g, T fill = T{})
        : grid(g), values((validate(g), g.voxel_count()), fill) {}

    T& at(int x, int y, int z) { return values[grid.linear_index(x, y, z)]; }
    const T& at(int x, int y, int z) const { return values[grid.linear_index(x, y, z)]; }
    T& at(const index3& v) { return at(v[0], v[1], v[2]); }
    const T& at(const index3& v) const { return at(v[0], v[1], v[2]); }
};

/// Throws std::invalid_argument naming the first voxel whose value is NaN or infinite.
inline void require_finite(const volume<float>& v) {
    // A NaN or an infinity has every exponent bit set: one branch-free pass the compiler
    // vectorises, and a second one only to name the voxel.
    std::uint32_t any = 0;
    for (const float value : v.values) {
        std::uint32_t bits;
        std::memcpy(&bits, &value, sizeof bits);
        any |= std::uint32_t((bits & 0x7f800000u) == 0x7f800000u);
    }
    if (any == 0) return;
    for (std::size_t i = 0; i < v.values.size(); ++i)
        if (!std::isfinite(v.values[i])) {
            const std::size_t nx = std::size_t(v.grid.dims[0]), ny = std::size_t(v.grid.dims[1]);
            throw std::invalid_argument("volume value at voxel (" + std::to_string(i % nx) + "," +
                                        std::to_string((i / nx) % ny) + "," +
                                        std::to_string(i / (nx * ny)) + ") is not finite");
        }
}

} // namespace shell
