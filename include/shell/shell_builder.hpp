/// The Shell builder: from a validated partition to the unit array of shell/shell_layout.hpp, in
/// two steps so that a caller can see the structure's size before anything is allocated for it:
/// plan_shell (validates the partition and sizes every SR) and build_shell (fills the units).
#pragma once

#include "shell/parallel.hpp"
#include "shell/partition.hpp"
#include "shell/shell_structure.hpp"

#include <cstdint>
#include <span>
#include <string>
#include <vector>

namespace shell {

/// A structure's plan: every SR's size and flags, and the region map they were planned from.
template <shell_layout Layout>
struct shell_plan {
    region_map map;                   ///< region id of every voxel (empty if planned by a lookup)
    std::vector<region_plan> regions; ///< by region id
    std::uint64_t units = 0;          ///< entry table and every SR

    std::uint64_t bytes() const { return units * sizeof(shell_unit); }
};

namespace detail {

template <shell_layout Layout>
void refuse_beyond_offsets(std::uint64_t units, const char* what) {
    if (units > Layout::max_units)
        throw layout_error("the " + std::string(Layout::name) + " layout would need " + what +
                           std::to_string(units) + " shell units; 32-bit offsets address at most " +
                           std::to_string(Layout::max_units));
}

inline constexpr shell_unit outside_unit{0, 0, SHELL_OUTSIDE, 0};

/// Checks the grid, the values and the fewest units the layout could need: a structure beyond
/// 32-bit offsets even at its fewest units is refused before anything voxel-sized is allocated.
template <shell_layout Layout, attribute A>
void check_plannable(const partition<A>& p) {
    validate(p.grid);
    Layout::check_grid(p.grid);
    if (p.values.size() != p.boxes.size())
        throw partition_error("partition has " + std::to_string(p.boxes.size()) + " boxes but " +
                              std::to_string(p.values.size()) + " values");
    std::uint64_t least = Layout::entry_units(p.grid.dims);
    for (const box& b : p.boxes) least += Layout::least_units(b);
    refuse_beyond_offsets<Layout>(least, "at least ");
}

/// Every SR's size and flags; region_at(v) names the region of voxel v.
template <shell_layout Layout, attribute A, class RegionAt>
void plan_regions(const partition<A>& p, const RegionAt& region_at, shell_plan<Layout>& plan) {
    plan.regions.resize(p.boxes.size());
    parallel_for(p.boxes.size(), [&](std::size_t id) {
        plan.regions[id] = Layout::plan(p.grid, p.boxes[id], region_at);
    });
    plan.units = Layout::entry_units(p.grid.dims);
    for (const region_plan& r : plan.regions) plan.units += r.units;
    refuse_beyond_offsets<Layout>(plan.units, "");
}

} // namespace detail

/// Validates the partition and plans its structure. Throws partition_error for an invalid
/// partition and layout_error for a grid or structure the layout cannot address; a structure
/// beyond 32-bit offsets even at its fewest units is refused before the region map is built.
template <shell_layout Layout, attribute A>
shell_plan<Layout> plan_shell(const partition<A>& p) {
    detail::check_plannable<Layout>(p);
    shell_plan<Layout> plan;
    plan.map = validate_partition(p.grid, p.boxes);
    detail::plan_regions(p, region_lookup(p.grid, plan.map), plan);
    return plan;
}

/// Plans the structure of a partition known to be valid (its split tree validated, say) through
/// a region lookup instead of a region map: region_at(v) names the region of voxel v. The plan
/// holds no map; build it with build_shell(p, plan, region_at).
template <shell_layout Layout, attribute A, class RegionAt>
shell_plan<Layout> plan_shell(const partition<A>& p, const RegionAt& region_at) {
    detail::check_plannable<Layout>(p);
    shell_plan<Layout> plan;
    detail::plan_regions(p, region_at, plan);
    return plan;
}

/// Builds the Shell structure of a partition from its plan (plan_shell of the same partition) and
/// the region lookup it was planned with.
template <attribute A, shell_layout Layout, class RegionAt>
shell_structure<A, Layout> build_shell(const partition<A>& p, const shell_plan<Layout>& plan,
                                       const RegionAt& region_at) {
    const grid& g = p.grid;
    shell_structure<A, Layout> s;
    s.grid = g;
    s.boxes = p.boxes;
    s.bases.resize(p.boxes.size());
    std::uint64_t next = Layout::entry_units(g.dims);
    for (std::size_t id = 0; id < p.boxes.size(); ++id) {
        s.bases[id] = std::uint32_t(next);
        next += plan.regions[id].units;
    }
    s.units.resize(plan.units);

    auto unit_at = [&](const index3& v) {
        if (!g.contains(v)) return detail::outside_unit;
        const std::uint32_t id = region_at(v);
        const auto [lo, hi] = Layout::pack(p.boxes[id], plan.regions[id].flags);
        return shell_unit{lo, hi, s.bases[id], A::encode(p.values[id])};
    };

    // Entry table: every boundary voxel of the grid, once per face it lies on.
    const index3 n = g.dims;
    for (int face = 0; face < 6; ++face) {
        const int axis = face / 2;
        box layer = grid_box(g);
        layer.lo[axis] = layer.hi[axis] = (face % 2) ? n[axis] - 1 : 0;
        for_each_voxel(layer, [&](const index3& v) {
            s.units[shell_entry_offset(face, v[0], v[1], v[2], n[0], n[1], n[2])] = unit_at(v);
        });
    }

    parallel_for(p.boxes.size(), [&](std::size_t id) {
        const box& b = p.boxes[id];
        const index3 d = b.extent();
        shell_unit* sr = s.units.data() + s.bases[id];
        if constexpr (Layout::id == SHELL_LAYOUT_PAPER) {
            // The layer around the box, skipping its interior rows.
            for (int z = b.lo[2] - 1; z <= b.hi[2] + 1; ++z)
                for (int y = b.lo[1] - 1; y <= b.hi[1] + 1; ++y) {
                    const bool interior_row =
                        z >= b.lo[2] && z <= b.hi[2] && y >= b.lo[1] && y <= b.hi[1];
                    for (int x = b.lo[0] - 1; x <= b.hi[0] + 1;
                         x = (interior_row && x == b.lo[0] - 1) ? b.hi[0] + 1 : x + 1)
                        sr[shell_unit_offset(x - b.lo[0], y - b.lo[1], z - b.lo[2],
                                             std::uint32_t(d[0]), std::uint32_t(d[1]),
                                             std::uint32_t(d[2]))] = unit_at({x, y, z});
                }
        } else {
            const shell_box sb = detail::to_shell_box(b);
            const std::uint32_t flags = plan.regions[id].flags;
            auto fill = [&](int face, const index3& v) {
                sr[shell_face_unit(Layout::id, sb, flags, face, v[0] - b.lo[0], v[1] - b.lo[1],
                                   v[2] - b.lo[2])] = unit_at(v);
            };
            for (int face = 0; face < 6; ++face) {
                const box layer = detail::face_layer(b, face);
                if ((flags >> face) & 1u)
                    fill(face, layer.lo); // one unit stands for the whole layer
                else
                    for_each_voxel(layer, [&](const index3& v) { fill(face, v); });
            }
        }
    });
    return s;
}

/// Builds the Shell structure of a partition from its plan (plan_shell of the same partition).
template <attribute A, shell_layout Layout>
shell_structure<A, Layout> build_shell(const partition<A>& p, const shell_plan<Layout>& plan) {
    return build_shell(p, plan, region_lookup(p.grid, plan.map));
}

/// Plans and builds the Shell structure of a partition in one go.
template <attribute A, shell_layout Layout = paper_layout>
shell_structure<A, Layout> build_shell(const partition<A>& p) {
    return build_shell<A, Layout>(p, plan_shell<Layout>(p));
}

} // namespace shell
