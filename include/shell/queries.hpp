/// Walk queries: what a walk computes from the regions it visits.
#pragma once

#include "shell/attributes.hpp"
#include "shell/walker.hpp"

#include <cstdint>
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
