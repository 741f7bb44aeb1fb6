/// The Shell builder: from a validated partition to the unit array of shell/shell_layout.hpp.
#pragma once

#include "shell/parallel.hpp"
#include "shell/partition.hpp"
#include "shell/shell_structure.hpp"

#include <cstdint>
#include <span>
#include <string>
#include <vector>

namespace shell {

/// Units the structure for this partition will hold, computed before anything is allocated.
template <class Layout = paper_layout>
std::uint64_t planned_units(const grid& g, std::span<const box> boxes) {
    std::uint64_t total = Layout::entry_units(g.dims);
    for (const box& b : boxes) total += Layout::region_units(b.extent());
    return total;
}

namespace detail {

inline shell_unit unit_for_region(const box& b, std::uint32_t base, std::uint32_t attribute) {
    return {shell_pack_voxel(b.lo[0], b.lo[1], b.lo[2]),
            shell_pack_voxel(b.hi[0], b.hi[1], b.hi[2]), base, attribute};
}

inline constexpr shell_unit outside_unit{0, 0, SHELL_OUTSIDE, 0};

} // namespace detail

/// Builds the Shell structure of a partition. Throws partition_error for an invalid partition
/// and layout_error, before allocating the units, for a grid or structure the layout cannot
/// address.
template <attribute A, class Layout = paper_layout>
shell_structure<A, Layout> build_shell(const partition<A>& p) {
    const grid& g = p.grid;
    validate(g);
    Layout::check_grid(g);
    if (p.values.size() != p.boxes.size())
        throw partition_error("partition has " + std::to_string(p.boxes.size()) + " boxes but " +
                              std::to_string(p.values.size()) + " values");
    const std::uint64_t total = planned_units<Layout>(g, p.boxes);
    if (total > Layout::max_units)
        throw layout_error("the structure would need " + std::to_string(total) +
                           " shell units; 32-bit offsets address at most " +
                           std::to_string(Layout::max_units));
    const region_map map = validate_partition(g, p.boxes);

    shell_structure<A, Layout> s;
    s.grid = g;
    s.boxes = p.boxes;
    s.bases.resize(p.boxes.size());
    std::uint64_t next = Layout::entry_units(g.dims);
    for (std::size_t id = 0; id < p.boxes.size(); ++id) {
        s.bases[id] = std::uint32_t(next);
        next += Layout::region_units(p.boxes[id].extent());
    }
    s.units.resize(total);

    auto unit_at = [&](const index3& v) {
        if (!g.contains(v)) return detail::outside_unit;
        const std::uint32_t id = map[g.linear_index(v[0], v[1], v[2])];
        return detail::unit_for_region(p.boxes[id], s.bases[id], A::encode(p.values[id]));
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

    // One SR per region: walk the layer around the box, skipping its interior rows.
    parallel_for(p.boxes.size(), [&](std::size_t id) {
        const box& b = p.boxes[id];
        const index3 d = b.extent();
        shell_unit* sr = s.units.data() + s.bases[id];
        for (int z = b.lo[2] - 1; z <= b.hi[2] + 1; ++z)
            for (int y = b.lo[1] - 1; y <= b.hi[1] + 1; ++y) {
                const bool interior_row =
                    z >= b.lo[2] && z <= b.hi[2] && y >= b.lo[1] && y <= b.hi[1];
                for (int x = b.lo[0] - 1; x <= b.hi[0] + 1;
                     x = (interior_row && x == b.lo[0] - 1) ? b.hi[0] + 1 : x + 1)
                    sr[shell_unit_offset(x - b.lo[0], y - b.lo[1], z - b.lo[2], std::uint32_t(d[0]),
                                         std::uint32_t(d[1]), std::uint32_t(d[2]))] =
                        unit_at({x, y, z});
            }
    });
    return s;
}

} // namespace shell
