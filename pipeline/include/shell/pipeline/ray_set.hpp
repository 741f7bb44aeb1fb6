/// The rays of one traced set, and how the pipeline picks its evidence among them: a DRR view
/// (its pixels' rays, calibrated on a lattice of pixels) or a list of the user's own rays
/// (calibrated on random ones, so that a file of interleaved detectors is not sampled on one).
#pragma once

#include "shell/accuracy.hpp"
#include "shell/drr.hpp"
#include "shell/planner/drr_planner.hpp"
#include "shell/ray.hpp"

#include <cstddef>
#include <cstdint>
#include <span>
#include <vector>

namespace shell::pipeline {

class ray_set {
  public:
    /// The pixels of `v`, the `index`-th view of a run (its random rays' stream).
    static ray_set of_view(const drr_view& v, std::size_t index) {
        ray_set s;
        s.view_ = v;
        s.index_ = index;
        s.size_ = std::size_t(v.resolution[0]) * std::size_t(v.resolution[1]);
        return s;
    }
    /// The caller's rays, borrowed: they must outlive the set.
    static ray_set of_rays(std::span<const ray> rays) {
        ray_set s;
        s.rays_ = rays;
        s.size_ = rays.size();
        return s;
    }

    std::size_t size() const { return size_; }
    bool is_view() const { return rays_.data() == nullptr && size_ > 0; }
    const drr_view& view() const { return view_; }

    /// Every ray, in order: a view's generated into `storage`, a list's as given.
    std::span<const ray> rays(std::vector<ray>& storage) const {
        if (!is_view()) return rays_;
        storage = drr_rays(view_);
        return storage;
    }
    ray at(std::uint32_t i) const { return is_view() ? drr_ray(view_, i) : rays_[i]; }

    /// About `count` rays to calibrate on: a view's lattice of pixels; a list's random rays, on
    /// the stream seed + 1 (apart from verification's).
    std::vector<std::uint32_t> calibration(std::size_t count, std::uint64_t seed) const {
        if (is_view()) return sample_pixels(view_.resolution[0], view_.resolution[1], count);
        return planner::random_indices(size_, count, seed + 1);
    }
    /// About `count` random rays to measure a result on, apart from the calibration's: a view's
    /// own stream for each view of a run; a list's stream `seed`.
    std::vector<std::uint32_t> verification(std::size_t count, std::uint64_t seed) const {
        if (is_view())
            return planner::random_indices(size_, count,
                                           seed + 0x9e3779b97f4a7c15ull * (index_ + 1));
        return planner::random_indices(size_, count, seed);
    }

  private:
    drr_view view_{};
    std::size_t index_ = 0;
    std::span<const ray> rays_;
    std::size_t size_ = 0;
};

/// Each view as a ray set of a run, in order.
inline std::vector<ray_set> view_sets(std::span<const drr_view> views) {
    std::vector<ray_set> out;
    for (std::size_t k = 0; k < views.size(); ++k) out.push_back(ray_set::of_view(views[k], k));
    return out;
}

/// The rays `indices` of `set` traced exactly through `dda` on the scalar backend, in double.
inline planner::ray_sample exact_sample(const dda_structure<density>& dda, const ray_set& set,
                                        std::vector<std::uint32_t> indices) {
    planner::ray_sample s;
    s.indices = std::move(indices);
    s.rays.reserve(s.indices.size());
    for (const std::uint32_t i : s.indices) s.rays.push_back(set.at(i));
    s.exact = scalar::path_integrals(dda, s.rays);
    return s;
}

} // namespace shell::pipeline
