/// Rays in world space, their validation, and their image in the grid's index space.
#pragma once

#include "shell/device/records.h"
#include "shell/device/shell_step.h"
#include "shell/grid.hpp"

#include <array>
#include <cmath>
#include <limits>
#include <span>
#include <stdexcept>
#include <string>

namespace shell {

/// A ray origin + t * direction for t in [t_min, t_max], in world units (mm). Lengths are
/// reported in world units whatever the direction's length; t values in the ray's own parameter.
/// Rays are float (`ray`); a ray in double (`exact_ray`) is what the scalar backend's gradients
/// are taken at, so that a finite-difference check can move it by less than a float's step.
template <class T>
struct basic_ray {
    std::array<T, 3> origin{T(0), T(0), T(0)};
    std::array<T, 3> direction{T(0), T(0), T(1)};
    T t_min = T(0);
    T t_max = std::numeric_limits<T>::infinity();
};

using ray = basic_ray<float>;
using exact_ray = basic_ray<double>;

/// A ray no walk can serve: NaN or infinite origin or direction, a zero direction, a NaN bound,
/// or t_min > t_max.
struct invalid_ray : std::invalid_argument {
    using std::invalid_argument::invalid_argument;
};

/// Why the ray is invalid, or nullptr if it is valid.
template <class T>
const char* ray_problem(const basic_ray<T>& r) {
    bool zero = true;
    for (int a = 0; a < 3; ++a) {
        if (!std::isfinite(r.origin[a])) return "origin is not finite";
        if (!std::isfinite(r.direction[a])) return "direction is not finite";
        zero = zero && r.direction[a] == T(0);
    }
    if (zero) return "direction is zero";
    if (std::isnan(r.t_min) || std::isnan(r.t_max)) return "t_min or t_max is NaN";
    if (r.t_min > r.t_max) return "t_min is greater than t_max";
    return nullptr;
}

template <class T>
void require_valid(const basic_ray<T>& r) {
    if (const char* problem = ray_problem(r))
        throw invalid_ray(std::string("invalid ray: ") + problem);
}

/// Throws invalid_ray naming the first ray no walk can serve.
template <class T>
void require_valid_rays(std::span<const basic_ray<T>> rays) {
    for (std::size_t i = 0; i < rays.size(); ++i)
        if (const char* problem = ray_problem(rays[i]))
            throw invalid_ray("ray " + std::to_string(i) + " is invalid: " + problem);
}

inline void require_valid(std::span<const ray> rays) {
    require_valid_rays(rays);
}

/// Euclidean length of the world direction: the factor from the ray parameter to millimetres.
template <class T>
double world_length(const basic_ray<T>& r) {
    return std::sqrt(double(r.direction[0]) * r.direction[0] +
                     double(r.direction[1]) * r.direction[1] +
                     double(r.direction[2]) * r.direction[2]);
}

/// The ray in index space, same parameter t. Direction components too small for a finite inverse
/// are treated as 0 (the ray is parallel to that axis at the walk's precision). Throws invalid_ray
/// if nothing is left of the direction, or if the origin lies beyond float range in index space.
template <class T>
shell_index_ray to_index_space(const grid& g, const basic_ray<T>& r) {
    shell_real o[3], d[3], inv[3];
    bool zero = true;
    for (int a = 0; a < 3; ++a) {
        o[a] = shell_real((double(r.origin[a]) - g.origin[a]) / g.spacing[a] + 0.5);
        d[a] = shell_real(double(r.direction[a]) / g.spacing[a]);
        if (!std::isfinite(o[a]))
            throw invalid_ray("invalid ray: origin is beyond the walk's float range");
        inv[a] = shell_inverse(d[a]);
        if (!std::isfinite(inv[a])) d[a] = inv[a] = 0;
        zero = zero && d[a] == 0;
    }
    if (zero) throw invalid_ray("invalid ray: direction is zero at the walk's precision");
    return {o[0], o[1], o[2], d[0], d[1], d[2], inv[0], inv[1], inv[2]};
}

/// A valid ray as a float walk takes it (the OpenCL kernels, the SIMD backend): in index space,
/// computed in double and rounded once, so that a ray on an integer lattice plane, or with a
/// direction of whole voxels, stays exactly so in float. Throws invalid_ray where float cannot
/// carry it: a direction whose every component underflows, an origin beyond float's range.
template <class T>
shell_ray_record float_record(const grid& g, const basic_ray<T>& r) {
    shell_ray_record out;
    bool moves = false;
    for (int a = 0; a < 3; ++a) {
        const double o = (double(r.origin[a]) - g.origin[a]) / g.spacing[a] + 0.5;
        out.origin[a] = float(o);
        out.direction[a] = float(double(r.direction[a]) / g.spacing[a]);
        if (!std::isfinite(out.origin[a]))
            throw invalid_ray("invalid ray: origin is beyond the device's float range");
        moves = moves || std::isfinite(1.0f / out.direction[a]);
    }
    if (!moves)
        throw invalid_ray("invalid ray: direction vanishes at the device's float precision");
    out.t_min = float(r.t_min);
    out.t_max = float(r.t_max);
    return out;
}

} // namespace shell
