/// The exact oracle: a double-precision line integral and voxel sequence over the raw grid
/// (Siddon's method: all plane crossings, sorted; each interval's voxel from its midpoint).
///
/// It shares no code with the Shell walker on purpose — it includes nothing of the library —
/// so that tests comparing the two compare independent computations.
#pragma once

#include <algorithm>
#include <array>
#include <cmath>
#include <cstddef>
#include <limits>
#include <span>
#include <vector>

namespace shell::oracle {

/// The raw grid: values x fastest; the centre of voxel (i,j,k) at origin + spacing * (i,j,k).
struct raw_grid {
    std::array<long, 3> dims;
    std::array<double, 3> spacing;
    std::array<double, 3> origin;
    std::span<const float> values;
};

struct ray {
    std::array<double, 3> origin;
    std::array<double, 3> direction;
    double t_min = 0.0;
    double t_max = std::numeric_limits<double>::infinity();
};

/// One voxel on the ray with positive length, in the ray's parameter.
struct voxel_segment {
    std::array<long, 3> voxel;
    double t_enter;
    double t_exit;
};

/// The voxel on one axis at parameter t, strictly between two plane crossings. The rounded
/// position only gives a first guess: the voxel is the one whose lower plane the ray has crossed
/// and whose upper plane it has not (the other way round for a backward ray), judged with the
/// same crossing parameters that bound the interval, so rounding cannot put it on the wrong side.
inline long voxel_at(double o, double d, double t, long n) {
    long v = std::clamp(long(std::floor(o + t * d)), 0L, n - 1);
    if (d == 0.0) return v;
    auto crossed = [&](long plane) { return (double(plane) - o) / d <= t; };
    if (d > 0.0) {
        while (v > 0 && !crossed(v)) --v;
        while (v < n - 1 && crossed(v + 1)) ++v;
    } else {
        while (v > 0 && crossed(v)) --v;
        while (v < n - 1 && !crossed(v + 1)) ++v;
    }
    return v;
}

/// The voxels the ray crosses, in order. A voxel covers [i,i+1) in index space, so a ray lying
/// in a plane between voxels belongs to the voxel on the plane's upper side.
inline std::vector<voxel_segment> voxel_walk(const raw_grid& g, const ray& r) {
    std::array<double, 3> o, d;
    double t0 = r.t_min, t1 = r.t_max;
    for (int a = 0; a < 3; ++a) {
        o[a] = (r.origin[a] - g.origin[a]) / g.spacing[a] + 0.5;
        d[a] = r.direction[a] / g.spacing[a];
        const double n = double(g.dims[a]);
        if (d[a] == 0.0) {
            if (!(o[a] >= 0.0 && o[a] < n)) return {};
            continue;
        }
        const double ta = (0.0 - o[a]) / d[a], tb = (n - o[a]) / d[a];
        t0 = std::max(t0, std::min(ta, tb));
        t1 = std::min(t1, std::max(ta, tb));
    }
    if (!(t0 < t1)) return {};
    std::vector<double> ts{t0, t1};
    for (int a = 0; a < 3; ++a) {
        if (d[a] == 0.0) continue;
        for (long k = 0; k <= g.dims[a]; ++k) {
            const double t = (double(k) - o[a]) / d[a];
            if (t > t0 && t < t1) ts.push_back(t);
        }
    }
    std::sort(ts.begin(), ts.end());
    std::vector<voxel_segment> out;
    for (std::size_t i = 0; i + 1 < ts.size(); ++i) {
        if (!(ts[i + 1] > ts[i])) continue;
        const double mid = 0.5 * (ts[i] + ts[i + 1]);
        std::array<long, 3> v;
        for (int a = 0; a < 3; ++a) v[a] = voxel_at(o[a], d[a], mid, g.dims[a]);
        if (!out.empty() && out.back().voxel == v) {
            out.back().t_exit = ts[i + 1];
            continue;
        }
        out.push_back({v, ts[i], ts[i + 1]});
    }
    return out;
}

/// A line integral and the integral of the magnitudes: the scale against which its error is judged
/// (a CT's HU integral can cancel to near zero while its terms do not).
struct integral {
    double value = 0.0;     ///< sum of voxel value x length, in value x world units
    double magnitude = 0.0; ///< sum of |voxel value| x length
    double length = 0.0;    ///< length of the ray inside the grid, in world units
};

inline integral line_integral(const raw_grid& g, const ray& r) {
    const double scale =
        std::sqrt(r.direction[0] * r.direction[0] + r.direction[1] * r.direction[1] +
                  r.direction[2] * r.direction[2]);
    integral sum;
    for (const voxel_segment& s : voxel_walk(g, r)) {
        const std::size_t index = std::size_t(s.voxel[0]) +
                                  std::size_t(g.dims[0]) * (std::size_t(s.voxel[1]) +
                                                            std::size_t(g.dims[1]) * s.voxel[2]);
        const double length = (s.t_exit - s.t_enter) * scale;
        sum.value += double(g.values[index]) * length;
        sum.magnitude += std::fabs(double(g.values[index])) * length;
        sum.length += length;
    }
    return sum;
}

} // namespace shell::oracle
