/// The planner's evidence: rays of each view traced exactly (a lattice of its pixels to calibrate,
/// random ones apart from them to verify), the error of traced results against them, and the
/// statistical claim a sampled check supports.
#pragma once

#include "shell/accuracy.hpp"
#include "shell/backends/scalar.hpp"
#include "shell/baselines/dda.hpp"
#include "shell/drr.hpp"

#include <algorithm>
#include <cstdint>
#include <cstdio>
#include <random>
#include <span>
#include <string>
#include <vector>

namespace shell::planner {

/// Rays of one view (or of any ray set) traced exactly: the planner's evidence.
struct ray_sample {
    std::vector<std::uint32_t> indices; ///< which of the view's rays
    std::vector<ray> rays;
    std::vector<float> exact;
};

/// A lattice of each view's pixels, traced exactly through the DDA.
inline std::vector<ray_sample> sample_views(const dda_structure<density>& dda,
                                            std::span<const drr_view> views, std::size_t per_view) {
    std::vector<ray_sample> out;
    for (const drr_view& view : views) {
        ray_sample s;
        s.indices = sample_pixels(view.resolution[0], view.resolution[1], per_view);
        for (const std::uint32_t i : s.indices) s.rays.push_back(drr_ray(view, i));
        s.exact = scalar::path_integrals(dda, s.rays);
        out.push_back(std::move(s));
    }
    return out;
}

/// About `count` distinct random indices below `n`, in order, drawn from `seed`; every index where
/// `count` reaches `n`.
inline std::vector<std::uint32_t> random_indices(std::uint64_t n, std::size_t count,
                                                 std::uint64_t seed) {
    std::vector<std::uint32_t> out;
    if (count >= n) {
        for (std::uint64_t i = 0; i < n; ++i) out.push_back(std::uint32_t(i));
        return out;
    }
    std::mt19937_64 rng(seed);
    std::uniform_int_distribution<std::uint64_t> pick(0, n - 1);
    for (std::size_t i = 0; i < count; ++i) out.push_back(std::uint32_t(pick(rng)));
    std::sort(out.begin(), out.end());
    out.erase(std::unique(out.begin(), out.end()), out.end());
    return out;
}

/// What a sampled check that found none of `body_rays` independent random body rays beyond the
/// tolerance supports: with 95 % confidence, at most 3 / body_rays of the body pixels exceed it
/// (the rule of three; the sample is random, the pixels are not all checked).
inline std::string sampled_claim(const ray_error& e, double tolerance) {
    char text[240];
    std::snprintf(text, sizeof text,
                  "worst of %zu independent random body rays %.3g%%; with 95%% confidence at most "
                  "%.2g%% of body pixels exceed %.3g%%",
                  e.body_rays, 100.0 * e.worst, e.body_rays ? 300.0 / double(e.body_rays) : 100.0,
                  100.0 * tolerance);
    return text;
}

/// The error of traced results (each sample's rays, in order) against the samples' exact ones,
/// each sample judged against its own largest value.
inline ray_error sample_error(const std::vector<ray_sample>& samples,
                              const std::vector<std::vector<float>>& traced) {
    ray_error e;
    for (std::size_t k = 0; k < samples.size(); ++k)
        e.add(relative_error(traced[k], samples[k].exact));
    return e;
}

/// The error of a whole traced image of a view against that view's sample: its sampled pixels.
inline ray_error image_error(std::span<const float> image, const ray_sample& sample) {
    std::vector<float> at;
    at.reserve(sample.indices.size());
    for (const std::uint32_t i : sample.indices) at.push_back(image[i]);
    return relative_error(at, sample.exact);
}

} // namespace shell::planner
