/// Partitions of a grid into box regions, the `partitioner` concept, and the validator.
///
/// A partitioner cuts a volume into non-overlapping boxes that cover the grid exactly; an
/// attribute policy then forms each region's value from its voxels. Models shipped with the
/// library: `partitioners::octree`, `partitioners::voxels`, `partitioners::custom`.
#pragma once

#include "shell/attributes.hpp"
#include "shell/box.hpp"
#include "shell/grid.hpp"
#include "shell/parallel.hpp"

#include <algorithm>
#include <atomic>
#include <concepts>
#include <cstdint>
#include <limits>
#include <span>
#include <stdexcept>
#include <string>
#include <vector>

namespace shell {

/// An invalid partition: the message names the offending boxes or voxel.
struct partition_error : std::invalid_argument {
    using std::invalid_argument::invalid_argument;
};

/// A partitioner turns a volume into boxes; `name()` says which one it is in reports.
template <class P>
concept partitioner = requires(const P& p, const volume<float>& v) {
    { p.partition(v) } -> std::convertible_to<std::vector<box>>;
    { p.name() } -> std::convertible_to<std::string>;
};

/// Region ids of every voxel (x fastest): what the builder needs to name each outside voxel's
/// region, and what a validated partition guarantees exists.
using region_map = std::vector<std::uint32_t>;

inline constexpr std::uint32_t no_region = std::numeric_limits<std::uint32_t>::max();

namespace detail {

/// validate_partition box by box, on one thread: slower, but it names the first problem.
inline region_map validate_partition_serially(const grid& g, std::span<const box> boxes) {
    region_map map(g.voxel_count(), no_region);
    for (std::size_t id = 0; id < boxes.size(); ++id) {
        const box& b = boxes[id];
        if (b.empty())
            throw partition_error("box " + std::to_string(id) + " " + to_string(b) + " is empty");
        if (!g.contains(b.lo) || !g.contains(b.hi))
            throw partition_error("box " + std::to_string(id) + " " + to_string(b) +
                                  " lies outside the grid " + to_string(g.dims));
        for (int z = b.lo[2]; z <= b.hi[2]; ++z)
            for (int y = b.lo[1]; y <= b.hi[1]; ++y)
                for (int x = b.lo[0]; x <= b.hi[0]; ++x) {
                    std::uint32_t& slot = map[g.linear_index(x, y, z)];
                    if (slot != no_region)
                        throw partition_error("boxes " + std::to_string(slot) + " " +
                                              to_string(boxes[slot]) + " and " +
                                              std::to_string(id) + " " + to_string(b) +
                                              " overlap at voxel (" + std::to_string(x) + "," +
                                              std::to_string(y) + "," + std::to_string(z) + ")");
                    slot = std::uint32_t(id);
                }
    }
    std::size_t uncovered = 0;
    std::size_t first = 0;
    for (std::size_t i = map.size(); i-- > 0;)
        if (map[i] == no_region) ++uncovered, first = i;
    if (uncovered) {
        const std::size_t nx = std::size_t(g.dims[0]), ny = std::size_t(g.dims[1]);
        throw partition_error("partition leaves a gap: voxel (" + std::to_string(first % nx) + "," +
                              std::to_string((first / nx) % ny) + "," +
                              std::to_string(first / (nx * ny)) + ") is in no box (" +
                              std::to_string(uncovered) + " voxels uncovered)");
    }
    return map;
}

} // namespace detail

/// Throws partition_error unless every region can have an id (no_region is none's).
inline void require_region_count(std::size_t regions) {
    if (regions >= no_region)
        throw partition_error("partition has " + std::to_string(regions) +
                              " regions; at most 2^32 - 2 are supported");
}

/// Checks that `boxes` are non-empty, inside the grid, pairwise disjoint and cover every voxel;
/// returns the region id of every voxel. Throws partition_error naming the first problem.
///
/// On every core: each box paints its voxels, then the map is scanned for a voxel no box painted.
/// Boxes whose sizes add up to the grid's and that leave no voxel unpainted cover it with no
/// voxel counted twice, so they are disjoint; the scan reads the map in order instead of each box
/// again. Any failure is looked at again box by box, for the message.
inline region_map validate_partition(const grid& g, std::span<const box> boxes) {
    validate(g);
    require_region_count(boxes.size());
    std::size_t voxels = 0;
    for (const box& b : boxes) {
        if (b.empty() || !g.contains(b.lo) || !g.contains(b.hi))
            return detail::validate_partition_serially(g, boxes);
        voxels += b.voxel_count();
    }
    if (voxels != g.voxel_count()) return detail::validate_partition_serially(g, boxes);
    region_map map(g.voxel_count(), no_region);
    // Boxes that overlap write the same slots from two threads: relaxed atomics make that defined.
    parallel_for(boxes.size(), [&](std::size_t id) {
        const box& b = boxes[id];
        for (int z = b.lo[2]; z <= b.hi[2]; ++z)
            for (int y = b.lo[1]; y <= b.hi[1]; ++y) {
                std::uint32_t* row = &map[g.linear_index(b.lo[0], y, z)];
                for (int x = 0; x <= b.hi[0] - b.lo[0]; ++x)
                    std::atomic_ref<std::uint32_t>(row[x]).store(std::uint32_t(id),
                                                                 std::memory_order_relaxed);
            }
    });
    constexpr std::size_t block = std::size_t(1) << 16;
    std::atomic<bool> covered{true};
    parallel_for((map.size() + block - 1) / block,
                 [&](std::size_t i) {
                     const auto first = map.begin() + std::ptrdiff_t(i * block);
                     const auto last =
                         map.begin() + std::ptrdiff_t(std::min(map.size(), (i + 1) * block));
                     if (std::find(first, last, no_region) != last) covered = false;
                 },
                 1);
    if (!covered) return detail::validate_partition_serially(g, boxes);
    return map;
}

/// The region of a voxel through a region map: a callable for the builder's lookups.
inline auto region_lookup(const grid& g, const region_map& map) {
    return [&g, &map](const index3& v) { return map[g.linear_index(v[0], v[1], v[2])]; };
}

/// Boxes with their attribute values, over a grid.
template <attribute A>
struct partition {
    using attribute_type = A;
    shell::grid grid;
    std::vector<box> boxes;
    std::vector<typename A::value_type> values;

    std::size_t regions() const { return boxes.size(); }
    double mean_voxels_per_region() const {
        return boxes.empty() ? 0.0 : double(grid.voxel_count()) / double(boxes.size());
    }
};

namespace detail {

/// The partition of boxes that tile v's grid, each region's value formed with A.
template <attribute A>
partition<A> with_values(const volume<float>& v, std::vector<box> boxes) {
    partition<A> p{v.grid, std::move(boxes), {}};
    p.values.resize(p.boxes.size());
    parallel_for(p.boxes.size(), [&](std::size_t id) { p.values[id] = A::form(v, p.boxes[id]); });
    return p;
}

} // namespace detail

/// Validates the volume and the boxes, and forms each region's value with the attribute policy A.
template <attribute A>
partition<A> make_partition(const volume<float>& v, std::vector<box> boxes) {
    require_finite(v);
    validate_partition(v.grid, boxes);
    return detail::with_values<A>(v, std::move(boxes));
}

/// Partitions a volume with a partitioner and forms the region values with A. The policies are
/// checked here, so a type that is not one fails with the requirement spelled out.
template <class A, class P>
auto make_partition(const volume<float>& v, const P& p) {
    static_assert(attribute<A>, "shell::make_partition<A>: A must model shell::attribute: a "
                                "value_type, encode(value) -> uint32_t, decode(uint32_t) -> "
                                "value_type and form(volume, box) -> value_type");
    static_assert(partitioner<P>, "shell::make_partition: P must model shell::partitioner: "
                                  "partition(const volume<float>&) -> std::vector<box> and "
                                  "name() -> std::string");
    require_finite(v);
    return make_partition<A>(v, p.partition(v));
}

} // namespace shell
