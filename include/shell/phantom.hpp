/// The embedded default scene: a procedural thorax in Hounsfield units, at any size.
///
/// Body (soft tissue with a fat rim), two lungs, a heart, ribs, a sternum, a segmented spine with
/// its canal, a tumour in the right lung, and integer noise inside the body; air (-1000 HU, no
/// noise) around it. Shapes are defined on the normalised box [-1,1]^3, so every size shows the
/// same anatomy; values are integers, as in an int16 CT.
#pragma once

#include "shell/grid.hpp"

#include <cmath>
#include <cstdint>

namespace shell {

namespace detail {

inline double squared(double x) {
    return x * x;
}

inline bool in_ellipsoid(double u, double v, double w, double cu, double cv, double cw, double ru,
                         double rv, double rw) {
    return squared((u - cu) / ru) + squared((v - cv) / rv) + squared((w - cw) / rw) <= 1.0;
}

/// A deterministic hash of a voxel, uniform in [0, 1).
inline double voxel_hash(int x, int y, int z, std::uint32_t seed) {
    std::uint32_t h = seed ^ (std::uint32_t(x) * 0x8da6b343u) ^ (std::uint32_t(y) * 0xd8163841u) ^
                      (std::uint32_t(z) * 0xcb1ab31fu);
    h ^= h >> 16;
    h *= 0x7feb352du;
    h ^= h >> 15;
    h *= 0x846ca68bu;
    h ^= h >> 16;
    return double(h) / 4294967296.0;
}

/// HU of the thorax at a normalised point, before noise; `body` says whether noise applies.
inline double thorax_hu(double u, double v, double w, bool& body) {
    constexpr double pi = 3.14159265358979323846;
    const double body_radius = squared(u / 0.85) + squared(v / 0.62);
    body = body_radius <= 1.0 && std::fabs(w) <= 0.98;
    if (!body) return -1000.0;
    double hu = body_radius > 0.8 ? -100.0 : 40.0;
    const double rib_band = squared(u / 0.76) + squared(v / 0.54);
    const bool rib_level = std::fmod(w + 2.0, 0.4) < 0.14;
    if (rib_band >= 0.86 && rib_band <= 1.0 && rib_level && v < 0.38) hu = 900.0;
    if (in_ellipsoid(u, v, w, -0.36, 0.0, 0.0, 0.26, 0.38, 0.86)) hu = -850.0;
    if (in_ellipsoid(u, v, w, 0.36, 0.0, 0.0, 0.26, 0.38, 0.86)) hu = -850.0;
    if (in_ellipsoid(u, v, w, 0.1, -0.12, -0.2, 0.24, 0.2, 0.32)) hu = 45.0;
    if (in_ellipsoid(u, v, w, -0.36, -0.08, 0.25, 0.07, 0.07, 0.07)) hu = 60.0;
    if (std::fabs(u) < 0.07 && v > -0.6 && v < -0.5 && std::fabs(w) < 0.6) hu = 600.0;
    const double spine_radius = std::sqrt(squared(u) + squared(v - 0.4));
    if (spine_radius < 0.1) hu = std::cos(w * 7.0 * pi) > -0.6 ? 700.0 : 80.0;
    if (spine_radius < 0.035) hu = 10.0;
    return hu;
}

} // namespace detail

/// The thorax phantom on a grid of `dims` voxels with `spacing` mm, centred on the world origin.
/// `noise_hu` is the amplitude of the uniform integer noise inside the body (0 for none).
inline volume<float> thorax_phantom(const index3& dims, const vec3& spacing = {1.953, 1.953, 2.5},
                                    double noise_hu = 20.0) {
    grid g{dims, spacing, {}};
    for (int a = 0; a < 3; ++a) g.origin[a] = -0.5 * spacing[a] * double(dims[a] - 1);
    volume<float> v(g);
    for (int z = 0; z < dims[2]; ++z)
        for (int y = 0; y < dims[1]; ++y)
            for (int x = 0; x < dims[0]; ++x) {
                const double u = (x + 0.5) / dims[0] * 2.0 - 1.0;
                const double w = (z + 0.5) / dims[2] * 2.0 - 1.0;
                const double vv = (y + 0.5) / dims[1] * 2.0 - 1.0;
                bool body = false;
                double hu = detail::thorax_hu(u, vv, w, body);
                if (body && noise_hu > 0.0)
                    hu += std::floor((detail::voxel_hash(x, y, z, 0x5eed) * 2.0 - 1.0) * noise_hu);
                v.at(x, y, z) = float(hu);
            }
    return v;
}

} // namespace shell
