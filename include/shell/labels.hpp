/// Label maps (segmentations): their label values, and the channel volume whose walks give a
/// projected mask per label. A channel volume holds, per voxel, the index of its label among the
/// chosen ones (or their count, for a label not chosen), so a lossless partition of it has regions
/// of one channel, a structure over it carries the channel as its label attribute, and
/// `label_lengths(rays, chosen.size())` on any backend gives each ray's chord length through each
/// chosen label. Labels not chosen merge into one value, so their regions merge too.
#pragma once

#include "shell/grid.hpp"
#include "shell/queries.hpp"
#include "shell/ray.hpp"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <limits>
#include <set>
#include <span>
#include <stdexcept>
#include <string>
#include <utility>
#include <vector>

namespace shell {

/// The largest label: labels travel as exact floats and as 32-bit attributes.
inline constexpr std::uint32_t max_label = (1u << 24) - 1;

/// The label a voxel value is; throws std::invalid_argument naming the voxel for a value that is
/// not an integer in [0, 2^24).
inline std::uint32_t label_of(float value, std::size_t voxel) {
    if (!(value >= 0.0f && value <= float(max_label) && std::floor(value) == value))
        throw std::invalid_argument("label map voxel " + std::to_string(voxel) + " holds " +
                                    std::to_string(value) +
                                    ", not a label (an integer from 0 to 16777215)");
    return std::uint32_t(value);
}

/// The distinct labels of a label map, ascending.
inline std::vector<std::uint32_t> label_values(const volume<float>& labels) {
    std::set<std::uint32_t> seen;
    // Labels come in runs along x: a voxel equal to the one before is neither checked nor looked up.
    float last = std::numeric_limits<float>::quiet_NaN(); // unequal to every voxel
    for (std::size_t i = 0; i < labels.values.size(); ++i)
        if (labels.values[i] != last) {
            seen.insert(label_of(labels.values[i], i));
            last = labels.values[i];
        }
    return {seen.begin(), seen.end()};
}

/// "0, 85, 127"
inline std::string listed_labels(std::span<const std::uint32_t> labels) {
    std::string out;
    for (std::uint32_t l : labels) out += (out.empty() ? "" : ", ") + std::to_string(l);
    return out;
}

/// The labels a run projects: `asked`, each of which the map must hold, or every label present.
inline std::vector<std::uint32_t> chosen_labels(const volume<float>& labels,
                                                std::span<const std::uint32_t> asked) {
    const std::vector<std::uint32_t> present = label_values(labels);
    if (asked.empty()) return present;
    for (std::uint32_t l : asked)
        if (!std::binary_search(present.begin(), present.end(), l))
            throw std::invalid_argument(
                "label " + std::to_string(l) +
                " is not in the label map (its labels: " + listed_labels(present) + ")");
    return {asked.begin(), asked.end()};
}

/// Refuses channels' labels that are not distinct labels up to max_label: a label twice is
/// named as `where` + "label L" + `twice`.
inline void require_channel_labels(std::span<const std::uint32_t> labels, const std::string& where,
                                   const std::string& twice) {
    std::vector<std::uint32_t> sorted(labels.begin(), labels.end());
    std::sort(sorted.begin(), sorted.end());
    if (const auto at = std::adjacent_find(sorted.begin(), sorted.end()); at != sorted.end())
        throw std::invalid_argument(where + "label " + std::to_string(*at) + twice);
    if (!sorted.empty() && sorted.back() > max_label)
        throw std::invalid_argument(where + "label " + std::to_string(sorted.back()) +
                                    " is beyond the largest label, 16777215");
}

/// The channel volume of a label map for the labels `chosen` (distinct; channel c is chosen[c]).
inline volume<float> label_channels(const volume<float>& labels,
                                    std::span<const std::uint32_t> chosen) {
    if (chosen.empty()) throw std::invalid_argument("no labels chosen");
    require_channel_labels(chosen, "", " is chosen twice");
    // (label, channel) pairs by label, for a binary search per voxel.
    std::vector<std::pair<std::uint32_t, float>> channel_of;
    for (std::size_t c = 0; c < chosen.size(); ++c) channel_of.emplace_back(chosen[c], float(c));
    std::sort(channel_of.begin(), channel_of.end());
    const float none = float(chosen.size());
    volume<float> out(labels.grid, none);
    float last = std::numeric_limits<float>::quiet_NaN(), last_channel = none;
    for (std::size_t i = 0; i < labels.values.size(); ++i) {
        if (labels.values[i] != last) {
            const std::uint32_t l = label_of(labels.values[i], i);
            const auto at = std::lower_bound(channel_of.begin(), channel_of.end(), l,
                                             [](const std::pair<std::uint32_t, float>& p,
                                                std::uint32_t x) { return p.first < x; });
            last = labels.values[i];
            last_channel = at != channel_of.end() && at->first == l ? at->second : none;
        }
        out.values[i] = last_channel;
    }
    return out;
}

/// Refuses a label map whose grid is not the volume's (voxel for voxel: the same dimensions, and
/// spacing and origin within a thousandth of a voxel), naming both grids.
inline void require_same_grid(const grid& labels, const grid& volume) {
    bool same = labels.dims == volume.dims;
    for (int a = 0; a < 3; ++a)
        same = same &&
               std::abs(labels.spacing[a] - volume.spacing[a]) <= 1e-3 * volume.spacing[a] &&
               std::abs(labels.origin[a] - volume.origin[a]) <= 1e-3 * volume.spacing[a];
    if (same) return;
    const auto text = [](const grid& g) {
        char out[200];
        std::snprintf(out, sizeof out, "%dx%dx%d voxels of %gx%gx%g mm from (%g, %g, %g)",
                      g.dims[0], g.dims[1], g.dims[2], g.spacing[0], g.spacing[1], g.spacing[2],
                      g.origin[0], g.origin[1], g.origin[2]);
        return std::string(out);
    };
    throw std::invalid_argument("the label map's grid (" + text(labels) +
                                ") is not the volume's (" + text(volume) +
                                "): resample one onto the other");
}

/// A stretch of a ray through voxels of one channel, in the ray's parameter.
struct channel_run {
    std::uint32_t channel;
    double t_start, t_end;
};

/// A ray's runs of one channel, from its region list over a label structure whose attribute is
/// the channel: consecutive segments of one channel joined, those of a channel at or above
/// `channels` (labels not chosen) left out.
inline std::vector<channel_run> channel_runs(std::span<const region_segment> segments,
                                             std::uint32_t channels) {
    std::vector<channel_run> runs;
    for (const region_segment& s : segments) {
        if (!runs.empty() && runs.back().channel == s.attribute && runs.back().t_end == s.t_enter) {
            runs.back().t_end = s.t_exit;
            continue;
        }
        runs.push_back({s.attribute, s.t_enter, s.t_exit});
    }
    std::erase_if(runs, [&](const channel_run& r) { return r.channel >= channels; });
    return runs;
}

/// The run as a ray of its own: `r` from the run's start to its end.
inline ray run_ray(const ray& r, const channel_run& run) {
    ray out = r;
    out.t_min = run.t_start;
    out.t_max = run.t_end;
    return out;
}

} // namespace shell
