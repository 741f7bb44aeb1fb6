/// Per-label DRRs of a CT (organ-wise line integrals): channel c of a ray is the integral of the
/// density over the ray's stretches through voxels of the c-th chosen label, exact.
///
/// The density's job is planned first, on its own volume. Where it traces with the 3D-DDA (a
/// noisy CT), one walk of the voxels adds each voxel's value x length to the channel of its
/// label (shell::voxel_label_integral, on every backend): a per-label DRR costs about what the
/// DRR costs. Elsewhere (a Shell over a piecewise-constant density) the label map gets a job of
/// its own (its channel volume, planned as the projected masks are), whose walk
/// splits each ray into runs of one channel; each run becomes a ray of its own, from the run's
/// start to its end, traced through the density's structure; a channel sums its runs.
#pragma once

#include "shell/labels.hpp"
#include "shell/pipeline/job.hpp"

#include <algorithm>
#include <cstdint>
#include <cstdio>
#include <optional>
#include <span>
#include <string>
#include <vector>

namespace shell::pipeline {

class label_drr_job {
  public:
    /// `channels`: a label map's channel volume (shell::label_channels) of `count` chosen labels;
    /// `density`: the values integrated, on the same grid. `labels` and `values` are the two jobs'
    /// requests (the channels' exact; the density's in its units).
    label_drr_job(const volume<float>& channels, std::uint32_t count, const volume<float>& density,
                  std::span<const ray_set> planning, std::size_t expected_rays,
                  const request& labels, const request& values, const backend_choice& on,
                  const progress_report& progress = {})
        : count_(checked(channels, density, count)),
          density_(density, planning, expected_rays, values, on, progress) {
        chosen_ = density_.chosen();
        if (density_.traced_dda()) {
            voxel_channels_.assign(channels.values.begin(), channels.values.end());
            labels_walk_ = "labels read voxel by voxel in the 3D-DDA's one walk";
            return;
        }
        labels_.emplace(channels, planning, expected_rays, channel_request(labels, count), on,
                        progress);
        const report& l = labels_->chosen();
        chosen_.plan_s += l.plan_s;
        chosen_.build_s += l.build_s;
        char text[300];
        std::snprintf(text, sizeof text,
                      "labels walked by %s%s%s over %zu %s (%.1f MB) into runs, each traced",
                      name(l.structure), l.layout.empty() ? "" : " ", l.layout.c_str(), l.regions,
                      l.structure == structure_kind::dda ? "voxels" : "regions",
                      double(l.structure_bytes) / 1e6);
        labels_walk_ = text;
    }

    /// The density's job's report, with the label job's plan and build times added.
    const report& chosen() const { return chosen_; }
    /// How the labels are walked.
    const std::string& labels_walk() const { return labels_walk_; }

    /// The set's per-label integrals, ray-major (ray i's channel c at i * count + c).
    traced trace(const ray_set& set, const std::string& what) const {
        traced out;
        std::vector<ray> storage;
        const std::span<const ray> rays = set.rays(storage);
        const auto start = clock::now();
        if (const auto& dda = density_.traced_dda()) {
            out.values = dda->label_integrals(rays, voxel_channels_, count_);
        } else {
            out.values = run_integrals(rays, what);
        }
        out.trace_s = seconds_since(start);
        return out;
    }

  private:
    /// The label job's runs of each ray, each traced through the density's job.
    std::vector<float> run_integrals(std::span<const ray> rays, const std::string& what) const {
        std::vector<double> sums(rays.size() * count_, 0.0);
        // A chunk's region lists at a time: a few tens of segments a ray.
        constexpr std::size_t chunk = 1 << 16;
        std::vector<ray> runs;
        std::vector<std::size_t> owner; // each run's place in sums
        for (std::size_t first = 0; first < rays.size(); first += chunk) {
            const std::span<const ray> part =
                rays.subspan(first, std::min(chunk, rays.size() - first));
            const std::vector<std::vector<region_segment>> lists =
                labels_->region_lists(ray_set::of_rays(part));
            runs.clear();
            owner.clear();
            for (std::size_t i = 0; i < part.size(); ++i)
                for (const channel_run& run : channel_runs(lists[i], count_)) {
                    runs.push_back(run_ray(part[i], run));
                    owner.push_back((first + i) * count_ + run.channel);
                }
            const std::vector<float> values = density_.trace(ray_set::of_rays(runs), what).values;
            for (std::size_t k = 0; k < runs.size(); ++k) sums[owner[k]] += values[k];
        }
        return {sums.begin(), sums.end()};
    }

    static request channel_request(request q, std::uint32_t count) {
        q.channels = count;
        return q;
    }
    /// The count, once the grids are found to match: before either job is built.
    static std::uint32_t checked(const volume<float>& channels, const volume<float>& density,
                                 std::uint32_t count) {
        require_same_grid(channels.grid, density.grid);
        return count;
    }

    std::uint32_t count_;
    job density_;
    std::optional<job> labels_; ///< the runs' walk, where the density's is not the DDA
    std::vector<std::uint32_t> voxel_channels_; ///< where the density's DDA takes the one walk
    report chosen_;
    std::string labels_walk_;
};

/// Per-label DRRs of views in one call, as drrs makes DRRs: each view's image ray-major.
inline drr_result label_drrs(const volume<float>& channels, std::uint32_t count,
                             const volume<float>& density, std::span<const drr_view> views,
                             const request& labels, const request& values,
                             const backend_choice& on = backend_choice(backend_kind::scalar)) {
    const std::vector<ray_set> sets = view_sets(views);
    std::size_t rays = 0;
    for (const ray_set& s : sets) rays += s.size();
    return trace_views(label_drr_job(channels, count, density, sets, rays, labels, values, on),
                       views);
}

} // namespace shell::pipeline
