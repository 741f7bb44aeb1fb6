/// The paper's four ray sets (Xiao et al., section 5; docs/design.md §7.1): every ray starts on the
/// volume's surface and points inwards.
///
/// | set  | directions                              | origins                                  |
/// |------|-----------------------------------------|------------------------------------------|
/// | RC-1 | one direction (the y- face's normal,    | a lattice over a small patch (1/8 of the |
/// |      | tilted a little so no ray is axis-bound)| face's width and height) of the y- face  |
/// | RC-2 | the same direction                      | a lattice over a larger patch (1/2)      |
/// | RC-3 | evenly over the inward hemisphere       | a lattice over the small patch           |
/// |      | (a Fibonacci spiral: radiotherapy-like) |                                          |
/// | RC-4 | random, inward                          | random on the whole surface, by area     |
#pragma once

#include "shell/grid.hpp"
#include "shell/ray.hpp"

#include <array>
#include <cmath>
#include <cstdint>
#include <random>
#include <stdexcept>
#include <string>
#include <vector>

namespace shell {

enum class ray_set { rc1, rc2, rc3, rc4 };

inline const char* name(ray_set s) {
    switch (s) {
    case ray_set::rc1:
        return "RC-1";
    case ray_set::rc2:
        return "RC-2";
    case ray_set::rc3:
        return "RC-3";
    case ray_set::rc4:
        return "RC-4";
    }
    return "?";
}

namespace detail {

/// A ray from an index-space point on the surface, index-space direction, as a world ray.
inline ray surface_ray(const grid& g, const vec3& origin, const vec3& direction) {
    const vec3 w = g.index_to_world(origin);
    ray r;
    double length = 0.0;
    for (int a = 0; a < 3; ++a) length += std::pow(direction[a] * g.spacing[a], 2);
    length = std::sqrt(length);
    for (int a = 0; a < 3; ++a) {
        r.origin[a] = float(w[a]);
        r.direction[a] = float(direction[a] * g.spacing[a] / length); // unit: t is in mm
    }
    return r;
}

/// Point i of an n-point lattice over [lo, hi)^2, row by row.
inline std::array<double, 2> lattice(std::size_t i, std::size_t n, std::array<double, 2> lo,
                                     std::array<double, 2> hi) {
    const std::size_t side = std::size_t(std::ceil(std::sqrt(double(n))));
    const double u = (double(i % side) + 0.5) / double(side);
    const double v = (double(i / side) + 0.5) / double(side);
    return {lo[0] + u * (hi[0] - lo[0]), lo[1] + v * (hi[1] - lo[1])};
}

/// A point on the y = 0 face, centred patch of the given fraction of the face.
inline vec3 patch_point(const grid& g, std::size_t i, std::size_t n, double fraction) {
    const double nx = g.dims[0], nz = g.dims[2];
    const auto p = lattice(i, n, {0.5 * nx * (1 - fraction), 0.5 * nz * (1 - fraction)},
                           {0.5 * nx * (1 + fraction), 0.5 * nz * (1 + fraction)});
    return {p[0], 0.0, p[1]};
}

} // namespace detail

/// `count` rays of a paper ray set over grid g, deterministic for a seed.
inline std::vector<ray> make_ray_set(ray_set set, const grid& g, std::size_t count,
                                     std::uint32_t seed = 1) {
    constexpr double pi = 3.14159265358979323846;
    std::vector<ray> rays;
    rays.reserve(count);
    const vec3 tilted{0.12, 1.0, 0.07};
    std::mt19937_64 rng(seed);
    std::uniform_real_distribution<double> unit(0.0, 1.0);
    const vec3 n{double(g.dims[0]), double(g.dims[1]), double(g.dims[2])};
    const double areas[3] = {n[1] * n[2], n[0] * n[2], n[0] * n[1]};
    for (std::size_t i = 0; i < count; ++i) {
        switch (set) {
        case ray_set::rc1:
            rays.push_back(detail::surface_ray(g, detail::patch_point(g, i, count, 0.125), tilted));
            break;
        case ray_set::rc2:
            rays.push_back(detail::surface_ray(g, detail::patch_point(g, i, count, 0.5), tilted));
            break;
        case ray_set::rc3: {
            // Fibonacci spiral over the hemisphere around +y (the y- face's inward normal).
            const double y = 1.0 - (double(i) + 0.5) / double(count);
            const double radius = std::sqrt(std::max(0.0, 1.0 - y * y));
            const double phi = double(i) * pi * (3.0 - std::sqrt(5.0));
            const vec3 d{radius * std::cos(phi), y, radius * std::sin(phi)};
            // Directions are world directions: undo the spacing for the index-space helper.
            rays.push_back(detail::surface_ray(
                g, detail::patch_point(g, i, count, 0.125),
                {d[0] / g.spacing[0], d[1] / g.spacing[1], d[2] / g.spacing[2]}));
            break;
        }
        case ray_set::rc4: {
            const double pick = unit(rng) * 2.0 * (areas[0] + areas[1] + areas[2]);
            const int axis = pick < 2 * areas[0] ? 0 : (pick < 2 * (areas[0] + areas[1]) ? 1 : 2);
            const bool high = unit(rng) < 0.5;
            vec3 o{unit(rng) * n[0], unit(rng) * n[1], unit(rng) * n[2]};
            o[axis] = high ? n[axis] : 0.0;
            // Uniform over the inward hemisphere of that face (world directions).
            vec3 d;
            double len = 0.0;
            do {
                d = {unit(rng) * 2 - 1, unit(rng) * 2 - 1, unit(rng) * 2 - 1};
                len = std::sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2]);
            } while (len > 1.0 || len < 1e-3);
            d[axis] = std::fabs(d[axis]) * (high ? -1.0 : 1.0);
            rays.push_back(detail::surface_ray(
                g, o, {d[0] / g.spacing[0], d[1] / g.spacing[1], d[2] / g.spacing[2]}));
            break;
        }
        }
    }
    return rays;
}

} // namespace shell
