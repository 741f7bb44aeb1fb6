/// How far a DRR is from the exact one, in the terms a user states a tolerance in
/// (docs/design.md §10): for every ray whose exact line integral is at least a tenth of its
/// view's largest (the body), the relative error |I - I_exact| / I_exact.
#pragma once

#include "shell/grid.hpp"

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <span>
#include <stdexcept>
#include <string>
#include <vector>

namespace shell {

/// Rays below this fraction of their view's largest exact integral are not body rays: their
/// relative error means little (air beside the patient).
inline constexpr double body_fraction = 0.1;

/// The measured relative error of a set of body rays.
struct ray_error {
    double worst = 0.0;
    double sum = 0.0;
    std::size_t body_rays = 0; ///< rays the error is over
    std::size_t rays = 0;      ///< rays compared, body or not

    double mean() const { return body_rays ? sum / double(body_rays) : 0.0; }
    void add(const ray_error& o) {
        worst = std::max(worst, o.worst);
        sum += o.sum;
        body_rays += o.body_rays;
        rays += o.rays;
    }
};

/// The relative error of `traced` against `exact` (the same rays of one view) over the body rays,
/// whose threshold is body_fraction of the largest exact value given. Refuses a view whose exact
/// integrals are nowhere positive: a relative bound means nothing there.
inline ray_error relative_error(std::span<const float> traced, std::span<const float> exact) {
    if (traced.size() != exact.size())
        throw std::invalid_argument("relative_error: traced and exact differ in length");
    ray_error e;
    e.rays = exact.size();
    const float largest = exact.empty() ? 0.0f : *std::max_element(exact.begin(), exact.end());
    if (!(largest > 0.0f))
        throw std::invalid_argument("a relative tolerance needs positive line integrals (convert "
                                    "HU to attenuation first)");
    for (std::size_t i = 0; i < exact.size(); ++i) {
        if (!(exact[i] >= body_fraction * largest)) continue;
        const double r = std::abs(double(traced[i]) - double(exact[i])) / double(exact[i]);
        e.worst = std::max(e.worst, r);
        e.sum += r;
        ++e.body_rays;
    }
    return e;
}

/// About `count` pixels of a w x h view on a regular lattice, centred in its cells, row-major:
/// the rays a run traces exactly to verify its images.
inline std::vector<std::uint32_t> sample_pixels(int w, int h, std::size_t count) {
    if (w < 1 || h < 1 || count == 0) throw std::invalid_argument("sample_pixels: empty view");
    const double pixels = double(w) * double(h);
    const int stride = std::max(1, int(std::ceil(std::sqrt(pixels / double(count)))));
    std::vector<std::uint32_t> out;
    for (int r = std::min(stride / 2, h - 1); r < h; r += stride)
        for (int c = std::min(stride / 2, w - 1); c < w; c += stride)
            out.push_back(std::uint32_t(r) * std::uint32_t(w) + std::uint32_t(c));
    return out;
}

/// The standard deviation of a volume's voxel noise, estimated robustly from the differences of
/// x-neighbours that are both at least `floor` (the median absolute difference / (sqrt 2 x
/// 0.6745), which edges barely move). 0 for a volume with no such pairs.
inline double noise_sigma(const volume<float>& v, float floor) {
    std::vector<float> d;
    const index3 n = v.grid.dims;
    for (int z = 0; z < n[2]; ++z)
        for (int y = 0; y < n[1]; ++y)
            for (int x = 0; x + 1 < n[0]; ++x) {
                const float a = v.at(x, y, z), b = v.at(x + 1, y, z);
                if (a >= floor && b >= floor) d.push_back(std::abs(a - b));
            }
    if (d.empty()) return 0.0;
    std::nth_element(d.begin(), d.begin() + std::ptrdiff_t(d.size() / 2), d.end());
    return double(d[d.size() / 2]) / (std::sqrt(2.0) * 0.6745);
}

} // namespace shell
