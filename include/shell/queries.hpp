/// Walk queries: what a walk computes from the regions it visits.
#pragma once

#include "shell/attributes.hpp"
#include "shell/walker.hpp"

#include <cstdint>
#include <stdexcept>
#include <string>
#include <vector>

namespace shell {

/// Sum of attribute x length in world units: the radiological path, a DRR's line integral.
template <attribute A = density>
struct path_integral {
    double sum = 0.0; ///< in attribute x ray-parameter units

    bool visit(const region_visit& v) {
        sum = shell_path_add(sum, shell_real(A::decode(v.attribute)), v.t_enter, v.t_exit);
        return true;
    }
    float result(const ray& r) const { return float(sum * world_length(r)); }
};

/// Per-channel sums in the ray's parameter as floats in world units.
inline std::vector<float> in_world_units(const std::vector<double>& sums, const ray& r) {
    const double length = world_length(r);
    std::vector<float> out(sums.size());
    for (std::size_t c = 0; c < sums.size(); ++c) out[c] = float(sums[c] * length);
    return out;
}

/// Chord lengths per channel in world units, over a structure whose attribute is a label naming
/// the channel (shell/labels.hpp maps label values to channels): a projected mask per label. A
/// region of a channel at or above `channels` counts nowhere.
struct label_length {
    std::uint32_t channels = 0;
    std::vector<double> sums; ///< per channel, in the ray's parameter
    shell_channel_run run = shell_channel_open();

    explicit label_length(std::uint32_t channel_count)
        : channels(channel_count), sums(channel_count, 0.0) {}

    bool visit(const region_visit& v) {
        shell_channel_run ended;
        if (shell_channel_visit(&run, v, channels, &ended))
            sums[ended.channel] += ended.t_end - ended.t_start;
        return true;
    }
    /// The sums with the last run closed, in the ray's parameter.
    std::vector<double> totals() const {
        std::vector<double> total = sums;
        if (run.channel < channels) total[run.channel] += run.t_end - run.t_start;
        return total;
    }
    /// The lengths with the last run closed, in world units.
    std::vector<float> result(const ray& r) const { return in_world_units(totals(), r); }
};

/// Per-label line integrals in world units over a 3D-DDA, whose visits name their voxel:
/// channel c sums value x length over the voxels whose entry of `channel_of` (one per voxel of
/// the grid, shell/labels.hpp's channel volume) is c; a voxel of a channel at or above `channels`
/// counts nowhere. A per-label DRR of a CT in one walk of its voxels.
template <attribute A = density>
struct voxel_label_integral {
    const std::uint32_t* channel_of = nullptr;
    std::uint32_t channels = 0;
    std::vector<double> sums; ///< per channel, in attribute x ray-parameter units

    voxel_label_integral(const std::uint32_t* channel_of_voxel, std::uint32_t channel_count)
        : channel_of(channel_of_voxel), channels(channel_count), sums(channel_count, 0.0) {}

    bool visit(const region_visit& v) {
        const std::uint32_t c = channel_of[v.base];
        if (c < channels)
            sums[c] =
                shell_path_add(sums[c], shell_real(A::decode(v.attribute)), v.t_enter, v.t_exit);
        return true;
    }
    std::vector<float> result(const ray& r) const { return in_world_units(sums, r); }
};

/// Refuses voxel channels (voxel_label_integral's `channel_of`) not one per voxel of the grid.
inline void require_voxel_channels(std::size_t given, std::size_t voxels) {
    if (given != voxels)
        throw std::invalid_argument("label_integrals: " + std::to_string(given) + " channels for " +
                                    std::to_string(voxels) + " voxels");
}

/// One entry of the paper's output L.
struct region_segment {
    std::uint32_t region; ///< region id (index into the partition's boxes)
    double t_enter;
    double t_exit;
    std::uint32_t attribute; ///< encoded; decode with the attribute policy
    friend bool operator==(const region_segment&, const region_segment&) = default;
};

/// The sequence of regions a ray crosses with positive length, with their intervals: the paper's
/// output L. Regions touched only at an edge or a corner (zero length) are left out. Works over
/// any structure that maps a walk's region handle to a region id (`region_of_base`).
template <class Structure>
struct region_list {
    const Structure* structure = nullptr;
    std::vector<region_segment> segments;

    explicit region_list(const Structure& s) : structure(&s) {}

    bool visit(const region_visit& v) {
        if (v.t_exit > v.t_enter) segments.push_back({v.base, v.t_enter, v.t_exit, v.attribute});
        return true;
    }
    std::vector<region_segment> result(const ray&) const {
        std::vector<region_segment> out = segments;
        for (region_segment& s : out) s.region = structure->region_of_base(s.region);
        return out;
    }
};

} // namespace shell
