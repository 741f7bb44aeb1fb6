/// The judgement of the fuzz harnesses and of shell_hostile_rays: a ray is refused as invalid, or
/// traced like the exact oracle within float error, through every structure. Core headers only.
#pragma once

#include "shell/backends/scalar.hpp"
#include "shell/baselines/dda.hpp"
#include "shell/baselines/kdrope.hpp"
#include "shell/testing/scenes.hpp"

#include <algorithm>
#include <array>
#include <cfloat>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <optional>
#include <span>
#include <sstream>
#include <string>
#include <vector>

namespace shell::fuzz {

using bytes = std::span<const std::uint8_t>;

enum class outcome { served, refused };

[[noreturn]] inline void broken(const std::string& what) {
    std::fprintf(stderr, "fuzz property broken: %s\n", what.c_str());
    std::abort();
}

/// The input read from the front, byte by byte; zeros once it is used up.
struct byte_source {
    bytes data;
    std::size_t at = 0;
    bool empty() const { return at >= data.size(); }
    std::uint8_t byte() { return empty() ? 0 : data[at++]; }
    /// An integer in [lo, hi].
    int in(int lo, int hi) { return lo + int(byte() % std::uint8_t(hi - lo + 1)); }
};

namespace detail {

/// Boxes of a guillotine partition of `cell`, cut as the bytes say (each byte: stop, or a cut on
/// an axis at a position), at most `budget` regions.
inline void guillotine(byte_source& in, const box& cell, std::size_t budget,
                       std::vector<box>& out) {
    const std::uint8_t b = in.byte();
    const int axis = b % 3;
    const int extent = cell.extent()[axis];
    if (budget <= 1 || b < 64 || extent < 2) {
        out.push_back(cell);
        return;
    }
    const int position = cell.lo[axis] + 1 + (b / 3) % (extent - 1);
    const auto [lower, upper] = split_box(cell, axis, position);
    guillotine(in, lower, budget / 2, out);
    guillotine(in, upper, budget - budget / 2, out);
}

/// A piecewise-constant volume over boxes: value 10 + 7 * id, so that regions differ.
inline volume<float> painted(const grid& g, const std::vector<box>& boxes) {
    volume<float> v(g);
    for (std::size_t id = 0; id < boxes.size(); ++id)
        for_each_voxel(boxes[id], [&](const index3& p) { v.at(p) = 10.0f + 7.0f * float(id); });
    return v;
}

/// A ray as a backend holds it: its index-space origin and direction (rounded to the backend's
/// precision) with the given ray's parameter range.
struct held_ray {
    std::array<double, 3> origin, direction;
};

/// The ray as the scalar walk holds it (shell::to_index_space: a component too small for a finite
/// inverse is zero).
inline held_ray held_by_walk(const grid& g, const ray& r) {
    const shell_index_ray ir = to_index_space(g, r);
    return {{ir.ox, ir.oy, ir.oz}, {ir.dx, ir.dy, ir.dz}};
}

/// The oracle's integral of the ray as a backend holds it (see held_ray).
inline oracle::integral held_integral(const testing::scene<density>& s, const ray& r,
                                      const held_ray& h) {
    const grid& g = s.parts.grid;
    const oracle::raw_grid unit{
        {g.dims[0], g.dims[1], g.dims[2]}, {1.0, 1.0, 1.0}, {0.5, 0.5, 0.5}, s.piecewise.values};
    const double scale = world_length(r);
    oracle::integral sum;
    for (const oracle::voxel_segment& v :
         oracle::voxel_walk(unit, {h.origin, h.direction, r.t_min, r.t_max})) {
        const double value = s.piecewise.at(int(v.voxel[0]), int(v.voxel[1]), int(v.voxel[2]));
        const double length = (v.t_exit - v.t_enter) * scale;
        sum.value += value * length;
        sum.magnitude += std::fabs(value) * length;
        sum.length += length;
    }
    return sum;
}

inline double max_value(const testing::scene<density>& s) {
    double out = 0.0;
    for (float v : s.piecewise.values) out = std::max(out, double(std::fabs(v)));
    return out;
}

/// True if the ray's parameters where it enters and leaves the grid's box (the held ray's, in
/// double) are within a few double rounding steps of each other: a far origin crossing the grid
/// in less than the oracle's own resolution of t, so that the oracle sees no chord where there
/// may be one as long as the grid's diagonal.
inline bool chord_unresolved(const grid& g, const held_ray& h) {
    double t0 = -INFINITY, t1 = INFINITY;
    for (int a = 0; a < 3; ++a) {
        if (h.direction[a] == 0.0) continue;
        const double ta = -h.origin[a] / h.direction[a];
        const double tb = (g.dims[a] - h.origin[a]) / h.direction[a];
        t0 = std::max(t0, std::min(ta, tb));
        t1 = std::min(t1, std::max(ta, tb));
    }
    return std::fabs(t1 - t0) <= 16.0 * DBL_EPSILON * std::max(std::fabs(t0), std::fabs(t1));
}

/// Why `got` is not the integral of valid ray r, or nothing if it is. It must equal the oracle's of
/// the ray as given (in double) or of the ray as the backend holds it (`held`: index space, at
/// the backend's precision: the input's own rounding), within float error: 1e-5 of the
/// magnitude, plus what float crossing parameters (plane - o) * inv lose with a far origin,
/// 4 eps N (1 + |o|) max|value| L for N planes, |o| the largest index-space origin component
/// and L the chord's length (the grid's diagonal where the oracle cannot resolve the chord).
inline std::optional<std::string> integral_problem(const testing::scene<density>& s,
                                                   double max_value, const ray& r,
                                                   const held_ray& held_as, float got) {
    const oracle::integral want =
        oracle::line_integral(testing::raw(s.piecewise), testing::to_oracle(r));
    const auto& o = held_as.origin;
    const double far = std::max({std::fabs(o[0]), std::fabs(o[1]), std::fabs(o[2])});
    const grid& g = s.parts.grid;
    const index3 n = g.dims;
    const double planes = n[0] + n[1] + n[2] + 3;
    const double diagonal =
        std::hypot(n[0] * g.spacing[0], n[1] * g.spacing[1], n[2] * g.spacing[2]);
    const bool unresolved = chord_unresolved(g, held_as);
    auto near = [&](const oracle::integral& o) {
        const double chord = unresolved ? diagonal : o.length;
        const double rounding =
            chord > 0 ? 4.0 * FLT_EPSILON * planes * (1.0 + far) * max_value * chord : 0.0;
        return std::fabs(double(got) - o.value) <= 1e-5 * o.magnitude + 1e-6 + rounding;
    };
    if (near(want)) return std::nullopt;
    const oracle::integral held = held_integral(s, r, held_as);
    if (near(held)) return std::nullopt;
    std::ostringstream what;
    what.precision(9);
    what << "ray (" << r.origin[0] << "," << r.origin[1] << "," << r.origin[2] << ") + t ("
         << r.direction[0] << "," << r.direction[1] << "," << r.direction[2] << "), t in ["
         << r.t_min << "," << r.t_max << "]: integral " << got << ", oracle " << want.value
         << " (as held: " << held.value << ")";
    return what.str();
}

/// Every ray through one structure: an invalid ray must be refused, a valid one traced as
/// integral_problem demands (or refused because its direction vanishes at float precision).
template <class Structure>
void judge(const char* name, const Structure& structure, const testing::scene<density>& s,
           std::span<const ray> rays) {
    const double top = max_value(s);
    for (std::size_t i = 0; i < rays.size(); ++i) {
        const ray& r = rays[i];
        const std::span<const ray> one(&r, 1);
        if (ray_problem(r)) {
            try {
                scalar::path_integrals(structure, one);
            } catch (const invalid_ray&) {
                continue;
            }
            broken(std::string(name) + ": invalid ray " + std::to_string(i) + " was traced");
        }
        float got = 0.0f;
        try {
            got = scalar::path_integrals(structure, one)[0];
        } catch (const invalid_ray& e) {
            const std::string why = e.what();
            if (why.find("at the walk's precision") != std::string::npos ||
                why.find("beyond the walk's float range") != std::string::npos)
                continue;
            broken(std::string(name) + ": valid ray " + std::to_string(i) +
                   " refused: " + e.what());
        }
        if (const auto problem = integral_problem(s, top, r, held_by_walk(s.parts.grid, r), got))
            broken(std::string(name) + ": " + *problem);
    }
}

/// Every structure of the scene (the Shell in every layout, the Kd-rope where the partition has a
/// tree, 3D-DDA) judged on the rays.
inline void judge_all(const testing::scene<density>& s, std::span<const ray> rays) {
    judge("shell", s.structure, s, rays);
    judge("shell (faces)", build_shell<density, faces_layout>(s.parts), s, rays);
    judge("shell (compressed)", build_shell<density, compressed_layout>(s.parts), s, rays);
    judge("shell (narrow)", build_shell<density, narrow_layout>(s.parts), s, rays);
    if (s.tree) judge("kd-rope", build_kdrope(s.parts, *s.tree), s, rays);
    judge("3d-dda", build_dda<density>(s.piecewise), s, rays);
}

/// A fixed scene for the ray harnesses: a guillotine partition of a 7x6x5 grid with unequal
/// spacing and an offset origin.
inline const testing::scene<density>& ray_scene() {
    static const testing::scene<density> s = [] {
        grid g;
        g.dims = {7, 6, 5};
        g.spacing = {1.0, 0.75, 1.25};
        g.origin = {-2.0, 1.0, 0.5};
        const std::uint8_t cuts[] = {200, 130, 95, 250, 70, 180, 66, 140, 99, 230, 77, 160, 120};
        byte_source in{cuts};
        std::vector<box> boxes;
        guillotine(in, grid_box(g), 16, boxes);
        return testing::make_scene<density>(painted(g, boxes), boxes);
    }();
    return s;
}

/// Rays read from float32 records of 8 values (origin, direction, t_min, t_max) in index space
/// of the scene's grid, so that the fuzzer's integers land on region corners and faces.
inline std::vector<ray> index_space_rays(const grid& g, bytes data) {
    std::vector<ray> rays;
    for (std::size_t at = 0; at + 32 <= data.size() && rays.size() < 64; at += 32) {
        float v[8];
        std::memcpy(v, data.data() + at, 32);
        ray r;
        for (int a = 0; a < 3; ++a) {
            r.origin[a] = float(g.origin[a] + g.spacing[a] * (double(v[a]) - 0.5));
            r.direction[a] = float(double(v[3 + a]) * g.spacing[a]);
        }
        r.t_min = v[6];
        r.t_max = v[7];
        rays.push_back(r);
    }
    return rays;
}

} // namespace detail

} // namespace shell::fuzz
