/// The Kd-rope baseline (Popov, Günther, Seidel, Slusallek 2007), the paper's comparison: a
/// kd-tree over the *same* regions as a Shell, with compact nodes (8-byte inner nodes, 48-byte
/// leaves holding box, attribute and six ropes) and Popov's rope optimisation (a rope points to
/// the deepest node containing the whole face's outside neighbourhood). The stackless walk leaves
/// a leaf through its exit face, follows that face's rope and descends to the leaf holding the
/// next voxel — the same voxel Shell's step computes, so both visit the same regions.
#pragma once

#include "shell/attributes.hpp"
#include "shell/device/kdrope_step.h"
#include "shell/partition.hpp"
#include "shell/ray.hpp"
#include "shell/shell_layout.hpp"
#include "shell/split_tree.hpp"
#include "shell/walker.hpp"

#include <array>
#include <cstddef>
#include <cstdint>
#include <span>
#include <stdexcept>
#include <vector>

namespace shell {

static_assert(sizeof(kdrope_node) == 8 && sizeof(kdrope_leaf) == 48, "Kd-rope node layouts");

template <attribute A = density>
struct kdrope_structure {
    using attribute_type = A;

    shell::grid grid;
    std::vector<kdrope_node> nodes;  ///< root at 0; an inner node's children are adjacent
    std::vector<kdrope_leaf> leaves; ///< one per region, by region id
    std::size_t depth = 0;

    std::size_t bytes() const {
        return nodes.size() * sizeof(kdrope_node) + leaves.size() * sizeof(kdrope_leaf);
    }
    /// A walk reports regions by their leaf index, which is the region id.
    std::uint32_t region_of_base(std::uint32_t base) const { return base; }
};

/// Builds the Kd-rope structure of a partition from its split tree (validated first).
template <attribute A>
kdrope_structure<A> build_kdrope(const partition<A>& p, const split_tree& tree) {
    paper_layout::check_grid(p.grid); // leaves pack their boxes like shell units
    validate_partition(p.grid, p.boxes);
    validate_split_tree(p.grid, tree, p.boxes);
    if (p.boxes.size() > KDROPE_POSITION_MASK)
        throw layout_error("Kd-rope leaf indices are 30-bit; the partition has too many regions");
    kdrope_structure<A> s;
    s.grid = p.grid;
    s.depth = tree.depth();
    s.leaves.resize(p.boxes.size());
    s.nodes.resize(1);

    using ropes = std::array<std::uint32_t, 6>;
    struct item {
        std::uint32_t source; ///< node in `tree`
        std::uint32_t target; ///< node in s.nodes
        ropes rope;
    };
    std::vector<item> todo{{0,
                            0,
                            {KDROPE_NO_ROPE, KDROPE_NO_ROPE, KDROPE_NO_ROPE, KDROPE_NO_ROPE,
                             KDROPE_NO_ROPE, KDROPE_NO_ROPE}}};
    std::vector<std::pair<std::uint32_t, ropes>> leaf_ropes;
    while (!todo.empty()) {
        const item it = todo.back();
        todo.pop_back();
        const split_node& n = tree.nodes[it.source];
        if (n.is_leaf()) {
            s.nodes[it.target] = {KDROPE_LEAF_AXIS << 30 | n.region, 0};
            leaf_ropes.push_back({n.region, it.rope});
            continue;
        }
        const std::uint32_t left = std::uint32_t(s.nodes.size());
        s.nodes.resize(s.nodes.size() + 2);
        s.nodes[it.target] = {std::uint32_t(n.axis) << 30 | std::uint32_t(n.position), left};
        item l{n.left, left, it.rope}, r{n.right, left + 1, it.rope};
        l.rope[2 * n.axis + 1] = left + 1;
        r.rope[2 * n.axis] = left;
        todo.push_back(l);
        todo.push_back(r);
    }

    // Popov's optimisation: push every rope down while one child holds the whole face.
    for (auto& [region, rope] : leaf_ropes) {
        const box& b = p.boxes[region];
        for (int face = 0; face < 6; ++face) {
            const int axis = face / 2;
            std::uint32_t at = rope[face];
            while (at != KDROPE_NO_ROPE && (s.nodes[at].meta >> 30) != KDROPE_LEAF_AXIS) {
                const kdrope_node& n = s.nodes[at];
                const int cut_axis = int(n.meta >> 30);
                const int cut = int(n.meta & KDROPE_POSITION_MASK);
                if (cut_axis == axis)
                    at = n.left + (face % 2 ? 0u : 1u);
                else if (b.hi[cut_axis] < cut)
                    at = n.left;
                else if (b.lo[cut_axis] >= cut)
                    at = n.left + 1;
                else
                    break;
            }
            rope[face] = at;
        }
        kdrope_leaf& leaf = s.leaves[region];
        leaf.lo = shell_pack_voxel(b.lo[0], b.lo[1], b.lo[2]);
        leaf.hi = shell_pack_voxel(b.hi[0], b.hi[1], b.hi[2]);
        leaf.attribute = A::encode(p.values[region]);
        leaf.reserved = 0;
        for (int face = 0; face < 6; ++face) leaf.rope[face] = rope[face];
        leaf.padding[0] = leaf.padding[1] = 0;
    }
    return s;
}

template <walk_query Q, attribute A>
shell_walk_counts count_walk(const kdrope_structure<A>& s, const walk_start& start, Q& q) {
    const auto& [ir, e] = start;
    const index3 n = s.grid.dims;
    shell_walk_counts c{};
    if (kdrope_walk(s.nodes.data(), s.leaves.data(), ir, e, n[0], n[1], n[2], &q, &c) &
        SHELL_FLAG_STEP_BOUND)
        throw std::logic_error("Kd-rope walk exceeded its step bound");
    return c;
}

template <walk_query Q, attribute A>
shell_walk_counts count_walk(const kdrope_structure<A>& s, const ray& r, Q& q) {
    return count_walk(s, start_walk(s.grid, r, q), q);
}

/// A Kd-rope walk reads leaves and, descending from a rope, nodes: both count as reads. A leaf
/// read loads its 16-byte head and one 4-byte rope, a node read its 8 bytes.
template <attribute A>
struct structure_traits<kdrope_structure<A>> {
    static constexpr const char* name = "kdrope";
    static constexpr const char* layout = paper_layout::name;
    static std::vector<std::span<const std::byte>> buffers(const kdrope_structure<A>& s) {
        return {std::as_bytes(std::span(s.nodes)), std::as_bytes(std::span(s.leaves))};
    }
    static walk_stats stats(const shell_walk_counts& c) {
        return {c.regions, c.reads + c.extra_reads, c.passes, 0,
                std::uint64_t(c.reads) * (16 + sizeof(shell_u32)) +
                    std::uint64_t(c.extra_reads) * sizeof(kdrope_node)};
    }
};

/// Walks a valid ray through s, feeding q.
template <walk_query Q, attribute A>
walk_stats walk(const kdrope_structure<A>& s, const ray& r, Q& q) {
    return structure_traits<kdrope_structure<A>>::stats(count_walk(s, r, q));
}

} // namespace shell
