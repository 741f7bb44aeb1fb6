/// The views a DRR run asks for, in plastimatch's terms (docs/design.md §9): one geometry turned
/// about vup for each of its angles, or one explicit view; each checked against the volume.
#pragma once

#include "shell/drr.hpp"
#include "shell/grid.hpp"
#include "shell/pipeline/ray_set.hpp"
#include "shell/ray.hpp"

#include <cmath>
#include <cstdio>
#include <optional>
#include <span>
#include <stdexcept>
#include <string>
#include <utility>
#include <vector>

namespace shell::pipeline {

/// A DRR run's views, before the volume's grid resolves them.
struct view_request {
    drr_geometry geometry;
    int angles = 1;
    double start_angle = 0.0; ///< degrees
    double angle_step = -1.0; ///< degrees; negative means 360 / angles
    std::optional<drr_view> explicit_view;

    int views() const { return explicit_view ? 1 : angles; }
    std::array<int, 2> resolution() const {
        return explicit_view ? explicit_view->resolution : geometry.resolution;
    }
};

namespace detail {

inline constexpr double pi = 3.14159265358979323846;

/// Rodrigues' rotation of `p` about a unit axis.
inline vec3 rotated(const vec3& p, const vec3& axis, double radians) {
    const double c = std::cos(radians), s = std::sin(radians);
    const double dot = p[0] * axis[0] + p[1] * axis[1] + p[2] * axis[2];
    const vec3 cross = shell::detail::cross(axis, p);
    vec3 out;
    for (int a = 0; a < 3; ++a) out[a] = p[a] * c + cross[a] * s + axis[a] * dot * (1 - c);
    return out;
}

inline bool inside(const grid& g, const vec3& p) {
    for (int a = 0; a < 3; ++a) {
        const double lo = g.origin[a] - 0.5 * g.spacing[a];
        const double hi = lo + g.dims[a] * g.spacing[a];
        if (!(p[a] > lo && p[a] < hi)) return false;
    }
    return true;
}

} // namespace detail

/// Refuses a view whose source or detector lies inside the volume (its rays would start inside
/// the patient and the image would mean nothing), or whose rays all miss the volume (an image of
/// zeros: an isocenter or image centre far off).
inline void require_outside(const grid& g, const drr_view& v) {
    if (detail::inside(g, v.source))
        throw std::invalid_argument("the DRR source lies inside the volume");
    const int w = v.resolution[0], h = v.resolution[1];
    const double c0 = v.center_px[0] < 0 ? 0.5 * (w - 1) : v.center_px[0];
    const double r0 = v.center_px[1] < 0 ? 0.5 * (h - 1) : v.center_px[1];
    for (const auto& [c, r] :
         {std::pair{0.0, 0.0}, {w - 1.0, 0.0}, {0.0, h - 1.0}, {w - 1.0, h - 1.0}, {c0, r0}}) {
        vec3 p;
        for (int a = 0; a < 3; ++a) p[a] = v.center[a] + (c - c0) * v.u[a] + (r - r0) * v.v[a];
        if (detail::inside(g, p))
            throw std::invalid_argument("the DRR detector lies inside the volume");
    }
    // Pixel by pixel until one crosses: most views find one in their first rows.
    bool any = false;
    for (std::size_t i = 0; !any && i < std::size_t(w) * std::size_t(h); ++i) {
        const ray r = drr_ray(v, i);
        const shell_index_ray ir = to_index_space(g, r);
        any = shell_enter_grid(ir, g.dims[0], g.dims[1], g.dims[2], r.t_min, r.t_max).status !=
              SHELL_ENTRY_MISS;
    }
    if (!any)
        throw std::invalid_argument("no pixel's ray crosses the volume: check -o, -c, -n and the "
                                    "detector size");
}

/// A request's number as the user wrote it (1500, 0.5, nan).
inline std::string number(double x) {
    char text[32];
    std::snprintf(text, sizeof text, "%g", x);
    return text;
}

/// The views a request asks for on grid `g`, in explicit form, unchecked.
inline std::vector<drr_view> views(const view_request& q, const grid& g) {
    if (q.explicit_view) return {*q.explicit_view};
    if (q.angles < 1) throw std::invalid_argument("-a needs at least one angle");
    const drr_geometry& base = q.geometry;
    if (!(base.sad > 0.0 && std::isfinite(base.sad)) ||
        !(base.sid > 0.0 && std::isfinite(base.sid)))
        throw std::invalid_argument("--sad and --sid must be positive distances in mm (--sad " +
                                    number(base.sad) + ", --sid " + number(base.sid) + ")");
    if (!(base.sid > base.sad))
        throw std::invalid_argument("--sid must exceed --sad: the detector must lie beyond the "
                                    "isocenter, seen from the source (--sad " +
                                    number(base.sad) + ", --sid " + number(base.sid) + ")");
    if (!(base.size_mm[0] > 0.0) || !(base.size_mm[1] > 0.0))
        throw std::invalid_argument("-z: the detector size must be positive");
    const double step = q.angle_step < 0.0 ? 360.0 / q.angles : q.angle_step;
    const vec3 axis = shell::detail::unit(base.vup, "--vup must be a non-zero vector");
    std::vector<drr_view> out;
    for (int k = 0; k < q.angles; ++k) {
        drr_geometry view = base;
        // Clockwise seen from vup's tip, as plastimatch's gantry turns (its source at angle a
        // lies at (cos a, -sin a, 0) with vup +z): the same sweep, view for view.
        view.normal =
            detail::rotated(base.normal, axis, -(q.start_angle + k * step) * detail::pi / 180.0);
        out.push_back(view_of(view, g));
    }
    return out;
}

/// The views, each refused (require_outside) where it would mean nothing.
inline std::vector<drr_view> checked_views(const view_request& q, const grid& g) {
    std::vector<drr_view> out = views(q, g);
    for (const drr_view& v : out) require_outside(g, v);
    return out;
}

} // namespace shell::pipeline
