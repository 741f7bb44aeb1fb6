/// Cone-beam DRR geometry with plastimatch's names and meanings (docs/design.md §9).
///
/// source = iso + sad * n; plt = unit(n x vup); pup = unit(plt x n); detector centre =
/// source - sid * n; pixel (c, r) at centre + (c - c0) (Wmm/W) (-plt) + (r - r0) (Hmm/H) (-pup);
/// row 0 lies on the vup side. A pixel's ray runs from the source to the pixel, so its path
/// integral covers the whole volume between them, in value x mm.
#pragma once

#include "shell/grid.hpp"
#include "shell/parallel.hpp"
#include "shell/ray.hpp"

#include <array>
#include <cmath>
#include <optional>
#include <stdexcept>
#include <vector>

namespace shell {

struct drr_geometry {
    double sad = 1000.0;                         ///< source to isocenter, mm
    double sid = 1500.0;                         ///< source to detector, mm
    vec3 normal{0.0, -1.0, 0.0};                 ///< isocenter -> source direction
    vec3 vup{0.0, 0.0, 1.0};                     ///< detector up
    std::array<int, 2> resolution{512, 512};     ///< W, H pixels
    std::array<double, 2> size_mm{400.0, 400.0}; ///< detector width, height
    std::array<double, 2> center_px{-1.0, -1.0}; ///< c0, r0; negative means (W-1)/2, (H-1)/2
    /// The point the source turns about, mm; unset: the centre of the volume's box, resolved
    /// where the volume's grid is known (view_of, drr_rays), as shellrt drr does.
    std::optional<vec3> isocenter;
};

/// The isocenter `g` means for a volume on grid `volume`: its own, else the volume's centre.
inline vec3 isocenter_of(const drr_geometry& g, const grid& volume) {
    if (g.isocenter) return *g.isocenter;
    vec3 centre{};
    for (int a = 0; a < 3; ++a)
        centre[a] = volume.origin[a] + 0.5 * (volume.dims[a] - 1) * volume.spacing[a];
    return centre;
}

/// A view in explicit form (TIGRE/ASTRA users convert to it without ambiguity): the source, the
/// detector's centre, and the world step from one pixel to the next along a row (u) and down a
/// column (v). Pixel (c, r) lies at centre + (c - c0) u + (r - r0) v.
struct drr_view {
    vec3 source{};
    vec3 center{};
    vec3 u{};
    vec3 v{};
    std::array<int, 2> resolution{512, 512};
    std::array<double, 2> center_px{-1.0, -1.0}; ///< negative means (W-1)/2, (H-1)/2
};

/// The explicit form of a plastimatch geometry, for a volume on grid `volume`.
inline drr_view view_of(const drr_geometry& g, const grid& volume) {
    const vec3 n = detail::unit(g.normal, "DRR normal must be a non-zero vector");
    const vec3 plt =
        detail::unit(detail::cross(n, g.vup), "DRR vup must not be parallel to the normal");
    const vec3 pup =
        detail::unit(detail::cross(plt, n), "DRR vup must not be parallel to the normal");
    if (g.resolution[0] < 1 || g.resolution[1] < 1)
        throw std::invalid_argument("DRR resolution must be at least 1x1");
    const double du = g.size_mm[0] / g.resolution[0], dv = g.size_mm[1] / g.resolution[1];
    const vec3 iso = isocenter_of(g, volume);
    drr_view view;
    for (int a = 0; a < 3; ++a) {
        view.source[a] = iso[a] + g.sad * n[a];
        view.center[a] = view.source[a] - g.sid * n[a];
        view.u[a] = -du * plt[a];
        view.v[a] = -dv * pup[a];
    }
    view.resolution = g.resolution;
    view.center_px = g.center_px;
    return view;
}

/// The ray of pixel `index` (row-major, x fastest) of a view, from the source (t = 0) to the
/// pixel (t = 1).
inline ray drr_ray(const drr_view& view, std::size_t index) {
    const int w = view.resolution[0], h = view.resolution[1];
    if (w < 1 || h < 1) throw std::invalid_argument("DRR resolution must be at least 1x1");
    const double c0 = view.center_px[0] < 0.0 ? 0.5 * (w - 1) : view.center_px[0];
    const double r0 = view.center_px[1] < 0.0 ? 0.5 * (h - 1) : view.center_px[1];
    const double c = double(index % std::size_t(w)), r = double(index / std::size_t(w));
    ray out;
    for (int a = 0; a < 3; ++a) {
        const double pixel = view.center[a] + (c - c0) * view.u[a] + (r - r0) * view.v[a];
        out.origin[a] = float(view.source[a]);
        out.direction[a] = float(pixel - view.source[a]);
    }
    out.t_min = 0.0f;
    out.t_max = 1.0f;
    return out;
}

/// A view as a pinhole camera, in the form plastimatch writes beside each image (its
/// projection-matrix text files, which its reconstruction and registration tools read): world
/// point X maps to pixel (image_center[0] + x / w, image_center[1] + y / w), where
/// (x, y, w) = projection * (X, 1). The camera frame's rows are the unit pixel steps u and v and
/// the unit normal from the source towards the detector, with the source at its origin.
struct camera_matrices {
    std::array<double, 2> image_center{}; ///< c0, r0: the pixel the central ray meets
    std::array<double, 12> projection{};  ///< 3 x 4, row-major: intrinsic x extrinsic
    double sad = 0.0;                     ///< source to isocenter, mm
    double sid = 0.0;                     ///< source to detector plane, mm
    vec3 normal{};                        ///< unit, from the source towards the detector
    std::array<double, 16> extrinsic{};   ///< 4 x 4: world to camera frame
    std::array<double, 12> intrinsic{};   ///< 3 x 4: diag(1/|u|, 1/|v|, 1/sid), last column 0
};

/// The camera of `view`, whose isocenter lies `sad` mm from its source. Only a detector square to
/// its central ray has one: an explicit view whose u, v and centre - source are not mutually
/// perpendicular (within 1e-9 of their lengths' products) is refused.
inline camera_matrices camera_of(const drr_view& view, double sad) {
    auto dot = [](const vec3& a, const vec3& b) { return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]; };
    vec3 axis{};
    for (int a = 0; a < 3; ++a) axis[a] = view.center[a] - view.source[a];
    const double sid = std::sqrt(dot(axis, axis));
    const double du = std::sqrt(dot(view.u, view.u)), dv = std::sqrt(dot(view.v, view.v));
    if (!(sid > 0.0 && du > 0.0 && dv > 0.0 && std::isfinite(sid * du * dv)))
        throw std::invalid_argument("a camera needs a detector away from the source and non-zero "
                                    "pixel steps");
    constexpr double square = 1e-9;
    if (std::abs(dot(axis, view.u)) > square * sid * du ||
        std::abs(dot(axis, view.v)) > square * sid * dv ||
        std::abs(dot(view.u, view.v)) > square * du * dv)
        throw std::invalid_argument("the view's detector is not square to its central ray (u, v "
                                    "and centre - source must be perpendicular): it has no "
                                    "projection matrix of this form");
    camera_matrices m;
    const int w = view.resolution[0], h = view.resolution[1];
    m.image_center = {view.center_px[0] < 0.0 ? 0.5 * (w - 1) : view.center_px[0],
                      view.center_px[1] < 0.0 ? 0.5 * (h - 1) : view.center_px[1]};
    m.sad = sad;
    m.sid = sid;
    const std::array<vec3, 3> rows{{{view.u[0] / du, view.u[1] / du, view.u[2] / du},
                                    {view.v[0] / dv, view.v[1] / dv, view.v[2] / dv},
                                    {axis[0] / sid, axis[1] / sid, axis[2] / sid}}};
    m.normal = rows[2];
    const std::array<double, 3> scale{1.0 / du, 1.0 / dv, 1.0 / sid};
    for (int r = 0; r < 3; ++r) {
        for (int a = 0; a < 3; ++a) m.extrinsic[4 * r + a] = rows[r][a];
        m.extrinsic[4 * r + 3] = -dot(rows[r], view.source);
        m.intrinsic[4 * r + r] = scale[r];
        for (int c = 0; c < 4; ++c) m.projection[4 * r + c] = scale[r] * m.extrinsic[4 * r + c];
    }
    m.extrinsic[15] = 1.0;
    return m;
}

/// One ray per pixel, row 0 first, x (column) fastest, from the source (t = 0) to the pixel
/// (t = 1).
inline std::vector<ray> drr_rays(const drr_view& view) {
    const int w = view.resolution[0], h = view.resolution[1];
    if (w < 1 || h < 1) throw std::invalid_argument("DRR resolution must be at least 1x1");
    std::vector<ray> rays(std::size_t(w) * std::size_t(h));
    // On every core: a serial loop here took 4 % of a simd DRR run's time.
    parallel_for(
        rays.size(), [&](std::size_t i) { rays[i] = drr_ray(view, i); }, 4096);
    return rays;
}

inline std::vector<ray> drr_rays(const drr_geometry& g, const grid& volume) {
    return drr_rays(view_of(g, volume));
}

} // namespace shell
