/// The Shell builder: from a validated partition to the unit array of shell/shell_layout.hpp, in
/// two steps so that a caller can see the structure's size before anything is allocated for it:
/// plan_shell (validates the partition and sizes every SR) and build_shell (fills the units).
#pragma once

#include "shell/parallel.hpp"
#include "shell/partition.hpp"
#include "shell/shell_structure.hpp"

#include <algorithm>
#include <atomic>
#include <cstdint>
#include <cstring>
#include <span>
#include <string>
#include <vector>

namespace shell {

/// A structure's plan: every SR's size and flags, and the region map they were planned from.
template <shell_layout Layout>
struct shell_plan {
    region_map map;                   ///< region id of every voxel (empty if planned by a lookup)
    std::vector<region_plan> regions; ///< by region id
    std::uint64_t cells = 0;          ///< entry table and every SR, in the layout's cells
    std::uint64_t units = 0;          ///< 16-byte units of the whole array (cells, then records)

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

/// Units of a structure of `cells` cells and `regions` regions: the cells, packed into whole
/// units, and the layout's records after them.
template <shell_layout Layout>
std::uint64_t structure_units(std::uint64_t cells, std::uint64_t regions) {
    constexpr std::uint64_t per_unit = sizeof(shell_unit) / Layout::cell_bytes;
    return (cells + per_unit - 1) / per_unit + Layout::records(regions);
}

/// Where a layout's records start in an array of `units` units for `regions` regions.
template <shell_layout Layout>
std::uint64_t records_at(std::uint64_t units, std::uint64_t regions) {
    return units - Layout::records(regions);
}

/// Refuses a structure whose cells or units 32-bit offsets cannot address.
template <shell_layout Layout>
void refuse_beyond_offsets(std::uint64_t cells, std::uint64_t regions, const char* what) {
    refuse_beyond_offsets<Layout>(std::max(cells, structure_units<Layout>(cells, regions)), what);
}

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
    refuse_beyond_offsets<Layout>(least, p.boxes.size(), "at least ");
}

/// Every SR's size and flags; lookup_for(id) gives what region id's plan asks its neighbourhood
/// of (a region lookup, one per region so that it may keep a hint, or a stored structure).
template <shell_layout Layout, attribute A, class LookupFor>
void plan_regions(const partition<A>& p, const LookupFor& lookup_for, shell_plan<Layout>& plan) {
    plan.regions.resize(p.boxes.size());
    parallel_for(p.boxes.size(), [&](std::size_t id) {
        plan.regions[id] = Layout::plan(p.grid, p.boxes[id], lookup_for(id));
    });
    plan.cells = Layout::entry_units(p.grid.dims);
    for (const region_plan& r : plan.regions) plan.cells += r.units;
    refuse_beyond_offsets<Layout>(plan.cells, p.boxes.size(), "");
    plan.units = structure_units<Layout>(plan.cells, p.boxes.size());
}

/// A region lookup over boxes that tile the grid, for planning: a layer lies in one region when
/// the region of its first voxel holds its last voxel too (a box that holds a layer's two corners
/// holds all of it, and tiling boxes hold every voxel once), so a face costs one lookup instead of
/// one per voxel.
template <class RegionAt>
struct tiling_lookup {
    RegionAt region_at;
    std::span<const box> boxes;

    std::uint32_t operator()(const index3& v) const { return region_at(v); }
};

template <class RegionAt>
bool in_one_region(const tiling_lookup<RegionAt>& t, const box& layer, std::uint64_t) {
    return t.boxes[t.region_at(layer.lo)].contains(layer.hi);
}

/// plan_regions through copies of region_at (one per region) over the partition's boxes, which
/// tile its grid.
template <shell_layout Layout, attribute A, class RegionAt>
void plan_tiling(const partition<A>& p, const RegionAt& region_at, shell_plan<Layout>& plan) {
    plan_regions(
        p,
        [&](std::size_t) {
            return tiling_lookup<RegionAt>{region_at, p.boxes};
        },
        plan);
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
    detail::plan_tiling(p, region_lookup(p.grid, plan.map), plan);
    return plan;
}

/// Plans the structure of a partition known to be valid (its split tree validated, say) through
/// a region lookup instead of a region map: region_at(v) names the region of voxel v. The plan
/// holds no map; build it with build_shell(p, plan, region_at).
template <shell_layout Layout, attribute A, class RegionAt>
shell_plan<Layout> plan_shell(const partition<A>& p, const RegionAt& region_at) {
    detail::check_plannable<Layout>(p);
    shell_plan<Layout> plan;
    detail::plan_tiling(p, region_at, plan);
    return plan;
}

namespace detail {

/// visit(offset, v) for every unit of the entry table: every boundary voxel v of the grid, once
/// per face it lies on, at its offset in the structure.
template <class Visit>
void for_each_entry_unit(const grid& g, Visit&& visit) {
    const index3 n = g.dims;
    for (int face = 0; face < 6; ++face) {
        const int axis = face / 2;
        box layer = grid_box(g);
        layer.lo[axis] = layer.hi[axis] = (face % 2) ? n[axis] - 1 : 0;
        for_each_voxel(layer, [&](const index3& v) {
            visit(shell_entry_offset(face, v[0], v[1], v[2], n[0], n[1], n[2]), v);
        });
    }
}

/// The unit that names region `id` of a planned partition (an outside voxel's is outside_unit).
template <attribute A, shell_layout Layout>
shell_unit region_unit(const partition<A>& p, const shell_plan<Layout>& plan,
                       std::span<const std::uint32_t> bases, std::uint32_t id) {
    const auto [lo, hi] = Layout::pack(p.boxes[id], plan.regions[id].flags);
    return shell_unit{lo, hi, bases[id], A::encode(p.values[id])};
}

inline bool same_unit(const shell_unit& a, const shell_unit& b) {
    return a.lo == b.lo && a.hi == b.hi && a.base == b.base && a.attribute == b.attribute;
}

} // namespace detail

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
    // A cell is the unit naming the voxel's region, or (narrow) a word with that unit's index in
    // the region table, which then holds the OSU and every region's unit in region order.
    const auto table = std::uint32_t(detail::records_at<Layout>(plan.units, p.boxes.size()));
    // Every region's unit, formed once: a cell copies it instead of packing its region's box, and
    // reads one array instead of four. A layout with a region table holds them there.
    std::vector<shell_unit> own_records;
    shell_unit* records = nullptr;
    if constexpr (Layout::records(1) > 0) {
        s.units[table] = detail::outside_unit;
        records = &s.units[table + 1];
    } else {
        own_records.resize(p.boxes.size());
        records = own_records.data();
    }
    parallel_for(p.boxes.size(), [&](std::size_t id) {
        records[id] = detail::region_unit(p, plan, s.bases, std::uint32_t(id));
    });
    auto put = [&](std::uint64_t cell, const RegionAt& at, const index3& v) {
        if constexpr (Layout::cell_bytes == sizeof(shell_unit))
            s.units[cell] = g.contains(v) ? records[at(v)] : detail::outside_unit;
        else
            reinterpret_cast<std::uint32_t*>(s.units.data())[cell] =
                g.contains(v) ? table + 1 + at(v) : table;
    };
    detail::for_each_entry_unit(
        g, [&](std::uint32_t offset, const index3& v) { put(offset, region_at, v); });
    parallel_for(p.boxes.size(), [&](std::size_t id) {
        const RegionAt at = region_at; // one per region: a lookup may keep a hint
        Layout::for_each_unit(
            p.boxes[id], plan.regions[id].flags,
            [&](std::uint32_t offset, const index3& v) { put(s.bases[id] + offset, at, v); });
    });
    return s;
}

namespace detail {

/// The region whose SR starts at a unit offset, in one read: bases increase by at least the
/// smallest SR, so each block of 2^shift units (2^shift <= that SR) holds at most one base, and
/// first_at[block] (the first region whose SR starts at or after the block) is the only region a
/// base in that block can be.
class base_index {
  public:
    base_index(std::span<const std::uint32_t> bases, std::uint64_t units) : bases_(bases) {
        std::uint64_t gap = units;
        for (std::size_t id = 0; id + 1 < bases.size(); ++id)
            gap = std::min<std::uint64_t>(gap, bases[id + 1] - std::min(bases[id], bases[id + 1]));
        while (shift_ < 31 && (std::uint64_t(2) << shift_) <= gap) ++shift_;
        first_at_.resize((units >> shift_) + 1);
        for (std::size_t block = 0, id = 0; block < first_at_.size(); ++block) {
            while (id < bases.size() && (std::uint64_t(bases[id]) >> shift_) < block) ++id;
            first_at_[block] = std::uint32_t(id);
        }
    }
    /// The region whose SR starts at `base`, or no_region.
    std::uint32_t region_of(std::uint32_t base) const {
        if ((std::uint64_t(base) >> shift_) >= first_at_.size()) return no_region;
        const std::uint32_t id = first_at_[base >> shift_];
        return id < bases_.size() && bases_[id] == base ? id : no_region;
    }

  private:
    std::span<const std::uint32_t> bases_;
    int shift_ = 0;
    std::vector<std::uint32_t> first_at_;
};

/// The unit a walk finds at `cell` of a stored array whose records start at `table`
/// (Layout::read_unit, bounded: a stored word may name anything), or nullptr where the cell lies
/// beyond the cells or its word names no record.
template <shell_layout Layout>
const shell_unit* stored_unit(std::span<const shell_unit> units, std::uint64_t table,
                              std::uint64_t cell) {
    constexpr std::uint64_t per_unit = sizeof(shell_unit) / Layout::cell_bytes;
    if (cell >= table * per_unit) return nullptr;
    if constexpr (per_unit == 1) {
        return &units[cell];
    } else {
        std::uint32_t word;
        std::memcpy(&word,
                    reinterpret_cast<const unsigned char*>(units.data()) + cell * sizeof word,
                    sizeof word);
        return word >= table && word < units.size() ? &units[word] : nullptr;
    }
}

/// A stored structure as the evidence for one region's plan: a face is one region when the unit
/// stored first for it names a region whose box holds the whole layer. shell_difference then
/// checks that unit, so a plan read this way is the one the partition gives or the structure is
/// refused.
template <shell_layout Layout>
struct unit_witness {
    std::span<const box> boxes;
    std::span<const shell_unit> units;
    std::uint64_t table; ///< where the stored records start
    const base_index* regions;
    std::uint64_t base; ///< the region's stored SR base
};

template <shell_layout Layout>
bool in_one_region(const unit_witness<Layout>& w, const box& layer, std::uint64_t first_unit) {
    const shell_unit* u = stored_unit<Layout>(w.units, w.table, w.base + first_unit);
    if (u == nullptr) return false;
    const std::uint32_t id = w.regions->region_of(u->base);
    return id != no_region && w.boxes[id].contains(layer.lo) && w.boxes[id].contains(layer.hi);
}

} // namespace detail

/// Plans the structure of a valid partition from a stored copy of it (`bases`, `units`, as
/// build_shell wrote them), without a region lookup: what the layout asks of the neighbourhood it
/// reads from the stored units. Check the copy with shell_difference against this plan.
template <shell_layout Layout, attribute A>
shell_plan<Layout> plan_shell_from_units(const partition<A>& p,
                                         std::span<const std::uint32_t> bases,
                                         std::span<const shell_unit> units) {
    detail::check_plannable<Layout>(p);
    if (bases.size() != p.boxes.size())
        throw partition_error("the structure holds " + std::to_string(bases.size()) +
                              " SR bases for " + std::to_string(p.boxes.size()) + " regions");
    const std::uint64_t records = Layout::records(p.boxes.size());
    const std::uint64_t table = units.size() >= records ? units.size() - records : 0;
    const detail::base_index regions(bases, table * (sizeof(shell_unit) / Layout::cell_bytes));
    shell_plan<Layout> plan;
    detail::plan_regions(
        p,
        [&](std::size_t id) {
            return detail::unit_witness<Layout>{p.boxes, units, table, &regions, bases[id]};
        },
        plan);
    return plan;
}

/// Checks that `bases` and `units` are exactly the structure build_shell(p, plan) builds, without
/// a region lookup: a unit names its region by the SR base it holds, and it is right when that
/// region's box holds the voxel the unit stands for (boxes that tile the grid, which plan_shell or
/// a validated split tree ensures, hold every voxel once). Returns an empty string, or the first
/// difference found.
template <attribute A, shell_layout Layout>
std::string shell_difference(const partition<A>& p, const shell_plan<Layout>& plan,
                             std::span<const std::uint32_t> bases,
                             std::span<const shell_unit> units) {
    const grid& g = p.grid;
    if (bases.size() != p.boxes.size() || units.size() != plan.units)
        return "it holds " + std::to_string(units.size()) + " units for " +
               std::to_string(bases.size()) + " regions where its partition needs " +
               std::to_string(plan.units) + " for " + std::to_string(p.boxes.size());
    std::uint64_t next = Layout::entry_units(g.dims);
    for (std::size_t id = 0; id < bases.size(); ++id) {
        if (bases[id] != next) return "region " + std::to_string(id) + "'s SR starts elsewhere";
        next += plan.regions[id].units;
    }
    const std::uint64_t table = detail::records_at<Layout>(plan.units, p.boxes.size());
    if constexpr (Layout::records(1) > 0) {
        // The region table, and the words that pad the cells to whole units.
        if (!detail::same_unit(units[table], detail::outside_unit))
            return "the region table's OSU differs";
        for (std::size_t id = 0; id < bases.size(); ++id)
            if (!detail::same_unit(units[table + 1 + id],
                                   detail::region_unit(p, plan, bases, std::uint32_t(id))))
                return "region " + std::to_string(id) + "'s record differs";
        const auto* bytes = reinterpret_cast<const unsigned char*>(units.data());
        if (std::any_of(bytes + plan.cells * Layout::cell_bytes, bytes + table * sizeof(shell_unit),
                        [](unsigned char c) { return c != 0; }))
            return "the words padding the cells to whole units are not zero";
    }
    const detail::base_index regions(bases, plan.cells);
    auto holds_right_unit = [&](std::uint32_t& hint, std::uint64_t at, const index3& v) {
        const shell_unit* stored = detail::stored_unit<Layout>(units, table, at);
        if (stored == nullptr) return false;
        const shell_unit& u = *stored;
        if (!g.contains(v)) return detail::same_unit(u, detail::outside_unit);
        if (bases[hint] != u.base) {
            const std::uint32_t id = regions.region_of(u.base);
            if (id == no_region) return false;
            hint = id;
        }
        return p.boxes[hint].contains(v) &&
               detail::same_unit(u, detail::region_unit(p, plan, bases, hint));
    };
    std::atomic<std::uint64_t> first_wrong{plan.cells};
    auto note_wrong = [&](std::uint64_t at) {
        for (std::uint64_t seen = first_wrong; at < seen;)
            if (first_wrong.compare_exchange_weak(seen, at)) break;
    };
    std::uint32_t hint = 0;
    detail::for_each_entry_unit(g, [&](std::uint32_t offset, const index3& v) {
        if (!holds_right_unit(hint, offset, v)) note_wrong(offset);
    });
    parallel_for(p.boxes.size(), [&](std::size_t id) {
        std::uint32_t near = std::uint32_t(id);
        Layout::for_each_unit(p.boxes[id], plan.regions[id].flags,
                              [&](std::uint32_t offset, const index3& v) {
                                  if (!holds_right_unit(near, bases[id] + offset, v))
                                      note_wrong(bases[id] + offset);
                              });
    });
    return first_wrong == plan.cells ? std::string()
                                     : "unit " + std::to_string(first_wrong.load()) + " differs";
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
