/// A tolerance kept on every body pixel by construction (docs/design.md §10): a certified error
/// bound per ray, and the stage that retraces exactly every pixel whose bound does not prove the
/// tolerance.
///
/// A region's value v_r is off each of its voxels by at most d_r = max |voxel - v_r|, so a ray
/// traced through the partition is off its exact integral by at most B = sum_r d_r x chord_r: the
/// same ray's integral through the same partition with d_r as the values. Tracing B is tracing the
/// same regions once more, on the same backend. A pixel whose traced value I and bound B satisfy
/// B <= E (I - B) is within E of the exact integral (the exact one is at least I - B); any other
/// pixel that may be a body pixel is traced again through the exact 3D-DDA. Both traces round in
/// float: `rounding` covers that, as a relative allowance on I + B.
#pragma once

#include "shell/accuracy.hpp"
#include "shell/parallel.hpp"
#include "shell/partition.hpp"
#include "shell/ray.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstddef>
#include <functional>
#include <limits>
#include <span>
#include <vector>

namespace shell::planner {

/// The relative float rounding a traced integral and its bound are allowed together: 2^-13, about
/// a thousand float steps of a walk's sum.
inline constexpr double rounding = 1.0 / 8192.0;

/// Each region's largest |voxel - value|: the most its value is off any voxel it stands for.
inline std::vector<float> region_deviations(const volume<float>& v,
                                            const partition<density>& parts) {
    std::vector<float> out(parts.regions(), 0.0f);
    parallel_for(parts.regions(), [&](std::size_t id) {
        float worst = 0.0f;
        const float value = parts.values[id];
        for_each_voxel(parts.boxes[id], [&](const index3& p) {
            worst = std::max(worst, std::fabs(v.at(p) - value));
        });
        out[id] = worst;
    });
    return out;
}

/// The same regions with other values: what a structure over `parts` built from them traces.
inline partition<density> revalued(const partition<density>& parts, std::vector<float> values) {
    partition<density> out;
    out.grid = parts.grid;
    out.boxes = parts.boxes;
    out.values = std::move(values);
    return out;
}

/// A volume with every voxel set to its region's entry of `values`: what the DDA through it
/// returns is what any structure over the partition with those values returns, up to rounding.
template <attribute A>
volume<float> painted(const partition<A>& parts, std::span<const float> values) {
    volume<float> out(parts.grid);
    parallel_for(parts.boxes.size(), [&](std::size_t id) {
        for_each_voxel(parts.boxes[id], [&](const index3& p) { out.at(p) = values[id]; });
    });
    return out;
}

/// A traced value's bound, with its rounding allowance, over what the tolerance allows it: at
/// most 1 where the bound proves the tolerance (0 for an exact value, infinite where nothing is
/// allowed).
inline double bound_ratio(double traced, double bound, double tolerance) {
    const double slack = bound + rounding * (std::fabs(traced) + bound);
    const double allowed = tolerance * (traced - slack);
    if (slack == 0.0) return allowed >= 0.0 ? 0.0 : std::numeric_limits<double>::infinity();
    return allowed > 0.0 ? slack / allowed : std::numeric_limits<double>::infinity();
}

/// Whether a traced value and its bound prove the tolerance.
inline bool proves(double traced, double bound, double tolerance) {
    return bound_ratio(traced, bound, tolerance) <= 1.0;
}

/// What certification did to the images of a run.
struct certification {
    std::size_t pixels = 0;     ///< pixels certified
    std::size_t candidates = 0; ///< pixels that may be body pixels (the rest provably are not)
    std::size_t retraced = 0;   ///< candidates whose bound did not prove the tolerance
    double worst_bound = 0.0;   ///< largest certified relative bound of a candidate kept
    double retrace_s = 0.0;     ///< seconds spent retracing

    void add(const certification& o) {
        pixels += o.pixels;
        candidates += o.candidates;
        retraced += o.retraced;
        worst_bound = std::max(worst_bound, o.worst_bound);
        retrace_s += o.retrace_s;
    }
};

/// A structure's path integrals on the backend it was placed on.
using tracer = std::function<std::vector<float>(std::span<const ray>)>;

/// Keeps `image` (the integrals of `rays` through a partition) within `tolerance` of the exact
/// integral on every body pixel: `bound` is each pixel's certified bound, and each pixel that may
/// be a body pixel (its exact value may reach body_fraction of the view's largest) and whose bound
/// does not prove the tolerance is replaced by `exact`'s integral. Without `exact` (a lossy
/// partition run without a tolerance) nothing is retraced: worst_bound is then the largest
/// relative bound of any candidate (infinite where a bound reaches the integral itself).
inline certification certify(std::vector<float>& image, std::span<const float> bound,
                             std::span<const ray> rays, double tolerance, const tracer& exact) {
    certification c;
    c.pixels = image.size();
    // The view's largest exact value is at least every pixel's I - B: a pixel whose I + B is
    // below body_fraction of that is provably no body pixel.
    double largest = 0.0;
    for (std::size_t i = 0; i < image.size(); ++i)
        largest = std::max(largest, double(image[i]) - double(bound[i]));
    const double body = body_fraction * largest;
    std::vector<std::size_t> again;
    for (std::size_t i = 0; i < image.size(); ++i) {
        const double traced = image[i], b = bound[i];
        if (traced + b * (1.0 + rounding) < body) continue;
        ++c.candidates;
        if (proves(traced, b, tolerance) || !exact) {
            if (b > 0.0)
                c.worst_bound =
                    std::max(c.worst_bound, traced > b ? b / (traced - b)
                                                       : std::numeric_limits<double>::infinity());
        } else {
            again.push_back(i);
        }
    }
    c.retraced = again.size();
    if (again.empty()) return c;
    const auto start = std::chrono::steady_clock::now();
    std::vector<ray> subset(again.size());
    for (std::size_t k = 0; k < again.size(); ++k) subset[k] = rays[again[k]];
    const std::vector<float> exact_values = exact(subset);
    for (std::size_t k = 0; k < again.size(); ++k) image[again[k]] = exact_values[k];
    c.retrace_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    return c;
}

} // namespace shell::planner
