/// Rendering a mesh scene: a pinhole camera's primary rays, a shadow ray per hit towards a
/// directional light, and Lambert shading of the two.
#pragma once

#include "shell/grid.hpp"
#include "shell/mesh.hpp"
#include "shell/ray.hpp"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <span>
#include <stdexcept>
#include <vector>

namespace shell {

namespace detail {

inline vec3 unit(const vec3& v) {
    return unit(v, "a direction is zero");
}

} // namespace detail

/// A pinhole camera: its position, the point it looks at, the image's up direction and the
/// vertical field of view.
struct camera {
    vec3 eye{0.0, 0.0, 1.0};
    vec3 look_at{0.0, 0.0, 0.0};
    vec3 up{0.0, 1.0, 0.0};
    double fov_degrees = 40.0;
    int width = 512;
    int height = 512;
};

/// A camera that frames the box {lo, hi}: looking at its centre from `from` (a direction, scaled
/// to keep the whole box in view), up as given.
inline camera framing(const std::array<vec3, 2>& bounds, const vec3& from, const vec3& up,
                      int width, int height, double fov_degrees = 40.0) {
    camera c;
    c.width = width;
    c.height = height;
    c.up = up;
    c.fov_degrees = fov_degrees;
    double radius = 0.0;
    for (int a = 0; a < 3; ++a) {
        c.look_at[a] = 0.5 * (bounds[0][a] + bounds[1][a]);
        radius += 0.25 * (bounds[1][a] - bounds[0][a]) * (bounds[1][a] - bounds[0][a]);
    }
    radius = std::sqrt(radius);
    const double pi = 3.14159265358979323846;
    const double distance = 1.1 * radius / std::sin(0.5 * fov_degrees * pi / 180.0);
    const vec3 d = detail::unit(from);
    for (int a = 0; a < 3; ++a) c.eye[a] = c.look_at[a] + distance * d[a];
    return c;
}

/// One ray per pixel through its centre, row by row from the top; unit directions, so t is in
/// world units.
inline std::vector<ray> primary_rays(const camera& c) {
    if (c.width < 1 || c.height < 1 || c.width > 16384 || c.height > 16384)
        throw std::invalid_argument("image size must be in [1, 16384] a side");
    if (!(c.fov_degrees > 0.0 && c.fov_degrees < 180.0))
        throw std::invalid_argument("the field of view must be in (0, 180) degrees");
    const vec3 forward =
        detail::unit({c.look_at[0] - c.eye[0], c.look_at[1] - c.eye[1], c.look_at[2] - c.eye[2]});
    const vec3 right = detail::unit(detail::cross(forward, c.up));
    const vec3 up = detail::cross(right, forward);
    const double pi = 3.14159265358979323846;
    const double half = std::tan(0.5 * c.fov_degrees * pi / 180.0);
    const double aspect = double(c.width) / double(c.height);
    std::vector<ray> rays(std::size_t(c.width) * std::size_t(c.height));
    for (int y = 0; y < c.height; ++y)
        for (int x = 0; x < c.width; ++x) {
            const double sx = (2.0 * (x + 0.5) / c.width - 1.0) * half * aspect;
            const double sy = (1.0 - 2.0 * (y + 0.5) / c.height) * half;
            vec3 d;
            for (int a = 0; a < 3; ++a) d[a] = forward[a] + sx * right[a] + sy * up[a];
            d = detail::unit(d);
            ray& r = rays[std::size_t(y) * std::size_t(c.width) + std::size_t(x)];
            for (int a = 0; a < 3; ++a) {
                r.origin[a] = float(c.eye[a]);
                r.direction[a] = float(d[a]);
            }
        }
    return rays;
}

/// The point where a ray hit, in world units.
inline vec3 hit_point(const ray& r, const hit& h) {
    return {r.origin[0] + double(h.t) * r.direction[0], r.origin[1] + double(h.t) * r.direction[1],
            r.origin[2] + double(h.t) * r.direction[2]};
}

/// One shadow ray per hit, in the order of the primary rays: from the hit point towards the
/// light (a unit direction), starting `offset` world units off the surface so that it does not
/// hit its own triangle.
inline std::vector<ray> shadow_rays(std::span<const ray> primary, std::span<const hit> hits,
                                    const vec3& light, double offset) {
    const vec3 l = detail::unit(light);
    std::vector<ray> out;
    for (std::size_t i = 0; i < primary.size(); ++i) {
        if (!hits[i].found()) continue;
        ray s;
        const vec3 p = hit_point(primary[i], hits[i]);
        for (int a = 0; a < 3; ++a) {
            s.origin[a] = float(p[a]);
            s.direction[a] = float(l[a]);
        }
        s.t_min = float(offset);
        out.push_back(s);
    }
    return out;
}

/// An 8-bit grey image: background 0; a hit shaded 40 + 215 (|n.v| (0.25 + 0.75 lit max(0, n.l)))
/// with the normal turned to face the viewer. `shadows` are the hits of shadow_rays' rays.
inline std::vector<std::uint8_t> shade(const mesh_scene& s, std::span<const ray> primary,
                                       std::span<const hit> hits, std::span<const hit> shadows,
                                       const vec3& light) {
    const vec3 l = detail::unit(light);
    std::vector<std::uint8_t> pixels(primary.size(), 0);
    std::size_t shadow = 0;
    for (std::size_t i = 0; i < primary.size(); ++i) {
        if (!hits[i].found()) continue;
        const bool lit = !shadows[shadow++].found();
        const auto& n = s.normals[hits[i].triangle];
        const ray& r = primary[i];
        double facing = n[0] * r.direction[0] + n[1] * r.direction[1] + n[2] * r.direction[2];
        const double sign = facing > 0.0 ? -1.0 : 1.0;
        facing = std::fabs(facing);
        const double lambert = std::max(0.0, sign * (n[0] * l[0] + n[1] * l[1] + n[2] * l[2]));
        const double value = 40.0 + 215.0 * facing * (0.25 + 0.75 * (lit ? lambert : 0.0));
        pixels[i] = std::uint8_t(std::clamp(value, 0.0, 255.0));
    }
    return pixels;
}

} // namespace shell
